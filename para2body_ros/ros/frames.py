"""
The ``map`` frame of the physics core's bodies: points, orientations, rates and fixes.

The planar core works in the report's frame: x forward along the flight path, z **down**,
origin at the aircraft's position at the start of the run. At the ROS interfaces everything is
in the ``map`` frame of REP-103 (right-handed, z up):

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

The spatial model's samples are in ``map`` already (x east, y north, z up): there the line's
orientation is the shortest rotation of z onto it (:func:`line_quaternion`), and
:func:`geodetic` gives a map point's fix. Pure Python and the numpy-only physics (no ROS).
"""

import math

from para2body_ros.physics.geodesy import LocalTangentPlane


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


def line_quaternion(dx, dy, dz, fallback):
    """
    Return ``(x, y, z, w)`` of the shortest rotation taking the body z axis onto (dx, dy, dz).

    In the vertical plane of heading 0 this is :func:`along_line` (the same rotation about y).
    ``fallback`` is the direction used while the vector is zero (the bodies coincide).
    """
    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    if norm == 0.0:
        dx, dy, dz = fallback
        norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    dx, dy, dz = dx / norm, dy / norm, dz / norm
    # q = (z x d, 1 + z . d), normalised; z x d = (-dy, dx, 0).
    w = 1.0 + dz
    size = math.sqrt(dx * dx + dy * dy + w * w)
    if size < 1e-12:
        return (1.0, 0.0, 0.0, 0.0)  # straight down: half a turn about x
    return (-dy / size, dx / size, 0.0, w / size)


def line_motion(pc, vc, pp, vp, trail):
    """
    Return the line's ``(d, quaternion, angular velocity)`` from the bodies' states in ``map``.

    ``d`` is the vector from the cargo (position ``pc``, velocity ``vc``) to the parachute
    (``pp``, ``vp``); the quaternion is :func:`line_quaternion` of ``d`` (``trail`` while the
    bodies coincide); the angular velocity (d x d') / |d|^2, zero while they coincide.
    """
    dx, dy, dz = pp[0] - pc[0], pp[1] - pc[1], pp[2] - pc[2]
    rotation = line_quaternion(dx, dy, dz, trail)
    d2 = dx * dx + dy * dy + dz * dz
    if d2 > 0.0:
        ex, ey, ez = vp[0] - vc[0], vp[1] - vc[1], vp[2] - vc[2]
        rate = ((dy * ez - dz * ey) / d2, (dz * ex - dx * ez) / d2, (dx * ey - dy * ex) / d2)
    else:
        rate = (0.0, 0.0, 0.0)
    return (dx, dy, dz), rotation, rate


def yaw_pitch_quaternion(heading, pitch_angle):
    """Return ``(x, y, z, w)`` of the yaw ``heading`` about z after the pitch about y."""
    cy, sy = math.cos(0.5 * heading), math.sin(0.5 * heading)
    cp, sp = math.cos(0.5 * pitch_angle), math.sin(0.5 * pitch_angle)
    return (-sy * sp, cy * sp, sy * cp, cy * cp)


def geodetic(origin, point):
    """
    Return ``(latitude, longitude, altitude)`` (deg, deg, m) of a ``map`` point.

    The map is the local tangent plane at ``origin`` = (latitude deg, longitude deg,
    ellipsoidal height m) of the drop zone, taken as equirectangular with the WGS-84 radii of
    curvature there (meridian M, prime vertical N): latitude = lat0 + y / M, longitude =
    lon0 + x / (N cos lat0), altitude = h0 + z; good to centimetres over a drop zone of tens
    of kilometres (the curvature of the plane is neglected). At a pole the longitude is the
    origin's.
    """
    return LocalTangentPlane(origin).geodetic(*point)
