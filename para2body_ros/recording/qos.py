"""
QoS profiles as rosbag2 records them (``offered_qos_profiles``), without rclpy.

rosbag2 (Jazzy, bag metadata version 9) stores, per topic, the list of QoS profiles its
publishers offered. ``ros2 bag play`` offers the recorded profile again, so a
``transient_local`` topic still latches on replay; with no profile it falls back to reliable,
volatile, depth 10. The same list appears twice in a bag:

* in each MCAP channel's metadata, key ``offered_qos_profiles``, as a YAML *string*
  (:func:`dump_offered_qos_profiles`);
* in ``metadata.yaml``, under ``topics_with_message_count[].topic_metadata``, as a YAML
  *sequence* (:meth:`QosProfile.to_dict`).

Each profile is a mapping in this key order, with the policies as lower-case names (metadata
version 9; version 8 and older used the rmw integers, which :func:`parse_offered_qos_profiles`
also accepts)::

    - history: keep_last
      depth: 10
      reliability: reliable
      durability: transient_local
      deadline: {sec: 0, nsec: 0}
      lifespan: {sec: 0, nsec: 0}
      liveliness: system_default
      liveliness_lease_duration: {sec: 0, nsec: 0}
      avoid_ros_namespace_conventions: false

A duration of 0 means "the rmw default"; :data:`INFINITE_NS` is ``RMW_DURATION_INFINITE``.
"""

from dataclasses import dataclass

from para2body_ros.recording.errors import RecordingError
import yaml

#: ``RMW_DURATION_INFINITE`` in nanoseconds (written as ``sec: 9223372036, nsec: 854775807``).
INFINITE_NS = 2 ** 63 - 1

HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
LIVELINESS = ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
              'best_available')

# rmw enum integers of metadata version <= 8 (rmw/types.h): the index in the tuples above.
_POLICIES = {
    'history': HISTORY,
    'reliability': RELIABILITY,
    'durability': DURABILITY,
    'liveliness': LIVELINESS,
}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
_FOXY_INFINITIES = frozenset({
    0x7FFFFFFF * 1_000_000_000 + 0xFFFFFFFF,  # Fast DDS
    0x7FFFFFFF * 1_000_000_000 + 0x7FFFFFFF,  # Connext
})
_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
         'liveliness_lease_duration', 'avoid_ros_namespace_conventions')


def _duration_to_dict(ns):
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def _duration_from_dict(value, key):
    try:
        ns = int(value['sec']) * 1_000_000_000 + int(value['nsec'])
    except (TypeError, KeyError, ValueError):
        raise RecordingError(
            f"QoS '{key}' must be a mapping with integer 'sec' and 'nsec', got {value!r}"
        ) from None
    # Foxy-era rmw implementations wrote their own "infinity"; rosbag2 maps them to
    # RMW_DURATION_INFINITE (rosbag2_storage/src/rosbag2_storage/qos.cpp), so do we.
    if ns in _FOXY_INFINITIES or ns > INFINITE_NS:
        return INFINITE_NS
    return ns


