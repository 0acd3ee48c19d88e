"""
A second implementation of the spatial equations of motion in moving air, a check.

78c5ff8's right-hand side of the spatial single-case core, kept under ``test/`` as the
reference that the flight kernel's step is checked against (with :mod:`.integrator`'s generic
RK-Gill step: the pure-Python reference step). The state is Cartesian in ``map`` (x east, y
north, z up), ground-relative::

    y = [x_c, y_c, z_c, u_c, v_c, w_c, x_p, y_p, z_p, u_p, v_p, w_p]

The wind is any object with ``velocity(altitude_m, t)``, the atmosphere any ``density``
function (``None``: the configuration's constant density). Square roots are ``math.sqrt``,
as in the kernel.
"""

from collections import namedtuple
import math

Constants = namedtuple('Constants', (
    'line_stiffness', 'line_length', 'cargo_mass', 'cargo_drag', 'gravity', 'canopy_weight',
    'half_rho', 'canopy_mass', 'reference_density'))


def constants(config):
    """Return the :class:`Constants` of an :class:`~.config.AirdropConfig`."""
    return Constants(config.line_stiffness, config.line_length, config.cargo_mass,
                     0.5 * config.air_density * config.cargo_drag_area, config.gravity,
                     config.canopy_mass * config.gravity, 0.5 * config.air_density,
                     config.canopy_mass, config.air_density)


def derivatives(y, t, c, p, wind, density=None):
    """
    Return dy/dt for the spatial state ``y`` at time ``t``.

    Cargo: m_c a_c = -(rho_c/2) C_Dc S_c |r_c| r_c - T e - m_c g z^, with r_c = v_c - w(z_c, t).
    Parachute: m_p a_p = -(rho_p/2) (C_D S)_p |r_p| r_p + T e - (dm_p/dt) r_p - m'_p g z^.
    ``p`` is the canopy state ``(m_p, dm_p/dt, (C_D S)_p)`` at the reference density.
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
    distance = math.sqrt(dx * dx + dy * dy + dz * dz)
    stretch = distance - length
    force = stiffness * stretch / distance if stretch > 0.0 else 0.0  # T / d; 0 when slack
    pull_x = force * dx
    pull_y = force * dy
    pull_z = force * dz
    drag_c = cargo_drag * math.sqrt(ru_c * ru_c + rv_c * rv_c + rw_c * rw_c)
    drag_p = drag_factor * math.sqrt(ru_p * ru_p + rv_p * rv_p + rw_p * rw_p) + mass_rate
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
