"""
The CDR bytes of ``sim_node``'s small fixed-size messages, packed directly with :mod:`struct`.

``rclpy.serialization.serialize_message`` costs 5-10 us per message, most of it converting the
Python message to C; packing the few numbers of a ``Clock``, ``Float64`` or a ``*Stamped`` in
the ``map`` frame takes about 1 us, and these messages go out hundreds to thousands of times
per simulated second. The bytes are what rclpy would publish (XCDR1, little endian; padding
zero), checked against rclpy's own deserialisation in the tests. doc/performance.md.
"""

import collections
import itertools
import math
import struct

from para2body_ros.physics.geodesy import LocalTangentPlane
from para2body_ros.physics.spatial import air_direction
from para2body_ros.ros import conversions
from para2body_ros.ros.conversions import FRAME_ID, NS
from para2body_ros.ros.frames import line_motion, yaw_pitch_quaternion
from sensor_msgs.msg import NavSatFix, NavSatStatus
from visualization_msgs.msg import Marker

ENCAPSULATION = b'\x00\x01\x00\x00'
"""CDR little-endian encapsulation header (what rmw_fastrtps writes)."""

_FRAME = FRAME_ID.encode() + b'\x00'
assert len(_FRAME) == 4, 'the stamped layouts below assume a 3-character frame id'

_CLOCK = struct.Struct('<4siI')
_FLOAT64 = struct.Struct('<4sd')
# Header (stamp, frame_id as uint32 length + bytes with NUL) then doubles, 8-aligned at 16.
_POSE = struct.Struct('<4siII4s7d')
_VECTORS = struct.Struct('<4siII4s6d')
_VECTOR = struct.Struct('<4siII4s3d')
# NavSatFix: header, status (int8, pad, uint16 service), 4 pad to 8, lat/lon/alt,
# covariance[9], covariance type (uint8).
_FIX = struct.Struct('<4siII4sbxH4x3d9dB')


def clock(sec, nanosec):
    """Return the CDR of a ``rosgraph_msgs/Clock``."""
    return _CLOCK.pack(ENCAPSULATION, sec, nanosec)


def float64(value):
    """Return the CDR of a ``std_msgs/Float64``."""
    return _FLOAT64.pack(ENCAPSULATION, value)


def pose_stamped(msg):
    """Return the CDR of a ``geometry_msgs/PoseStamped`` in ``map``."""
    stamp, p, q = msg.header.stamp, msg.pose.position, msg.pose.orientation
    return _POSE.pack(ENCAPSULATION, stamp.sec, stamp.nanosec, len(_FRAME), _FRAME,
                      p.x, p.y, p.z, q.x, q.y, q.z, q.w)


def twist_stamped(msg):
    """Return the CDR of a ``geometry_msgs/TwistStamped`` in ``map``."""
    stamp, v, w = msg.header.stamp, msg.twist.linear, msg.twist.angular
    return _VECTORS.pack(ENCAPSULATION, stamp.sec, stamp.nanosec, len(_FRAME), _FRAME,
                         v.x, v.y, v.z, w.x, w.y, w.z)


def vector3_stamped(msg):
    """Return the CDR of a ``geometry_msgs/Vector3Stamped`` in ``map``."""
    stamp, v = msg.header.stamp, msg.vector
    return _VECTOR.pack(ENCAPSULATION, stamp.sec, stamp.nanosec, len(_FRAME), _FRAME,
                        v.x, v.y, v.z)


def point_stamped(msg):
    """Return the CDR of a ``geometry_msgs/PointStamped`` in ``map``."""
    stamp, p = msg.header.stamp, msg.point
    return _VECTOR.pack(ENCAPSULATION, stamp.sec, stamp.nanosec, len(_FRAME), _FRAME,
                        p.x, p.y, p.z)


def nav_sat_fix(msg):
    """Return the CDR of a ``sensor_msgs/NavSatFix`` in ``map``."""
    stamp, status = msg.header.stamp, msg.status
    return _FIX.pack(ENCAPSULATION, stamp.sec, stamp.nanosec, len(_FRAME), _FRAME,
                     status.status, status.service, msg.latitude, msg.longitude, msg.altitude,
                     *msg.position_covariance, msg.position_covariance_type)


def wrench_stamped(msg):
    """Return the CDR of a ``geometry_msgs/WrenchStamped`` in ``map``."""
    stamp, f, t = msg.header.stamp, msg.wrench.force, msg.wrench.torque
    return _VECTORS.pack(ENCAPSULATION, stamp.sec, stamp.nanosec, len(_FRAME), _FRAME,
                         f.x, f.y, f.z, t.x, t.y, t.z)


