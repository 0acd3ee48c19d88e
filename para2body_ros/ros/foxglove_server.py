"""
The live view of ``sim_node`` in Foxglove: a Foxglove WebSocket server inside the node.

The Foxglove SDK (PyPI ``foxglove-sdk``) runs the server in the node's process, on threads of
its own. :class:`FoxgloveServer` gives it:

* one channel per topic the node publishes, named like the resolved ROS topic, with message
  encoding ``cdr`` and the ``ros2msg`` schema the recorder writes
  (:func:`~para2body_ros.recording.schemas.message_definition`), carrying the very bytes the
  node published and recorded (:meth:`FoxgloveServer.write`);
* the sim time, as the protocol's time messages (at most one per :data:`SEND_PERIOD_S` of
  wall time: they share the control queue that, when full, disconnects a client);
* the transforms ``map`` -> ``cargo``, ``parachute``, ``aircraft`` as Foxglove
  ``FrameTransforms`` on a channel of their own (:data:`FRAMES_TOPIC`), which the 3D panel
  needs to follow a body, optionally recorded in a second MCAP file of the run's bag directory;
* the node's services ``release``, ``reefing_cut``, ``pause``, ``step`` and ``reset`` as
  Foxglove services, and its parameters for the parameter panel. Both are answered in the
  node's executor thread by the node's own service callbacks and parameter gate, so a call
  from Foxglove is applied, recorded and refused exactly as the same ROS call. Unless
  ``foxglove_allow_commands`` is true, every service call and parameter change is refused.

The node thread only appends each publish to an outbox (one entry for the state's 13 topics);
a sender thread hands the outbox to the SDK every :data:`SEND_PERIOD_S`, skipping the channels
nobody subscribed to (while no client subscribed to anything, the node thread skips the outbox
too). A slow client loses its oldest messages (the SDK's per-client
backlog of :data:`MESSAGE_BACKLOG` messages); the simulator never waits for it, and the node
logs a warning when it happens. README, section "Foxglove live view".
"""

import collections
import inspect
import logging
import os
import re
import struct
import threading
import time

import foxglove
from foxglove import Capability, MessageSchema, Schema, Service, ServiceSchema
from foxglove.channels import FrameTransformsChannel
from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3
from foxglove.websocket import ServerListener, StatusLevel
from para2body_ros.recording import schemas
from para2body_ros.recording.bag import FOXGLOVE_FRAMES_SUFFIX
from para2body_ros.recording.errors import RecordingError
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter as RosParameter
from rclpy.serialization import deserialize_message, serialize_message

SEND_PERIOD_S = 0.005
"""Wall-time period of the sender thread: it hands the node's messages to the SDK in bursts
and sends the latest sim time after each (at most 200 time messages per second)."""

OUTBOX_LIMIT = 10_000
"""Publishes held for the sender thread (one entry for one topic's message, or for the state's
messages of one sim time); beyond, the oldest are dropped (with a warning)."""

MESSAGE_BACKLOG = 1024
"""Messages the SDK queues per client before it drops the oldest."""

CALL_TIMEOUT_S = 60.0
"""Longest wait of a Foxglove request for the node's executor thread."""

SLOW_CLIENT_WARNING_PERIOD_S = 10.0
"""Shortest wall time between two slow-client warnings."""

FRAMES_TOPIC = 'frames'
"""The channel of the ``map`` -> body transforms (resolved in the node's namespace)."""

FRAMES_FILE_SUFFIX = FOXGLOVE_FRAMES_SUFFIX
"""Name of the transforms' MCAP file in a bag directory: ``<run name>_foxglove_frames.mcap``."""

FRAME_POSES = {'cargo/pose': 'cargo', 'parachute/pose': 'parachute', 'aircraft/pose': 'aircraft'}
"""The pose topics whose poses are also served as transforms, and each one's child frame."""

PARENT_FRAME = 'map'

SERVICE_ENCODING = 'cdr'
"""The encoding of service requests and responses (as ROS serialises them)."""

_SLOW_CLIENT_LOGGER = 'foxglove.websocket.connected_client.send_lossy'
_sdk_logging = {'on': False}


class FoxgloveError(Exception):
    """The Foxglove server cannot start (port in use, bad address)."""


