"""
The Foxglove side of ``sim_node``'s live view, in a process of its own.

:class:`~para2body_ros.ros.foxglove_server.FoxgloveServer` starts it as ``python -m
para2body_ros.ros.foxglove_bridge READ_FD WRITE_FD`` and talks to it over that pipe pair
(:mod:`.foxglove_wire`). Here the Foxglove SDK (PyPI ``foxglove-sdk``) runs the WebSocket server
and, for the recorded transforms, an MCAP writer. Every call into the SDK holds the Python
interpreter's lock for its whole work (about a microsecond per message), and flat out the node
publishes some 40,000 messages per second of wall time: made in the node's process, those
calls would take the interpreter from the simulation that many times; here they take nothing
from it. The node sends one message per :data:`~.foxglove_wire.SEND_PERIOD_S`.

From the node (``(kind, ...)``): ``init`` (channels, services, address), then ``batch``
(published messages, ``/clock``, the sim time, and control items: replies, parameter values,
status texts), ``start_run`` (the transforms file of a run) and ``close``. To the node:
``ready``/``failed`` (the server's start), ``idle`` (whether anything listens: while nothing
does, the node sends no messages), ``log`` (lines for the node's log) and the clients' requests
``call``, ``get``, ``set``, each answered by a ``reply`` of the same id. The end of the pipe
from the node (the node gone, even killed) ends this process, the transforms file finished.
"""

import itertools
import logging
import signal
import struct
import sys
import threading
import time

import foxglove
from foxglove import Capability, MessageSchema, Schema, Service, ServiceSchema
from foxglove.channels import FrameTransformsChannel
from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3
from foxglove.websocket import ServerListener, StatusLevel
from para2body_ros.errors import Para2BodyError
from para2body_ros.ros import foxglove_wire as wire

FRAME_POSES = {'cargo/pose': 'cargo', 'parachute/pose': 'parachute', 'aircraft/pose': 'aircraft'}
"""The pose topics whose poses are also served as transforms, and each one's child frame."""

PARENT_FRAME = 'map'

SERVICE_ENCODING = 'cdr'
"""The encoding of service requests and responses (as ROS serialises them)."""

IDLE_PERIOD_S = 0.02
"""Period of the check whether anything listens (a subscription tells the node at once)."""

_SLOW_CLIENT_LOGGER = 'foxglove.websocket.connected_client.send_lossy'

_POSE = struct.Struct('<7d')


class RequestFailedError(Para2BodyError):
    """A client's request the node refused or could not answer (its text is the reason)."""


def service_schema(type_name, request, response):
    """Return the Foxglove :class:`ServiceSchema` of a ROS service from its definition texts."""
    return ServiceSchema(
        type_name,
        request=MessageSchema(encoding=SERVICE_ENCODING, schema=Schema(
            name=f'{type_name}_Request', encoding='ros2msg', data=request.encode())),
        response=MessageSchema(encoding=SERVICE_ENCODING, schema=Schema(
            name=f'{type_name}_Response', encoding='ros2msg', data=response.encode())))


class _SlowClientLog(logging.Handler):
    """Turn the SDK's "outbox full" lines into a node warning, at most once per period."""

    def __init__(self, bridge):
        super().__init__(logging.INFO)
        self._bridge = bridge
        self._next = 0.0

    def emit(self, record):
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + wire.SLOW_CLIENT_WARNING_PERIOD_S
        client = record.getMessage().removeprefix('outbox for client ').removesuffix(' full')
        self._bridge.log(
            'warning', f'Foxglove client {client} is too slow: its oldest messages are dropped '
            f'(backlog {wire.MESSAGE_BACKLOG} messages per client); the simulation keeps its '
            'pace')


def _route_sdk_logging(bridge):
    """Route the SDK's log to Python's ``logging``, keeping only its slow-client lines."""
    sdk = logging.getLogger('foxglove')
    sdk.propagate = False
    sdk.addHandler(logging.NullHandler())
    slow = logging.getLogger(_SLOW_CLIENT_LOGGER)
    slow.setLevel(logging.INFO)  # the SDK says it at INFO
    slow.addHandler(_SlowClientLog(bridge))
    foxglove.set_log_level('INFO')
    for handler in list(logging.getLogger().handlers):
        # set_log_level configures the root logger when nothing did: nothing else is wanted.
        logging.getLogger().removeHandler(handler)


