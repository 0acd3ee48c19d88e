"""
The live view of ``sim_node`` in Foxglove: a Foxglove WebSocket server beside the node.

The Foxglove SDK (PyPI ``foxglove-sdk``) runs the server in a process of the node's own, the
bridge (:mod:`.foxglove_bridge`), fed over a pipe (:mod:`.foxglove_wire`): an SDK call holds
the interpreter's lock for all its work, and flat out the node publishes some 40,000 messages
per second of wall time, so in the node's process those calls would take turns with the
simulation. :class:`FoxgloveServer` gives the bridge:

* one channel per topic the node publishes, named like the resolved ROS topic, with message
  encoding ``cdr`` and the ``ros2msg`` schema the recorder writes
  (:func:`~para2body_ros.recording.schemas.message_definition`), carrying the very bytes the
  node published and recorded (:meth:`FoxgloveServer.write`);
* the sim time, as the protocol's time messages (at most one per
  :data:`~.foxglove_wire.SEND_PERIOD_S` of wall time);
* the transforms ``map`` -> ``cargo``, ``parachute``, ``aircraft`` as Foxglove
  ``FrameTransforms`` on a channel of their own (:data:`FRAMES_TOPIC`), which the 3D panel
  needs to follow a body, optionally recorded in a second MCAP file of the run's bag directory;
* the node's services ``release``, ``reefing_cut``, ``pause``, ``step`` and ``reset`` as
  Foxglove services, and its parameters for the parameter panel. Both are answered
  (:mod:`.foxglove_requests`) in the node's executor thread by the node's own service
  callbacks and parameter gate, so a call from Foxglove is applied, recorded and refused
  exactly as the same ROS call. Unless ``foxglove_allow_commands`` is true, every service call
  and parameter change is refused.

The node thread only appends each publish to an outbox (one entry for the state's 13 topics);
a sender thread pickles the outbox into one message to the bridge every period (while nothing
listens, the node thread skips the outbox too). A slow client loses its oldest messages (the
SDK's per-client backlog of :data:`~.foxglove_wire.MESSAGE_BACKLOG` messages); the simulator
never waits for it, and the node logs a warning when it happens. doc/foxglove.md.
"""

import collections
import os
import site
import subprocess
import sys
import threading
import time

import para2body_ros
from para2body_ros.errors import Para2BodyError
from para2body_ros.recording import schemas
from para2body_ros.recording.bag import FOXGLOVE_FRAMES_SUFFIX
from para2body_ros.ros import foxglove_requests as requests
from para2body_ros.ros import foxglove_wire as wire
from para2body_ros.ros.foxglove_requests import CommandRefusedError  # noqa: F401 (public)
from para2body_ros.ros.session import type_name
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

OUTBOX_LIMIT = 10_000
"""Publishes held for the sender thread (one entry for one topic's message, or for the state's
messages of one sim time); beyond, the oldest are dropped (with a warning)."""

START_TIMEOUT_S = 30.0
"""Longest wait for the bridge process to start its server."""

BATCH_ENTRIES = 256
"""Most outbox entries per message to the bridge (flat out a period holds some 50; after a
stall, the outbox's 10,000 go in pieces, so no pickle holds the interpreter long)."""

STOP_TIMEOUT_S = 10.0
"""Longest wait for the bridge process to finish (its transforms file) and end."""

FRAMES_TOPIC = 'frames'
"""The channel of the ``map`` -> body transforms (resolved in the node's namespace)."""

FRAMES_FILE_SUFFIX = FOXGLOVE_FRAMES_SUFFIX
"""Name of the transforms' MCAP file in a bag directory: ``<run name>_foxglove_frames.mcap``."""


class FoxgloveError(Para2BodyError):
    """The Foxglove server cannot start (port in use, bad address)."""


