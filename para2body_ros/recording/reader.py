"""
Read a ROS 2 MCAP run log without ROS: topics, recorded QoS, messages and their decoding.

A log is given as a rosbag2 bag directory (``metadata.yaml`` beside ``<bag>_0.mcap``; a
directory holding exactly one ``.mcap`` and no ``metadata.yaml`` is accepted too) or as a bare
``.mcap`` file. :class:`RunLog` opens it and checks, with a one-line reason on failure
(:class:`~para2body_ros.recording.RecordingError`), that it is an MCAP file with the ``ros2``
profile and a summary section (a log cut short by a crash has none: ``recover`` repairs it)
that matches its CRC; reading checks each chunk's header against the summary's index and the
message counts against its statistics, so damage is reported, never skipped.

Messages come out in log-time order as :class:`LogMessage` (raw CDR bytes, as recorded).
:class:`MessageDecoder` turns them into message objects with the ``rosbags`` type system,
built from the schema texts stored in the file, so a log decodes on a machine without ROS and
without the message packages. The objects have the ROS field names
(``msg.pose.position.z``); :meth:`MessageDecoder.decode` also checks that the CDR payload is
consumed exactly, since a wrong schema can otherwise decode silently.

Example::

    with RunLog('runs/case1_0001') as log:
        decoder = MessageDecoder(log)
        for message in log.messages(topics=['/cargo/pose']):
            pose = decoder.decode(message)
            print(message.log_time_ns, pose.pose.position.z)
"""

from dataclasses import dataclass
import io
from pathlib import Path
import struct
import zlib

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import DataEnd, Metadata, Statistics
from mcap.stream_reader import StreamReader
from para2body_ros import user_files
from para2body_ros.recording.bag import METADATA_FILENAME, read_metadata_yaml, TopicInfo
from para2body_ros.recording.errors import RecordingError
import zstandard

MAGIC = b'\x89MCAP0\r\n'
"""The 8 bytes every MCAP file starts with."""

ROS2_PROFILE = 'ros2'
"""The MCAP header profile of ROS 2 logs."""

MAX_ROS_TIME_NS = (2**31 - 1) * 1_000_000_000 + 999_999_999
"""The latest time a ROS message can carry (``builtin_interfaces/Time``: int32 seconds)."""

# What the mcap reader raises on damaged input (it has no single base class for all of them).
READ_ERRORS = (McapError, zstandard.ZstdError, struct.error, ValueError, EOFError, KeyError,
               IndexError, UnicodeDecodeError, OSError, OverflowError, MemoryError)

# Opcode, record length, then the fixed fields of a chunk record up to the compression name's
# length (MCAP spec, Chunk).
_CHUNK_HEAD = struct.Struct('<BQQQQII')
# The footer record: opcode, length, summary start, summary offset start, summary CRC.
_FOOTER = struct.Struct('<BQQQI')
_NS = 1e9


def _first_line(err):
    text = str(err).strip() or type(err).__name__
    return text.splitlines()[0]


@dataclass(frozen=True)
class LogMessage:
    """
    One recorded message.

    :param topic: the topic name.
    :param type_name: the message type, ``pkg/msg/Type`` (the schema name).
    :param log_time_ns: log time, in ns (sim time in our logs).
    :param publish_time_ns: publish time, in ns.
    :param data: the serialised message (CDR), as recorded.
    :param channel_id: the MCAP channel id.
    """

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    channel_id: int


def _describe(value):
    """Return a short description of a metadata value, never the whole of a large one."""
    if value is None:
        return 'missing'
    if isinstance(value, str):
        return repr(value if len(value) <= 40 else value[:40] + '...')
    return f'a {type(value).__name__}'


def read_bag_info(bag_dir):
    """
    Return the ``rosbag2_bagfile_information`` mapping of a bag directory's ``metadata.yaml``.

    :raises RecordingError: if the file cannot be read, is not UTF-8 YAML or not rosbag2
        metadata.
    """
    path = Path(bag_dir) / METADATA_FILENAME
    info = read_metadata_yaml(bag_dir)
    if not isinstance(info, dict):
        raise RecordingError(f'{path}: rosbag2_bagfile_information is {_describe(info)}, '
                             'not a mapping')
    return info


