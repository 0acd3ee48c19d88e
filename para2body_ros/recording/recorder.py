"""
The run recorder: one run as a rosbag2 bag directory holding one ROS 2 MCAP file, no rclpy.

See doc/recording.md, "Log layout" (the file layout) and "Recording in sim_node" (crash
safety, full disks).
"""

import atexit
import collections
from dataclasses import dataclass
import errno
import os
from pathlib import Path
import threading
import time

from mcap.writer import CompressionType, IndexType, Writer
from para2body_ros.recording.bag import BagSummary, TopicInfo, write_metadata_yaml
from para2body_ros.recording.errors import RecordingError
from para2body_ros.recording.mcap_format import (
    LIBRARY,
    PROFILE,
    RESERVE_NAME,
    ROSBAG2_METADATA_NAME,
)
from para2body_ros.recording.qos import DEFAULT, QosProfile
from para2body_ros.recording.schemas import message_definition

# Bytes of an MCAP Message record besides its payload: opcode, length, channel id, sequence,
# log time, publish time.
_MESSAGE_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8

#: Smallest disk reserve, in bytes; it grows with what the summary will need.
RESERVE_BYTES = 64 * 1024
# Longest a write() waits for a writer that falls behind, in s: a stalled disk must not
# stall the simulation.
_MAX_WAIT_S = 0.25

_MESSAGE, _TOPIC, _METADATA, _FLUSH = range(4)


def _reason(err):
    if isinstance(err, OSError) and err.strerror:
        return err.strerror
    return str(err) or type(err).__name__


class _FileSink:
    """Unbuffered, position-tracking file for the mcap Writer (it writes whole records)."""

    def __init__(self, path):
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
        self.position = 0

    def write(self, data):
        view = memoryview(data)
        while view:
            written = os.write(self.fd, view)
            self.position += written
            view = view[written:]
        return len(data)

    def tell(self):
        return self.position

    def flush(self):
        pass

    def truncate(self, size):
        os.ftruncate(self.fd, size)
        os.lseek(self.fd, size, os.SEEK_SET)
        self.position = size

    def close(self, sync):
        if self.fd < 0:
            return
        try:
            if sync:
                os.fsync(self.fd)
        finally:
            os.close(self.fd)
            self.fd = -1


@dataclass(frozen=True)
class RecorderStats:
    """
    A snapshot of a recorder's counters.

    :param queued: messages accepted by :meth:`RunRecorder.write` (one less than ``written``
        when a signal handler closed the recorder in the middle of a write).
    :param written: messages handed to the MCAP writer.
    :param durable: messages in closed chunks (on disk, recoverable after a crash).
    :param dropped: messages refused (queue full, after a fault, or after close).
    :param chunks: chunks closed.
    :param size_bytes: bytes written to the file so far.
    """

    queued: int
    written: int
    durable: int
    dropped: int
    chunks: int
    size_bytes: int