_HEAD = struct.Struct('<4siII4s')  # encapsulation, stamp, frame id: 16 bytes after the header
_3D = struct.Struct('<3d')
_6D = struct.Struct('<6d')
_7D = struct.Struct('<7d')
_FIX_STATUS = struct.pack('<bxH4x', NavSatStatus.STATUS_FIX, NavSatStatus.SERVICE_GPS)
_FIX_TAIL = struct.pack('<9dB', *[0.0] * 9, NavSatFix.COVARIANCE_TYPE_UNKNOWN)


class StatePacker:
    """
    The CDR of every state topic of a spatial run, packed from the simulator's numbers.

    What :class:`~.conversions.SpatialMessages` fills, serialised, without a message object:
    setting the fields of rclpy messages costs more than packing them, and the node publishes
    and records thirteen state messages per publish period. The same numbers as
    :meth:`~.conversions.SpatialMessages.fill` (the tests compare the bytes with rclpy's).

    :param config: the run's :class:`~para2body_ros.physics.AirdropConfig`.
    :param heading: the track's ENU yaw, rad.
    :param origin: the drop zone (latitude deg, longitude deg, elevation m).
    """

    TOPICS = ('cargo/pose', 'parachute/pose', 'cargo/twist', 'parachute/twist', 'line/tension',
              'line/wrench', 'aircraft/pose', 'aircraft/twist', 'wind', 'cargo/fix',
              'parachute/fix', 'aircraft/fix', 'markers')
    """The topics of :meth:`pack`, in its order."""

    def __init__(self, config, heading, origin):
        self._example = conversions.SpatialMessages(config, heading, origin)
        # While the bodies coincide the line is taken along the flight path, backwards.
        self._trail = tuple(-e for e in air_direction(heading, config.flight_path_angle))
        self._plane = LocalTangentPlane(origin)
        self._aircraft_rotation = yaw_pitch_quaternion(
            heading, config.flight_path_angle)
        self._crown_ratio = config.crown_ratio
        self._markers = MarkerArrayPacker()
        example = self._example
        self._line_pose = _pose_values(example.line.pose)
        self._line_scale = _xyz(example.line.scale)
        self._box_scale = _xyz(example.cargo_box.scale)
        self._aircraft_scale = _xyz(example.aircraft.scale)
        self._aircraft_shown = None
        self._scene_key = ()
        self._scene_values = []

    def set_scene(self, **scene):
        """Set the scene markers after the bodies' (see ``SpatialMessages.set_scene``)."""
        self._example.set_scene(**scene)
        markers = self._example.scene_markers
        # The layout key names the markers (not only actions and point counts), so that two
        # scenes of as many markers never share a template.
        self._scene_key = tuple((m.id, len(m.points)) for m in markers)
        self._scene_values = [(_pose_values(m.pose), _xyz(m.scale),
                               tuple(_xyz(p) for p in m.points)) for m in markers]

    def pack(self, time_ns, y, tension, canopy_radius, wind_c, carried, aircraft):
        """
        Return the CDR of the state topics (:data:`TOPICS`, in order) and the line's rotation.

        :param y: the 12 components (positions and velocities of cargo and parachute, ``map``).
        :param tension: the line tension, N (0 while carried and after landing).
        :param canopy_radius: the canopy's projected radius, m.
        :param wind_c: the wind at the cargo, m/s.
        :param carried: whether the cargo is still in the aircraft.
        :param aircraft: the aircraft's ``(position, velocity)``.
        :returns: ``([bytes per topic], rotation)``.
        """
        sec, nanosec = divmod(time_ns, NS)
        head = _HEAD.pack(ENCAPSULATION, sec, nanosec, len(_FRAME), _FRAME)
        pc, vc, pp, vp = y[0:3], y[3:6], y[6:9], y[9:12]
        (dx, dy, dz), q, rate = line_motion(pc, vc, pp, vp, self._trail)
        pack3, pack6, pack7 = _3D.pack, _6D.pack, _7D.pack
        cargo_pose = head + pack7(*pc, *q)
        parachute_pose = head + pack7(*pp, *q)
        cargo_twist = head + pack6(*vc, *rate)
        parachute_twist = head + pack6(*vp, *rate)
        distance = math.sqrt(dx * dx + dy * dy + dz * dz)  # as the sample's and the kernel's
        if distance > 0.0 and tension > 0.0:
            scale = tension / distance
            wrench = head + pack6(scale * dx, scale * dy, scale * dz, 0.0, 0.0, 0.0)
        else:
            wrench = head + _ZERO_WRENCH
        position_a, velocity_a = aircraft
        qa = self._aircraft_rotation
        geodetic = self._plane.geodetic
        out = [cargo_pose, parachute_pose, cargo_twist, parachute_twist,
               _FLOAT64.pack(ENCAPSULATION, tension), wrench,
               head + pack7(*position_a, *qa), head + pack6(*velocity_a, 0.0, 0.0, 0.0),
               head + pack3(*wind_c),
               head + _FIX_STATUS + pack3(*geodetic(*pc)) + _FIX_TAIL,
               head + _FIX_STATUS + pack3(*geodetic(*pp)) + _FIX_TAIL,
               head + _FIX_STATUS + pack3(*geodetic(*position_a)) + _FIX_TAIL,
               self._pack_markers(sec, nanosec, pc, pp, q, canopy_radius, carried,
                                  position_a)]
        return out, q

    def _pack_markers(self, sec, nanosec, pc, pp, q, canopy_radius, carried, position_a):
        diameter = 2.0 * canopy_radius
        values = [(sec, nanosec, (*pp, *q), (diameter, diameter, diameter * self._crown_ratio),
                   ()),
                  (sec, nanosec, self._line_pose, self._line_scale, (pc, pp)),
                  (sec, nanosec, (*pc, *q), self._box_scale, ())]
        key = _SPATIAL_LAYOUT
        if carried or self._aircraft_shown is not False:
            # While carried, show the aircraft; once after it, delete it.
            values.append((sec, nanosec, (*position_a, *self._aircraft_rotation),
                           self._aircraft_scale, ()))
            key = _CARRIED_LAYOUT if carried else _DELETE_LAYOUT
            self._aircraft_shown = carried
        values.extend((sec, nanosec, pose, scale, points)
                      for pose, scale, points in self._scene_values)
        return self._markers.pack_values((key, self._scene_key), values, self._example_markers)

    def _example_markers(self, key):
        bodies, _ = key
        example = self._example
        markers = [example.canopy, example.line, example.cargo_box]
        if len(bodies) == 4:
            example.aircraft.action = bodies[3][0]
            markers.append(example.aircraft)
        example.markers.markers = markers + example.scene_markers
        return example.markers


