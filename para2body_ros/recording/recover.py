"""
Recover a truncated or damaged MCAP run log; ``seal_in_place`` finishes a cut one.

Command line: ``recover IN [OUT]`` (also ``python -m para2body_ros.recording.recover``); see
doc/recording.md, "recover".
"""

import argparse
from dataclasses import dataclass, field
import errno
import io
import mmap
import os
from pathlib import Path
import re
import struct
import sys
import zlib

from mcap.data_stream import RecordBuilder
from mcap.exceptions import McapError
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
from mcap.stream_reader import breakup_chunk, StreamReader
from mcap.writer import CompressionType, IndexType, Writer
from para2body_ros import user_files
from para2body_ros.recording.bag import (
    BagSummary,
    FOXGLOVE_FRAMES_SUFFIX,
    load_yaml,
    METADATA_FILENAME,
    read_metadata_yaml,
    TopicInfo,
    write_metadata_yaml,
)
from para2body_ros.recording.errors import RecordingError
from para2body_ros.recording.mcap_format import (
    LIBRARY,
    MAGIC,
    PROFILE,
    RESERVE_NAME,
    ROSBAG2_METADATA_NAME,
)
from para2body_ros.recording.qos import dump_offered_qos_profiles, QosProfile
from para2body_ros.recording.schemas import message_definition

_HEADER = struct.Struct('<BQ')  # opcode, record length
_OPCODES = frozenset(int(op) for op in Opcode)
# Records a scan may resume at after damage (message indexes: they count what a damaged
# chunk held).
_RESUME_AT = re.compile(b'[%s]' % bytes([Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE,
                                         Opcode.CHUNK, Opcode.MESSAGE_INDEX, Opcode.ATTACHMENT,
                                         Opcode.METADATA, Opcode.DATA_END]))
#: Compressions the MCAP specification allows for chunks.
COMPRESSIONS = ('', 'zstd', 'lz4')
# An uncompressed chunk larger than this is taken as a damaged size field, not as data.
_MAX_CHUNK = 1 << 31


class CorruptMcapError(RecordingError):
    """The MCAP file holds invalid data (bad record, chunk CRC or compression)."""


class _TruncatedError(RecordingError):
    """The record at this offset runs past the end of the file."""


class _InvalidError(RecordingError):
    """The bytes at this offset are not a valid record."""


@dataclass
class _Chunk:
    offset: int
    length: int  # of the whole record, header included
    record: Chunk
    messages: list
    # channel id -> [(log_time, offset in the uncompressed chunk)], None if not computable
    indexes: dict
    index_offsets: dict = field(default_factory=dict)
    index_length: int = 0


@dataclass
class _Summary:
    """What the summary section of a file (found through its footer) says."""

    start: int = 0
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    offsets: list = field(default_factory=list)  # data record offsets it indexes
    chunk_offsets: set = field(default_factory=set)


@dataclass
class _Scan:
    """Everything valid found in a (possibly truncated or damaged) MCAP file."""

    size: int = 0
    header: Header = None
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    chunks: list = field(default_factory=list)
    loose_messages: list = field(default_factory=list)
    metadata: list = field(default_factory=list)  # (offset, length, Metadata)
    attachments: list = field(default_factory=list)  # (offset, length, Attachment)
    end_offset: int = 8  # end of the last data record read in order, without damage before
    finished: bool = False  # a DataEnd record was found
    footer: bool = False  # a valid footer and closing magic end the file
    problem: str = ''  # how the input ends early ('' when complete)
    damage: list = field(default_factory=list)  # (start, end) of skipped data-section bytes
    summary_damaged: bool = False
    damaged_tail: bool = False  # the data after the last valid record is damaged
    skipped_chunks: int = 0
    skipped_messages: int = 0
    undefined_messages: int = 0  # messages of channels defined nowhere
    repaired_lengths: int = 0  # chunks kept although their record length field was wrong
    definitions_from: str = ''  # '' or where missing channels were taken from

    def messages(self):
        return [m for c in self.chunks for m in c.messages] + self.loose_messages

    def counts(self):
        counts, start, end = {}, None, None
        for m in self.messages():
            counts[m.channel_id] = counts.get(m.channel_id, 0) + 1
            start = m.log_time if start is None else min(start, m.log_time)
            end = m.log_time if end is None else max(end, m.log_time)
        return counts, start, end


