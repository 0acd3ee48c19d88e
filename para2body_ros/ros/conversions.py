"""
From the physics core's samples to ROS messages, in REP-103 and SI.

The frames (the report's, ``map``) are :mod:`.frames`. :class:`StateMessages` fills one
reusable message per state topic of the planar model in place (five times cheaper than
building new messages); :class:`SpatialMessages` does the same for the three-dimensional
model, whose samples are in ``map`` already, and adds the aircraft, the wind, the fixes and
the scene markers (target, landing point, CARP, landing ellipses). The functions build new
messages through the same ``fill_*`` code. ``sim_node`` publishes the bytes of
:mod:`.cdr`, which packs the same numbers; these messages are its templates and its tests'
reference.

Only message modules (and the numpy-only physics) are imported here (no ``rclpy.init`` is
needed to use it).
"""

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import (
    Point,
    PointStamped,
    PoseStamped,
    TwistStamped,
    Vector3,
    Vector3Stamped,
    WrenchStamped,
)
from nav_msgs.msg import Path
from para2body_ros.physics.geodesy import LocalTangentPlane
from para2body_ros.physics.spatial import air_direction
from para2body_ros.ros.frames import (  # noqa: F401 (line_quaternion, geodetic: public here)
    along_line,
    geodetic,
    line_angle,
    line_motion,
    line_quaternion,
    line_rate,
    map_point,
    pitch,
    yaw_pitch_quaternion,
)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import NavSatFix, NavSatStatus
from std_msgs.msg import ColorRGBA, Float64
from visualization_msgs.msg import Marker, MarkerArray

FRAME_ID = 'map'
"""The frame of every stamped output (REP-105 ``map``: world-fixed, z up)."""

MARKER_NAMESPACE = 'para2body'
"""The ``ns`` of every marker."""

CANOPY_ID, LINE_ID, CARGO_ID, AIRCRAFT_ID, TARGET_ID, LANDING_ID, CARP_ID, ELLIPSE_ID = range(8)
"""Marker ids in ``markers``: the bodies, then the scene (target, landing point, CARP, and the
landing ellipses from ``ELLIPSE_ID`` on, one id each)."""

TARGET_DIAMETER_M = 20.0
"""Diameter of the target disc marker, in m."""

LANDING_DIAMETER_M = 6.0
"""Diameter of the landing point disc marker, in m."""

CARP_DIAMETER_M = 8.0
"""Diameter of the CARP sphere marker, in m."""

ELLIPSE_POINTS = 72
"""Segments of a landing ellipse's line marker."""

ELLIPSE_COLORS = ((0.17, 0.63, 0.17), (1.0, 0.5, 0.05), (0.84, 0.15, 0.16))
"""The colours of the 1st, 2nd, 3rd landing ellipse (1, 2, 3 sigma: as ``montecarlo
--plots`` draws them), then again from the first."""

MIN_CARGO_SIZE_M = 0.5
"""Smallest side of the cargo box marker, in m (the box's side is sqrt of the drag area)."""

LINE_WIDTH_M = 0.2
"""Width of the line marker, in m."""

AIRCRAFT_LENGTH_M = 30.0
"""Length of the aircraft arrow marker, in m."""

NS = 1_000_000_000
"""Nanoseconds per second."""


def stamp(time_ns):
    """
    Return a ``builtin_interfaces/Time`` for a time in integer nanoseconds.

    :param time_ns: a time >= 0, in ns.
    """
    sec, nanosec = divmod(int(time_ns), NS)
    return Time(sec=sec, nanosec=nanosec)


def set_stamp(header, time_ns):
    """Set ``header.stamp`` of a message header to ``time_ns`` (ns), in place."""
    sec, nanosec = divmod(int(time_ns), NS)
    header.stamp.sec = sec
    header.stamp.nanosec = nanosec


def clock(time_ns):
    """Return a ``rosgraph_msgs/Clock`` at ``time_ns`` (ns)."""
    return Clock(clock=stamp(time_ns))