def resolve_mcap(path):
    """
    Return the MCAP file of a log given as a bag directory or a file.

    :param path: a bag directory or an ``.mcap`` file.
    :returns: ``(mcap_path, bag_dir)``; ``bag_dir`` is ``None`` for a bare file.
    :raises RecordingError: if there is no such file, or the directory holds no single log.
    """
    path = Path(path)
    if path.is_dir():
        metadata_path = path / METADATA_FILENAME
        if metadata_path.exists():
            info = read_bag_info(path)
            files = info.get('relative_file_paths')
            # Type-check before formatting anything: a YAML alias bomb is small as text but
            # astronomically large once printed.
            if not isinstance(files, list) or not files:
                raise RecordingError(f'{metadata_path} lists no storage file '
                                     f'(relative_file_paths is {_describe(files)})')
            if len(files) > 1:
                raise RecordingError(
                    f'{path} is split over {len(files)} files; only one-file bags are supported')
            name = files[0]
            if not isinstance(name, str) or not name or '\0' in name:
                raise RecordingError(f'{metadata_path}: relative_file_paths holds '
                                     f'{_describe(name)}, not a file name')
            storage = info.get('storage_identifier', 'mcap')
            mcap_path = path / name
            if storage != 'mcap' or mcap_path.suffix != '.mcap':
                raise RecordingError(
                    f'{path} is not an MCAP bag (storage {_describe(storage)}, file {name!r})')
            if not mcap_path.is_file():
                raise RecordingError(f'{mcap_path} (listed in {METADATA_FILENAME}) is missing')
            return mcap_path, path
        candidates = sorted(path.glob('*.mcap'))
        if len(candidates) != 1:
            raise RecordingError(
                f'{path} has no {METADATA_FILENAME} and {len(candidates)} .mcap files '
                '(expected a bag directory or an .mcap file)')
        return candidates[0], path
    if not path.exists():
        raise RecordingError(f'{path}: no such file or directory')
    if not path.is_file():
        raise RecordingError(f'{path} is not a file or a directory')
    return path, None


