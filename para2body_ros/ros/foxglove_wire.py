"""
The pipe between ``sim_node`` and its Foxglove bridge process.

Messages are tuples ``(kind, ...)`` of plain Python values, each sent as its pickle behind a
4-byte little-endian length. Both ends are this package, over a pair of anonymous pipes the
node creates for the process it starts, so the pickles never come from anyone else. Neither
module of either end is needed here: the bridge imports no ``rclpy``, the node no Foxglove SDK.
"""

import fcntl
import os
import pickle
import select
import struct
import threading

_LENGTH = struct.Struct('<I')

BRIDGE_MODULE = 'para2body_ros.ros.foxglove_bridge'
"""The module the node runs as the bridge: ``python -m BRIDGE_MODULE READ_FD WRITE_FD``."""

SEND_PERIOD_S = 0.005
"""Wall-time period of the node's sender thread: it hands the node's messages to the bridge in
one message per period, which sends them to the clients and the latest sim time after them
(at most 200 time messages per second: they share the control queue that, when full,
disconnects a client)."""

MESSAGE_BACKLOG = 1024
"""Messages the SDK queues per client before it drops the oldest."""

SLOW_CLIENT_WARNING_PERIOD_S = 10.0
"""Shortest wall time between two slow-client warnings."""

PIPE_SIZE = 1 << 20
"""Bytes each pipe holds (asked of the kernel; Linux's default limit for a user is 1 MiB): a
period's messages flat out, some 100 kB, go in one write without waiting for the reader."""

CALL_TIMEOUT_S = 60.0
"""Longest wait of a Foxglove request for the node's executor thread."""


class Pipe:
    """
    One end of the pipe pair: :meth:`send` on one file descriptor, :meth:`receive` on another.

    :meth:`send` may be called from any thread (one message at a time is written whole);
    :meth:`receive` from one thread only.
    """

    def __init__(self, read_fd, write_fd):
        self._reader = open(read_fd, 'rb', buffering=1 << 16)
        self._read_fd = read_fd
        self._write_fd = write_fd
        self._lock = threading.Lock()
        try:
            fcntl.fcntl(write_fd, fcntl.F_SETPIPE_SZ, PIPE_SIZE)
        except OSError:
            pass  # a lower limit of the machine (/proc/sys/fs/pipe-max-size): the default then

    def send(self, message):
        """
        Write one message (blocking while the pipe is full; the GIL is free meanwhile).

        :raises OSError: (``BrokenPipeError``) once the other end is gone.
        """
        data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        header = _LENGTH.pack(len(data))
        with self._lock:
            if self._write_fd is None:
                raise BrokenPipeError('this end of the pipe is closed')
            written = os.writev(self._write_fd, (header, data))
            if written < len(header):  # the rest of a write a signal cut short
                view = memoryview(header + data)[written:]
            else:
                view = memoryview(data)[written - len(header):]
            while view:
                view = view[os.write(self._write_fd, view):]

    def receive(self, timeout=None):
        """
        Return the next message, or ``None`` once the other end closed its side.

        :param timeout: the longest wait for the message's first byte, s (``None``: no limit);
            meant for the first message, while nothing is buffered yet.
        :raises TimeoutError: if nothing came within ``timeout``.
        """
        if timeout is not None and not select.select([self._read_fd], [], [], timeout)[0]:
            raise TimeoutError(f'nothing came within {timeout:g} s')
        header = self._reader.read(_LENGTH.size)
        if len(header) < _LENGTH.size:
            return None
        (size,) = _LENGTH.unpack(header)
        data = self._reader.read(size)
        if len(data) < size:
            return None
        return pickle.loads(data)

    def close_writing(self):
        """Close the sending side: the other end reads the end of the pipe (idempotent)."""
        with self._lock:
            if self._write_fd is not None:
                os.close(self._write_fd)
                self._write_fd = None

    def close(self):
        """Close both sides (idempotent)."""
        self.close_writing()
        self._reader.close()