def fill_pose(msg, time_ns, x, z, release_altitude, rotation):
    """
    Fill a ``PoseStamped`` in ``map`` at a core position, in place.

    :param rotation: ``(qy, qw)`` of a rotation about the map y axis.
    :returns: ``msg``.
    """
    set_stamp(msg.header, time_ns)
    position = msg.pose.position
    position.x, position.y, position.z = map_point(x, z, release_altitude)
    orientation = msg.pose.orientation
    orientation.y, orientation.w = rotation
    return msg


def fill_twist(msg, time_ns, u, w, angular_rate):
    """
    Fill a ``TwistStamped`` in ``map`` for a core velocity, in place.

    :param u: forward speed, in m/s.
    :param w: downward speed, in m/s (becomes ``linear.z = -w``).
    :param angular_rate: rotation rate about the map y axis, in rad/s.
    :returns: ``msg``.
    """
    set_stamp(msg.header, time_ns)
    msg.twist.linear.x = u
    msg.twist.linear.z = -w
    msg.twist.angular.y = angular_rate
    return msg


def fill_wrench(msg, time_ns, sample):
    """
    Fill the line's force on the cargo into a ``WrenchStamped`` in ``map``, in N, in place.

    The force is the tension along the line, from the cargo towards the parachute; the torque
    is zero (the line is attached at the cargo's centre of mass).

    :returns: ``msg``.
    """
    set_stamp(msg.header, time_ns)
    force = msg.wrench.force
    if sample.distance > 0.0 and sample.tension > 0.0:
        scale = sample.tension / sample.distance
        # cargo -> parachute in map axes: (x_p - x_c, 0, -(z_p - z_c))
        force.x = scale * (sample.x_p - sample.x_c)
        force.z = scale * (sample.z_c - sample.z_p)
    else:
        force.x = 0.0
        force.z = 0.0
    return msg


def pose(time_ns, x, z, release_altitude, rotation):
    """Return a new ``PoseStamped``; see :func:`fill_pose`."""
    msg = PoseStamped()
    msg.header.frame_id = FRAME_ID
    return fill_pose(msg, time_ns, x, z, release_altitude, rotation)


def twist(time_ns, u, w, angular_rate):
    """Return a new ``TwistStamped``; see :func:`fill_twist`."""
    msg = TwistStamped()
    msg.header.frame_id = FRAME_ID
    return fill_twist(msg, time_ns, u, w, angular_rate)


def line_wrench(time_ns, sample):
    """Return a new ``WrenchStamped``; see :func:`fill_wrench`."""
    msg = WrenchStamped()
    msg.header.frame_id = FRAME_ID
    return fill_wrench(msg, time_ns, sample)


def path(time_ns, poses):
    """Return a ``nav_msgs/Path`` in ``map`` holding ``poses`` (a list of ``PoseStamped``)."""
    msg = Path()
    set_stamp(msg.header, time_ns)
    msg.header.frame_id = FRAME_ID
    msg.poses = list(poses)
    return msg


def _color(r, g, b, a=1.0):
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _marker(marker_id, marker_type, color):
    marker = Marker()
    marker.header.frame_id = FRAME_ID
    marker.ns = MARKER_NAMESPACE
    marker.id = marker_id
    marker.type = marker_type
    marker.action = Marker.ADD
    marker.pose.orientation.w = 1.0
    marker.color = color
    return marker