def _xyz(vector):
    return (vector.x, vector.y, vector.z)


def _pose_values(pose):
    p, q = pose.position, pose.orientation
    return (p.x, p.y, p.z, q.x, q.y, q.z, q.w)


_ZERO_WRENCH = _6D.pack(*[0.0] * 6)
_SPATIAL_LAYOUT = ((Marker.ADD, 0), (Marker.ADD, 2), (Marker.ADD, 0))
_CARRIED_LAYOUT = _SPATIAL_LAYOUT + ((Marker.ADD, 0),)
_DELETE_LAYOUT = _SPATIAL_LAYOUT + ((Marker.DELETE, 0),)


class PathPacker:
    """
    The CDR of ``cargo/path`` (a ``nav_msgs/Path`` in ``map``), kept packed pose by pose.

    Serialising the whole ``Path`` message at every publish costs time in proportion to its
    length (hundreds of poses: most of a millisecond); here each pose is packed once, when it
    is added, and a publish joins the bytes.

    :param maxlen: the most poses kept; older ones are dropped.
    """

    def __init__(self, maxlen):
        self._poses = collections.deque(maxlen=maxlen)

    def __len__(self):
        """Return the number of poses."""
        return len(self._poses)

    def append(self, time_ns, position, quaternion):
        """Add the pose ``(position, quaternion)`` in ``map``, stamped ``time_ns``."""
        sec, nanosec = divmod(time_ns, NS)
        values = (sec, nanosec, len(_FRAME), _FRAME, *position, *quaternion)
        self._poses.append((values, _PATH_POSE.pack(*values)))

    def pack(self, time_ns):
        """Return the CDR of the path, stamped ``time_ns``."""
        sec, nanosec = divmod(time_ns, NS)
        poses = self._poses
        head = _HEAD.pack(ENCAPSULATION, sec, nanosec, len(_FRAME), _FRAME) + _UINT32.pack(
            len(poses))
        if not poses:
            return head
        # The sequence starts 4 bytes past an 8-byte boundary: the first pose has 4 bytes of
        # padding before its doubles, each later one starts on a boundary and has none.
        first, _ = poses[0]
        rest = itertools.islice(poses, 1, None)
        return b''.join([head, _PATH_FIRST_POSE.pack(*first), *(data for _, data in rest)])