def _natural_length(record):
    """Return the length the record's own fields give it (what a writer puts in its header)."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.count - 9


def _chunk_length(data, position):
    """Return a chunk's record length from its compression and data size fields."""
    try:
        compression_length, = struct.unpack_from('<I', data, position + 9 + 28)
        if compression_length > 16:
            raise _InvalidError('chunk compression name too long')
        data_length, = struct.unpack_from('<Q', data, position + 9 + 32 + compression_length)
    except struct.error:
        raise _TruncatedError() from None
    return 32 + compression_length + 8 + data_length


def _record_at(data, position, opcode=None):
    """
    Parse the record at ``position`` with mcap's stream reader.

    A chunk's extent comes from its own size fields, so that a damaged record length does not
    lose a chunk whose content checks out; every other record must fill its length exactly.

    :param opcode: the opcode to assume (where the summary says a chunk starts) instead of
        the one in the file.
    :returns: ``(record, end)``.
    :raises _TruncatedError: if the record runs past the end of the file.
    :raises _InvalidError: if the bytes are no valid record.
    """
    size = len(data)
    if position + 9 > size:
        raise _TruncatedError()
    found, length = _HEADER.unpack_from(data, position)
    opcode = found if opcode is None else opcode
    if opcode not in _OPCODES:
        raise _InvalidError(f'unknown opcode 0x{opcode:02x}')
    natural = _chunk_length(data, position) if opcode == Opcode.CHUNK else length
    end = position + 9 + natural
    if end > size:
        raise _TruncatedError()
    body = data[position:end]
    if natural != length or opcode != found:
        body = _HEADER.pack(opcode, natural) + body[9:]
    reader = StreamReader(io.BytesIO(body), skip_magic=True, emit_chunks=True,
                          validate_crcs=True, record_size_limit=None)
    try:
        record = next(iter(reader.records))
        if opcode != Opcode.CHUNK and _natural_length(record) != length:
            raise _InvalidError('record content does not fill its length')
    except (McapError, ValueError, struct.error, StopIteration, MemoryError,
            OverflowError) as err:
        raise _InvalidError(str(err) or type(err).__name__) from None
    return record, end


def _expand(chunk):
    """
    Check a chunk (compression, size, CRC) with mcap's ``breakup_chunk`` and take it apart.

    :returns: ``(messages, schemas, channels, indexes)``; ``indexes`` maps channel ids to the
        ``(log_time, offset)`` entries of their message index (None if offsets are unknown).
    :raises _InvalidError: if the chunk does not check out.
    """
    if chunk.compression not in COMPRESSIONS:
        raise _InvalidError(f"unsupported chunk compression '{chunk.compression}'")
    if chunk.uncompressed_size > _MAX_CHUNK:
        raise _InvalidError('chunk size field out of range')
    try:
        records = breakup_chunk(chunk, validate_crc=True)
    except Exception as err:  # noqa: BLE001 - any decoder failure on damaged bytes
        raise _InvalidError(str(err) or type(err).__name__) from None
    messages, schemas, channels, indexes, offset = [], [], [], {}, 0
    for record in records:
        if isinstance(record, Message):
            messages.append(record)
            indexes.setdefault(record.channel_id, []).append((record.log_time, offset))
            offset += 9 + 22 + len(record.data)
        else:
            (schemas if isinstance(record, Schema) else channels).append(record)
            offset += 9 + _natural_length(record)
    if offset != chunk.uncompressed_size:
        if not chunk.uncompressed_crc:
            raise _InvalidError('chunk content does not match its size')
        indexes = None  # records mcap does not know: the offsets are unknown
    return messages, schemas, channels, indexes


def _valid_at(data, position, scan, summary):
    """Return ``(record, end)`` if a record to resume at starts at ``position``, else None."""
    try:
        record, end = _record_at(data, position)
        if isinstance(record, Chunk):
            _expand(record)
            return record, end
        if isinstance(record, Message) and not (record.channel_id in scan.channels
                                                or record.channel_id in summary.channels):
            return None
        if isinstance(record, (Schema, Channel, Message, MessageIndex, Metadata)):
            # No CRC here: the next record must start where this one ends.
            if end + 9 <= len(data):
                opcode, length = _HEADER.unpack_from(data, end)
                if opcode not in _OPCODES or end + 9 + length > len(data):
                    return None
        return record, end
    except (_InvalidError, _TruncatedError):
        return None