class CommandRefusedError(Exception):
    """A Foxglove service call or parameter change while ``foxglove_allow_commands`` is false."""


def _srv_texts(srv_type):
    """Return the ``(request, response)`` definition texts of a service from its ``.srv``."""
    package = srv_type.__module__.split('.')[0]
    for share in schemas.share_directories():
        path = share / package / 'srv' / f'{srv_type.__name__}.srv'
        if path.is_file():
            # The request, a line '---', the response (either may be empty).
            request, response = _SRV_SEPARATOR.split(path.read_text(encoding='utf-8'), 1)
            return request, response
    raise RecordingError(f'no installed definition of {package}/srv/{srv_type.__name__}')


_SRV_SEPARATOR = re.compile(r'^---[ \t]*\n?', re.MULTILINE)


def service_schema(srv_type):
    """Return the Foxglove :class:`ServiceSchema` of a ROS service type (cdr, ``ros2msg``)."""
    package = srv_type.__module__.split('.')[0]
    name = f'{package}/srv/{srv_type.__name__}'
    request, response = _srv_texts(srv_type)
    return ServiceSchema(
        name,
        request=MessageSchema(encoding=SERVICE_ENCODING, schema=Schema(
            name=f'{name}_Request', encoding='ros2msg', data=request.encode())),
        response=MessageSchema(encoding=SERVICE_ENCODING, schema=Schema(
            name=f'{name}_Response', encoding='ros2msg', data=response.encode())))


def decode_request(srv_type, payload):
    """
    Return the ROS request of a Foxglove service call's CDR payload.

    A request type without fields (``Trigger``) takes any payload, even an empty one.

    :raises RuntimeError: (rclpy's) for a payload that does not decode.
    """
    request_type = srv_type.Request
    if not request_type.get_fields_and_field_types():
        return request_type()
    return deserialize_message(bytes(payload), request_type)


class _ExecutorCalls:
    """Functions handed from the server's threads to the node's executor thread."""

    def __init__(self, node):
        self._pending = collections.deque()
        self._closed = False
        self._guard = node.create_guard_condition(self._run)

    def call(self, function, timeout=CALL_TIMEOUT_S):
        """
        Run ``function(finish)`` in the executor thread; return what it passes to ``finish``.

        :raises TimeoutError: if the node did not answer within ``timeout`` s.
        """
        done = threading.Event()
        box = {}

        def finish(value=None, error=None):
            box['value'], box['error'] = value, error
            done.set()

        if self._closed:
            raise RuntimeError('sim_node is shutting down')
        self._pending.append((function, finish))
        self._guard.trigger()
        if not done.wait(timeout):
            raise TimeoutError(f'sim_node did not answer within {timeout:g} s')
        if box['error'] is not None:
            raise box['error']
        return box['value']

    def _run(self):
        while self._pending:
            function, finish = self._pending.popleft()
            try:
                function(finish)
            except Exception as exc:  # noqa: BLE001 - handed back to the caller's thread
                finish(error=exc)

    def close(self):
        """Fail every pending call (the node is going away)."""
        self._closed = True
        while self._pending:
            _, finish = self._pending.popleft()
            finish(error=RuntimeError('sim_node is shutting down'))