class StateMessages:
    """
    One reusable message per state topic, filled in place from a sample.

    The messages are overwritten by the next :meth:`fill`; publish (or serialise) them before
    that. Markers: the canopy is an ellipsoid at the parachute, oriented along the line, with
    the current projected radius r and the crown depth ``crown_ratio * r``; the line joins the
    two bodies; the cargo box has the side sqrt(C_Dc S_c) (at least :data:`MIN_CARGO_SIZE_M`);
    while the cargo is carried an arrow shows the aircraft, and the first array after release
    deletes it.

    :param config: the run's :class:`~para2body_ros.physics.AirdropConfig`.
    :param release_altitude: the aircraft's altitude at the start of the run, in m.
    """

    def __init__(self, config, release_altitude):
        self.config = config
        self.release_altitude = release_altitude
        self.cargo_pose = pose(0, 0.0, 0.0, 0.0, (0.0, 1.0))
        self.parachute_pose = pose(0, 0.0, 0.0, 0.0, (0.0, 1.0))
        self.aircraft_pose = pose(0, 0.0, 0.0, 0.0, pitch(config.flight_path_angle))
        self.cargo_twist = twist(0, 0.0, 0.0, 0.0)
        self.parachute_twist = twist(0, 0.0, 0.0, 0.0)
        self.tension = Float64()
        self.wrench = line_wrench(0, _AtRest)
        self.canopy = _marker(CANOPY_ID, Marker.SPHERE, _color(1.0, 0.45, 0.0, 0.8))
        self.line = _marker(LINE_ID, Marker.LINE_STRIP, _color(0.9, 0.9, 0.9))
        self.line.points = [Point(), Point()]
        self.line.scale.x = LINE_WIDTH_M
        self.cargo_box = _marker(CARGO_ID, Marker.CUBE, _color(0.35, 0.55, 0.2))
        side = max(math.sqrt(config.cargo_drag_area), MIN_CARGO_SIZE_M)
        self.cargo_box.scale = Vector3(x=side, y=side, z=side)
        self.aircraft = _marker(AIRCRAFT_ID, Marker.ARROW, _color(0.6, 0.6, 0.7))
        self.aircraft.scale = Vector3(x=AIRCRAFT_LENGTH_M, y=3.0, z=3.0)
        self.aircraft.pose.orientation.y, self.aircraft.pose.orientation.w = pitch(
            config.flight_path_angle)
        self.markers = MarkerArray()
        self._aircraft_shown = None

    def fill(self, time_ns, sample, carried):
        """
        Fill every message from ``sample`` at sim time ``time_ns``.

        :param carried: whether the cargo is still in the aircraft (``aircraft_pose`` and the
            aircraft marker are meaningful only then).
        """
        h0 = self.release_altitude
        rotation = along_line(line_angle(sample, self.config.flight_path_angle))
        rate = line_rate(sample)
        fill_pose(self.cargo_pose, time_ns, sample.x_c, sample.z_c, h0, rotation)
        fill_pose(self.parachute_pose, time_ns, sample.x_p, sample.z_p, h0, rotation)
        fill_twist(self.cargo_twist, time_ns, sample.u_c, sample.w_c, rate)
        fill_twist(self.parachute_twist, time_ns, sample.u_p, sample.w_p, rate)
        self.tension.data = sample.tension
        fill_wrench(self.wrench, time_ns, sample)
        if carried:
            fill_pose(self.aircraft_pose, time_ns, sample.x_c, sample.z_c, h0,
                      pitch(self.config.flight_path_angle))
        cargo = map_point(sample.x_c, sample.z_c, h0)
        qy, qw = rotation
        self._fill_markers(time_ns, cargo, map_point(sample.x_p, sample.z_p, h0),
                           (0.0, qy, 0.0, qw), sample.canopy_radius, carried, cargo)

    def _fill_markers(self, time_ns, cargo, parachute, rotation, canopy_radius, carried,
                      aircraft, scene=()):
        """Fill the bodies' markers (``map`` points, the line's quaternion), then ``scene``."""
        canopy, line, box = self.canopy, self.line, self.cargo_box
        set_stamp(line.header, time_ns)
        for marker, point in ((canopy, parachute), (box, cargo)):
            set_stamp(marker.header, time_ns)
            p, q = marker.pose.position, marker.pose.orientation
            p.x, p.y, p.z = point
            q.x, q.y, q.z, q.w = rotation
        diameter = 2.0 * canopy_radius
        scale = canopy.scale
        scale.x = scale.y = diameter
        scale.z = diameter * self.config.crown_ratio
        cargo_end, parachute_end = line.points
        cargo_end.x, cargo_end.y, cargo_end.z = cargo
        parachute_end.x, parachute_end.y, parachute_end.z = parachute
        markers = [canopy, line, box]
        if carried or self._aircraft_shown is not False:
            # While carried, show the aircraft; once after it, delete it.
            marker = self.aircraft
            set_stamp(marker.header, time_ns)
            marker.action = Marker.ADD if carried else Marker.DELETE
            p = marker.pose.position
            p.x, p.y, p.z = aircraft
            markers.append(marker)
            self._aircraft_shown = carried
        for marker in scene:
            set_stamp(marker.header, time_ns)
        self.markers.markers = markers + list(scene)