_UINT32 = struct.Struct('<I')
_PATH_FIRST_POSE = struct.Struct('<iII4s4x7d')
_PATH_POSE = struct.Struct('<iII4s7d')


class MarkerArrayPacker:
    """
    The CDR of ``sim_node``'s ``markers``, patched into a template instead of serialised.

    A ``MarkerArray`` costs 40-250 us to serialise (four markers, each with strings and
    sequences), but only its stamps, poses, scales and line points change from one publish to
    the next. For each layout (the markers' actions and point counts) the packer serialises the
    array once with a distinct sentinel in every changing field, finds each sentinel's offset
    in the bytes, and from then on packs the current values at those offsets.
    """

    def __init__(self):
        self._layouts = {}

    def pack(self, array):
        """Return the CDR of ``array`` (a ``visualization_msgs/MarkerArray``)."""
        markers = array.markers
        key = tuple((m.action, len(m.points)) for m in markers)
        values = [(m.header.stamp.sec, m.header.stamp.nanosec, _pose_values(m.pose),
                   _xyz(m.scale), [_xyz(point) for point in m.points]) for m in markers]
        return self.pack_values(key, values, lambda _key: array)

    def pack_values(self, key, values, example):
        """
        Return the CDR of a ``MarkerArray`` from its changing values.

        :param key: the layout: ``(action, number of points)`` per marker.
        :param values: per marker ``(sec, nanosec, pose, scale, points)``: the stamp, the pose
            ``(x, y, z, qx, qy, qz, qw)``, the scale ``(x, y, z)`` and the points ``(x, y, z)``.
        :param example: ``example(key)`` returns a ``MarkerArray`` of that layout (called once
            per layout, to find the offsets).
        """
        layout = self._layouts.get(key)
        if layout is None:
            layout = self._layouts[key] = _discover(example(key))
        template, offsets = layout
        data = bytearray(template)
        stamp_into, pose_into, xyz_into = _STAMP_INTO, _7D.pack_into, _3D.pack_into
        for (sec, nanosec, pose, scale, points), (stamp_at, pose_at, scale_at, points_at) in zip(
                values, offsets):
            stamp_into(data, stamp_at, sec, nanosec)
            pose_into(data, pose_at, *pose)
            xyz_into(data, scale_at, *scale)
            for point, at in zip(points, points_at):
                xyz_into(data, at, *point)
        return bytes(data)


_STAMP_INTO = struct.Struct('<iI').pack_into


def _discover(array):
    """Return ``(template, [(stamp, pose, scale, [point]) offsets per marker])``."""
    from rclpy.serialization import deserialize_message, serialize_message
    probe = deserialize_message(serialize_message(array), type(array))
    counter = iter(range(1, 1 << 30))

    def sentinel():
        return 7.0e17 + 1.0e5 * next(counter)  # exact in binary, never a real value

    plan = []
    for index, marker in enumerate(probe.markers):
        stamp = marker.header.stamp
        stamp.sec, stamp.nanosec = 0x5A000000 + index, 0x5B000000 + index
        p, q, scale = marker.pose.position, marker.pose.orientation, marker.scale
        pose = [sentinel() for _ in range(7)]
        p.x, p.y, p.z, q.x, q.y, q.z, q.w = pose
        scale.x, scale.y, scale.z = sizes = [sentinel() for _ in range(3)]
        points = []
        for point in marker.points:
            point.x, point.y, point.z = xyz = [sentinel() for _ in range(3)]
            points.append(xyz)
        plan.append((stamp.sec, stamp.nanosec, pose, sizes, points))
    data = serialize_message(probe)

    def offset(fmt, *values):
        packed = struct.pack(fmt, *values)
        at = data.find(packed)
        if at < 0 or data.find(packed, at + 1) >= 0:
            raise ValueError(f'unexpected MarkerArray layout ({fmt} not found once)')
        return at

    offsets = [(offset('<iI', sec, nanosec), offset('<7d', *pose), offset('<3d', *sizes),
                [offset('<3d', *xyz) for xyz in points])
               for sec, nanosec, pose, sizes, points in plan]
    return bytes(data), offsets
