"""
The CDR bytes of ``sim_node``'s small fixed-size messages, packed directly with :mod:`struct`.

``rclpy.serialization.serialize_message`` costs 5-10 us per message, most of it converting the
Python message to C; packing the few numbers of a ``Clock``, ``Float64`` or a ``*Stamped`` in
the ``map`` frame takes about 1 us, and these messages go out hundreds to thousands of times
per simulated second. The bytes are what rclpy would publish (XCDR1, little endian; padding
zero), checked against rclpy's own deserialisation in the tests. README, section "sim_node",
paragraph "Performance".
"""

import struct

from para2body_ros.ros.conversions import FRAME_ID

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
        layout = self._layouts.get(key)
        if layout is None:
            layout = self._layouts[key] = _discover(array)
        template, offsets = layout
        data = bytearray(template)
        pack_into = struct.pack_into
        for marker, (stamp_at, pose_at, scale_at, points_at) in zip(markers, offsets):
            stamp, pose, scale = marker.header.stamp, marker.pose, marker.scale
            p, q = pose.position, pose.orientation
            pack_into('<iI', data, stamp_at, stamp.sec, stamp.nanosec)
            pack_into('<7d', data, pose_at, p.x, p.y, p.z, q.x, q.y, q.z, q.w)
            pack_into('<3d', data, scale_at, scale.x, scale.y, scale.z)
            for point, at in zip(marker.points, points_at):
                pack_into('<3d', data, at, point.x, point.y, point.z)
        return bytes(data)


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