def _resume(data, start, length, scan, summary):
    """
    Find where to go on after damage at ``start``: the next offset holding a valid record.

    Tried in order: the end the damaged record's header gives, then every offset up to the
    next record the summary indexes, then that record (a chunk counts only if its CRC checks
    out), and so on to the end of the file.

    :returns: the offset, or None if no valid record follows.
    """
    size = len(data)
    if length is not None and start + 9 + length < size:
        skip_to = start + 9 + length
        if _valid_at(data, skip_to, scan, summary) is not None:
            return skip_to
    while start < size:
        known = next((o for o in summary.offsets if o > start), size)
        for match in _RESUME_AT.finditer(data, start + 1, known):
            position = match.start()
            if position + 9 > size:
                break
            opcode, length = _HEADER.unpack_from(data, position)
            if opcode != Opcode.CHUNK and position + 9 + length > size:
                continue  # a chunk's extent comes from its own fields: try it anyway
            if _valid_at(data, position, scan, summary) is not None:
                return position
        if known < size and _valid_at(data, known, scan, summary) is not None:
            return known
        start = known
    return None


def _read_summary(data):
    """Read the summary section through the footer; what it yields only guides the scan."""
    summary = _Summary()
    size = len(data)
    footer_at = size - 8 - 9 - 20
    if footer_at < 8 or data[size - 8:] != MAGIC:
        return summary
    try:
        footer, _ = _record_at(data, footer_at)
    except (_InvalidError, _TruncatedError):
        return summary
    if not isinstance(footer, Footer) or not 8 < footer.summary_start <= footer_at:
        return summary
    summary.start = footer.summary_start
    position = footer.summary_start
    while position < footer_at:
        try:
            record, position = _record_at(data, position)
        except (_InvalidError, _TruncatedError):
            break
        if isinstance(record, Schema):
            summary.schemas[record.id] = record
        elif isinstance(record, Channel):
            summary.channels[record.id] = record
        elif isinstance(record, ChunkIndex):
            summary.offsets.append(record.chunk_start_offset)
            summary.chunk_offsets.add(record.chunk_start_offset)
        elif isinstance(record, (MetadataIndex, AttachmentIndex)):
            summary.offsets.append(record.offset)
    summary.offsets = sorted(o for o in set(summary.offsets) if 8 < o < summary.start)
    return summary


def _open(path):
    try:
        f = user_files.open_regular(path)  # never a FIFO or a device
    except user_files.UserFileError as err:
        raise RecordingError(f"'{path}': {err.problem}") from None
    with f:
        size = os.fstat(f.fileno()).st_size
        if size == 0:
            raise RecordingError(f"'{path}' is empty")
        try:
            return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        except OSError as err:
            raise RecordingError(f"cannot read '{path}': {err.strerror}") from None


def _scan(path):
    """
    Read every valid record of a possibly truncated or damaged MCAP file.

    :raises RecordingError: if the file is empty, unreadable, or holds no MCAP data at all.
    """
    path = Path(path)
    data = _open(path)
    try:
        return _scan_data(path, data)
    finally:
        data.close()


def _scan_data(path, data):
    scanner = _Scanner(data)
    scanner.read_header(path)
    scanner.read_records()
    _complete_definitions(scanner.scan, scanner.summary)
    return scanner.scan