class RunLog:
    """
    A run log opened for reading (see the module docstring).

    :param path: a bag directory or an ``.mcap`` file.
    :raises RecordingError: if the log cannot be opened, is not a ROS 2 MCAP file, has no
        summary (truncated or unfinished), or times no ROS time can hold.
    """

    def __init__(self, path):
        self.path, self.bag_dir = resolve_mcap(path)
        try:
            self._file = user_files.open_regular(self.path)  # never a FIFO or a device
        except user_files.UserFileError as err:
            raise RecordingError(f'{self.path}: {err.problem}') from None
        try:
            self._open()
        except BaseException:
            self._file.close()
            raise

    def _open(self):
        name = self.path
        magic = self._file.read(len(MAGIC))
        if magic != MAGIC:
            raise RecordingError(f'{name} is not an MCAP file (it does not start with the '
                                 'MCAP magic bytes)')
        self._size = self._file.seek(0, io.SEEK_END)
        self._file.seek(0)
        try:
            # A damaged length field must not make the reader allocate gigabytes.
            self._reader = SeekingReader(self._file, validate_crcs=True,
                                         record_size_limit=self._size)
            self.header = self._reader.get_header()
        except READ_ERRORS as err:
            raise RecordingError(f'{name}: unreadable MCAP header: {_first_line(err)}') from None
        try:
            summary = self._reader.get_summary()
        except READ_ERRORS:
            summary = None
        if summary is None:
            raise RecordingError(
                f'{name} is truncated or unfinished (no MCAP footer and summary); '
                f'run `recover {name}` to repair it')
        if not self._summary_crc_ok():
            raise RecordingError(
                f'{name}: the summary section is damaged (its CRC does not match); '
                f'`recover {name} <new log>` rebuilds it from the data')
        if self.header.profile != ROS2_PROFILE:
            raise RecordingError(
                f"{name} is not a ROS 2 log: MCAP profile {self.header.profile!r}, not 'ros2'")
        self.summary = summary
        self.topics = {}
        self.schemas = {}
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            if schema is None or channel.message_encoding != 'cdr':
                continue  # not a ROS 2 message channel; nothing here can use it
            try:
                info = TopicInfo.from_channel(channel.topic, schema.name,
                                              channel.message_encoding, channel.metadata)
            except RecordingError as err:
                raise RecordingError(f'{name}: topic {channel.topic}: {err}') from None
            except (ValueError, TypeError, AttributeError, RecursionError) as err:
                raise RecordingError(f'{name}: topic {channel.topic}: unreadable '
                                     f'offered_qos_profiles: {_first_line(err)}') from None
            self.topics[channel.topic] = info
            self.schemas[schema.name] = schema
        stats = summary.statistics
        if stats is None:  # optional in MCAP: count once
            stats = self._count()
        self.message_count = stats.message_count
        self.start_ns = stats.message_start_time
        self.end_ns = stats.message_end_time
        if self.message_count == 0:
            self.start_ns = self.end_ns = None  # no message, no time range
        late = [index.message_end_time for index in summary.chunk_indexes]
        if self.end_ns is not None:
            late.append(self.end_ns)
        if late and max(late) > MAX_ROS_TIME_NS:
            raise RecordingError(
                f'{name}: log time {max(late)} ns is beyond the latest time ROS can represent '
                f'({MAX_ROS_TIME_NS} ns, int32 seconds): the log is damaged')
        self.channel_message_counts = {}
        for channel_id, count in stats.channel_message_counts.items():
            channel = summary.channels.get(channel_id)
            if channel is not None:  # several channels may share a topic
                self.channel_message_counts[channel.topic] = \
                    self.channel_message_counts.get(channel.topic, 0) + count
        self._chunk_damage = None

    def _count(self):
        """Return the :class:`Statistics` of a summary without them, from one read."""
        counts, start, end = {}, None, None
        try:
            for _, channel, message in self._reader.iter_messages(log_time_order=False):
                counts[channel.id] = counts.get(channel.id, 0) + 1
                start = message.log_time if start is None else min(start, message.log_time)
                end = message.log_time if end is None else max(end, message.log_time)
        except READ_ERRORS as err:
            raise RecordingError(f'{self.path}: corrupt data: {_first_line(err)}') from None
        return Statistics(
            message_count=sum(counts.values()), schema_count=len(self.summary.schemas),
            channel_count=len(self.summary.channels), attachment_count=0, metadata_count=0,
            chunk_count=len(self.summary.chunk_indexes), message_start_time=start or 0,
            message_end_time=end or 0, channel_message_counts=counts)

    def _summary_crc_ok(self):
        """Return whether the summary matches the footer's CRC (true when it has none)."""
        self._file.seek(self._size - len(MAGIC) - _FOOTER.size)
        _opcode, _length, start, _offsets, crc = _FOOTER.unpack(self._file.read(_FOOTER.size))
        if crc == 0:
            return True  # the writer did not compute one
        # The CRC covers the summary and the footer up to the CRC field.
        self._file.seek(start)
        remaining = self._size - len(MAGIC) - 4 - start
        value = 0
        while remaining > 0:
            block = self._file.read(min(remaining, 1 << 20))
            if not block:
                return False
            value = zlib.crc32(block, value)
            remaining -= len(block)
        return value == crc

    # Context manager and closing.

    def close(self):
        """Close the file (idempotent)."""
        self._file.close()

    def __enter__(self):
        """Return the log."""
        return self

    def __exit__(self, exc_type, exc, tb):
        """Close the log."""
        self.close()

    # Contents.

    def metadata(self):
        """
        Return the MCAP metadata records.

        Without a metadata index in the summary (it is optional in MCAP), the data section is
        scanned for the records.

        :returns: ``{name: {key: value}}`` (a later record of the same name wins).
        :raises RecordingError: if a metadata record cannot be read.
        """
        try:
            if self.summary.metadata_indexes:
                records = list(self._reader.iter_metadata())
            else:
                records = self._scan_metadata()
            return {record.name: dict(record.metadata) for record in records}
        except READ_ERRORS as err:
            raise RecordingError(f'{self.path}: corrupt metadata record: {_first_line(err)}') \
                from None

    def _scan_metadata(self):
        self._file.seek(0)
        records = []
        # Chunks are passed over whole (not decompressed): metadata records are never in one.
        for record in StreamReader(self._file, emit_chunks=True,
                                   record_size_limit=self._size).records:
            if isinstance(record, Metadata):
                records.append(record)
            elif isinstance(record, DataEnd):
                break
        return records

    def chunk_damage(self):
        """
        Return what the summary indexes but the file does not hold where it says.

        Only the record header of each chunk is read (opcode, length, times, sizes), so this is
        cheap: it finds chunks overwritten or moved, not damage inside a chunk (the chunk CRC
        catches that when the messages are read).

        :returns: a list of one-line descriptions, empty for an intact log.
        """
        if self._chunk_damage is None:
            self._chunk_damage = []
            indexes = sorted(self.summary.chunk_indexes, key=lambda i: i.chunk_start_offset)
            for number, index in enumerate(indexes, 1):
                problem = self._check_chunk_header(index)
                if problem:
                    self._chunk_damage.append(
                        f'chunk {number} of {len(indexes)} (byte {index.chunk_start_offset}, '
                        f'log time {index.message_start_time / _NS:.3f}..'
                        f'{index.message_end_time / _NS:.3f} s) {problem}')
        return self._chunk_damage

    def _refuse_chunk_damage(self):
        damage = self.chunk_damage()
        if damage:
            more = f' (and {len(damage) - 1} more damaged chunks)' if len(damage) > 1 else ''
            raise RecordingError(f'{self.path}: {damage[0]}{more}; `recover {self.path} '
                                 '<new log>` keeps the intact chunks')

    def _check_chunk_header(self, index):
        if index.chunk_start_offset + index.chunk_length > self._size:
            return 'lies beyond the end of the file'
        self._file.seek(index.chunk_start_offset)
        head = self._file.read(_CHUNK_HEAD.size)
        if len(head) < _CHUNK_HEAD.size:
            return 'lies beyond the end of the file'
        opcode, length, start, end, uncompressed, _crc, name_length = _CHUNK_HEAD.unpack(head)
        if opcode != Opcode.CHUNK or length != index.chunk_length - 9:
            return 'is not where the summary says (no chunk record there)'
        if (start, end, uncompressed) != (index.message_start_time, index.message_end_time,
                                          index.uncompressed_size) \
                or name_length != len(index.compression.encode()):
            return 'does not match its summary index (damaged chunk header)'
        compression = self._file.read(name_length)
        size = self._file.read(8)
        if compression != index.compression.encode() or len(size) < 8 \
                or struct.unpack('<Q', size)[0] != index.compressed_size:
            return 'does not match its summary index (damaged chunk header)'
        return None

    def messages(self, topics=None, start_ns=None, end_ns=None):
        """
        Iterate over the recorded messages in log-time order.

        Every chunk header is checked against the summary first (:meth:`chunk_damage`), and a
        read of the whole log (no time bounds) checks the count per topic against the
        statistics at the end, so a missing chunk is never skipped silently.

        :param topics: topic names to read (default: every ROS 2 topic of :attr:`topics`).
        :param start_ns: first log time to read, in ns (inclusive).
        :param end_ns: log time to stop at, in ns (exclusive).
        :returns: an iterator of :class:`LogMessage`.
        :raises RecordingError: when damage is found (after the messages before it).
        """
        wanted = list(self.topics) if topics is None else [t for t in topics if t in self.topics]
        if not wanted:
            return
        self._refuse_chunk_damage()
        counts = dict.fromkeys(wanted, 0)
        try:
            for schema, channel, message in self._reader.iter_messages(
                    topics=wanted, start_time=start_ns, end_time=end_ns, log_time_order=True):
                counts[channel.topic] += 1
                yield LogMessage(channel.topic, schema.name, message.log_time,
                                 message.publish_time, message.data, channel.id)
        except READ_ERRORS as err:
            raise RecordingError(f'{self.path}: corrupt data: {_first_line(err)}') from None
        if start_ns is None and end_ns is None:
            for topic, count in counts.items():
                expected = self.channel_message_counts.get(topic, 0)
                if count != expected:
                    raise RecordingError(
                        f'{self.path}: {topic}: {count} messages found, but the summary counts '
                        f'{expected} (damaged or missing chunks)')

    def check(self):
        """
        Read every message once (chunk CRCs checked) and compare the counts with the summary.

        :returns: the number of messages read.
        :raises RecordingError: on corrupt data, or if a count disagrees with the statistics.
        """
        self._refuse_chunk_damage()
        count = 0
        try:
            for _ in self._reader.iter_messages(log_time_order=False):
                count += 1
        except READ_ERRORS as err:
            raise RecordingError(f'{self.path}: corrupt data: {_first_line(err)}') from None
        if count != self.message_count:
            raise RecordingError(f'{self.path}: {count} messages found, but the summary '
                                 f'counts {self.message_count}')
        return count