def _start_bridge():
    """Start the bridge process; return it and the node's :class:`~.foxglove_wire.Pipe`."""
    to_bridge, from_node = os.pipe()
    to_node, from_bridge = os.pipe()
    env = dict(os.environ)
    # The package as this process imports it: a venv's or colcon's is found by the same
    # interpreter as it is; a source tree's (run from the checkout) only through PYTHONPATH.
    root = os.path.dirname(os.path.dirname(os.path.abspath(para2body_ros.__file__)))
    found = set(site.getsitepackages()) | {site.getusersitepackages()}
    found.update(env.get('PYTHONPATH', '').split(os.pathsep))
    if root not in found:
        env['PYTHONPATH'] = os.pathsep.join(p for p in (root, env.get('PYTHONPATH')) if p)
    try:
        # -P: not the working directory's package, if there is one, but this one.
        process = subprocess.Popen(
            [sys.executable, '-P', '-m', wire.BRIDGE_MODULE, str(to_bridge), str(from_bridge)],
            pass_fds=(to_bridge, from_bridge), stdin=subprocess.DEVNULL, env=env)
    except OSError:
        os.close(to_node)
        os.close(from_node)
        raise
    finally:
        os.close(to_bridge)
        os.close(from_bridge)
    return process, wire.Pipe(to_node, from_node)