class _Scanner:
    """One pass over the records of a file, front to back, resuming after damage."""

    def __init__(self, data):
        self.data = data
        self.size = len(data)
        self.scan = _Scan(size=self.size)
        self.magic_ok = data[:8] == MAGIC
        self.summary = _read_summary(data) if self.magic_ok else _Summary()
        self.position = 8
        self.pending = None  # the last chunk, collecting its message indexes
        self.after_damage = False  # damage was skipped since the last chunk
        self.uncounted = False  # damage was skipped that may have been a chunk
        self.in_summary = False

    def read_header(self, path):
        """Read magic and header record, or find the first valid record after them."""
        data, scan = self.data, self.scan
        if self.size < 8 and data[:] == MAGIC[:self.size]:
            raise RecordingError(f"'{path}' is truncated inside the MCAP magic")
        try:
            record, end = _record_at(data, 8)
            problem = None if isinstance(record, Header) else 'no header record'
        except _TruncatedError:
            problem = 'truncated before its MCAP header'
        except _InvalidError:
            problem = 'no header record'
        if problem is None:
            scan.header = record
            self.position = scan.end_offset = end
            if not self.magic_ok:
                scan.damage.append((0, 8))
            return
        found = _resume(data, 7, None, scan, self.summary)
        if found is None:
            if not self.magic_ok:
                raise RecordingError(f"'{path}' is not an MCAP file (bad magic)")
            if problem == 'no header record':
                raise RecordingError(f"'{path}' is not a valid MCAP file: {problem}")
            raise RecordingError(f"'{path}' is {problem}")
        scan.damage.append((8 if self.magic_ok else 0, found))
        self.position = found

    def read_records(self):
        """Read every record up to the footer, skipping damaged bytes."""
        scan = self.scan
        while self.position < self.size:
            try:
                record, end, content = self._next_record()
            except (_InvalidError, _TruncatedError) as err:
                if not self._skip_damage(isinstance(err, _TruncatedError)):
                    break
                continue
            if isinstance(record, Footer):
                scan.footer = end == self.size - 8 and self.data[end:] == MAGIC
                break
            if self.in_summary or type(record) in _SUMMARY_TYPES:
                self.in_summary = True
                if isinstance(record, Schema):
                    self.summary.schemas.setdefault(record.id, record)
                elif isinstance(record, Channel):
                    self.summary.channels.setdefault(record.id, record)
            else:
                self._take(record, end, content)
                if not scan.damage:
                    scan.end_offset = self.position if isinstance(record, DataEnd) else end
            self.position = end
        if not scan.problem and not scan.footer:
            scan.problem = 'file ends without a footer' if not scan.finished else 'footer missing'

    def _next_record(self):
        """Return ``(record, end, content of a chunk)`` at the current position."""
        data, position = self.data, self.position
        try:
            record, end = _record_at(data, position)
        except _InvalidError:
            # Its record header may be all that is damaged: a chunk whose CRC checks out (or
            # that the summary indexes here) is kept.
            forced = self._chunk_at(position)
            if forced is None:
                raise
            return forced
        return record, end, _expand(record) if isinstance(record, Chunk) else None

    def _chunk_at(self, position):
        """Return ``(chunk, end, content)`` if a chunk with messages starts here, else None."""
        try:
            record, end = _record_at(self.data, position, Opcode.CHUNK)
            if not (record.uncompressed_crc or position in self.summary.chunk_offsets):
                return None
            content = _expand(record)
        except (_InvalidError, _TruncatedError):
            return None
        return (record, end, content) if content[0] else None

    def _skip_damage(self, truncated):
        """Go on at the next valid record; return False if there is none."""
        scan, data, position = self.scan, self.data, self.position
        length = _HEADER.unpack_from(data, position)[1] if position + 9 <= self.size else None
        found = _resume(data, position, length, scan, self.summary)
        self.after_damage = True
        if found is None and truncated:
            scan.problem = f'truncated at byte {position} of {self.size}'
            return False
        if self.in_summary:
            scan.summary_damaged = True
        else:
            scan.damage.append((position, self.size if found is None else found))
            if data[position] == Opcode.CHUNK or position in self.summary.chunk_offsets:
                scan.skipped_chunks += 1
            else:
                self.uncounted = True
        if found is None:
            scan.damaged_tail = not self.in_summary
            scan.problem = f'damaged from byte {position} to its end'
            return False
        self.position = found
        return True

    def _take(self, record, end, content):
        """Keep one data record."""
        scan, position = self.scan, self.position
        if isinstance(record, MessageIndex):
            pending = self.pending
            if pending is not None and (not self.after_damage or _indexes(pending, record)):
                pending.index_offsets[record.channel_id] = position
                pending.index_length += end - position
            else:
                # Message indexes without their chunk: they count what damage took.
                scan.skipped_messages += len(record.records)
                if self.uncounted:
                    scan.skipped_chunks += 1
                    self.uncounted = False
            return
        self.pending, self.uncounted, self.after_damage = None, False, False
        if isinstance(record, Chunk):
            messages, schemas, channels, indexes = content
            scan.schemas.update((schema.id, schema) for schema in schemas)
            scan.channels.update((channel.id, channel) for channel in channels)
            if _HEADER.unpack_from(self.data, position) != (Opcode.CHUNK, end - position - 9):
                scan.repaired_lengths += 1
            self.pending = _Chunk(position, end - position, record, messages, indexes)
            scan.chunks.append(self.pending)
        elif isinstance(record, Schema):
            scan.schemas[record.id] = record
        elif isinstance(record, Channel):
            scan.channels[record.id] = record
        elif isinstance(record, Message):
            scan.loose_messages.append(record)
        elif isinstance(record, Metadata):
            scan.metadata.append((position, end - position, record))
        elif isinstance(record, Attachment):
            scan.attachments.append((position, end - position, record))
        elif isinstance(record, DataEnd):
            scan.finished = self.in_summary = True
        elif isinstance(record, Header):
            scan.damage.append((position, end))


