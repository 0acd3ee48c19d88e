"""
From the physics core's samples to ROS messages, in REP-103 and SI.

The core works in the report's frame: x forward along the flight path, z **down**, origin at
the aircraft's position at the start of the run. At the ROS interfaces everything is in the
``map`` frame of REP-103 (right-handed, z up):

* a point ``(x, z)`` of the core is the map point ``(x, 0, altitude)`` with
  ``altitude = release_altitude_m - z``: x along the release heading, y = 0 (the motion stays
  in the vertical x-z plane), z up = altitude above ground;
* a velocity ``(u, w)`` is ``(u, 0, -w)``;
* the bodies' orientation is "along the line": the rotation about the map y axis by
  ``beta = theta - pi/2`` (theta: the report's line angle from the horizontal), which takes the
  body z axis onto the direction from the cargo to the parachute. It is the identity when the
  parachute hangs straight above the cargo (theta = 90 deg); while the bodies coincide
  (carried), the line is taken along the flight path (theta = Phi_0). The angular velocity is
  ``(0, dtheta/dt, 0)``;
* the aircraft's orientation is its pitch: the rotation about y by Phi_0 (REP-103: a positive
  rotation about y, which points left, lowers the nose; Phi_0 > 0 is a dive).

Only message modules are imported here (no ``rclpy.init`` is needed to use it).
:class:`StateMessages` fills one reusable message per topic in place (five times cheaper than
building new messages, which matters at 50 Hz of sim time in as-fast-as-possible mode); the
functions build new messages through the same ``fill_*`` code.
"""

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped, TwistStamped, Vector3, WrenchStamped
from nav_msgs.msg import Path
from rosgraph_msgs.msg import Clock
from std_msgs.msg import ColorRGBA, Float64
from visualization_msgs.msg import Marker, MarkerArray

FRAME_ID = 'map'
"""The frame of every stamped output (REP-105 ``map``: world-fixed, z up)."""

MARKER_NAMESPACE = 'para2body'
"""The ``ns`` of every marker."""

CANOPY_ID, LINE_ID, CARGO_ID, AIRCRAFT_ID = range(4)
"""Marker ids in ``markers``."""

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


def map_point(x, z, release_altitude):
    """
    Return the map point ``(x, y, z)`` of a core position.

    :param x: core x (forward), in m.
    :param z: core z (down, from the aircraft at the start of the run), in m.
    :param release_altitude: the aircraft's altitude above ground at the start of the run, in m.
    :returns: ``(x, 0.0, release_altitude - z)``.
    """
    return x, 0.0, release_altitude - z


def line_angle(sample, flight_path_angle):
    """
    Return the line angle theta of a sample, in rad (the report's convention).

    :param sample: a :class:`~para2body_ros.physics.Sample`.
    :param flight_path_angle: Phi_0, in rad, used while the bodies coincide.
    """
    if sample.distance == 0.0:
        return flight_path_angle
    return sample.theta


def line_rate(sample):
    """Return dtheta/dt of a sample, in rad/s (0 while the bodies coincide)."""
    dx = sample.x_c - sample.x_p
    dz = sample.z_c - sample.z_p
    d2 = dx * dx + dz * dz
    if d2 == 0.0:
        return 0.0
    return (dx * (sample.w_c - sample.w_p) - dz * (sample.u_c - sample.u_p)) / d2


def pitch(angle):
    """Return ``(qy, qw)`` of the quaternion of a rotation by ``angle`` (rad) about map y."""
    return math.sin(0.5 * angle), math.cos(0.5 * angle)


def along_line(theta):
    """
    Return ``(qy, qw)`` of the orientation "along the line" for the line angle ``theta``.

    The rotation about y by ``theta - pi/2`` takes the body z axis onto the direction from the
    cargo to the parachute, ``(-cos theta, 0, sin theta)`` in the map frame.
    """
    return pitch(theta - 0.5 * math.pi)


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
        self._fill_markers(time_ns, sample, rotation, carried)

    def _fill_markers(self, time_ns, sample, rotation, carried):
        h0 = self.release_altitude
        canopy, line, box = self.canopy, self.line, self.cargo_box
        for marker in (canopy, line, box):
            set_stamp(marker.header, time_ns)
        position = canopy.pose.position
        position.x, position.y, position.z = map_point(sample.x_p, sample.z_p, h0)
        canopy.pose.orientation.y, canopy.pose.orientation.w = rotation
        diameter = 2.0 * sample.canopy_radius
        scale = canopy.scale
        scale.x = scale.y = diameter
        scale.z = diameter * self.config.crown_ratio
        cargo_end, parachute_end = line.points
        cargo_end.x, cargo_end.y, cargo_end.z = map_point(sample.x_c, sample.z_c, h0)
        parachute_end.x, parachute_end.y, parachute_end.z = map_point(
            sample.x_p, sample.z_p, h0)
        position = box.pose.position
        position.x, position.y, position.z = map_point(sample.x_c, sample.z_c, h0)
        box.pose.orientation.y, box.pose.orientation.w = rotation
        markers = [canopy, line, box]
        if carried or self._aircraft_shown is not False:
            # While carried, show the aircraft; once after it, delete it.
            aircraft = self.aircraft
            set_stamp(aircraft.header, time_ns)
            aircraft.action = Marker.ADD if carried else Marker.DELETE
            position = aircraft.pose.position
            position.x, position.y, position.z = map_point(sample.x_c, sample.z_c, h0)
            markers.append(aircraft)
            self._aircraft_shown = carried
        self.markers.markers = markers


class _AtRest:
    """A stand-in sample with no line force, for initialising the wrench."""

    distance = 0.0
    tension = 0.0
