"""
What ``sim_node`` publishes, and the one way out of each message.

:data:`OUTPUTS` is every topic with its message type and QoS. :class:`Publishing` holds their
publishers and sends each message on: every message is encoded once, and those very bytes go
to DDS, into the run log (:attr:`Publishing.run_log`) and to the Foxglove server
(:attr:`Publishing.foxglove`), while a publish hook gets the message they decode to. The
encoder of the state topics is :mod:`.cdr` (:class:`~.cdr.StatePacker`,
:class:`~.cdr.PathPacker`, :func:`~.cdr.clock`, packed from the simulator's numbers); the other
topics (``phase``, ``events``, ``target``, ``/diagnostics``) are message objects, serialised by
rclpy once when a log or the server needs the bytes. doc/sim_node.md ("Publish hooks").
"""

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import (
    PointStamped,
    PoseStamped,
    TwistStamped,
    Vector3Stamped,
    WrenchStamped,
)
from nav_msgs.msg import Path
from para2body_ros.recording import qos
from para2body_ros.ros import cdr, session
from para2body_ros.ros.conversions import NS
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import NavSatFix
from std_msgs.msg import Float64, String
from visualization_msgs.msg import MarkerArray

CLOCK_QOS = qos.CLOCK.to_rclpy()
STATE_QOS = qos.STATE.to_rclpy()
COMMAND_QOS = qos.COMMAND.to_rclpy()
EVENTS_QOS = qos.EVENTS.to_rclpy()
LATCHED_QOS = qos.LATCHED_STATE.to_rclpy()

OUTPUTS = {
    '/clock': (Clock, CLOCK_QOS),
    'cargo/pose': (PoseStamped, STATE_QOS),
    'parachute/pose': (PoseStamped, STATE_QOS),
    'cargo/twist': (TwistStamped, STATE_QOS),
    'parachute/twist': (TwistStamped, STATE_QOS),
    'line/tension': (Float64, STATE_QOS),
    'line/wrench': (WrenchStamped, STATE_QOS),
    'aircraft/pose': (PoseStamped, STATE_QOS),
    'aircraft/twist': (TwistStamped, STATE_QOS),
    'wind': (Vector3Stamped, STATE_QOS),
    'cargo/fix': (NavSatFix, STATE_QOS),
    'parachute/fix': (NavSatFix, STATE_QOS),
    'aircraft/fix': (NavSatFix, STATE_QOS),
    'target': (PointStamped, LATCHED_QOS),
    'markers': (MarkerArray, STATE_QOS),
    'cargo/path': (Path, STATE_QOS),
    'phase': (String, LATCHED_QOS),
    'events': (String, EVENTS_QOS),
    '/diagnostics': (DiagnosticArray, STATE_QOS),
}
"""Every topic ``sim_node`` publishes: ``{name: (message type, QoS profile)}``."""

STATE_TOPICS = cdr.StatePacker.TOPICS
"""The topics of one state publish (:meth:`Publishing.publish_state`), in the packer's order."""

BUNDLE_STATE_TOPICS = ('cargo/pose', 'parachute/pose', 'cargo/twist', 'parachute/twist',
                       'line/tension', 'cargo/fix', 'parachute/fix')
"""A stick's bundle's state topics, each under ``bundle_<k>/`` (K > 1)."""

BUNDLE_TOPICS = BUNDLE_STATE_TOPICS + ('phase', 'events')
"""Every topic of a stick's bundle under ``bundle_<k>/``."""


def bundle_outputs(bundles):
    """Return the outputs of a stick's bundles (none for K = 1): ``bundle_<k>/<topic>``."""
    if bundles < 2:
        return {}
    return {f'bundle_{k}/{topic}': OUTPUTS[topic] for k in range(1, bundles + 1)
            for topic in BUNDLE_TOPICS}