class FoxgloveServer:
    """
    The Foxglove side of one ``sim_node`` (see the module docstring).

    :param node: the :class:`~para2body_ros.ros.sim_node.SimNode`.
    :param topics: ``{key: (resolved topic name, message class)}`` of every topic the node
        publishes; :meth:`write` is called with ``key``.
    :param latched: the keys of the transient-local topics: a client that subscribes to one
        gets its last message at once, as a late ROS subscriber does.
    :param conflated: ``{key: latest}`` of the best-effort, keep-last-1 topics (``/clock``):
        each send period serves only the latest message, ``latest()`` (its ``(data,
        time_ns)``, or ``None`` before the first), as such a ROS subscription keeps only the
        latest (a ``/clock`` at 1 kHz of sim time flat out would otherwise be most of the
        traffic; the time messages carry the sim time anyway). The sender thread asks for it,
        so the node publishes such a topic without a call to the server; :meth:`write` of
        one of these keys is ignored.
    :param services: ``{name: (service type, callback)}``: the callbacks of the node's ROS
        services, called as rclpy calls them (``callback(request, response)``, possibly a
        coroutine).
    :param host: the address to bind to.
    :param port: the TCP port (``None``: no WebSocket server, only the frames file).
    :param allow_commands: whether service calls and parameter changes are accepted.
    :param record_frames: write the transforms to ``<bag dir>/<run name>``
        :data:`FRAMES_FILE_SUFFIX` (see :meth:`start_run`).
    :raises FoxgloveError: if the server cannot start, naming the address and port.

    Attributes: ``port``, the server's TCP port (``None`` without a server); ``pid``, the
    server process's id; ``frames_topic``, the resolved name of the transforms' channel.
    """

    def __init__(self, node, topics, services, *, latched=(), conflated=None, host='127.0.0.1',
                 port=None, allow_commands=False, record_frames=False):
        self._node = node
        self._logger = node.get_logger()
        self._record_frames = record_frames
        self._node_name = node.get_fully_qualified_name()
        services = dict(services)
        channels = []
        for key, (name, msg_type) in topics.items():
            definition = schemas.message_definition(type_name(msg_type))
            channels.append((key, name, definition.name, definition.encoding, definition.text))
        self.frames_topic = node.resolve_topic_name(FRAMES_TOPIC)
        settings = {
            'name': f'para2body_ros {self._node_name}', 'host': host, 'port': port,
            'channels': channels, 'latched': list(latched), 'frames_topic': self.frames_topic,
            'services': [(name, type_name(srv_type), *requests.srv_texts(type_name(srv_type)))
                         for name, (srv_type, _) in services.items()]}
        self._latched = frozenset(latched)
        self._conflated = dict(conflated or {})
        self._conflated_ns = dict.fromkeys(self._conflated, -1)
        self._special = frozenset(self._conflated) | self._latched
        self._plain_keys = None
        self._calls = requests.ExecutorCalls(node)
        self._requests = requests.Requests(node, services, allow_commands, self._control,
                                           self._calls)
        self._time_sent_ns = -1
        self._time_ns = -1  # the latest sim time written (node thread only)
        self._outbox = collections.deque()
        self._controls = collections.deque()
        self._idle = True
        self._broken = False
        self._lost_lock = threading.Lock()
        self._closing = False
        self._outbox_dropped = self._dropped_seen = 0
        self._latched_last = {}  # {key: its last outbox entry}
        self._next_drop_warning = 0.0
        self._run = self._sent_run = 0  # runs started (node thread), and told the bridge
        self._run_files = {}  # {run: its transforms file, or None}, until told
        self._drain_lock = threading.Lock()
        self._stopping = threading.Event()
        self._sender = self._reader = None
        self.port = None
        try:
            self._process, self._pipe = _start_bridge()
        except OSError as exc:
            self._calls.close()
            raise FoxgloveError(f'cannot start the Foxglove server process: {exc}') from None
        self.pid = self._process.pid
        early = []  # what came before 'ready' (a client may subscribe at once)
        try:
            self._pipe.send(('init', settings))
            deadline = time.monotonic() + START_TIMEOUT_S
            while True:
                answer = self._pipe.receive(timeout=max(0.0, deadline - time.monotonic()))
                if answer is None or answer[0] in ('ready', 'failed'):
                    break
                early.append(answer)
        except (OSError, TimeoutError) as exc:
            answer = ('failed', f'the server process did not start ({exc})')
        if answer is None or answer[0] != 'ready':
            reason = 'the server process ended' if answer is None else answer[1]
            self._end_bridge()
            self._pipe.close()
            self._calls.close()
            if port is None:
                raise FoxgloveError(f'cannot record the Foxglove transforms: {reason}')
            raise FoxgloveError(
                f'cannot start the Foxglove server on {host}:{port}: {reason} (choose another '
                'foxglove_port, or 0 for no server)')
        self.port = answer[1]
        for message in early:
            self._dispatch(message)
        self._reader = threading.Thread(target=self._read_loop, name='foxglove_reader',
                                        daemon=True)
        self._reader.start()
        if port is not None:
            node.add_post_set_parameters_callback(self._requests.parameters_set)
            self._logger.info(
                f'Foxglove server on ws://{host}:{self.port} (commands '
                + ('allowed' if allow_commands else 'off: foxglove_allow_commands false') + ')')
        self._sender = threading.Thread(target=self._send_loop, name='foxglove_sender',
                                        daemon=True)
        self._sender.start()

    # Data.

    def write(self, key, data, time_ns):
        """
        Serve one published message: ``data`` (its CDR) on ``key``'s channel at ``time_ns``.

        Called by the node in its executor thread right after the publish. The message only
        joins the outbox here: the sender thread hands the outbox to the bridge. A latched
        topic's message joins it even while nothing listens (the bridge keeps it for a later
        subscriber).
        """
        if key in self._conflated:
            return
        if time_ns > self._time_ns:
            self._time_ns = time_ns
        if key in self._latched:
            entry = self._latched_last[key] = ((key,), (data,), time_ns, self._run)
            if not self._broken:
                self._enqueue(entry)
        elif not self._idle:
            self._enqueue(((key,), (data,), time_ns, self._run))

    def write_all(self, keys, datas, time_ns):
        """
        Serve the messages of one publish of several topics (the state), as :meth:`write`.

        ``keys`` is best one and the same tuple at every call: its check is then made once.
        """
        self._time_ns = time_ns  # (the state's times only grow)
        if self._idle:
            return
        if keys is not self._plain_keys:
            if not self._special.isdisjoint(keys):
                for key, data in zip(keys, datas):
                    self.write(key, data, time_ns)
                return
            self._plain_keys = keys
        self._enqueue((keys, datas, time_ns, self._run))

    def _enqueue(self, entry):
        outbox = self._outbox
        if len(outbox) >= OUTBOX_LIMIT:
            try:
                self._outbox_dropped += len(outbox.popleft()[0])
            except IndexError:  # the sender emptied it meanwhile
                pass
            now = time.monotonic()
            if now >= self._next_drop_warning:
                # Said here, in the node thread: the sender may be the one stuck.
                self._next_drop_warning = now + wire.SLOW_CLIENT_WARNING_PERIOD_S
                self._logger.warning(
                    f'Foxglove: {self._outbox_dropped} messages dropped so far, the oldest '
                    f'first (the server process fell {OUTBOX_LIMIT} publishes behind); the '
                    'simulation keeps its pace')
        outbox.append(entry)

    def _send_loop(self):
        """Drain every period; at the stop, the rest and ``close`` (the bridge then ends)."""
        try:
            while not self._stopping.wait(wire.SEND_PERIOD_S) and not self._broken:
                self._drain()
            self._drain(then=('close',))
        except Exception as exc:  # noqa: BLE001 - a bug here must not pass unseen
            self._logger.error(f'Foxglove: the sender thread failed: {exc!r}')
            self._lost(exc)

    def _drain(self, then=None):
        """
        Send the outbox, the latest ``/clock``, the sim time and the control items.

        :param then: a message to send right after them (before any later batch).
        """
        with self._drain_lock:
            entries, items = _take(self._outbox), _take(self._controls)
            if self._outbox_dropped != self._dropped_seen:
                # The latched topics' last messages may be among those dropped: again.
                self._dropped_seen = self._outbox_dropped
                entries.extend(self._latched_last.values())
            # Each run's messages go before the next run's start (its transforms file).
            while self._sent_run < self._run:
                split = next((i for i, entry in enumerate(entries)
                              if entry[3] > self._sent_run), len(entries))
                self._send_entries(entries[:split])
                del entries[:split]
                self._sent_run += 1
                self._send(('start_run', self._run_files.pop(self._sent_run)))
            clocks = []
            time_ns = self._time_ns
            for key, latest in self._conflated.items():
                value = latest()
                if value is None or value[1] <= self._conflated_ns[key]:
                    continue
                data, latest_ns = value
                self._conflated_ns[key] = latest_ns
                if not self._idle:
                    clocks.append((key, data, latest_ns))
                time_ns = max(time_ns, latest_ns)
            while len(entries) > BATCH_ENTRIES:
                self._send_entries(entries[:BATCH_ENTRIES])
                del entries[:BATCH_ENTRIES]
            if entries or items or clocks or time_ns > self._time_sent_ns:
                self._time_sent_ns = time_ns
                self._send(('batch', entries, clocks, time_ns, items))
            if then is not None:
                self._send(then)

    def _send_entries(self, entries):
        if entries:
            self._send(('batch', entries, [], self._time_sent_ns, []))

    def _send(self, message):
        if self._broken:
            return
        try:
            self._pipe.send(message)
        except OSError as exc:
            self._lost(exc)

    def _lost(self, error=None):
        """Stop serving after the bridge process ended; say so once (unless closing)."""
        with self._lost_lock:
            if self._broken:
                return
            self._broken = True
        self._idle = True
        if self._closing:
            return
        try:
            how = f'exit code {self._process.wait(1.0)}'
        except subprocess.TimeoutExpired:
            how = f'still running, but {error}'
        self._logger.error(f'Foxglove: the server process ended ({how}); no live view from '
                           'now on, the simulation goes on')

    # The bridge's messages (reader thread).

    def _read_loop(self):
        while True:
            try:
                message = self._pipe.receive()
            except (OSError, ValueError, EOFError) as exc:
                self._lost(exc)
                return
            if message is None:
                self._lost('its pipe closed')
                return
            self._dispatch(message)

    def _dispatch(self, message):
        kind, *values = message
        if kind == 'idle':
            self._idle = values[0] or self._broken
        elif kind == 'log':
            level, text = values
            (self._logger.error if level == 'error' else self._logger.warning)(text)
        elif kind in ('call', 'get', 'set'):
            threading.Thread(target=self._requests.answer, args=(kind, *values),
                             name='foxglove_request', daemon=True).start()

    def _control(self, *item):
        """Send ``item`` with the sender thread's next message (any thread)."""
        self._controls.append(item)

    # Runs.

    def start_run(self, bag_dir):
        """
        Close the transforms file of the last run; open this run's in ``bag_dir`` (if recorded).

        :param bag_dir: the run's bag directory, ``None`` when the run is not recorded.
        """
        path = None
        if self._record_frames and bag_dir is not None:
            bag_dir = os.fspath(bag_dir)
            path = os.path.join(bag_dir, os.path.basename(bag_dir) + FRAMES_FILE_SUFFIX)
        # Told the bridge by the sender thread after the last run's messages (so the last
        # run's transforms go into the last run's file), never waiting here for the bridge.
        self._run_files[self._run + 1] = path
        self._run += 1
        if path is not None and not self._broken:
            self._idle = False  # the file takes every transform from the first on

    def close(self):
        """Send what is left, finish the transforms file and stop the server (idempotent)."""
        self._closing = True
        self._calls.close()
        self._stopping.set()
        if self._sender is not None:
            # The sender sends the rest and 'close'; if it is stuck writing to a server
            # process that does not read, that process is killed.
            self._sender.join(STOP_TIMEOUT_S)
            if self._sender.is_alive():
                self._logger.error('Foxglove: the server process does not read: killed')
                self._process.kill()
                self._sender.join()
            self._sender = None
        self._end_bridge()
        if self._reader is not None:
            self._reader.join(STOP_TIMEOUT_S)
            if not self._reader.is_alive():
                self._pipe.close()
            self._reader = None

    def _end_bridge(self):
        """Close the pipe to the bridge and wait for its end (kill it if it does not end)."""
        self._closing = True
        self._pipe.close_writing()
        try:
            self._process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self._logger.error('Foxglove: the server process did not end: killed')
            self._process.kill()
            self._process.wait()