def _indexes(chunk, index):
    """Whether a message index found after damage indexes ``chunk`` (by its log times)."""
    if chunk.indexes is None:
        return True
    times = [t for t, _ in chunk.indexes.get(index.channel_id, ())]
    return times == [t for t, _ in index.records]


_SUMMARY_TYPES = frozenset({ChunkIndex, AttachmentIndex, Statistics, MetadataIndex,
                            SummaryOffset})


def _complete_definitions(scan, summary):
    """Take channels and schemas defined only in damaged chunks from the summary."""
    used = {m.channel_id for m in scan.messages()}
    for channel_id in sorted(used - set(scan.channels)):
        channel = summary.channels.get(channel_id)
        if channel is not None:
            scan.channels[channel_id] = channel
            scan.definitions_from = 'the summary'
    for channel in scan.channels.values():
        if channel.schema_id and channel.schema_id not in scan.schemas:
            schema = summary.schemas.get(channel.schema_id)
            if schema is not None:
                scan.schemas[schema.id] = schema
                scan.definitions_from = 'the summary'


def _definitions_from_bag(scan, bag_metadata):
    """
    Rebuild channels missing everywhere in the file from the bag's ``metadata.yaml``.

    The recorder numbers channels, and schemas by first use, from 1 in the order of
    ``metadata.yaml``'s topics, so ids can be matched for its own files only.
    """
    if bag_metadata is None or (scan.header is not None
                                and not scan.header.library.startswith(LIBRARY.split(';')[0])):
        return
    used = {m.channel_id for m in scan.messages()}
    if used <= set(scan.channels):
        return
    try:
        topics = [entry['topic_metadata'] for entry in bag_metadata['topics_with_message_count']]
        rebuilt_schemas, rebuilt_channels = {}, {}
        for channel_id, topic in enumerate(topics, start=1):
            type_name = str(topic['type'])
            schema_id = rebuilt_schemas.setdefault(type_name, len(rebuilt_schemas) + 1)
            profiles = [QosProfile.from_dict(p) for p in topic.get('offered_qos_profiles') or []]
            rebuilt_channels[channel_id] = Channel(
                id=channel_id, topic=str(topic['name']), schema_id=schema_id,
                message_encoding=str(topic.get('serialization_format', 'cdr')),
                metadata={'offered_qos_profiles': dump_offered_qos_profiles(profiles),
                          'topic_type_hash': str(topic.get('type_description_hash', ''))})
    except (KeyError, TypeError, ValueError, AttributeError, RecordingError):
        return
    for channel_id in sorted(used - set(scan.channels)):
        channel = rebuilt_channels.get(channel_id)
        if channel is None:
            continue
        scan.channels[channel_id] = channel
        scan.definitions_from = METADATA_FILENAME
        if channel.schema_id not in scan.schemas:
            type_name = next(t for t, i in rebuilt_schemas.items() if i == channel.schema_id)
            try:
                text = message_definition(type_name).text.encode('utf-8')
            except RecordingError:
                text = b''
            scan.schemas[channel.schema_id] = Schema(
                id=channel.schema_id, name=type_name, encoding='ros2msg', data=text)