class _AtRest:
    """A stand-in sample with no line force, for initialising the wrench."""

    distance = 0.0
    tension = 0.0


# The spatial model (x east, y north, z up in ``map`` already): no frame change, only the
# orientations, the fixes and the wind.

def _fix():
    msg = NavSatFix()
    msg.header.frame_id = FRAME_ID
    msg.status.status = NavSatStatus.STATUS_FIX
    msg.status.service = NavSatStatus.SERVICE_GPS
    msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
    return msg


def _set_pose(msg, time_ns, position, quaternion):
    set_stamp(msg.header, time_ns)
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = position
    q.x, q.y, q.z, q.w = quaternion


def _set_twist(msg, time_ns, linear, angular):
    set_stamp(msg.header, time_ns)
    v, w = msg.twist.linear, msg.twist.angular
    v.x, v.y, v.z = linear
    w.x, w.y, w.z = angular


class SpatialMessages(StateMessages):
    """
    The state messages of a :class:`~para2body_ros.physics.spatial.SpatialSimulator` run.

    As :class:`StateMessages` (markers, line, twists), from a
    :class:`~para2body_ros.physics.spatial.SpatialSample`, which is already in ``map``; the
    orientation along the line is the shortest rotation of z onto the line (cargo to
    parachute), the angular velocity the line's (d x d') / |d|^2. Adds the aircraft's
    pose and twist for the whole run, the wind at the cargo and the three fixes.

    :param config: the run's configuration.
    :param heading: the track's ENU yaw, rad.
    :param origin: the drop zone (latitude deg, longitude deg, elevation m).
    """

    def __init__(self, config, heading, origin):
        super().__init__(config, 0.0)
        self.heading = heading
        self.origin = origin
        self._plane = LocalTangentPlane(origin)
        self._trail = tuple(-e for e in air_direction(heading, config.flight_path_angle))
        self._aircraft_rotation = yaw_pitch_quaternion(heading, config.flight_path_angle)
        self.aircraft_twist = twist(0, 0.0, 0.0, 0.0)
        self.wind = Vector3Stamped()
        self.wind.header.frame_id = FRAME_ID
        self.cargo_fix, self.parachute_fix, self.aircraft_fix = _fix(), _fix(), _fix()
        q = self.aircraft.pose.orientation
        q.x, q.y, q.z, q.w = self._aircraft_rotation
        self._scene = []

    def fill(self, time_ns, sample, carried, aircraft=None):
        """
        Fill every message from ``sample`` and the aircraft's ``(position, velocity)``.

        :param carried: whether the cargo is still in the aircraft.
        """
        pc, pp = sample.position_c, sample.position_p
        vc, vp = sample.velocity_c, sample.velocity_p
        (dx, dy, dz), rotation, rate = line_motion(pc, vc, pp, vp, self._trail)
        _set_pose(self.cargo_pose, time_ns, pc, rotation)
        _set_pose(self.parachute_pose, time_ns, pp, rotation)
        _set_twist(self.cargo_twist, time_ns, vc, rate)
        _set_twist(self.parachute_twist, time_ns, vp, rate)
        self.tension.data = sample.tension
        set_stamp(self.wrench.header, time_ns)
        force = self.wrench.wrench.force
        if sample.distance > 0.0 and sample.tension > 0.0:
            scale = sample.tension / sample.distance
            force.x, force.y, force.z = scale * dx, scale * dy, scale * dz
        else:
            force.x = force.y = force.z = 0.0
        if aircraft is None:
            aircraft = (pc, vc)
        position_a, velocity_a = aircraft
        _set_pose(self.aircraft_pose, time_ns, position_a, self._aircraft_rotation)
        _set_twist(self.aircraft_twist, time_ns, velocity_a, (0.0, 0.0, 0.0))
        set_stamp(self.wind.header, time_ns)
        w = self.wind.vector
        w.x, w.y, w.z = sample.wind_c
        geodetic_of = self._plane.geodetic
        for fix, point in ((self.cargo_fix, pc), (self.parachute_fix, pp),
                           (self.aircraft_fix, position_a)):
            set_stamp(fix.header, time_ns)
            fix.latitude, fix.longitude, fix.altitude = geodetic_of(*point)
        self._fill_markers(time_ns, pc, pp, rotation, sample.canopy_radius, carried, position_a,
                           self._scene)

    @property
    def scene_markers(self):
        """Return the scene markers of :meth:`set_scene` (shared: do not change them)."""
        return list(self._scene)

    def set_scene(self, target=None, landing=None, carp=None, ellipses=()):
        """
        Set the scene markers that follow the bodies' in ``markers`` (``None``: not shown).

        :param target: the target point ``(x, y)`` in ``map`` (a red disc on the ground).
        :param landing: the landing point ``(x, y)`` (a blue disc), once known.
        :param carp: a computed air release point ``(x, y, altitude)`` (a yellow sphere).
        :param ellipses: landing ellipses ``(x, y, semi-major, semi-minor, angle)``, m and rad
            (ENU yaw of the major axis), each drawn as a closed line on the ground (ids
            ``ELLIPSE_ID``, ``ELLIPSE_ID + 1``, ...; :data:`ELLIPSE_COLORS`).
        """
        scene = []
        if target is not None:
            scene.append(_disc(TARGET_ID, target, TARGET_DIAMETER_M, _color(0.85, 0.1, 0.1, 0.8)))
        if landing is not None:
            scene.append(_disc(LANDING_ID, landing, LANDING_DIAMETER_M,
                               _color(0.1, 0.3, 0.9, 0.9)))
        if carp is not None:
            marker = _marker(CARP_ID, Marker.SPHERE, _color(1.0, 0.85, 0.0, 0.9))
            p = marker.pose.position
            p.x, p.y, p.z = (float(v) for v in carp)
            marker.scale = Vector3(x=CARP_DIAMETER_M, y=CARP_DIAMETER_M, z=CARP_DIAMETER_M)
            scene.append(marker)
        for k, ellipse in enumerate(ellipses):
            x, y, major, minor, angle = (float(v) for v in ellipse)
            marker = _marker(ELLIPSE_ID + k, Marker.LINE_STRIP,
                             _color(*ELLIPSE_COLORS[k % len(ELLIPSE_COLORS)], 0.9))
            marker.scale.x = 2.0 * LINE_WIDTH_M
            c, s = math.cos(angle), math.sin(angle)
            for i in range(ELLIPSE_POINTS + 1):
                a = 2.0 * math.pi * i / ELLIPSE_POINTS
                u, v = major * math.cos(a), minor * math.sin(a)
                marker.points.append(Point(x=x + c * u - s * v, y=y + s * u + c * v, z=0.3))
            scene.append(marker)
        self._scene = scene


def _disc(marker_id, point, diameter, color):
    """Return a flat cylinder marker lying on the ground at ``point`` (x, y)."""
    marker = _marker(marker_id, Marker.CYLINDER, color)
    p = marker.pose.position
    p.x, p.y, p.z = float(point[0]), float(point[1]), 0.25
    marker.scale = Vector3(x=diameter, y=diameter, z=0.5)
    return marker


def spatial_pose(time_ns, position, quaternion):
    """Return a new ``PoseStamped`` in ``map`` at ``position`` with ``quaternion``."""
    msg = PoseStamped()
    msg.header.frame_id = FRAME_ID
    _set_pose(msg, time_ns, position, quaternion)
    return msg


def point_stamped(time_ns, x, y, z=0.0):
    """Return a ``geometry_msgs/PointStamped`` in ``map``."""
    msg = PointStamped()
    msg.header.frame_id = FRAME_ID
    set_stamp(msg.header, time_ns)
    msg.point.x, msg.point.y, msg.point.z = float(x), float(y), float(z)
    return msg