class _Listener(ServerListener):
    """The server's callbacks (SDK threads)."""

    def __init__(self, bridge):
        self._bridge = bridge

    def on_subscribe(self, client, channel):
        """Serve the channel from now on; send a latched topic's last message."""
        self._bridge.subscribed(channel.id)

    def on_get_parameters(self, client, param_names, request_id=None):
        """Return the node's parameters (all when ``param_names`` is empty)."""
        return _parameters(self._bridge.request('get', list(param_names)))

    def on_set_parameters(self, client, parameters, request_id=None):
        """Set parameters through the node's gate; return their values afterwards."""
        changes = [(p.name, p.get_value()) for p in parameters]
        return _parameters(self._bridge.request('set', changes))


def _parameters(values):
    return [foxglove.Parameter(name, value=value) for name, value in values]


class Bridge:
    """
    The server and the transforms of one node, fed by :meth:`serve` from the node's pipe.

    :param pipe: the :class:`~.foxglove_wire.Pipe` to the node.
    :param settings: the ``init`` message's dictionary (see
        :class:`~para2body_ros.ros.foxglove_server.FoxgloveServer`).
    :raises RuntimeError, OSError, ValueError: (the SDK's) if the server cannot start.
    """

    def __init__(self, pipe, settings):
        self._pipe = pipe
        self._context = foxglove.Context()
        self._channels = {}
        for key, topic, schema_name, encoding, text in settings['channels']:
            self._channels[key] = foxglove.Channel(
                topic, message_encoding='cdr', context=self._context,
                schema=Schema(name=schema_name, encoding=encoding, data=text.encode()))
        # The SDK's own log call of each channel: Channel.log adds type checks and reads the
        # encoding back from the SDK each time, several times the cost of the log itself.
        self._log = {key: channel.base.log for key, channel in self._channels.items()}
        self._latched = dict.fromkeys(settings['latched'])
        self._latched_by_id = {self._channels[key].id(): key for key in self._latched}
        self._latched_lock = threading.Lock()
        self._frames_topic = settings['frames_topic']
        self._frames = FrameTransformsChannel(self._frames_topic, context=self._context)
        self._frames_writer = None
        self._transforms = []
        self._transforms_ns = None
        self._pose_slots = {}
        self._time_sent_ns = -1
        self._idle = True
        self._idle_lock = threading.Lock()
        self._closed = threading.Event()
        self._requests = {}
        self._request_ids = itertools.count(1)
        self.server = None
        self.port = None
        _route_sdk_logging(self)
        if settings['port'] is not None:
            services = [
                Service(name, schema=service_schema(*texts),
                        handler=self._service_handler(name))
                for name, *texts in settings['services']]
            self.server = foxglove.start_server(
                name=settings['name'], host=settings['host'], port=settings['port'],
                context=self._context,
                capabilities=[Capability.Time, Capability.Services, Capability.Parameters],
                supported_encodings=[SERVICE_ENCODING], services=services,
                server_listener=_Listener(self), message_backlog_size=wire.MESSAGE_BACKLOG)
            self.port = self.server.port
        self._watcher = threading.Thread(target=self._watch_sinks, name='foxglove_sinks',
                                         daemon=True)
        self._watcher.start()

    # The node's messages (the main thread).

    def serve(self):
        """Apply the node's messages until ``close`` or the end of the pipe; then finish."""
        try:
            while True:
                message = self._pipe.receive()
                if message is None or message[0] == 'close':
                    break
                kind, *values = message
                if kind == 'batch':
                    self._batch(*values)
                elif kind == 'start_run':
                    self._start_run(*values)
        finally:
            self.close()

    def _batch(self, entries, clocks, time_ns, controls):
        for control in controls:
            self._control(*control)
        # Who listens now: the SDK knows which channels have a subscriber (or a file).
        live = {key: log for key, log in self._log.items()
                if self._channels[key].has_sinks()}
        frames = self._frames.has_sinks()
        every_transform = frames and self._frames_writer is not None
        poses = {}
        latched = self._latched
        for keys, datas, entry_ns, _run in entries:
            for key, data in zip(keys, datas):
                if key in latched:
                    self._latch(key, data, entry_ns)
                    continue
                log = live.get(key)
                if log is not None:
                    log(data, entry_ns, None)
            if frames:
                for index, child in self._poses_of(keys):
                    if every_transform:
                        self._add_transform(child, datas[index], entry_ns)
                    else:
                        poses[child] = (datas[index], entry_ns)
        self._flush_transforms()
        if poses:
            for child, (data, pose_ns) in poses.items():
                self._add_transform(child, data, pose_ns)
            self._flush_transforms()
        for key, data, clock_ns in clocks:
            if key in live:
                live[key](data, clock_ns, None)
        if self.server is not None and time_ns > self._time_sent_ns:
            self._time_sent_ns = time_ns
            self.server.broadcast_time(time_ns)

    def _latch(self, key, data, time_ns):
        """Keep a latched topic's last message and serve it (one lock with subscribed())."""
        with self._latched_lock:
            self._latched[key] = (data, time_ns)
            if self._channels[key].has_sinks():  # asked now: a subscriber of a moment ago
                self._log[key](data, time_ns, None)

    def _control(self, kind, *values):
        if kind == 'reply':
            request_id, value, error = values
            waiting = self._requests.get(request_id)
            if waiting is not None:
                waiting[1:] = [value, error]
                waiting[0].set()
        elif self.server is None:
            return
        elif kind == 'parameters':
            self.server.publish_parameter_values(_parameters(values[0]))
        elif kind == 'status':
            self.server.publish_status(values[0], StatusLevel.Warning)

    def _refresh_idle(self, always=False):
        """Tell the node whether anything listens: when that changed, or ``always``."""
        with self._idle_lock:
            idle = not self._frames.has_sinks() and not any(
                channel.has_sinks() for channel in self._channels.values())
            if idle != self._idle or always:
                self._idle = idle
                self._send(('idle', idle))

    def _watch_sinks(self):
        """Refresh :meth:`_refresh_idle` every :data:`IDLE_PERIOD_S` until closed."""
        while not self._closed.wait(IDLE_PERIOD_S):
            self._refresh_idle()

    def _poses_of(self, keys):
        """Return ``[(index, child frame)]`` of the :data:`FRAME_POSES` among ``keys``."""
        slots = self._pose_slots.get(keys)
        if slots is None:
            slots = self._pose_slots[keys] = [(i, FRAME_POSES[key]) for i, key in
                                              enumerate(keys) if key in FRAME_POSES]
        return slots

    def _add_transform(self, child, data, time_ns):
        """
        Collect one body's transform; log the three of one sim time as one message.

        :param data: the ``PoseStamped`` CDR; the pose's seven doubles end the bytes,
            whatever the frame id's length.
        """
        if time_ns != self._transforms_ns:
            self._flush_transforms()
            self._transforms_ns = time_ns
        x, y, z, qx, qy, qz, qw = _POSE.unpack_from(data, len(data) - _POSE.size)
        self._transforms.append(FrameTransform(
            timestamp=Timestamp(*divmod(time_ns, 1_000_000_000)), parent_frame_id=PARENT_FRAME,
            child_frame_id=child, translation=Vector3(x=x, y=y, z=z),
            rotation=Quaternion(x=qx, y=qy, z=qz, w=qw)))
        if len(self._transforms) == len(FRAME_POSES):
            self._flush_transforms()

    def _flush_transforms(self):
        if self._transforms:
            self._frames.log(FrameTransforms(transforms=self._transforms),
                             log_time=self._transforms_ns)
            self._transforms = []

    def _start_run(self, path):
        """Close the last run's transforms file; open ``path`` (``None``: no file)."""
        self._flush_transforms()
        topic = self._frames_topic
        # One step for the watcher: no moment without a file between the two (it would tell
        # the node that nothing listens, and the new file would miss the node's next messages).
        with self._idle_lock:
            self._close_frames()
            if path is not None:
                try:
                    self._frames_writer = foxglove.open_mcap(
                        path, context=self._context,
                        channel_filter=lambda channel: channel.topic == topic)
                except (RuntimeError, OSError) as exc:
                    self.log('error', f'cannot record the Foxglove transforms to {path}: {exc}')
        # Said even unchanged: the node, told of a file, waits for no answer and sends.
        self._refresh_idle(always=True)

    def _close_frames(self):
        writer, self._frames_writer = self._frames_writer, None
        if writer is not None:
            writer.close()

    def close(self):
        """Finish the transforms file and stop the server (idempotent)."""
        self._closed.set()
        self._flush_transforms()
        self._close_frames()
        for waiting in list(self._requests.values()):
            waiting[1:] = [None, 'sim_node is shutting down']
            waiting[0].set()
        if self.server is not None:
            server, self.server = self.server, None
            server.stop()

    # To the node (any thread).

    def _send(self, message):
        try:
            self._pipe.send(message)
        except OSError:
            pass  # the node is gone: serve() reads the end of the pipe and finishes

    def log(self, level, text):
        """Have the node log ``text`` at ``level`` (``'warning'``, ``'error'``)."""
        self._send(('log', level, text))

    def subscribed(self, channel_id):
        """
        Serve a channel a client has just subscribed to (SDK thread).

        The node sends messages again at once; a latched channel's last message is logged
        again, to every subscriber (they keep one).
        """
        with self._idle_lock:
            if self._idle:
                self._idle = False
                self._send(('idle', False))
        key = self._latched_by_id.get(channel_id)
        if key is not None:
            with self._latched_lock:
                last = self._latched[key]
                if last is not None:
                    self._log[key](last[0], last[1], None)

    def request(self, kind, *values):
        """
        Hand a client's request to the node; return its answer (an SDK thread waits here).

        :raises RequestFailedError: with the node's reason, if it refused or did not answer.
        """
        if self._closed.is_set():
            raise RequestFailedError('sim_node is shutting down')
        request_id = next(self._request_ids)
        waiting = self._requests[request_id] = [threading.Event(), None, None]
        try:
            self._send((kind, request_id, *values))
            if not waiting[0].wait(wire.CALL_TIMEOUT_S + 5.0):
                raise RequestFailedError(
                    f'sim_node did not answer within {wire.CALL_TIMEOUT_S:g} s')
        finally:
            del self._requests[request_id]
        _, value, error = waiting
        if error is not None:
            raise RequestFailedError(error)
        return value

    def _service_handler(self, name):
        def handle(request):
            return self.request('call', name, bytes(request.payload))
        return handle


def _terminate(signum, frame):
    raise SystemExit(0)  # through Bridge.serve's finally: the file finished, the server stopped


def main(argv=None):
    """Run the bridge on the pipe of ``argv`` (``READ_FD WRITE_FD``) until the node ends it."""
    argv = sys.argv[1:] if argv is None else argv
    # Ctrl-C in a terminal reaches the node's whole process group: the node finishes, then
    # closes the pipe, which ends this process too; a signal of its own would cut it short.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # SIGTERM ends it at once, but finishing the transforms file and stopping the server.
    signal.signal(signal.SIGTERM, _terminate)
    read_fd, write_fd = (int(fd) for fd in argv)
    pipe = wire.Pipe(read_fd, write_fd)
    message = pipe.receive()
    if message is None or message[0] != 'init':
        return 1
    try:
        bridge = Bridge(pipe, message[1])
    except Exception as exc:  # noqa: BLE001 - told the node, which says it in one line
        reason = str(exc).removeprefix('FoxgloveError: ') or type(exc).__name__
        pipe.send(('failed', reason))
        return 2
    pipe.send(('ready', bridge.port))
    bridge.serve()
    pipe.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