class Publishing:
    """
    The publishers of :data:`OUTPUTS` on ``node``, and where each message goes besides DDS.

    :param node: the node the publishers belong to.
    :param own_clock: whether the node publishes ``/clock`` (``clock_mode: own``); a follower
        offers no ``/clock`` publisher at all.

    Attributes: ``outputs``, the node's part of :data:`OUTPUTS`; ``publishers``, their
    publishers by topic; ``run_log`` (a :class:`~.session.RecordingSession`) and ``foxglove``
    (a :class:`~.foxglove_server.FoxgloveServer`), ``None`` until set; ``last_clock_ns``, the
    sim time of the last ``/clock`` published (-1 before the first).
    """

    def __init__(self, node, own_clock=True, bundles=1):
        self.outputs = {topic: spec for topic, spec in OUTPUTS.items()
                        if own_clock or topic != '/clock'}
        self.outputs.update(bundle_outputs(bundles))
        self.publishers = {topic: node.create_publisher(msg_type, topic, profile)
                           for topic, (msg_type, profile) in self.outputs.items()}
        # The C publishers themselves, for the messages published thousands of times per
        # second of wall time flat out: Publisher.publish(bytes) costs 2 us more per message
        # (its handle guard and type checks), as much as the publish itself; the node's one
        # executor thread is the only one that could destroy them.
        self._state_handles = [self.publishers[topic].handle for topic in STATE_TOPICS]
        self._clock_handle = self.publishers['/clock'].handle if own_clock else None
        self._hooks = []
        self.run_log = None
        self.foxglove = None
        self.last_clock_ns = -1

    def topics(self):
        """Return ``{topic: (resolved name, message type, QoS profile)}`` of every output."""
        return {topic: (self.publishers[topic].topic_name, msg_type, profile)
                for topic, (msg_type, profile) in self.outputs.items()}

    def record_to(self, record_dir, node, received):
        """
        Record every output, and the ``received`` topics, in run logs from now on.

        :param record_dir: the directory of the run logs (``record_dir``).
        :param node: the node (its name and logger).
        :param received: ``{key: (resolved name, message type, QoS profile)}`` of the topics
            the node records as it receives them (the commands).
        :raises RecordingError: if ``record_dir`` is empty.
        """
        self.run_log = session.RecordingSession(
            record_dir, session.node_prefix(node.get_fully_qualified_name()),
            {**self.topics(), **received}, node.get_logger())

    def start_run(self, run, make_metadata):
        """
        Open run ``run``'s log (if recording) and the Foxglove server's run (if serving).

        :param make_metadata: ``callable(run_name)``, the log's configuration record.
        :raises RecordingError: for the first run's log that cannot be created (later runs
            record the fault and go on unrecorded).
        """
        if self.run_log is None:
            return
        bag_dir = self.run_log.start(run, make_metadata, strict=run == 1)
        if self.foxglove is not None:
            self.foxglove.start_run(bag_dir)

    def record(self, topic, data, time_ns):
        """Record a message the node received (a command) without publishing it."""
        if self.run_log is not None:
            self.run_log.write(topic, data, time_ns)

    def add_hook(self, hook, raw=False):
        """
        Call ``hook(topic, message, time_ns)`` for every message published from now on.

        ``raw``: ``hook(topic, data, time_ns)`` with the message's CDR (the bytes published)
        instead of the decoded message.
        """
        self._hooks.append((hook, raw))

    def remove_hook(self, hook):
        """
        Stop calling a hook added with :meth:`add_hook` (its first registration).

        :raises ValueError: if ``hook`` was not added.
        """
        for k, (added, _) in enumerate(self._hooks):
            if added == hook:  # (a bound method is a new object each time: equal, not same)
                del self._hooks[k]
                return
        raise ValueError(f'{hook!r} is not a publish hook of this node')

    def publish(self, topic, time_ns, msg=None, data=None, record=True):
        """
        Publish one message on ``topic`` (a key of :data:`OUTPUTS`), stamped ``time_ns``.

        :param msg: the message object, for a topic published as one (``data`` ``None``): it
            is serialised once, here, if the log or the Foxglove server takes it.
        :param data: the message's CDR, for a topic :mod:`.cdr` packs (``msg`` ``None``).
        :param record: ``False`` publishes without recording (``/clock`` between two state
            publishes: doc/recording.md, "Recording in sim_node").
        """
        log = self.run_log if record else None
        serve = self.foxglove
        if data is None and (serve is not None or log is not None and log.active):
            data = serialize_message(msg)
        if data is None:
            self.publishers[topic].publish(msg)
        else:
            self.publishers[topic].handle.publish_raw(data)
        if log is not None:
            log.write(topic, data if log.active else None, time_ns)
        if serve is not None:
            serve.write(topic, data, time_ns)
        if self._hooks:
            self._call_hooks(topic, msg, data, time_ns)

    def publish_state(self, time_ns, datas):
        """Publish the CDR of every state topic (:data:`STATE_TOPICS`, in order) at once."""
        log = self.run_log
        active = log is not None and log.active
        hooks = self._hooks
        for topic, data, handle in zip(STATE_TOPICS, datas, self._state_handles):
            handle.publish_raw(data)
            if log is not None:
                log.write(topic, data if active else None, time_ns)
            if hooks:
                self._call_hooks(topic, None, data, time_ns)
        if self.foxglove is not None:
            self.foxglove.write_all(STATE_TOPICS, datas, time_ns)

    def publish_clock(self, time_ns, record=True):
        """Publish ``/clock`` at ``time_ns`` unless it already showed that time (or later)."""
        if time_ns <= self.last_clock_ns or self._clock_handle is None:
            return
        self.last_clock_ns = time_ns
        data = cdr.clock(*divmod(time_ns, NS))
        if record and self.run_log is not None or self._hooks:
            self.publish('/clock', time_ns, data=data, record=record)
        else:
            # The common case flat out (1 kHz of sim time, not recorded): the bytes, directly.
            self._clock_handle.publish_raw(data)

    def latest_clock(self):
        """
        Return ``(CDR, sim time ns)`` of the last ``/clock`` published, or ``None`` (any thread).

        The Foxglove server's sender thread asks for it once per period, so the node's 1 kHz
        ``/clock`` costs the node nothing more with a server; the bytes are those published
        (:func:`.cdr.clock` of the same time).
        """
        now = self.last_clock_ns
        if now < 0:
            return None
        return cdr.clock(*divmod(now, NS)), now

    def _call_hooks(self, topic, msg, data, time_ns):
        for hook, raw in self._hooks:
            if raw:
                if data is None:
                    data = serialize_message(msg)
                hook(topic, data, time_ns)
            else:
                if msg is None:
                    msg = deserialize_message(data, self.outputs[topic][0])
                hook(topic, msg, time_ns)
