"""
Recover a truncated MCAP run log (after SIGKILL, power loss or a full disk).

An MCAP file is written front to back: header, then data records (here: chunks, each followed
by its message indexes, and metadata records), and only at the end the summary and footer.
A writer killed mid-run leaves a file with no footer, which indexed readers (Foxglove,
rosbag2, ``rosbags``) refuse. This module reads such a file record by record up to the last
complete one, keeps every message of every complete chunk (and any complete loose record),
and writes a finished file.

* :func:`recover` rewrites ``IN`` into a new valid, chunked, zstd-compressed, indexed file with
  summary and statistics (the messages, times and bytes are kept; chunks are rebuilt), plus a
  fresh ``rosbag2`` metadata record; given a bag directory it also rewrites ``metadata.yaml``.
* :func:`seal_in_place` appends the missing summary and footer to a file cut at a record
  boundary, without copying it (used by the recorder when the disk is full).

Command line::

    python -m para2body_ros.recording.recover IN [OUT]

``IN`` is a ``.mcap`` file or a bag directory. Without ``OUT`` the file is recovered in
place and the original is kept beside it as ``<name>.mcap.orig``. With ``OUT``, a bag
directory ``IN`` is written as the bag directory ``OUT`` and a file as the file ``OUT``. It
prints how many messages it kept. A chunk whose CRC or compression is bad is skipped (its
record header gives its length) and the scan goes on after it; the line says how many chunks,
and how many messages by their message indexes, were skipped. A bad record header stops the
scan. Exit status: 0 when recovered (also when the input was already complete); 1 when the
input is not an MCAP file, is empty, or cannot be read; 2 when corrupt data was found: every
readable chunk was kept and written, the skipped chunks (or, after a bad record header, the
rest of the file) are lost.
"""

import argparse
from dataclasses import dataclass, field
import io
import os
from pathlib import Path
import struct
import sys
import zlib

from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import CompressionType, IndexType, Writer
import zstandard

from para2body_ros.recording.bag import (
    BagSummary,
    METADATA_FILENAME,
    TopicInfo,
    write_metadata_yaml,
)
from para2body_ros.recording.errors import RecordingError

RESERVE_NAME = '.recording-reserve'  # the recorder's spare-space file (see recorder.py)

MAGIC = b'\x89MCAP0\r\n'
_ROSBAG2 = 'rosbag2'
_VALID_OPCODES = frozenset(int(op) for op in Opcode)
_DATA_OPCODES = frozenset({Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.CHUNK,
                           Opcode.MESSAGE_INDEX, Opcode.ATTACHMENT, Opcode.METADATA})
# A record longer than this is taken as corruption, not as data.
_MAX_RECORD = 1 << 36


class CorruptMcapError(RecordingError):
    """The MCAP file holds invalid data (bad record, chunk CRC or compression)."""


@dataclass
class _Chunk:
    offset: int
    length: int
    record: Chunk
    # channel id -> [(log_time, offset in the uncompressed chunk)]
    indexes: dict
    messages: list = field(default_factory=list)
    index_offsets: dict = field(default_factory=dict)
    index_length: int = 0


@dataclass
class _Scan:
    """Everything complete in the data section of a (possibly truncated) MCAP file."""

    header: Header = None
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    chunks: list = field(default_factory=list)
    loose_messages: list = field(default_factory=list)
    metadata: list = field(default_factory=list)  # (offset, length, Metadata)
    attachments: list = field(default_factory=list)  # (offset, length, Attachment)
    counts: dict = field(default_factory=dict)
    start_ns: int = None
    end_ns: int = None
    end_offset: int = 8  # end of the last complete data record
    finished: bool = False  # a DataEnd record was found (the file was finished)
    problem: str = ''  # why scanning stopped early: '' (end or DataEnd), truncated, corrupt
    corrupt: bool = False  # scanning stopped at corrupt data
    skipped: list = field(default_factory=list)  # (offset, reason) of skipped corrupt chunks
    skipped_messages: int = 0  # messages of the skipped chunks, per their message indexes

    @property
    def message_count(self):
        return sum(self.counts.values())

    def count(self, channel_id, log_time):
        self.counts[channel_id] = self.counts.get(channel_id, 0) + 1
        if self.start_ns is None:
            self.start_ns = self.end_ns = log_time
        else:
            self.start_ns = min(self.start_ns, log_time)
            self.end_ns = max(self.end_ns, log_time)