def _drop_orphans(scan):
    """Leave out messages whose channel is defined nowhere; count them as lost."""
    lost = 0
    for chunk in scan.chunks:
        kept = [m for m in chunk.messages if m.channel_id in scan.channels]
        lost += len(chunk.messages) - len(kept)
        chunk.messages = kept
    kept = [m for m in scan.loose_messages if m.channel_id in scan.channels]
    lost += len(scan.loose_messages) - len(kept)
    scan.loose_messages = kept
    scan.undefined_messages = lost


def _bag_summary(scan, file_name, custom_data=None):
    counts_by_id, start, end = scan.counts()
    topics, counts = [], {}
    for channel_id, channel in sorted(scan.channels.items()):
        schema = scan.schemas.get(channel.schema_id)
        try:
            info = TopicInfo.from_channel(channel.topic, schema.name if schema else '',
                                          channel.message_encoding, channel.metadata)
        except (RecordingError, TypeError, ValueError):
            info = TopicInfo(channel.topic, schema.name if schema else '', (),
                             channel.metadata.get('topic_type_hash', ''),
                             channel.message_encoding)
        topics.append(info)
        counts[channel.topic] = counts.get(channel.topic, 0) + counts_by_id.get(channel_id, 0)
    if custom_data is None:
        custom_data = _previous_custom_data(scan)
    return BagSummary(file_name=file_name, topics=topics, message_counts=counts,
                      start_ns=start or 0, end_ns=end or 0, custom_data=custom_data)


def _previous_custom_data(scan):
    for _, _, record in scan.metadata:
        if record.name == ROSBAG2_METADATA_NAME and 'serialized_metadata' in record.metadata:
            try:
                custom = load_yaml(record.metadata['serialized_metadata'],
                                   ROSBAG2_METADATA_NAME).get('custom_data')
            except (RecordingError, AttributeError):
                return None
            if isinstance(custom, dict):
                return {str(k): str(v) for k, v in custom.items()}
            return None
    return None


