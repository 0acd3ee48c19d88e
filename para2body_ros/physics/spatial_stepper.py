"""
The two-body equations in three dimensions and moving air, and their unrolled RK-Gill step.

The state is Cartesian in the drop zone's ENU frame ``map`` (x east, y north, z up = altitude
above the ground plane), ground-relative, SI::

    y = [x_c, y_c, z_c, u_c, v_c, w_c, x_p, y_p, z_p, u_p, v_p, w_p]

(u, v, w: east, north and up velocity). The forces are those of :mod:`.dynamics` with the drag,
and the conservative form's -(dm_p/dt) v, on each body's velocity relative to the wind at its
own altitude, the density at its own altitude, and gravity along -z. :func:`spatial_derivatives`
is the right-hand side; :func:`spatial_rk_gill` is :func:`.integrator.rk_gill_step` on it,
unrolled, the same operations in the same order (``test/test_physics_spatial.py`` compares them
bit for bit), like :mod:`.stepper` for the planar state. See doc/physics.md, "Beyond the report:
three dimensions in moving air".

A wind is any object with ``velocity(altitude_m, t) -> (east, north, up)`` (m/s, where the air
moves to); an atmosphere any object with ``density(altitude_m) -> kg/m^3``, or ``None`` for
the configuration's constant density (the report's, and the fast path).
"""

from collections import namedtuple

from .dynamics import constants
from .integrator import A31, A32, A42, A43, B1, B2, B3, B4

SPATIAL_STATE_SIZE = 12
SPATIAL_STATE_NAMES = ('x_c', 'y_c', 'z_c', 'u_c', 'v_c', 'w_c',
                       'x_p', 'y_p', 'z_p', 'u_p', 'v_p', 'w_p')

SpatialConstants = namedtuple('SpatialConstants', (
    'line_stiffness', 'line_length', 'cargo_mass', 'cargo_drag', 'gravity', 'canopy_weight',
    'half_rho', 'canopy_mass', 'reference_density'))
SpatialConstants.__doc__ = """
The planar :class:`~.dynamics.Constants` plus what a varying density needs.

``cargo_drag``, ``half_rho`` and the canopy state's m_p and dm_p/dt are those of the
configuration's density ``reference_density``; at a local density rho each scales by
rho / reference_density (the included air, eq 12, is rho Vol), ``canopy_mass`` m'_p not.
"""


def spatial_constants(config):
    """Return the :class:`SpatialConstants` of an :class:`~.config.AirdropConfig`."""
    return SpatialConstants(*constants(config), config.canopy_mass, config.air_density)


def spatial_derivatives(y, t, c, p, wind, density=None):
    """
    Return dy/dt for the spatial state ``y`` at time ``t``.

    Cargo: m_c a_c = -(rho_c/2) C_Dc S_c |r_c| r_c - T e - m_c g z^, with r_c = v_c - w(z_c, t).
    Parachute: m_p a_p = -(rho_p/2) (C_D S)_p |r_p| r_p + T e - (dm_p/dt) r_p - m'_p g z^.
    e is the unit vector from the parachute to the cargo, z^ points up, T = k (d - l) when
    taut; rho_c, rho_p the densities at each body's altitude (m_p and dm_p/dt with rho_p).

    :param y: the state (see the module docstring).
    :param t: the time, in s (the wind may depend on it).
    :param c: :class:`SpatialConstants`.
    :param p: the canopy state ``(m_p, dm_p/dt, (C_D S)_p)`` at the reference density.
    :param wind: a wind model; :param density: an atmosphere's ``density`` or ``None``.
    """
    x_c, y_c, z_c, u_c, v_c, w_c, x_p, y_p, z_p, u_p, v_p, w_p = y
    stiffness, length, m_c, cargo_drag, gravity, canopy_weight, half_rho, canopy_mass, rho0 = c
    m_p, mass_rate, drag_area = p
    drag_factor = half_rho * drag_area
    if density is not None:
        scale_c = density(z_c) / rho0
        scale_p = density(z_p) / rho0
        cargo_drag = cargo_drag * scale_c
        m_p = canopy_mass + (m_p - canopy_mass) * scale_p
        mass_rate = mass_rate * scale_p
        drag_factor = drag_factor * scale_p
    east_c, north_c, up_c = wind.velocity(z_c, t)
    east_p, north_p, up_p = wind.velocity(z_p, t)
    ru_c = u_c - east_c
    rv_c = v_c - north_c
    rw_c = w_c - up_c
    ru_p = u_p - east_p
    rv_p = v_p - north_p
    rw_p = w_p - up_p
    dx = x_c - x_p
    dy = y_c - y_p
    dz = z_c - z_p
    distance = (dx * dx + dy * dy + dz * dz) ** 0.5
    stretch = distance - length
    force = stiffness * 0.5 * (stretch + abs(stretch)) / distance  # T / d; 0 when slack
    pull_x = force * dx
    pull_y = force * dy
    pull_z = force * dz
    drag_c = cargo_drag * (ru_c * ru_c + rv_c * rv_c + rw_c * rw_c) ** 0.5
    drag_p = drag_factor * (ru_p * ru_p + rv_p * rv_p + rw_p * rw_p) ** 0.5 + mass_rate
    return [
        u_c, v_c, w_c,
        (-drag_c * ru_c - pull_x) / m_c,
        (-drag_c * rv_c - pull_y) / m_c,
        (-drag_c * rw_c - pull_z) / m_c - gravity,
        u_p, v_p, w_p,
        (-drag_p * ru_p + pull_x) / m_p,
        (-drag_p * rv_p + pull_y) / m_p,
        (-drag_p * rw_p + pull_z - canopy_weight) / m_p,
    ]