@dataclass(frozen=True)
class QosProfile:
    """
    One offered QoS profile, as rosbag2 records it.

    :param history: one of :data:`HISTORY`.
    :param depth: history depth (meaningful for ``keep_last``).
    :param reliability: one of :data:`RELIABILITY`.
    :param durability: one of :data:`DURABILITY`; ``transient_local`` makes a topic latch.
    :param deadline_ns: deadline in ns (0: rmw default).
    :param lifespan_ns: lifespan in ns (0: rmw default).
    :param liveliness: one of :data:`LIVELINESS`.
    :param liveliness_lease_duration_ns: lease duration in ns (0: rmw default).
    :param avoid_ros_namespace_conventions: as in ``rmw_qos_profile_t``.
    :raises RecordingError: if a policy name or a number is out of range.
    """

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness: str = 'system_default'
    liveliness_lease_duration_ns: int = 0
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self):
        """Validate every field."""
        for key, allowed in _POLICIES.items():
            if getattr(self, key) not in allowed:
                raise RecordingError(
                    f'QoS {key} = {getattr(self, key)!r} is not one of {", ".join(allowed)}')
        if not isinstance(self.depth, int) or isinstance(self.depth, bool) or self.depth < 0:
            raise RecordingError(f'QoS depth = {self.depth!r} must be an integer >= 0')
        for key in ('deadline_ns', 'lifespan_ns', 'liveliness_lease_duration_ns'):
            value = getattr(self, key)
            if not isinstance(value, int) or not 0 <= value <= INFINITE_NS:
                raise RecordingError(f'QoS {key} = {value!r} must be an integer in [0, 2**63-1]')
        if not isinstance(self.avoid_ros_namespace_conventions, bool):
            raise RecordingError('QoS avoid_ros_namespace_conventions must be a bool')

    def to_dict(self):
        """
        Return the profile as the rosbag2 version-9 mapping (key order as rosbag2 writes it).

        :returns: a ``dict`` ready for YAML.
        """
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': _duration_to_dict(self.deadline_ns),
            'lifespan': _duration_to_dict(self.lifespan_ns),
            'liveliness': self.liveliness,
            'liveliness_lease_duration': _duration_to_dict(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_dict(cls, data):
        """
        Build a profile from a rosbag2 mapping (version 9 names or version <= 8 integers).

        :param data: a mapping with the keys of :meth:`to_dict`.
        :returns: the :class:`QosProfile`.
        :raises RecordingError: if a key is missing or a value is not understood.
        """
        if not isinstance(data, dict):
            raise RecordingError(f'a QoS profile must be a mapping, got {data!r}')
        missing = [k for k in _KEYS if k not in data]
        if missing:
            raise RecordingError(f'QoS profile lacks {", ".join(missing)}')
        fields = {}
        for key, allowed in _POLICIES.items():
            value = data[key]
            if isinstance(value, int) and not isinstance(value, bool):
                if not 0 <= value < len(allowed):
                    raise RecordingError(f'QoS {key} = {value} is not an rmw {key} policy')
                value = allowed[value]
            fields[key] = value
        fields['depth'] = data['depth']
        for key in _DURATIONS:
            fields[f'{key}_ns'] = _duration_from_dict(data[key], key)
        fields['avoid_ros_namespace_conventions'] = data['avoid_ros_namespace_conventions']
        return cls(**fields)

    @classmethod
    def from_rclpy(cls, profile):
        """
        Convert an ``rclpy.qos.QoSProfile`` (duck-typed: rclpy is not imported here).

        :param profile: the profile a publisher or subscription was created with.
        :returns: the equivalent :class:`QosProfile`.
        """
        def ns(duration):
            value = getattr(duration, 'nanoseconds', duration)
            return min(int(value), INFINITE_NS)

        return cls(
            history=profile.history.name.lower(),
            depth=int(profile.depth),
            reliability=profile.reliability.name.lower(),
            durability=profile.durability.name.lower(),
            deadline_ns=ns(profile.deadline),
            lifespan_ns=ns(profile.lifespan),
            liveliness=profile.liveliness.name.lower(),
            liveliness_lease_duration_ns=ns(profile.liveliness_lease_duration),
            avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
        )

    def to_rclpy(self):
        """
        Build the equivalent ``rclpy.qos.QoSProfile`` (imports rclpy; for replay).

        :returns: an ``rclpy.qos.QoSProfile``.
        """
        from rclpy.duration import Duration
        from rclpy.qos import (
            DurabilityPolicy,
            HistoryPolicy,
            LivelinessPolicy,
            QoSProfile,
            ReliabilityPolicy,
        )
        return QoSProfile(
            history=HistoryPolicy[self.history.upper()],
            depth=max(self.depth, 1) if self.history == 'keep_last' else self.depth,
            reliability=ReliabilityPolicy[self.reliability.upper()],
            durability=DurabilityPolicy[self.durability.upper()],
            deadline=Duration(nanoseconds=self.deadline_ns),
            lifespan=Duration(nanoseconds=self.lifespan_ns),
            liveliness=LivelinessPolicy[self.liveliness.upper()],
            liveliness_lease_duration=Duration(nanoseconds=self.liveliness_lease_duration_ns),
            avoid_ros_namespace_conventions=self.avoid_ros_namespace_conventions,
        )


#: Plain reliable, volatile, keep last 10 (what ``ros2 bag play`` offers when nothing is known).
DEFAULT = QosProfile()
#: A latched topic: reliable, transient local, keep last 1.
LATCHED = QosProfile(depth=1, durability='transient_local')
#: ``qos_profile_sensor_data``: best effort, volatile, keep last 5.
SENSOR_DATA = QosProfile(depth=5, reliability='best_effort')

# The project's one QoS table: what each kind of topic offers, in the node, in the logs and in
# replay (``.to_rclpy()`` where a publisher needs it).

#: State outputs (poses, twists, tension, markers, path, diagnostics): reliable, volatile, keep
#: last 10, so rosbag2, Foxglove and any default subscriber connect.
STATE = DEFAULT
#: ``release`` and ``reefing_cut``: reliable and volatile, so a late-joining simulator never
#: acts on an old command.
COMMAND = DEFAULT
#: ``events``: reliable, volatile, a deeper history so that a burst of events (release and cut
#: in one step) is not overwritten.
EVENTS = QosProfile(depth=100)
#: ``phase``, ``target``: latched.
LATCHED_STATE = LATCHED
#: ``/clock``: best effort, keep last 1, as ``rclcpp::ClockQoS`` and rclpy's own ``/clock``
#: subscription.
CLOCK = QosProfile(depth=1, reliability='best_effort')


def dump_offered_qos_profiles(profiles):
    """
    Serialise profiles to the YAML string rosbag2 stores in MCAP channel metadata.

    :param profiles: an iterable of :class:`QosProfile` (one per publisher).
    :returns: the block-style YAML sequence, or ``''`` for no profile (as rosbag2 writes).
    """
    dicts = [p.to_dict() for p in profiles]
    if not dicts:
        return ''
    return yaml.safe_dump(dicts, sort_keys=False, default_flow_style=False)


def parse_offered_qos_profiles(value):
    """
    Parse ``offered_qos_profiles`` as found in channel metadata or ``metadata.yaml``.

    :param value: a YAML string (channel metadata, metadata v4-v8), a list of mappings
        (metadata v9), ``''`` or ``None``.
    :returns: a list of :class:`QosProfile` (empty when nothing was recorded).
    :raises RecordingError: if the value is not valid YAML or not a list of profiles.
    """
    if value is None or value == '':
        return []
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as err:
            reason = str(err).splitlines()[0]
            raise RecordingError(f'offered_qos_profiles is not valid YAML: {reason}') from None
        if value is None:
            return []
    if not isinstance(value, list):
        raise RecordingError(f'offered_qos_profiles must be a list, got {type(value).__name__}')
    return [QosProfile.from_dict(item) for item in value]