class MessageDecoder:
    """
    Decode the messages of a log without ROS, from the schema texts stored in it.

    :param log: a :class:`RunLog`.
    :raises RecordingError: if a schema text cannot be parsed.
    """

    def __init__(self, log):
        from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores

        self._store = get_typestore(Stores.EMPTY)
        self._failed = {}
        for name, schema in log.schemas.items():
            try:
                text = schema.data.decode('utf-8')
                if schema.encoding == 'ros2msg':
                    types = get_types_from_msg(text, name)
                elif schema.encoding == 'ros2idl':
                    types = get_types_from_idl(text)
                else:
                    raise RecordingError(f'unknown schema encoding {schema.encoding!r}')
                self._store.register(types)
            except Exception as err:  # noqa: BLE001 - rosbags raises many kinds; report them
                self._failed[name] = _first_line(err)

    def decode(self, message):
        """
        Return the message object of a :class:`LogMessage`.

        :raises RecordingError: if the type's schema was unusable or the bytes do not decode
            to exactly one message.
        """
        name = message.type_name
        if name in self._failed:
            raise RecordingError(f'schema {name} cannot be parsed: {self._failed[name]}')
        try:
            msg = self._store.deserialize_cdr(message.data, name)
        except Exception as err:  # noqa: BLE001 - a damaged payload fails in many ways
            raise RecordingError(
                f'{message.topic} at {message.log_time_ns} ns does not decode as {name}: '
                f'{_first_line(err)}') from None
        return msg