class _SlowClientLog(logging.Handler):
    """Turn the SDK's "outbox full" lines into a node warning, at most once per period."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.loggers = []
        self._next = 0.0

    def emit(self, record):
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + SLOW_CLIENT_WARNING_PERIOD_S
        client = record.getMessage().removeprefix('outbox for client ').removesuffix(' full')
        for logger in list(self.loggers):
            logger.warning(
                f'Foxglove client {client} is too slow: its oldest messages are dropped '
                f'(backlog {MESSAGE_BACKLOG} messages per client); the simulation keeps its '
                'pace')


_slow_client_log = _SlowClientLog()


def _enable_sdk_logging():
    """Route the SDK's log to Python's ``logging`` once, keeping only its slow-client lines."""
    if _sdk_logging['on']:
        return
    _sdk_logging['on'] = True
    sdk = logging.getLogger('foxglove')
    sdk.propagate = False
    sdk.addHandler(logging.NullHandler())
    slow = logging.getLogger(_SLOW_CLIENT_LOGGER)
    slow.setLevel(logging.INFO)  # the SDK says it at INFO
    slow.addHandler(_slow_client_log)
    root = logging.getLogger()
    had_handlers = bool(root.handlers)
    foxglove.set_log_level('INFO')
    if not had_handlers and root.handlers:
        # set_log_level configures the root logger when nothing did: leave it as it was.
        for handler in list(root.handlers):
            root.removeHandler(handler)


class _Listener(ServerListener):
    """The server's callbacks (SDK threads): latched topics and parameters."""

    def __init__(self, server):
        self._server = server

    def on_subscribe(self, client, channel):
        """Serve the channel from now on; send a latched topic's last message."""
        self._server.subscribed(channel.id)

    def on_get_parameters(self, client, param_names, request_id=None):
        """Return the node's parameters (all when ``param_names`` is empty)."""
        return self._server.get_parameters(param_names)

    def on_set_parameters(self, client, parameters, request_id=None):
        """Set parameters through the node's gate; return their values afterwards."""
        return self._server.set_parameters(parameters)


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
    """

    def __init__(self, node, topics, services, *, latched=(), conflated=None, host='127.0.0.1',
                 port=None, allow_commands=False, record_frames=False):
        _enable_sdk_logging()
        self._node = node
        self._logger = node.get_logger()
        self._allow_commands = allow_commands
        self._record_frames = record_frames
        self._node_name = node.get_fully_qualified_name()
        self._context = foxglove.Context()
        self._channels = {}
        for key, (name, msg_type) in topics.items():
            definition = schemas.message_definition(_type_name(msg_type))
            self._channels[key] = foxglove.Channel(
                name, message_encoding='cdr', context=self._context, schema=Schema(
                    name=definition.name, encoding=definition.encoding,
                    data=definition.text.encode()))
        # The SDK's own log call of each channel: Channel.log adds type checks and reads the
        # encoding back from the SDK each time, several times the cost of the log itself.
        self._log = {key: channel.base.log for key, channel in self._channels.items()}
        self._latched = dict.fromkeys(latched)
        self._latched_by_id = {self._channels[key].id(): key for key in latched}
        self.frames_topic = node.resolve_topic_name(FRAMES_TOPIC)
        self._frames = FrameTransformsChannel(self.frames_topic, context=self._context)
        self._transforms = []
        self._transforms_ns = None
        self._frames_writer = None
        self._calls = _ExecutorCalls(node)
        self._time_sent_ns = -1
        self._time_ns = -1  # the latest sim time written (node thread only)
        self._outbox = collections.deque()
        self._conflated = dict(conflated or {})
        self._conflated_ns = dict.fromkeys(self._conflated, -1)
        self._special = frozenset(self._conflated) | frozenset(latched)
        self._plain_keys = None
        self._pose_slots = {}
        self._idle = True
        self._outbox_dropped = 0
        self._outbox_reported = 0
        self._drain_lock = threading.Lock()
        self._stopping = threading.Event()
        self._sender = None
        self.server = None
        self.port = None
        if port is not None:
            service_list = [
                Service(name, schema=service_schema(srv_type),
                        handler=self._service_handler(name, srv_type, callback))
                for name, (srv_type, callback) in services.items()]
            try:
                self.server = foxglove.start_server(
                    name=f'para2body_ros {self._node_name}', host=host, port=port,
                    context=self._context,
                    capabilities=[Capability.Time, Capability.Services, Capability.Parameters],
                    supported_encodings=[SERVICE_ENCODING], services=service_list,
                    server_listener=_Listener(self), message_backlog_size=MESSAGE_BACKLOG)
            except (RuntimeError, OSError, ValueError) as exc:
                self._calls.close()
                reason = str(exc).removeprefix('FoxgloveError: ')
                raise FoxgloveError(
                    f'cannot start the Foxglove server on {host}:{port}: {reason} (choose '
                    'another foxglove_port, or 0 for no server)') from None
            self.port = self.server.port
            _slow_client_log.loggers.append(self._logger)
            node.add_post_set_parameters_callback(self._parameters_set)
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
        joins the outbox here: the sender thread hands it to the SDK (an SDK log call costs
        several microseconds when it must wake the SDK's own sender, a burst of them a
        fraction of that). The poses of :data:`FRAME_POSES` also make the transforms (read
        back from their bytes there).
        """
        if key in self._conflated:
            return
        if time_ns > self._time_ns:
            self._time_ns = time_ns
        if key in self._latched:
            self._latched[key] = (data, time_ns)
        if not self._idle:
            self._enqueue(((key,), (data,), time_ns))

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
        self._enqueue((keys, datas, time_ns))

    def _enqueue(self, entry):
        outbox = self._outbox
        if len(outbox) >= OUTBOX_LIMIT:
            self._outbox_dropped += len(outbox.popleft()[0])
        outbox.append(entry)

    def _send_loop(self):
        failed = False
        while not self._stopping.wait(SEND_PERIOD_S):
            try:
                self._drain()
            except Exception as exc:  # noqa: BLE001 - the sender must outlive one bad message
                if not failed:
                    self._logger.error(f'Foxglove: a message could not be served: {exc}')
                failed = True

    def _drain(self):
        """Hand the outbox to the SDK, then send the latest sim time (sender thread)."""
        with self._drain_lock:
            # Who listens now: the SDK knows which channels have a subscriber (or a file).
            live = {key: log for key, log in self._log.items()
                    if self._channels[key].has_sinks()}
            frames = self._frames.has_sinks()
            self._idle = not live and not frames
            every_transform = frames and self._record_frames
            poses = {}
            outbox = self._outbox
            while outbox:
                keys, datas, time_ns = outbox.popleft()
                for key, data in zip(keys, datas):
                    log = live.get(key)
                    if log is not None:
                        log(data, time_ns, None)
                if frames:
                    for index, child in self._poses_of(keys):
                        if every_transform:
                            self._add_transform((child, datas[index]), time_ns)
                        else:
                            poses[child] = ((child, datas[index]), time_ns)
            self._flush_transforms()
            if poses:
                for values, pose_ns in poses.values():
                    self._add_transform(values, pose_ns)
                self._flush_transforms()
            time_ns = self._time_ns
            for key, latest in self._conflated.items():
                value = latest()
                if value is None or value[1] <= self._conflated_ns[key]:
                    continue
                data, latest_ns = value
                self._conflated_ns[key] = latest_ns
                if key in live:
                    live[key](data, latest_ns, None)
                time_ns = max(time_ns, latest_ns)
            if self.server is not None and time_ns > self._time_sent_ns:
                self._time_sent_ns = time_ns
                self.server.broadcast_time(time_ns)
        dropped = self._outbox_dropped
        if dropped > self._outbox_reported:
            self._outbox_reported = dropped
            self._logger.warning(
                f'Foxglove: {dropped} messages dropped so far, the oldest first (the sender '
                f'thread fell {OUTBOX_LIMIT} publishes behind); the simulation keeps its pace')

    def _poses_of(self, keys):
        """Return ``[(index, child frame)]`` of the :data:`FRAME_POSES` among ``keys``."""
        slots = self._pose_slots.get(keys)
        if slots is None:
            slots = self._pose_slots[keys] = [(i, FRAME_POSES[key]) for i, key in
                                              enumerate(keys) if key in FRAME_POSES]
        return slots

    def _add_transform(self, pose, time_ns):
        """
        Collect one body's transform; log the three of one sim time as one message.

        :param pose: ``(child frame, PoseStamped CDR)``; the pose's seven doubles end the
            bytes, whatever the frame id's length.
        """
        if time_ns != self._transforms_ns:
            self._flush_transforms()
            self._transforms_ns = time_ns
        child, data = pose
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

    def subscribed(self, channel_id):
        """
        Serve a channel a client has just subscribed to (SDK thread).

        The node thread queues messages again at once (the sender's next period sees the new
        subscriber); a latched channel's last message is logged again, to every subscriber
        (they keep one).
        """
        self._idle = False
        key = self._latched_by_id.get(channel_id)
        last = None if key is None else self._latched[key]
        if last is not None:
            self._log[key](last[0], last[1], None)

    # Runs.

    def start_run(self, bag_dir):
        """
        Close the frames file of the last run; open this run's in ``bag_dir`` (if recorded).

        :param bag_dir: the run's bag directory, ``None`` when the run is not recorded.
        """
        self._drain()  # the last run's transforms into the last run's file
        self._close_frames()
        if not self._record_frames or bag_dir is None:
            return
        bag_dir = os.fspath(bag_dir)
        path = os.path.join(bag_dir, os.path.basename(bag_dir) + FRAMES_FILE_SUFFIX)
        topic = self.frames_topic
        try:
            self._frames_writer = foxglove.open_mcap(
                path, context=self._context, channel_filter=lambda channel: channel.topic == topic)
        except (RuntimeError, OSError) as exc:
            self._logger.error(f'cannot record the Foxglove transforms to {path}: {exc}')
            return
        self._idle = False  # the file takes every transform from the first on

    def _close_frames(self):
        writer, self._frames_writer = self._frames_writer, None
        if writer is not None:
            writer.close()

    def close(self):
        """Send what is left, finish the frames file and stop the server (idempotent)."""
        self._calls.close()
        self._stopping.set()
        if self._sender is not None:
            self._sender.join()
            self._sender = None
        self._drain()
        self._close_frames()
        if self.server is not None:
            server, self.server = self.server, None
            if self._logger in _slow_client_log.loggers:
                _slow_client_log.loggers.remove(self._logger)
            server.stop()

    # Services and parameters (SDK threads: handed to the executor thread).

    def _refusal(self, what):
        """Log and return the refusal of ``what`` while Foxglove commands are off."""
        text = (f'{what} refused: Foxglove commands are off (start sim_node with '
                '-p foxglove_allow_commands:=true to allow them)')
        self._logger.warning(text)
        return text

    def _service_handler(self, name, srv_type, callback):
        def handle(request):
            if not self._allow_commands:
                raise CommandRefusedError(self._refusal(f'{name} from Foxglove'))
            ros_request = decode_request(srv_type, request.payload)

            def apply(finish):
                result = callback(ros_request, srv_type.Response())
                if inspect.iscoroutine(result):
                    task = self._node.executor.create_task(result)
                    task.add_done_callback(lambda done: finish(
                        done.result() if done.exception() is None else None, done.exception()))
                else:
                    finish(result)

            return serialize_message(self._calls.call(apply))
        return handle

    def _parameter_values(self, names):
        """Return the Foxglove parameters of ``names`` (all: empty); executor thread."""
        prefix = self._node_name + '.'
        values = {name: parameter.value for name, parameter in
                  self._node.get_parameters_by_prefix('').items()}
        wanted = [n.removeprefix(prefix) for n in names] if names else sorted(values)
        return [foxglove.Parameter(prefix + name, value=values[name])
                for name in wanted if values.get(name) is not None]

    def get_parameters(self, names):
        """Return the node's parameters as Foxglove parameters, named ``/node.name``."""
        return self._calls.call(lambda finish: finish(self._parameter_values(names)))

    def set_parameters(self, parameters):
        """Set parameters as a ROS client would; return their values afterwards."""
        names = [p.name for p in parameters]
        if not self._allow_commands:
            self._status(self._refusal('setting ' + ', '.join(names) + ' from Foxglove'))
            return self.get_parameters(names)
        prefix = self._node_name + '.'

        def apply(finish):
            changes = [RosParameter(p.name.removeprefix(prefix), value=p.get_value())
                       for p in parameters]
            for change in changes:
                try:
                    result = self._node.set_parameters([change])[0]
                except (ParameterException, ValueError, TypeError) as exc:
                    self._status(f'{change.name} refused: {exc}')
                    continue
                if not result.successful:
                    self._status(f'{change.name} refused: {result.reason}')
            finish(self._parameter_values(names))

        return self._calls.call(apply)

    def _parameters_set(self, parameters):
        """Push the new values of parameters set (by anyone) to the subscribed clients."""
        server = self.server
        if server is not None:
            prefix = self._node_name + '.'
            server.publish_parameter_values([foxglove.Parameter(prefix + p.name, value=p.value)
                                             for p in parameters if p.value is not None])

    def _status(self, text):
        if self.server is not None:
            self.server.publish_status(text, StatusLevel.Warning)


_POSE = struct.Struct('<7d')


def _type_name(msg_type):
    package, kind = msg_type.__module__.split('.')[:2]
    return f'{package}/{kind}/{msg_type.__name__}'