def _stream(body):
    return ReadDataStream(io.BytesIO(body))


def _decompress(chunk):
    if chunk.compression == 'zstd':
        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == '':
        data = chunk.data
    else:
        raise CorruptMcapError(f"unsupported chunk compression '{chunk.compression}'")
    if len(data) != chunk.uncompressed_size:
        raise CorruptMcapError('chunk size does not match its header')
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise CorruptMcapError('chunk CRC mismatch')
    return data


def _chunk_records(data):
    """Yield (offset, opcode, body) of the records inside an uncompressed chunk."""
    position = 0
    while position < len(data):
        if position + 9 > len(data):
            raise CorruptMcapError('chunk ends inside a record header')
        opcode, length = struct.unpack_from('<BQ', data, position)
        end = position + 9 + length
        if end > len(data):
            raise CorruptMcapError('chunk record runs past the chunk')
        yield position, opcode, data[position + 9:end]
        position = end


def _scan(path, skip_corrupt_chunks=False):
    """
    Read a possibly truncated MCAP file; raise RecordingError if it is not MCAP at all.

    :param skip_corrupt_chunks: skip a chunk whose CRC, compression or content is bad (its
        record header gives its length, so the scan goes on after it) instead of stopping
        there. A bad record header still stops the scan: nothing after it can be located.
    """
    path = Path(path)
    try:
        f = open(path, 'rb')
    except OSError as err:
        raise RecordingError(f"cannot open '{path}': {err.strerror}") from None
    with f:
        size = os.fstat(f.fileno()).st_size
        if size == 0:
            raise RecordingError(f"'{path}' is empty")
        magic = f.read(8)
        if magic != MAGIC[:len(magic)] or len(magic) < 8:
            if magic == MAGIC[:len(magic)]:
                raise RecordingError(f"'{path}' is truncated inside the MCAP magic")
            raise RecordingError(f"'{path}' is not an MCAP file (bad magic)")
        scan = _Scan()
        position = 8
        pending = None  # the last chunk, still collecting its message indexes
        skipping = False  # the message indexes that follow belong to a skipped chunk
        while True:
            if position + 9 > size:
                if position < size:
                    scan.problem = f'truncated at byte {position} of {size}'
                elif scan.header is not None and not scan.finished:
                    scan.problem = 'file ends without a footer'
                break
            opcode, length = struct.unpack('<BQ', f.read(9))
            if opcode not in _VALID_OPCODES or length > _MAX_RECORD:
                scan.problem = f'invalid record (opcode 0x{opcode:02x}) at byte {position}'
                scan.corrupt = True
                break
            if position + 9 + length > size:
                scan.problem = f'truncated inside a record at byte {position} of {size}'
                break
            body = f.read(length)
            if scan.header is None:
                if opcode != Opcode.HEADER:
                    raise RecordingError(f"'{path}' is not a valid MCAP file: no header record")
                scan.header = Header.read(_stream(body))
                position += 9 + length
                scan.end_offset = position
                continue
            if opcode == Opcode.DATA_END or opcode not in _DATA_OPCODES:
                scan.finished = opcode == Opcode.DATA_END
                if not scan.finished:
                    scan.problem = f'summary record without data end at byte {position}'
                break
            try:
                if opcode == Opcode.MESSAGE_INDEX:
                    if pending is not None:
                        pending.index_offsets[MessageIndex.read(_stream(body)).channel_id] = (
                            position)
                        pending.index_length += 9 + length
                    elif skipping:
                        scan.skipped_messages += _index_count(body)
                else:
                    skipping = False
                    pending = _scan_data_record(scan, opcode, body, position, length)
            except (CorruptMcapError, zstandard.ZstdError, struct.error, UnicodeDecodeError,
                    ValueError) as err:
                if not (skip_corrupt_chunks and opcode == Opcode.CHUNK):
                    scan.problem = f'corrupt record at byte {position}: {err}'
                    scan.corrupt = True
                    break
                scan.skipped.append((position, str(err) or type(err).__name__))
                pending, skipping = None, True
            position += 9 + length
            scan.end_offset = position
        if scan.header is None:
            raise RecordingError(f"'{path}' is truncated before its MCAP header")
        return scan


