"""
A second implementation of the planar equations of motion (eqs 2-11 with D4 and D6), a check.

78c5ff8's planar single-case core, kept under ``test/`` as the reference that the flight
kernel's step is checked against: Cartesian, in the report's frame (x forward along the flight
path, z **down**, origin at the aircraft's position at t = 0), SI units::

    y = [x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p]

positions (m) and velocities (m/s) of the cargo (c) and the parachute (p). Forces are vectors, so
there is no 1/V singularity; :func:`polar_rates` gives the report's eqs 2-6 for the same physics,
and the tests prove the two agree by projection at random states. Square roots are
``math.sqrt`` (correctly rounded), as in the kernel; with :mod:`.integrator` it is the pure-Python
reference step.
"""

from collections import namedtuple
import math

X_C, Z_C, U_C, W_C, X_P, Z_P, U_P, W_P = range(8)
STATE_SIZE = 8
STATE_NAMES = ('x_c', 'z_c', 'u_c', 'w_c', 'x_p', 'z_p', 'u_p', 'w_p')

Constants = namedtuple('Constants', (
    'line_stiffness', 'line_length', 'cargo_mass', 'cargo_drag', 'gravity', 'canopy_weight',
    'half_rho'))
Constants.__doc__ = """
Time-invariant coefficients of the equations of motion.

``cargo_drag`` is (rho/2) C_Dc S_c in kg/m; ``canopy_weight`` is m'_p g in N (D4: gravity acts
on the canopy's own mass, not on its included or apparent air); ``half_rho`` is rho/2.
"""

CanopyState = namedtuple('CanopyState', ('mass', 'mass_rate', 'drag_area'))
CanopyState.__doc__ = """
Time-varying canopy quantities: m_p (kg), the rate of m_p used by the conservative momentum
form (kg/s; 0 for the paper's form) and the drag area (C_D S)_p (m^2).
"""


def constants(config):
    """Return the :class:`Constants` of an :class:`~.config.AirdropConfig`."""
    return Constants(
        line_stiffness=config.line_stiffness, line_length=config.line_length,
        cargo_mass=config.cargo_mass,
        cargo_drag=0.5 * config.air_density * config.cargo_drag_area,
        gravity=config.gravity, canopy_weight=config.canopy_mass * config.gravity,
        half_rho=0.5 * config.air_density)


def tension(distance, line_stiffness, line_length):
    """Return the line tension T = k (d - l) for d > l, else 0 (a slack line carries no load)."""
    stretch = distance - line_length
    return line_stiffness * 0.5 * (stretch + abs(stretch))


def derivatives(y, c, p):
    """
    Return dy/dt for state ``y`` under constants ``c`` and canopy state ``p``.

    Cargo: m_c a_c = -(rho/2) C_Dc S_c |v_c| v_c - T e + m_c g z^.
    Parachute: m_p a_p = -(rho/2) (C_D S)_p |v_p| v_p + T e - (dm_p/dt) v_p + m'_p g z^,
    where e is the unit vector from the parachute to the cargo and z^ points down.

    :param y: the state (see the module docstring).
    :param c: :class:`Constants`.
    :param p: :class:`CanopyState`.

    The kernel's :func:`~para2body_ros.physics.kernel.rates` does these operations in this order
    on the state in ``map`` (``test/test_physics_dynamics.py`` compares the steps bit for bit).
    """
    x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p = y
    # Unpacked once: this is the innermost loop of every run (tuple unpacking beats
    # attribute lookups on a namedtuple).
    stiffness, length, m_c, cargo_drag, gravity, canopy_weight, half_rho = c
    m_p, mass_rate, drag_area = p
    dx = x_c - x_p
    dz = z_c - z_p
    distance = math.sqrt(dx * dx + dz * dz)
    stretch = distance - length
    force = stiffness * 0.5 * (stretch + abs(stretch)) / distance  # tension(distance) / d
    speed_c = math.sqrt(u_c * u_c + w_c * w_c)
    speed_p = math.sqrt(u_p * u_p + w_p * w_p)
    drag_c = cargo_drag * speed_c
    drag_p = half_rho * drag_area * speed_p + mass_rate
    return [
        u_c, w_c,
        (-drag_c * u_c - force * dx) / m_c,
        (-drag_c * w_c - force * dz) / m_c + gravity,
        u_p, w_p,
        (-drag_p * u_p + force * dx) / m_p,
        (-drag_p * w_p + force * dz + canopy_weight) / m_p,
    ]


def polar_rates(speed_c, phi_c, speed_p, phi_p, theta, distance, c, p):
    """
    Return the report's eqs 2-6: dV_c/dt, dphi_c/dt, dV_p/dt, dphi_p/dt and dtheta/dt.

    Angles in rad: phi is a body's flight-path angle below the horizontal, theta the angle from
    the horizontal of the line from parachute to cargo, alpha = phi - theta. ``distance`` is
    l + delta l. With the conservative momentum form (D6), eq 4 gains -(dm_p/dt) V_p.
    """
    tension_ = tension(distance, c.line_stiffness, c.line_length)
    alpha_c = phi_c - theta
    alpha_p = phi_p - theta
    m_c = c.cargo_mass
    dv_c = (-c.cargo_drag * speed_c**2 - tension_ * math.cos(alpha_c)
            + m_c * c.gravity * math.sin(phi_c)) / m_c
    dphi_c = (tension_ * math.sin(alpha_c) + m_c * c.gravity * math.cos(phi_c)) / (m_c * speed_c)
    dv_p = (-c.half_rho * p.drag_area * speed_p**2 + tension_ * math.cos(alpha_p)
            + c.canopy_weight * math.sin(phi_p) - p.mass_rate * speed_p) / p.mass
    dphi_p = (-tension_ * math.sin(alpha_p) + c.canopy_weight * math.cos(phi_p)) \
        / (p.mass * speed_p)
    dtheta = (speed_c * math.sin(alpha_c) - speed_p * math.sin(alpha_p)) / distance
    return dv_c, dphi_c, dv_p, dphi_p, dtheta