def spatial_rk_gill(c, wind, density=None):
    """
    Return ``step(y, t, h, p1, p2, p4) -> y1``: one Runge-Kutta-Gill step of the spatial state.

    :param c: :class:`SpatialConstants`, bound once here.
    :param wind: the wind model (its ``velocity`` is bound here: a new wind, a new step).
    :param density: an atmosphere's ``density``, or ``None`` for the constant density of ``c``.

    The returned function takes the state ``y`` at ``t`` (12 floats), the step ``h`` and the
    canopy at the stage times t, t + h/2 and t + h (as :func:`.stepper.planar_rk_gill`), and
    returns the state at t + h as a new list. Each stage evaluates the wind (and the density)
    at both bodies' stage altitudes and at the stage time.
    """
    stiffness, length, m_c, cargo_drag, gravity, canopy_weight, half_rho, canopy_mass, rho0 = c
    half_stiffness = stiffness * 0.5  # exact, and the order of spatial_derivatives
    velocity = wind.velocity
    gill = (A31, A32, A42, A43, B1, B2, B3, B4)

    def uniform(t, z_c, z_p, dx, dy, u_c, v_c, w_c, u_p, v_p, w_p,
                m_p, drag_factor, mass_rate):
        """Return the six velocity rates of :func:`spatial_derivatives` at one stage."""
        east_c, north_c, up_c = velocity(z_c, t)
        east_p, north_p, up_p = velocity(z_p, t)
        ru_c = u_c - east_c
        rv_c = v_c - north_c
        rw_c = w_c - up_c
        ru_p = u_p - east_p
        rv_p = v_p - north_p
        rw_p = w_p - up_p
        dz = z_c - z_p
        distance = (dx * dx + dy * dy + dz * dz) ** 0.5
        stretch = distance - length
        force = half_stiffness * (stretch + abs(stretch)) / distance
        pull_x = force * dx
        pull_y = force * dy
        pull_z = force * dz
        drag_c = cargo_drag * (ru_c * ru_c + rv_c * rv_c + rw_c * rw_c) ** 0.5
        drag_p = drag_factor * (ru_p * ru_p + rv_p * rv_p + rw_p * rw_p) ** 0.5 + mass_rate
        return ((-drag_c * ru_c - pull_x) / m_c,
                (-drag_c * rv_c - pull_y) / m_c,
                (-drag_c * rw_c - pull_z) / m_c - gravity,
                (-drag_p * ru_p + pull_x) / m_p,
                (-drag_p * rv_p + pull_y) / m_p,
                (-drag_p * rw_p + pull_z - canopy_weight) / m_p)

    def varying(t, z_c, z_p, dx, dy, u_c, v_c, w_c, u_p, v_p, w_p,
                m_p, drag_factor, mass_rate):
        """As ``uniform``, the cargo drag and the canopy state scaled to the local density."""
        scale_c = density(z_c) / rho0
        scale_p = density(z_p) / rho0
        east_c, north_c, up_c = velocity(z_c, t)
        east_p, north_p, up_p = velocity(z_p, t)
        ru_c = u_c - east_c
        rv_c = v_c - north_c
        rw_c = w_c - up_c
        ru_p = u_p - east_p
        rv_p = v_p - north_p
        rw_p = w_p - up_p
        dz = z_c - z_p
        distance = (dx * dx + dy * dy + dz * dz) ** 0.5
        stretch = distance - length
        force = half_stiffness * (stretch + abs(stretch)) / distance
        pull_x = force * dx
        pull_y = force * dy
        pull_z = force * dz
        m_p = canopy_mass + (m_p - canopy_mass) * scale_p
        drag_c = cargo_drag * scale_c * (ru_c * ru_c + rv_c * rv_c + rw_c * rw_c) ** 0.5
        drag_p = drag_factor * scale_p * (ru_p * ru_p + rv_p * rv_p + rw_p * rw_p) ** 0.5 \
            + mass_rate * scale_p
        return ((-drag_c * ru_c - pull_x) / m_c,
                (-drag_c * rv_c - pull_y) / m_c,
                (-drag_c * rw_c - pull_z) / m_c - gravity,
                (-drag_p * ru_p + pull_x) / m_p,
                (-drag_p * rv_p + pull_y) / m_p,
                (-drag_p * rw_p + pull_z - canopy_weight) / m_p)

    # Two right-hand sides rather than a test at every stage: the constant density is the
    # report's and the node's default.
    accelerations = uniform if density is None else varying

    def step(y, t, h, p1, p2, p4):
        """Advance ``y`` from ``t`` by ``h`` (see :func:`spatial_rk_gill`)."""
        x_c, y_c, z_c, u_c, v_c, w_c, x_p, y_p, z_p, u_p, v_p, w_p = y
        # Gill's coefficients as locals: each is read 12 times per stage.
        a31, a32, a42, a43, b1, b2, b3, b4 = gill
        m_1, rate_1, area_1 = p1
        m_2, rate_2, area_2 = p2
        m_4, rate_4, area_4 = p4
        drag_1 = half_rho * area_1
        drag_2 = half_rho * area_2
        drag_4 = half_rho * area_4
        half = 0.5 * h
        t_2 = t + half
        # As in stepper.planar_rk_gill: a stage k_i is (velocities of stage i, accelerations
        # of stage i), so position rows take the stage's velocities.
        # k1 = f(t, y)
        (au_c1, av_c1, aw_c1, au_p1, av_p1, aw_p1) = accelerations(
            t, z_c, z_p, x_c - x_p, y_c - y_p,
            u_c, v_c, w_c, u_p, v_p, w_p, m_1, drag_1, rate_1)
        # k2 = f(t + h/2, y + h/2 k1)
        x_c2 = x_c + half * u_c
        y_c2 = y_c + half * v_c
        z_c2 = z_c + half * w_c
        u_c2 = u_c + half * au_c1
        v_c2 = v_c + half * av_c1
        w_c2 = w_c + half * aw_c1
        x_p2 = x_p + half * u_p
        y_p2 = y_p + half * v_p
        z_p2 = z_p + half * w_p
        u_p2 = u_p + half * au_p1
        v_p2 = v_p + half * av_p1
        w_p2 = w_p + half * aw_p1
        (au_c2, av_c2, aw_c2, au_p2, av_p2, aw_p2) = accelerations(
            t_2, z_c2, z_p2, x_c2 - x_p2, y_c2 - y_p2,
            u_c2, v_c2, w_c2, u_p2, v_p2, w_p2, m_2, drag_2, rate_2)
        # k3 = f(t + h/2, y + h (a31 k1 + a32 k2))
        x_c3 = x_c + h * (a31 * u_c + a32 * u_c2)
        y_c3 = y_c + h * (a31 * v_c + a32 * v_c2)
        z_c3 = z_c + h * (a31 * w_c + a32 * w_c2)
        u_c3 = u_c + h * (a31 * au_c1 + a32 * au_c2)
        v_c3 = v_c + h * (a31 * av_c1 + a32 * av_c2)
        w_c3 = w_c + h * (a31 * aw_c1 + a32 * aw_c2)
        x_p3 = x_p + h * (a31 * u_p + a32 * u_p2)
        y_p3 = y_p + h * (a31 * v_p + a32 * v_p2)
        z_p3 = z_p + h * (a31 * w_p + a32 * w_p2)
        u_p3 = u_p + h * (a31 * au_p1 + a32 * au_p2)
        v_p3 = v_p + h * (a31 * av_p1 + a32 * av_p2)
        w_p3 = w_p + h * (a31 * aw_p1 + a32 * aw_p2)
        (au_c3, av_c3, aw_c3, au_p3, av_p3, aw_p3) = accelerations(
            t_2, z_c3, z_p3, x_c3 - x_p3, y_c3 - y_p3,
            u_c3, v_c3, w_c3, u_p3, v_p3, w_p3, m_2, drag_2, rate_2)
        # k4 = f(t + h, y + h (a42 k2 + a43 k3))
        x_c4 = x_c + h * (a42 * u_c2 + a43 * u_c3)
        y_c4 = y_c + h * (a42 * v_c2 + a43 * v_c3)
        z_c4 = z_c + h * (a42 * w_c2 + a43 * w_c3)
        u_c4 = u_c + h * (a42 * au_c2 + a43 * au_c3)
        v_c4 = v_c + h * (a42 * av_c2 + a43 * av_c3)
        w_c4 = w_c + h * (a42 * aw_c2 + a43 * aw_c3)
        x_p4 = x_p + h * (a42 * u_p2 + a43 * u_p3)
        y_p4 = y_p + h * (a42 * v_p2 + a43 * v_p3)
        z_p4 = z_p + h * (a42 * w_p2 + a43 * w_p3)
        u_p4 = u_p + h * (a42 * au_p2 + a43 * au_p3)
        v_p4 = v_p + h * (a42 * av_p2 + a43 * av_p3)
        w_p4 = w_p + h * (a42 * aw_p2 + a43 * aw_p3)
        (au_c4, av_c4, aw_c4, au_p4, av_p4, aw_p4) = accelerations(
            t + h, z_c4, z_p4, x_c4 - x_p4, y_c4 - y_p4,
            u_c4, v_c4, w_c4, u_p4, v_p4, w_p4, m_4, drag_4, rate_4)
        # y1 = y + h (b1 k1 + b2 k2 + b3 k3 + b4 k4)
        return [
            x_c + h * (b1 * u_c + b2 * u_c2 + b3 * u_c3 + b4 * u_c4),
            y_c + h * (b1 * v_c + b2 * v_c2 + b3 * v_c3 + b4 * v_c4),
            z_c + h * (b1 * w_c + b2 * w_c2 + b3 * w_c3 + b4 * w_c4),
            u_c + h * (b1 * au_c1 + b2 * au_c2 + b3 * au_c3 + b4 * au_c4),
            v_c + h * (b1 * av_c1 + b2 * av_c2 + b3 * av_c3 + b4 * av_c4),
            w_c + h * (b1 * aw_c1 + b2 * aw_c2 + b3 * aw_c3 + b4 * aw_c4),
            x_p + h * (b1 * u_p + b2 * u_p2 + b3 * u_p3 + b4 * u_p4),
            y_p + h * (b1 * v_p + b2 * v_p2 + b3 * v_p3 + b4 * v_p4),
            z_p + h * (b1 * w_p + b2 * w_p2 + b3 * w_p3 + b4 * w_p4),
            u_p + h * (b1 * au_p1 + b2 * au_p2 + b3 * au_p3 + b4 * au_p4),
            v_p + h * (b1 * av_p1 + b2 * av_p2 + b3 * av_p3 + b4 * av_p4),
            w_p + h * (b1 * aw_p1 + b2 * aw_p2 + b3 * aw_p3 + b4 * aw_p4),
        ]

    return step