def _index_count(body):
    """Return the number of entries of a message index record (0 if it is unreadable)."""
    try:
        return len(MessageIndex.read(_stream(body)).records)
    except (struct.error, ValueError):
        return 0


def _scan_data_record(scan, opcode, body, position, length):
    """Take one data record into the scan; return the new pending chunk (or None)."""
    if opcode == Opcode.SCHEMA:
        schema = Schema.read(_stream(body))
        scan.schemas[schema.id] = schema
    elif opcode == Opcode.CHANNEL:
        channel = Channel.read(_stream(body))
        scan.channels[channel.id] = channel
    elif opcode == Opcode.MESSAGE:
        message = Message.read(_stream(body), length)
        scan.loose_messages.append(message)
        scan.count(message.channel_id, message.log_time)
    elif opcode == Opcode.CHUNK:
        record = Chunk.read(_stream(body))
        data = _decompress(record)
        indexes = {}
        # Collect first, count after: a chunk is kept whole or not at all.
        schemas, channels, messages = [], [], []
        for offset, inner, inner_body in _chunk_records(data):
            if inner == Opcode.SCHEMA:
                schemas.append(Schema.read(_stream(inner_body)))
            elif inner == Opcode.CHANNEL:
                channels.append(Channel.read(_stream(inner_body)))
            elif inner == Opcode.MESSAGE:
                message = Message.read(_stream(inner_body), len(inner_body))
                messages.append(message)
                indexes.setdefault(message.channel_id, []).append((message.log_time, offset))
        for schema in schemas:
            scan.schemas[schema.id] = schema
        for channel in channels:
            scan.channels[channel.id] = channel
        for message in messages:
            scan.count(message.channel_id, message.log_time)
        chunk = _Chunk(position, 9 + length, record, indexes, messages)
        scan.chunks.append(chunk)
        return chunk
    elif opcode == Opcode.METADATA:
        scan.metadata.append((position, 9 + length, Metadata.read(_stream(body))))
    elif opcode == Opcode.ATTACHMENT:
        scan.attachments.append((position, 9 + length, Attachment.read(_stream(body))))
    return None


def _bag_summary(scan, file_name, custom_data=None):
    topics, counts = [], {}
    for channel_id, channel in sorted(scan.channels.items()):
        schema = scan.schemas.get(channel.schema_id)
        info = TopicInfo.from_channel(channel.topic, schema.name if schema else '',
                                      channel.message_encoding, channel.metadata)
        topics.append(info)
        counts[channel.topic] = counts.get(channel.topic, 0) + scan.counts.get(channel_id, 0)
    if custom_data is None:
        custom_data = _previous_custom_data(scan)
    return BagSummary(file_name=file_name, topics=topics, message_counts=counts,
                      start_ns=scan.start_ns or 0, end_ns=scan.end_ns or 0,
                      custom_data=custom_data)


def _previous_custom_data(scan):
    import yaml
    for _, _, record in scan.metadata:
        if record.name == _ROSBAG2 and 'serialized_metadata' in record.metadata:
            try:
                return yaml.safe_load(record.metadata['serialized_metadata']).get('custom_data')
            except (yaml.YAMLError, AttributeError):
                return None
    return None


def _statistics(scan):
    return Statistics(
        attachment_count=len(scan.attachments),
        channel_count=len(scan.channels),
        channel_message_counts=dict(scan.counts),
        chunk_count=len(scan.chunks),
        message_count=scan.message_count,
        metadata_count=len(scan.metadata),
        message_start_time=scan.start_ns or 0,
        message_end_time=scan.end_ns or 0,
        schema_count=len(scan.schemas),
    )


