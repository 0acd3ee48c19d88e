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
import functools
import linecache

from . import integrator
from .dynamics import constants
from .wind import CALM, ConstantWind, ProfileWind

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
    force = stiffness * stretch / distance if stretch > 0.0 else 0.0  # T / d; 0 when slack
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
    :param wind: the wind model, bound here (a new wind, a new step function).
    :param density: an atmosphere's ``density``, or ``None`` for the constant density of ``c``.

    The returned function takes the state ``y`` at ``t`` (12 floats), the step ``h`` and the
    canopy at the stage times t, t + h/2 and t + h (as :func:`.stepper.planar_rk_gill`), and
    returns the state at t + h as a new list. Each stage evaluates the wind (and the density)
    at both bodies' stage altitudes and at the stage time.

    The step is :func:`.integrator.rk_gill_step` on :func:`spatial_derivatives` with the four
    stages written out, the same operations in the same order. Its source is generated (see
    :func:`step_source`) for the kind of wind, so that still air, a constant wind and a wind
    profile, the common cases, cost no call per stage: in a profile each body keeps the table
    row it is in from step to step. Any other wind is called.
    """
    if wind is CALM:
        kind = 'calm'
    elif type(wind) is ConstantWind:
        kind = 'constant'
    elif type(wind) is ProfileWind:
        kind = 'profile'
    else:
        kind = 'general'
    bind = _compiled(kind, density is not None)
    east, north, up = wind.velocity(0.0, 0.0) if kind == 'constant' else (0.0, 0.0, 0.0)
    piece = wind.piece if kind == 'profile' else None
    return bind(c, wind.velocity, piece, east, north, up, density)


# A stage k of the step: the air-relative velocity of each body at the stage's altitude, then
# the accelerations of spatial_derivatives. {s} is the suffix of the stage's state (x_c, x_c2,
# ...), {t} its time, {j} the suffix of its canopy state (m_1, m_2, m_2, m_4).
_AIR_VELOCITY = {
    # wind.CALM: v - 0.0 is v for every float, so nothing is subtracted.
    'calm': """
        ru_{b} = u_{b}{s}
        rv_{b} = v_{b}{s}
        rw_{b} = w_{b}{s}""",
    # A wind.ConstantWind: its components bound once.
    'constant': """
        ru_{b} = u_{b}{s} - wind_east
        rv_{b} = v_{b}{s} - wind_north
        rw_{b} = w_{b}{s} - wind_up""",
    # A wind.ProfileWind: the piece of the table around the body, kept from step to step (a body
    # moves centimetres per step); ProfileWind.piece gives the numbers its velocity uses.
    'profile': """
        if not lo_{b} <= z_{b}{s} < hi_{b}:
            lo_{b}, hi_{b}, z0_{b}, span_{b}, e0_{b}, de_{b}, n0_{b}, dn_{b} = piece(z_{b}{s})
        f = (z_{b}{s} - z0_{b}) / span_{b}
        ru_{b} = u_{b}{s} - (e0_{b} + f * de_{b})
        rv_{b} = v_{b}{s} - (n0_{b} + f * dn_{b})
        rw_{b} = w_{b}{s}""",
    # Any other model: its velocity(altitude_m, t).
    'general': """
        east, north, up = velocity(z_{b}{s}, {t})
        ru_{b} = u_{b}{s} - east
        rv_{b} = v_{b}{s} - north
        rw_{b} = w_{b}{s} - up""",
}

_FORCES = """
        dx = x_c{s} - x_p{s}
        dy = y_c{s} - y_p{s}
        dz = z_c{s} - z_p{s}
        distance = (dx * dx + dy * dy + dz * dz) ** 0.5
        stretch = distance - length
        force = stiffness * stretch / distance if stretch > 0.0 else 0.0
        pull_x = force * dx
        pull_y = force * dy
        pull_z = force * dz"""

_ACCELERATIONS = {
    # The configuration's constant density (the report's).
    False: """
        drag_c = cargo_drag * (ru_c * ru_c + rv_c * rv_c + rw_c * rw_c) ** 0.5
        drag_p = drag_{j} * (ru_p * ru_p + rv_p * rv_p + rw_p * rw_p) ** 0.5 + rate_{j}
        mass_p = m_{j}""",
    # The density at each body's altitude: the cargo's drag and the canopy state scaled.
    True: """
        scale_c = density(z_c{s}) / rho0
        scale_p = density(z_p{s}) / rho0
        mass_p = canopy_mass + (m_{j} - canopy_mass) * scale_p
        drag_c = cargo_drag * scale_c * (ru_c * ru_c + rv_c * rv_c + rw_c * rw_c) ** 0.5
        drag_p = (drag_{j} * scale_p * (ru_p * ru_p + rv_p * rv_p + rw_p * rw_p) ** 0.5
                  + rate_{j} * scale_p)""",
}

_RATES = """
        au_c{k} = (-drag_c * ru_c - pull_x) / m_c
        av_c{k} = (-drag_c * rv_c - pull_y) / m_c
        aw_c{k} = (-drag_c * rw_c - pull_z) / m_c - gravity
        au_p{k} = (-drag_p * ru_p + pull_x) / mass_p
        av_p{k} = (-drag_p * rv_p + pull_y) / mass_p
        aw_p{k} = (-drag_p * rw_p + pull_z - canopy_weight) / mass_p"""

# The state at a stage, row by row: y + h * (Gill's combination of the earlier stages); position
# rows take the stages' velocities, velocity rows their accelerations.
_COMPONENTS = (('x_c', 'u_c'), ('y_c', 'v_c'), ('z_c', 'w_c'),
               ('u_c', 'au_c'), ('v_c', 'av_c'), ('w_c', 'aw_c'),
               ('x_p', 'u_p'), ('y_p', 'v_p'), ('z_p', 'w_p'),
               ('u_p', 'au_p'), ('v_p', 'av_p'), ('w_p', 'aw_p'))

# (stage k, suffix of its state, its time, suffix of its canopy, its state's combination of
# the earlier stages: (coefficient, stage) pairs; 'half' is h/2, as in integrator.rk_gill_step)
_STAGES = ((1, '', 't', '1', ()),
           (2, '2', 't_2', '2', (('half', 1),)),
           (3, '3', 't_2', '2', (('a31', 1), ('a32', 2))),
           (4, '4', 't_4', '4', (('a42', 2), ('a43', 3))))

_FINAL = (('b1', 1), ('b2', 2), ('b3', 3), ('b4', 4))

_PIECE_NAMES = ('lo', 'hi', 'z0', 'span', 'e0', 'de', 'n0', 'dn')

_HEAD = """\
import math