def _statistics(scan):
    counts, start, end = scan.counts()
    return Statistics(
        attachment_count=len(scan.attachments),
        channel_count=len(scan.channels),
        channel_message_counts=counts,
        chunk_count=len(scan.chunks),
        message_count=sum(counts.values()),
        metadata_count=len(scan.metadata),
        message_start_time=start or 0,
        message_end_time=end or 0,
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
    :raises RecordingError: if the file is not MCAP, holds damaged data (use :func:`recover`)
        or cannot be written.
    """
    path = Path(path)
    scan = _scan(path)
    if scan.damage or scan.header is None:
        raise CorruptMcapError(f"'{path}' holds damaged data; run recover on it")
    if scan.finished and scan.footer:
        return _bag_summary(scan, path.name, custom_data)
    builder = RecordBuilder()
    try:
        with open(path, 'r+b') as f:
            end = scan.end_offset
            last = scan.chunks[-1] if scan.chunks else None
            if (last is not None and last.indexes is not None
                    and set(last.index_offsets) != set(last.indexes)):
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
    :param chunks_in: valid chunks found in the input.
    :param problem: how the input ended early ('' if it was complete).
    :param corrupt: whether the input ends in damaged data (after its last valid record).
    :param summary: the :class:`~para2body_ros.recording.bag.BagSummary` of the output.
    :param skipped_chunks: damaged chunks skipped; the scan went on at the next valid record.
    :param skipped_messages: messages lost: those of the skipped chunks, as their message
        indexes count them (0 where those are damaged too), and ``undefined_messages``.
    :param undefined_messages: messages left out because their channel is defined nowhere
        (it was only in damaged records).
    :param skipped_bytes: bytes of the data section skipped as damaged.
    :param notes: what else was repaired, as short phrases for the report line.
    """

    output: Path
    messages: int
    chunks_in: int
    problem: str
    corrupt: bool
    summary: BagSummary
    skipped_chunks: int = 0
    skipped_messages: int = 0
    undefined_messages: int = 0
    skipped_bytes: int = 0
    notes: tuple = ()


def _rewrite(scan, out_path, chunk_duration_ns, chunk_bytes):
    """Write the scanned content as a new finished MCAP file; return its BagSummary."""
    summary = _bag_summary(scan, out_path.name)
    with open(out_path, 'xb') as f:
        writer = Writer(f, chunk_size=1 << 62, compression=CompressionType.ZSTD,
                        index_types=IndexType.ALL)
        profile = scan.header.profile if scan.header is not None else _guess_profile(scan)
        writer.start(profile=profile, library=f'{LIBRARY} (recovered)')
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
            if record.name != ROSBAG2_METADATA_NAME:
                writer.add_metadata(record.name, record.metadata)
        for _, _, a in scan.attachments:
            writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        span_min = span_max = None
        size = 0
        for m in scan.messages():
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
        if profile == PROFILE:
            writer.add_metadata(ROSBAG2_METADATA_NAME,
                                {'serialized_metadata': summary.serialized_metadata()})
        writer.finish()
        f.flush()
        os.fsync(f.fileno())
    return summary


def _guess_profile(scan):
    cdr = any(c.message_encoding == 'cdr' for c in scan.channels.values())
    return PROFILE if cdr else ''


def _bag_mcap(bag_dir):
    # sim_node's optional Foxglove transforms file is not part of the rosbag2 log.
    files = sorted(p for p in Path(bag_dir).iterdir() if p.suffix == '.mcap' and p.is_file()
                   and not p.name.endswith(FOXGLOVE_FRAMES_SUFFIX))
    if not files:
        raise RecordingError(f"bag directory '{bag_dir}' holds no .mcap file")
    if len(files) > 1:
        raise RecordingError(
            f"bag directory '{bag_dir}' holds {len(files)} .mcap files; recover them one by one")
    return files[0]


def _bag_metadata(in_file):
    """Return the ``metadata.yaml`` mapping beside ``in_file`` that lists it, or None."""
    try:
        info = read_metadata_yaml(in_file.parent)
        return info if in_file.name in info['relative_file_paths'] else None
    except (RecordingError, TypeError, KeyError):
        return None


def _no_space_error(err, out_file, in_file, size):
    if isinstance(err, OSError) and err.errno in (errno.ENOSPC, errno.EDQUOT):
        return RecordingError(
            f'no space left on the device of {str(out_file.parent)!r} for the recovered copy '
            f'(about {max(1, size // 1_000_000)} MB); {in_file} is unchanged; recover to a '
            f'path on another file system: recover {in_file} OUT')
    reason = err.strerror if isinstance(err, OSError) and err.strerror else err
    return RecordingError(f"cannot write '{out_file}': {reason}; {in_file} is unchanged")


def recover(source, destination=None, *, chunk_duration_ns=1_000_000_000, chunk_bytes=1 << 20):
    """
    Rewrite a (possibly truncated or damaged) MCAP file or bag into a valid, indexed one.

    :param source: a ``.mcap`` file or a bag directory.
    :param destination: output file (for a file) or bag directory (for a bag); ``None``
        recovers in place, keeping the original as ``<name>.mcap.orig``.
    :param chunk_duration_ns: longest sim-time span of an output chunk, in ns.
    :param chunk_bytes: largest uncompressed output chunk, in bytes.
    :returns: a :class:`RecoveryResult`.
    :raises RecordingError: if the input is not MCAP, is empty or unreadable, holds no
        complete message (truncated inside its first chunk: nothing is written), or the output
        cannot be written (it is never overwritten if it exists, and the input is unchanged).
    """
    source = Path(source)
    if not source.exists():
        raise RecordingError(f"'{source}' does not exist")
    bag_in = source.is_dir()
    in_file = _bag_mcap(source) if bag_in else source
    scan = _scan(in_file)
    _definitions_from_bag(scan, _bag_metadata(in_file))
    _drop_orphans(scan)
    if not scan.messages():
        raise RecordingError(f"nothing to recover: '{in_file}' holds no complete message "
                             f'({_nothing_kept(scan)}); nothing written, the input is unchanged')
    if destination is None:
        out_file = in_file.with_name(f'.{in_file.name}.recovering')
        backup = in_file.with_name(f'{in_file.name}.orig')
        if backup.exists():
            raise RecordingError(f"'{backup}' already exists; move it away first")
        # A crash leaves the recorder's spare space behind: this is when it is freed.
        (in_file.parent / RESERVE_NAME).unlink(missing_ok=True)
    else:
        destination = Path(destination)
        if destination.exists():
            raise RecordingError(f"'{destination}' already exists")
        out_file = destination / f'{destination.name}_0.mcap' if bag_in else destination
    made_dir = False
    try:
        if bag_in and destination is not None:
            destination.mkdir(parents=True)
            made_dir = True
        out_file.unlink(missing_ok=True)
        summary = _rewrite(scan, out_file, chunk_duration_ns, chunk_bytes)
    except (OSError, ValueError) as err:
        out_file.unlink(missing_ok=True)
        if made_dir:
            try:
                destination.rmdir()
            except OSError:
                pass
        raise _no_space_error(err, out_file, in_file, scan.size) from None
    try:
        if destination is None:
            os.replace(in_file, backup)
            os.replace(out_file, in_file)
            out_file = in_file
            summary.file_name = in_file.name
        if bag_in:
            write_metadata_yaml(out_file.parent, summary)
    except OSError as err:
        raise RecordingError(f"cannot write '{out_file}': {err.strerror or err}") from None
    return RecoveryResult(
        output=out_file, messages=summary.message_count, chunks_in=len(scan.chunks),
        problem=scan.problem, corrupt=scan.damaged_tail, summary=summary,
        skipped_chunks=scan.skipped_chunks,
        skipped_messages=scan.skipped_messages + scan.undefined_messages,
        undefined_messages=scan.undefined_messages,
        skipped_bytes=sum(end - start for start, end in scan.damage), notes=_notes(scan))


def _nothing_kept(scan):
    """Say why a scan kept no message: how the input ends and what was lost."""
    parts = [f'input {scan.problem}' if scan.problem else 'input complete, with no message']
    lost = scan.skipped_messages
    if scan.skipped_chunks:
        parts.append(f'{scan.skipped_chunks} corrupt chunk{"s" if scan.skipped_chunks > 1 else ""}'
                     f' skipped ({lost} messages lost)')
    if scan.undefined_messages:
        parts.append(f'{scan.undefined_messages} messages of undefined channels lost')
    return '; '.join(parts)


def _notes(scan):
    notes = []
    if scan.header is None:
        notes.append('damaged MCAP header')
    elif scan.damage and scan.damage[0] == (0, 8):
        notes.append('damaged MCAP magic')
    if scan.repaired_lengths:
        notes.append(f'{scan.repaired_lengths} damaged chunk record header'
                     f'{"s" if scan.repaired_lengths > 1 else ""} repaired (content intact)')
    if scan.definitions_from:
        notes.append(f'channels taken from {scan.definitions_from}')
    if scan.summary_damaged:
        notes.append('damaged summary rebuilt')
    return tuple(notes)


def main(argv=None):
    """
    Run the ``recover`` command line.

    :param argv: arguments without the program name (default: ``sys.argv[1:]``).
    :returns: the exit status: 0 recovered, 1 nothing recoverable or output not written, 2
        recovered but damaged data was skipped.
    """
    parser = argparse.ArgumentParser(
        prog='recover',
        description='Rewrite a truncated or damaged MCAP run log (or bag directory) into a '
                    'valid, indexed one and report how many messages were kept.')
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
    line = (f'recover: kept {result.messages} messages from {result.chunks_in} valid chunks '
            f'({state}); wrote {where}')
    if Path(args.input).is_dir():
        line += f' with {METADATA_FILENAME}'
    if result.skipped_chunks:
        line += (f'; skipped {result.skipped_chunks} corrupt '
                 f'chunk{"s" if result.skipped_chunks > 1 else ""} '
                 f'({result.skipped_messages - result.undefined_messages} messages lost)')
    if result.undefined_messages:
        line += f'; {result.undefined_messages} messages of undefined channels lost'
    if result.skipped_bytes:
        line += f'; {result.skipped_bytes} damaged bytes skipped'
    for note in result.notes:
        line += f'; {note}'
    if result.skipped_bytes or result.skipped_messages:
        print(line, file=sys.stderr)
        return 2
    print(line)
    return 0


if __name__ == '__main__':
    sys.exit(main())