def seal_in_place(path, custom_data=None):
    """
    Finish a file that was cut at a record boundary by appending data end, summary and footer.

    A file that is already finished is left alone. Anything after the last complete data
    record (a partial record) is cut off first; a last chunk whose message indexes are
    missing gets them written.

    :param path: the ``.mcap`` file.
    :param custom_data: ``custom_data`` for the returned summary (default: from the file).
    :returns: a :class:`~para2body_ros.recording.bag.BagSummary` of what the file now holds.
    :raises RecordingError: if the file is not MCAP or cannot be written.
    """
    path = Path(path)
    scan = _scan(path)
    if scan.finished:
        return _bag_summary(scan, path.name, custom_data)
    builder = RecordBuilder()
    try:
        with open(path, 'r+b') as f:
            end = scan.end_offset
            last = scan.chunks[-1] if scan.chunks else None
            if last is not None and set(last.index_offsets) != set(last.indexes):
                # Rebuild the last chunk's message indexes (the writer died writing them).
                end = last.offset + last.length
                last.index_offsets, last.index_length = {}, 0
                for channel_id, records in sorted(last.indexes.items()):
                    last.index_offsets[channel_id] = end + builder.count
                    MessageIndex(channel_id=channel_id, records=records).write(builder)
                last.index_length = builder.count
            f.truncate(end)
            f.seek(end)
            DataEnd(0).write(builder)
            f.write(builder.end())
            f.write(_summary_bytes(scan, f.tell()))
            f.flush()
            os.fsync(f.fileno())
    except OSError as err:
        raise RecordingError(f"cannot finish '{path}': {err.strerror}") from None
    return _bag_summary(scan, path.name, custom_data)


def _summary_bytes(scan, summary_start):
    """Return summary, footer and closing magic, as mcap's Writer.finish lays them out."""
    builder = RecordBuilder()
    offsets = []

    def group(opcode, records):
        start = builder.count
        for record in records:
            record.write(builder)
        offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                     group_length=builder.count - start))

    group(Opcode.SCHEMA, scan.schemas.values())
    group(Opcode.CHANNEL, scan.channels.values())
    group(Opcode.STATISTICS, [_statistics(scan)])
    group(Opcode.CHUNK_INDEX, [ChunkIndex(
        message_start_time=c.record.message_start_time,
        message_end_time=c.record.message_end_time,
        chunk_start_offset=c.offset,
        chunk_length=c.length,
        message_index_offsets=dict(c.index_offsets),
        message_index_length=c.index_length,
        compression=c.record.compression,
        compressed_size=len(c.record.data),
        uncompressed_size=c.record.uncompressed_size,
    ) for c in scan.chunks])
    group(Opcode.ATTACHMENT_INDEX, [AttachmentIndex(
        offset=o, length=n, create_time=a.create_time, log_time=a.log_time,
        data_size=len(a.data), name=a.name, media_type=a.media_type,
    ) for o, n, a in scan.attachments])
    group(Opcode.METADATA_INDEX, [MetadataIndex(offset=o, length=n, name=m.name)
                                  for o, n, m in scan.metadata])
    summary_offset_start = summary_start + builder.count
    for offset in offsets:
        offset.write(builder)
    data = builder.end()
    crc = zlib.crc32(data)
    crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, 20, summary_start,
                                 summary_offset_start), crc)
    footer = RecordBuilder()
    Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
           summary_crc=crc).write(footer)
    return data + footer.end() + MAGIC