def serve(node, topics, services, settings, latest):
    """
    Start the Foxglove server of a node as its ``foxglove_*`` parameters say, if they ask for one.

    :param topics: ``{key: (resolved name, message type, QoS profile)}`` of every output; the
        transient-local ones are latched, the best-effort keep-last-1 ones (``/clock``)
        conflated.
    :param services: ``{name: (service type, callback)}`` of the node's services.
    :param settings: the node's :class:`~.parameters.Settings`.
    :param latest: ``{key: latest}`` of the conflated topics (see :class:`FoxgloveServer`).
    :returns: the :class:`FoxgloveServer`, or ``None`` (no ``foxglove_port``, and no
        transforms file to record).
    :raises FoxgloveError: if the server cannot start.
    """
    if settings.record_foxglove_frames and not settings.record:
        node.get_logger().warning('record_foxglove_frames: no transforms file without a run '
                                  'log (record is false)')
    if not (settings.foxglove_port or settings.record_foxglove_frames and settings.record):
        return None
    return FoxgloveServer(
        node, {key: (name, msg_type) for key, (name, msg_type, _) in topics.items()},
        {node.resolve_service_name(name): spec for name, spec in services.items()},
        latched=[key for key, (_, _, profile) in topics.items()
                 if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL],
        conflated={key: latest[key] for key, (_, _, profile) in topics.items()
                   if profile.reliability == ReliabilityPolicy.BEST_EFFORT
                   and profile.depth == 1},
        host=settings.foxglove_address, port=settings.foxglove_port or None,
        allow_commands=settings.foxglove_allow_commands,
        record_frames=settings.record_foxglove_frames)


def _take(queue):
    """Return the items of ``queue`` (a deque others append to), taken from its left."""
    items = []
    try:
        for _ in range(len(queue)):
            items.append(queue.popleft())
    except IndexError:  # another thread took the oldest meanwhile (the outbox when full)
        pass
    return items