def bind(c, velocity, piece, wind_east, wind_north, wind_up, density):
    (stiffness, length, m_c, cargo_drag, gravity, canopy_weight, half_rho,
     canopy_mass, rho0) = c
    a31, a32, a42, a43, b1, b2, b3, b4 = GILL
{pieces}
    def step(y, t, h, p1, p2, p4):
{declarations}\
        x_c, y_c, z_c, u_c, v_c, w_c, x_p, y_p, z_p, u_p, v_p, w_p = y
        m_1, rate_1, area_1 = p1
        m_2, rate_2, area_2 = p2
        m_4, rate_4, area_4 = p4
        drag_1 = half_rho * area_1
        drag_2 = half_rho * area_2
        drag_4 = half_rho * area_4
        half = 0.5 * h
        t_2 = t + half
        t_4 = t + h
"""


def _term(coefficient, rate, k):
    """Return 'coefficient * rate_k': the rate of a state row at stage k (1: the state's)."""
    name = rate if k == 1 and not rate.startswith('a') else f'{rate}{k}'
    return f'{coefficient} * {name}'


def _row(component, rate, terms):
    """Return the expression of one state row: y + h/2 k1, or y + h * (a k_i + b k_j)."""
    if terms == (('half', 1),):
        return f'{component} + {_term("half", rate, 1)}'
    return f'{component} + h * ({" + ".join(_term(a, rate, k) for a, k in terms)})'


@functools.cache
def step_source(kind, varying_density):
    """
    Return the Python source of the step for a kind of wind and density.

    :param kind: ``'calm'``, ``'constant'``, ``'profile'`` or ``'general'`` (the wind).
    :param varying_density: whether the density varies with altitude (an atmosphere).
    """
    pieces = nonlocal_ = ''
    if kind == 'profile':
        # The pieces start empty, so the first stage of each body looks its piece up.
        pieces = ('    lo_c = lo_p = math.inf\n    hi_c = hi_p = -math.inf\n'
                  + ''.join(f'    {" = ".join(f"{n}_{b}" for n in _PIECE_NAMES[2:])} = 0.0\n'
                            for b in 'cp'))
        nonlocal_ = ''.join(f'        nonlocal {", ".join(f"{n}_{b}" for n in _PIECE_NAMES)}\n'
                            for b in 'cp')
    lines = [_HEAD.format(pieces=pieces, declarations=nonlocal_)]
    for k, s, t, j, terms in _STAGES:
        lines.append(f'        # k{k}\n')
        lines.extend(f'        {component}{s} = {_row(component, rate, terms)}\n'
                     for component, rate in _COMPONENTS if terms)
        for text in (_AIR_VELOCITY[kind].format(b='c', s=s, t=t),
                     _AIR_VELOCITY[kind].format(b='p', s=s, t=t),
                     _FORCES.format(s=s),
                     _ACCELERATIONS[varying_density].format(s=s, j=j),
                     _RATES.format(k=k)):
            lines.append(text.strip('\n') + '\n')
    lines.append('        return [\n')
    lines.extend(f'            {component} + h * '
                 f'({" + ".join(_term(b, rate, k) for b, k in _FINAL)}),\n'
                 for component, rate in _COMPONENTS)
    lines.append('        ]\n\n    return step\n')
    return ''.join(lines)


@functools.cache
def _compiled(kind, varying_density):
    """Compile :func:`step_source` once per variant; return its ``bind`` function."""
    source = step_source(kind, varying_density)
    filename = f'<spatial_rk_gill {kind}{" varying density" if varying_density else ""}>'
    # Registered with linecache, so that tracebacks and debuggers show the generated lines.
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    namespace = {'GILL': (integrator.A31, integrator.A32, integrator.A42, integrator.A43,
                          integrator.B1, integrator.B2, integrator.B3, integrator.B4)}
    exec(compile(source, filename, 'exec'), namespace)  # noqa: S102 (our own template)
    return namespace['bind']