@dataclass(frozen=True)
class RecoveryResult:
    """
    What :func:`recover` did.

    :param output: the recovered ``.mcap`` path.
    :param messages: messages kept.
    :param chunks_in: complete chunks found in the input.
    :param problem: why the input ended early ('' if it was complete).
    :param corrupt: whether scanning stopped at corrupt data (the rest of the input was lost).
    :param summary: the :class:`~para2body_ros.recording.bag.BagSummary` of the output.
    :param skipped_chunks: corrupt chunks (bad CRC or compression) skipped; the scan went on
        after each.
    :param skipped_messages: messages in the skipped chunks, as their message indexes count
        them (0 where those are missing too).
    """

    output: Path
    messages: int
    chunks_in: int
    problem: str
    corrupt: bool
    summary: BagSummary
    skipped_chunks: int = 0
    skipped_messages: int = 0


def _rewrite(scan, out_path, chunk_duration_ns, chunk_bytes):
    """Write the scanned content as a new finished MCAP file; return its BagSummary."""
    summary = _bag_summary(scan, out_path.name)
    with open(out_path, 'xb') as f:
        writer = Writer(f, chunk_size=1 << 62, compression=CompressionType.ZSTD,
                        index_types=IndexType.ALL)
        writer.start(profile=scan.header.profile, library=f'{_library()} (recovered)')
        schema_ids = {}
        for old_id, schema in sorted(scan.schemas.items()):
            schema_ids[old_id] = writer.register_schema(schema.name, schema.encoding,
                                                        schema.data)
        channel_ids = {}
        for old_id, channel in sorted(scan.channels.items()):
            channel_ids[old_id] = writer.register_channel(
                channel.topic, channel.message_encoding, schema_ids.get(channel.schema_id, 0),
                channel.metadata)
        for _, _, record in scan.metadata:
            if record.name != _ROSBAG2:
                writer.add_metadata(record.name, record.metadata)
        for _, _, a in scan.attachments:
            writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        span_min = span_max = None
        size = 0
        messages = [m for c in scan.chunks for m in c.messages] + scan.loose_messages
        for m in messages:
            if m.channel_id not in channel_ids:
                continue
            if span_min is not None and (max(span_max, m.log_time) - min(span_min, m.log_time)
                                         >= chunk_duration_ns or size >= chunk_bytes):
                writer.flush()
                span_min = span_max = None
                size = 0
            writer.add_message(channel_ids[m.channel_id], m.log_time, m.data, m.publish_time,
                               m.sequence)
            span_min = m.log_time if span_min is None else min(span_min, m.log_time)
            span_max = m.log_time if span_max is None else max(span_max, m.log_time)
            size += 31 + len(m.data)
        if scan.header.profile == 'ros2':
            writer.add_metadata(_ROSBAG2,
                                {'serialized_metadata': summary.serialized_metadata()})
        writer.finish()
        f.flush()
        os.fsync(f.fileno())
    return summary


def _library():
    from para2body_ros.recording.recorder import LIBRARY
    return LIBRARY


def _bag_mcap(bag_dir):
    files = sorted(p for p in Path(bag_dir).iterdir() if p.suffix == '.mcap' and p.is_file())
    if not files:
        raise RecordingError(f"bag directory '{bag_dir}' holds no .mcap file")
    if len(files) > 1:
        raise RecordingError(
            f"bag directory '{bag_dir}' holds {len(files)} .mcap files; recover them one by one")
    return files[0]