class RunRecorder:
    """
    Write one run as a rosbag2 bag directory with one chunked, indexed ROS 2 MCAP file.

    :meth:`write` queues serialised messages (CDR bytes from
    ``rclpy.serialization.serialize_message`` or any encoder); a background thread builds,
    compresses and writes the chunks. Calls come from one thread; :meth:`close` is idempotent
    and safe from a signal handler and ``atexit``. I/O errors after the constructor never
    raise: they stop recording, are kept in :attr:`fault` and the file is sealed at its last
    complete chunk.

    A crash loses at most ``chunk_duration_ns + max_lag_ns`` of sim time (0.8 s by default) or,
    slower than real time, about ``chunk_wall_s`` of wall time: the open chunk and what waits
    for the writer.

    :param record_dir: directory that holds the runs; created if missing.
    :param run_name: the bag directory name (also the ``.mcap`` stem); must not exist yet.
    :param chunk_duration_ns: longest span of sim time a chunk may hold, in ns.
    :param chunk_bytes: largest uncompressed chunk, in bytes (a chunk closes once it reaches it).
    :param chunk_wall_s: longest wall time a chunk with messages stays open, in s
        (bounds what a crash loses while the simulation is paused or slow).
    :param max_lag_ns: how far, in sim time, queued messages may run ahead of the writer: a
        :meth:`write` beyond it waits (at most 0.25 s) for the writer to catch up.
    :param queue_limit: most messages waiting for the background thread; more are dropped and
        counted in :attr:`RecorderStats.dropped`.
    :param custom_data: ``str`` to ``str`` mapping for ``metadata.yaml`` ``custom_data``.
    :param on_fault: ``callable(RecordingError)`` called once, from the background thread, on
        the first I/O error.
    :raises RecordingError: if the bag directory or file cannot be created and written; the
        message names the path and the reason.
    """

    def __init__(self, record_dir, run_name, *, chunk_duration_ns=500_000_000,
                 chunk_bytes=1 << 20, chunk_wall_s=1.0, max_lag_ns=300_000_000,
                 queue_limit=100_000, custom_data=None, on_fault=None):
        """Create the bag directory and the MCAP file, write its header, start the writer."""
        if (not isinstance(run_name, str) or run_name in ('', '.', '..')
                or '/' in run_name or os.sep in run_name or '\0' in run_name):
            raise RecordingError(
                f'run name {run_name!r} must be a non-empty file name without a separator')
        if (not chunk_duration_ns > 0 or not chunk_bytes > 0 or not chunk_wall_s > 0
                or not max_lag_ns > 0):
            raise RecordingError(
                'chunk_duration_ns, chunk_bytes, chunk_wall_s and max_lag_ns must be > 0')
        if custom_data is not None and not all(
                isinstance(k, str) and isinstance(v, str) for k, v in custom_data.items()):
            raise RecordingError('custom_data must map str to str')
        self.record_dir = Path(record_dir)
        self.run_name = run_name
        self.bag_dir = self.record_dir / run_name
        self.mcap_path = self.bag_dir / f'{run_name}_0.mcap'
        self.reserve_path = self.bag_dir / RESERVE_NAME
        self._chunk_duration_ns = int(chunk_duration_ns)
        self._chunk_bytes = int(chunk_bytes)
        self._chunk_wall_s = float(chunk_wall_s)
        self._max_lag_ns = int(max_lag_ns)
        self._queue_limit = int(queue_limit)
        self._custom_data = dict(custom_data) if custom_data else None
        self._on_fault = on_fault

        self._sink = self._create_file()
        try:
            self._writer = Writer(
                self._sink,
                chunk_size=1 << 62,  # chunks are closed here, by time and size, not by mcap
                compression=CompressionType.ZSTD,
                index_types=IndexType.ALL,
                repeat_channels=True,
                repeat_schemas=True,
                use_chunking=True,
                use_statistics=True,
                use_summary_offsets=True,
                enable_crcs=True,
            )
            self._writer.start(profile=PROFILE, library=LIBRARY)
        except OSError as err:
            self._sink.close(sync=False)
            self._remove_partial()
            raise RecordingError(
                f"cannot record into '{self.bag_dir}': {_reason(err)}") from None

        # Caller side (one thread).
        self._queue = collections.deque()
        self._topics = {}
        self._metadata_names = []
        self._queued = 0
        self._dropped = 0
        self._stalled_at = None  # the writer's position when a wait for it timed out
        self._closing = False
        self._closed = False

        # Writer side (the background thread only).
        self._channel_ids = {}
        self._schema_ids = {}
        self._topic_infos = []
        self._counts = {}
        self._sequences = {}
        self._start_ns = None
        self._end_ns = None
        self._written = 0
        self._durable = 0
        self._durable_offset = self._sink.position
        self._chunks = 0
        self._chunk_messages = 0
        self._chunk_bytes_now = 0
        self._chunk_min = 0
        self._chunk_max = 0
        self._chunk_opened = 0.0
        self._handled_ns = 0  # sim time of the last message the writer took
        self._reserve_size = RESERVE_BYTES
        self._reserve_released = False
        self._definitions_bytes = 0  # schema and channel records, as the summary repeats them
        self._yaml_bytes = None  # bound on metadata.yaml (and the rosbag2 record), None: stale
        self._fault = None
        self.summary = None

        self._thread = threading.Thread(
            target=self._run, name=f'recorder:{run_name}', daemon=True)
        self._thread.start()
        atexit.register(self.close)

    # ------------------------------------------------------------------ caller side

    def _create_file(self):
        try:
            self.record_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise RecordingError(
                f"cannot record into '{self.record_dir}': {_reason(err)}") from None
        try:
            self.bag_dir.mkdir()
        except FileExistsError:
            raise RecordingError(f"run log '{self.bag_dir}' already exists") from None
        except OSError as err:
            raise RecordingError(
                f"cannot record into '{self.record_dir}': {_reason(err)}") from None
        try:
            self._reserve()
            return _FileSink(self.mcap_path)
        except OSError as err:
            self._remove_partial()
            raise RecordingError(
                f"cannot record into '{self.bag_dir}': {_reason(err)}") from None

    def _reserve(self, size=RESERVE_BYTES, create=True):
        # Disk space set aside so that, when the disk fills up, the summary and metadata.yaml
        # can still be written: it is freed first whenever the file is finished.
        flags = os.O_WRONLY | os.O_CLOEXEC | (os.O_CREAT | os.O_EXCL if create else 0)
        fd = os.open(self.reserve_path, flags, 0o644)
        try:
            os.posix_fallocate(fd, 0, size)
        except OSError as err:
            if err.errno not in (errno.EOPNOTSUPP, errno.EINVAL):
                raise
            current = os.fstat(fd).st_size
            os.pwrite(fd, bytes(max(0, size - current)), current)
            os.fsync(fd)
        finally:
            os.close(fd)

    def _release_reserve(self):
        self._reserve_released = True
        try:
            self.reserve_path.unlink()
        except OSError:
            pass

    def _summary_need(self, chunks):
        """Return the bytes that finishing a file of ``chunks`` chunks needs at most."""
        channels = len(self._channel_ids)
        if self._yaml_bytes is None:
            # Counts and times at their widest: the bound holds however long the run is.
            widest = BagSummary(
                file_name=self.mcap_path.name, topics=list(self._topic_infos),
                message_counts={t.name: 1 << 64 for t in self._topic_infos},
                start_ns=1 << 63, end_ns=1 << 64, custom_data=self._custom_data)
            self._yaml_bytes = len(widest.serialized_metadata().encode('utf-8')) + 64
        chunk_index = 9 + 32 + 4 + 10 * channels + 8 + 8 + 16
        metadata_indexes = sum(9 + 20 + len(name) for name in self._metadata_names)
        fixed = (
            13  # data end
            + self._definitions_bytes
            + 9 + 46 + 10 * channels  # statistics
            + metadata_indexes + 9 + 20 + len(ROSBAG2_METADATA_NAME)
            + 6 * 26 + 29 + 8  # summary offsets, footer, magic
            + 9 + 32 + len(ROSBAG2_METADATA_NAME) + self._yaml_bytes  # the rosbag2 record
            + self._yaml_bytes  # metadata.yaml
        )
        return fixed + chunks * chunk_index

    def _keep_reserve_ahead(self, chunks):
        """Grow the reserve, before a chunk is written, to finish a file of ``chunks`` chunks."""
        if self._reserve_released:
            return
        need = self._summary_need(chunks)
        # Slack for the blocks the file system rounds the summary and metadata.yaml up to.
        block = 4096
        try:
            block = max(block, os.statvfs(self.bag_dir).f_frsize)
        except OSError:
            pass
        if need + 4 * block <= self._reserve_size:
            return
        # Ahead by 64 chunks, so that it grows once in a while, not at every chunk.
        target = need + 4 * block + 64 * (self._summary_need(chunks + 1) - need)
        target = -(-target // block) * block
        self._reserve(target, create=False)
        self._reserve_size = target

    def _remove_partial(self):
        self._release_reserve()
        for path in (self.mcap_path, self.bag_dir):
            try:
                path.unlink() if path is self.mcap_path else path.rmdir()
            except OSError:
                pass

    def add_topic(self, topic, type_name, qos=DEFAULT):
        """
        Declare a topic (an MCAP channel, with its schema) before writing to it.

        :param topic: absolute topic name, e.g. ``'/cargo/pose'``.
        :param type_name: ``pkg/msg/Type``; its ``.msg`` files must be installed.
        :param qos: the offered :class:`~para2body_ros.recording.qos.QosProfile`, a sequence of
            them (one per publisher), or an ``rclpy.qos.QoSProfile``.
        :raises RecordingError: if the name or type is invalid, the type is not installed, or
            the topic was declared before with another type.
        """
        if not isinstance(topic, str) or not topic.startswith('/'):
            raise RecordingError(f"topic {topic!r} must be an absolute name such as '/clock'")
        definition = message_definition(type_name)
        if isinstance(qos, QosProfile):
            profiles = (qos,)
        elif hasattr(qos, 'reliability'):
            profiles = (QosProfile.from_rclpy(qos),)
        else:
            profiles = tuple(qos)
            if not all(isinstance(p, QosProfile) for p in profiles):
                raise RecordingError('qos must be a QosProfile, a sequence of them, or an '
                                     'rclpy QoSProfile')
        info = TopicInfo(topic, definition.name, profiles, definition.type_hash)
        known = self._topics.get(topic)
        if known is not None:
            if known != info:
                raise RecordingError(
                    f"topic '{topic}' was added as {known.type_name} with other QoS or type")
            return
        self._topics[topic] = info
        self._queue.append((_TOPIC, info, definition))

    def add_metadata(self, name, data):
        """
        Add an MCAP metadata record, e.g. the run's configuration.

        :param name: record name (``'rosbag2'`` is reserved).
        :param data: mapping of ``str`` to ``str``.
        :raises RecordingError: if the name is reserved or the mapping is not ``str`` to ``str``.
        """
        if not isinstance(name, str) or not name or name == ROSBAG2_METADATA_NAME:
            raise RecordingError(f'metadata name {name!r} is empty or reserved')
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
            raise RecordingError(f"metadata '{name}' must map str to str")
        if not self._closing:
            self._metadata_names.append(name)
            self._queue.append((_METADATA, name, dict(data)))

    def write(self, topic, data, time_ns):
        """
        Queue one serialised message; never raises for I/O.

        It returns at once unless the writer has fallen more than ``max_lag_ns`` of sim time
        behind: then it waits for it, at most 0.25 s.

        :param topic: a topic declared with :meth:`add_topic`.
        :param data: the CDR bytes (``rclpy.serialization.serialize_message(msg)``).
        :param time_ns: sim time in ns; used as log time and publish time.
        :returns: ``True`` if queued, ``False`` if dropped (queue full, fault, or closed).
        :raises RecordingError: if the topic was not declared or the time is not in
            ``[0, 2**64)`` (programming errors, not I/O).
        """
        if topic not in self._topics:
            raise RecordingError(f"topic '{topic}' was not added before writing")
        if not 0 <= time_ns < 1 << 64:
            raise RecordingError(f'message time {time_ns!r} ns is outside [0, 2**64)')
        if (self._closing or self._fault is not None
                or len(self._queue) >= self._queue_limit):
            self._dropped += 1
            return False
        if type(data) is not bytes:
            data = bytes(data)
        time_ns = int(time_ns)
        self._queue.append((_MESSAGE, topic, data, time_ns))
        self._queued += 1
        if time_ns - self._handled_ns > self._max_lag_ns:
            self._wait_for_writer(time_ns)
        return True

    def _wait_for_writer(self, time_ns):
        # Running flat out, the caller can outpace the writer: what waits in the queue is lost
        # in a crash, so the caller is held back to keep that within max_lag_ns of sim time.
        if self._stalled_at is not None:
            if self._handled_ns == self._stalled_at:
                return  # the writer is stuck (a slow disk): do not stall the caller too
            self._stalled_at = None
        deadline = time.monotonic() + _MAX_WAIT_S
        # Down to half the limit: fewer, longer waits hand the writer the GIL less often.
        while (time_ns - self._handled_ns > self._max_lag_ns // 2 and not self._closing
               and self._fault is None and self._thread.is_alive()):
            if time.monotonic() > deadline:
                self._stalled_at = self._handled_ns
                return
            time.sleep(0.0005)

    def flush(self):
        """Ask the background thread to close the current chunk now (returns at once)."""
        if not self._closing:
            self._queue.append((_FLUSH,))

    @property
    def fault(self):
        """Return the :class:`RecordingError` that stopped recording, or ``None``."""
        return self._fault

    @property
    def closed(self):
        """Whether :meth:`close` has finished."""
        return self._closed

    def stats(self):
        """
        Return the current counters.

        :returns: a :class:`RecorderStats`.
        """
        return RecorderStats(
            queued=self._queued, written=self._written, durable=self._durable,
            dropped=self._dropped, chunks=self._chunks, size_bytes=self._sink.position)

    def close(self, timeout=None):
        """
        Finish the file (last chunk, summary, footer) and write ``metadata.yaml``.

        Idempotent; safe from a signal handler or ``atexit``. Never raises for I/O: check
        :attr:`fault` afterwards.

        :param timeout: seconds to wait for the background thread (``None``: as long as it
            takes).
        :returns: ``True`` if the file was finished without fault.
        """
        self._closing = True
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)
        if not self._thread.is_alive():
            self._closed = True
            try:
                atexit.unregister(self.close)
            except Exception:  # noqa: BLE001 - interpreter shutting down
                pass
        return self._closed and self._fault is None

    def __enter__(self):
        """Return the recorder."""
        return self

    def __exit__(self, exc_type, exc, tb):
        """Close the recorder."""
        self.close()

    # ------------------------------------------------------------------ writer side

    def _run(self):
        queue = self._queue
        while True:
            try:
                item = queue.popleft()
            except IndexError:
                if self._closing and not queue:
                    break
                if (self._chunk_messages and self._fault is None
                        and time.monotonic() - self._chunk_opened >= self._chunk_wall_s):
                    self._guard(self._close_chunk)
                time.sleep(0.002)
                continue
            if self._fault is not None:
                if item[0] == _MESSAGE:
                    self._dropped += 1
                continue
            self._guard(self._handle, item)
            if (self._chunk_messages and self._fault is None
                    and time.monotonic() - self._chunk_opened >= self._chunk_wall_s):
                self._guard(self._close_chunk)  # busy for long, but slow in sim time
        self._finish()

    def _guard(self, function, *args):
        try:
            function(*args)
        except Exception as err:  # noqa: BLE001 - any failure here must not kill the thread
            self._set_fault(err)

    def _set_fault(self, err):
        if self._fault is not None:
            return
        self._fault = RecordingError(
            f"writing run log '{self.mcap_path}' failed after {self._durable} messages on "
            f'disk: {_reason(err)}; recording stopped, later messages are dropped')
        if self._on_fault is not None:
            try:
                self._on_fault(self._fault)
            except Exception:  # noqa: BLE001 - a failing callback must not stop the writer
                pass

    def _handle(self, item):
        kind = item[0]
        if kind == _MESSAGE:
            _, topic, data, t = item
            if self._chunk_messages and (max(self._chunk_max, t) - min(self._chunk_min, t)
                                         >= self._chunk_duration_ns):
                self._close_chunk()
            channel_id = self._channel_ids[topic]
            sequence = self._sequences[topic] = self._sequences[topic] + 1
            self._writer.add_message(channel_id, t, data, t, sequence)
            self._handled_ns = t
            self._written += 1
            self._counts[topic] += 1
            if self._start_ns is None:
                self._start_ns = self._end_ns = t
            else:
                self._start_ns = min(self._start_ns, t)
                self._end_ns = max(self._end_ns, t)
            if self._chunk_messages:
                self._chunk_min = min(self._chunk_min, t)
                self._chunk_max = max(self._chunk_max, t)
            else:
                self._chunk_min = self._chunk_max = t
                self._chunk_opened = time.monotonic()
            self._chunk_messages += 1
            self._chunk_bytes_now += _MESSAGE_OVERHEAD + len(data)
            if self._chunk_bytes_now >= self._chunk_bytes:
                self._close_chunk()
        elif kind == _TOPIC:
            _, info, definition = item
            schema_id = self._schema_ids.get(definition.name)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    definition.name, definition.encoding, definition.text.encode('utf-8'))
                self._schema_ids[definition.name] = schema_id
                schema_bytes = 25 + len(definition.name) + len(definition.text.encode('utf-8'))
                self._chunk_bytes_now += schema_bytes
                self._definitions_bytes += schema_bytes
            metadata = info.channel_metadata()
            self._channel_ids[info.name] = self._writer.register_channel(
                info.name, info.serialization_format, schema_id, metadata)
            channel_bytes = 25 + len(info.name.encode('utf-8')) + sum(
                8 + len(k.encode('utf-8')) + len(v.encode('utf-8')) for k, v in metadata.items())
            self._chunk_bytes_now += channel_bytes
            self._definitions_bytes += channel_bytes
            self._yaml_bytes = None
            self._topic_infos.append(info)
            self._counts[info.name] = 0
            self._sequences[info.name] = 0
        elif kind == _METADATA:
            _, name, data = item
            self._writer.add_metadata(name, data)
            if not self._chunk_messages:
                self._durable_offset = self._sink.position
        elif kind == _FLUSH:
            self._close_chunk()

    def _close_chunk(self):
        if not self._chunk_messages:
            return
        self._keep_reserve_ahead(self._chunks + 1)
        self._writer.flush()
        self._chunks += 1
        self._durable = self._written
        self._durable_offset = self._sink.position
        self._chunk_messages = 0
        self._chunk_bytes_now = 0

    def _bag_summary(self):
        return BagSummary(
            file_name=self.mcap_path.name,
            topics=list(self._topic_infos),
            message_counts=dict(self._counts),
            start_ns=self._start_ns or 0,
            end_ns=self._end_ns or 0,
            custom_data=self._custom_data,
        )

    def _finish(self):
        self._release_reserve()
        if self._fault is None:
            try:
                self._close_chunk()
                summary = self._bag_summary()
                self._writer.add_metadata(
                    ROSBAG2_METADATA_NAME, {'serialized_metadata': summary.serialized_metadata()})
                self._writer.finish()
                self._sink.close(sync=True)
                write_metadata_yaml(self.bag_dir, summary)
                self.summary = summary
                return
            except Exception as err:  # noqa: BLE001 - reported through fault
                self._set_fault(err)
        self._finish_after_fault()

    def _finish_after_fault(self):
        """Cut the file back to its last complete chunk and try to make it readable again."""
        # Imported here, not at the top: the package imports this module, and runpy warns
        # when `python -m para2body_ros.recording.recover` finds recover already imported.
        from para2body_ros.recording.recover import seal_in_place
        try:
            if self._sink.fd >= 0:
                self._sink.truncate(self._durable_offset)
                self._sink.close(sync=False)
            summary = seal_in_place(self.mcap_path, custom_data=self._custom_data)
            write_metadata_yaml(self.bag_dir, summary)
            self.summary = summary
        except Exception:  # noqa: BLE001 - best effort; `recover` can still run later
            try:
                self._sink.close(sync=False)
            except OSError:
                pass