def recover(source, destination=None, *, chunk_duration_ns=1_000_000_000, chunk_bytes=1 << 20):
    """
    Rewrite a (possibly truncated) MCAP file or bag into a valid, indexed one.

    :param source: a ``.mcap`` file or a bag directory.
    :param destination: output file (for a file) or bag directory (for a bag); ``None``
        recovers in place, keeping the original as ``<name>.mcap.orig``.
    :param chunk_duration_ns: longest sim-time span of an output chunk, in ns.
    :param chunk_bytes: largest uncompressed output chunk, in bytes.
    :returns: a :class:`RecoveryResult`.
    :raises RecordingError: if the input is not MCAP, is empty or unreadable, or the output
        cannot be written (it is never overwritten if it exists).
    """
    source = Path(source)
    if not source.exists():
        raise RecordingError(f"'{source}' does not exist")
    bag_in = source.is_dir()
    in_file = _bag_mcap(source) if bag_in else source
    scan = _scan(in_file, skip_corrupt_chunks=True)
    if scan.skipped:
        _drop_orphans(scan)
    if destination is None:
        out_file = in_file.with_name(f'.{in_file.name}.recovering')
        backup = in_file.with_name(f'{in_file.name}.orig')
        if backup.exists():
            raise RecordingError(f"'{backup}' already exists; move it away first")
    else:
        destination = Path(destination)
        if destination.exists():
            raise RecordingError(f"'{destination}' already exists")
        if bag_in:
            out_file = destination / f'{destination.name}_0.mcap'
        else:
            out_file = destination
        backup = None
    try:
        if bag_in and destination is not None:
            destination.mkdir(parents=True)
        if out_file.exists():
            out_file.unlink()
        summary = _rewrite(scan, out_file, chunk_duration_ns, chunk_bytes)
        if destination is None:
            os.replace(in_file, backup)
            os.replace(out_file, in_file)
            out_file = in_file
            summary.file_name = in_file.name
        if bag_in:
            write_metadata_yaml(out_file.parent, summary)
            if destination is None:
                (source / RESERVE_NAME).unlink(missing_ok=True)
    except OSError as err:
        raise RecordingError(f"cannot write '{out_file}': {err.strerror or err}") from None
    return RecoveryResult(output=out_file, messages=summary.message_count,
                          chunks_in=len(scan.chunks), problem=scan.problem,
                          corrupt=scan.corrupt, summary=summary,
                          skipped_chunks=len(scan.skipped),
                          skipped_messages=scan.skipped_messages)


def _drop_orphans(scan):
    """
    Leave out messages whose channel was defined only in a skipped chunk, and recount.

    They cannot be written without their channel; they are counted as skipped.
    """
    def known(message):
        return message.channel_id in scan.channels
    lost = 0
    for chunk in scan.chunks:
        kept = [m for m in chunk.messages if known(m)]
        lost += len(chunk.messages) - len(kept)
        chunk.messages = kept
    kept = [m for m in scan.loose_messages if known(m)]
    lost += len(scan.loose_messages) - len(kept)
    scan.loose_messages = kept
    if lost:
        scan.skipped_messages += lost
        scan.counts, scan.start_ns, scan.end_ns = {}, None, None
        for message in [m for c in scan.chunks for m in c.messages] + scan.loose_messages:
            scan.count(message.channel_id, message.log_time)


def main(argv=None):
    """
    Run the ``recover`` command line.

    :param argv: arguments without the program name (default: ``sys.argv[1:]``).
    :returns: the exit status.
    """
    parser = argparse.ArgumentParser(
        prog='recover',
        description='Rewrite a truncated MCAP run log (or bag directory) into a valid, '
                    'indexed one and report how many messages were kept.')
    parser.add_argument('input', help='a .mcap file or a rosbag2 bag directory')
    parser.add_argument('output', nargs='?',
                        help='output file or bag directory (default: recover in place, '
                             'keeping the original as <name>.mcap.orig)')
    args = parser.parse_args(argv)
    try:
        result = recover(args.input, args.output)
    except RecordingError as err:
        print(f'recover: error: {err}', file=sys.stderr)
        return 1
    where = result.output.parent if Path(args.input).is_dir() else result.output
    state = f'input {result.problem}' if result.problem else 'input was complete'
    line = (f'recover: kept {result.messages} messages from {result.chunks_in} complete chunks '
            f'({state}); wrote {where}')
    if Path(args.input).is_dir():
        line += f' with {METADATA_FILENAME}'
    if result.skipped_chunks:
        line += (f'; skipped {result.skipped_chunks} corrupt '
                 f'chunk{"s" if result.skipped_chunks > 1 else ""} '
                 f'({result.skipped_messages} messages lost)')
    if result.corrupt:
        print(f'{line}; the rest of the input is corrupt and was lost', file=sys.stderr)
        return 2
    if result.skipped_chunks:
        print(line, file=sys.stderr)
        return 2
    print(line)
    return 0


if __name__ == '__main__':
    sys.exit(main())
