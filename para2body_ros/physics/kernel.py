"""
The flight kernel: the two-body equations in moving air, one RK-Gill step, one set of events.

Written once as scalar code over one drop and compiled with numba (``njit``, ``cache=True``,
no fastmath: IEEE arithmetic in the order written). Every run of the model goes through it:
one drop stepped incrementally (:func:`advance`: ``sim_node`` and the Python API, in
:mod:`.simulator` and :mod:`.spatial`) and M drops flown to their ends (:func:`fly`: sweeps,
scans, ``--to-ground``, ``carp``, ``optimize``, ``montecarlo``, through :mod:`.engine`).

- The state and the drop's records are the flat rows of :mod:`.state` (named slices per body).
- The equations (:func:`rates`): cargo and parachute as point masses joined by the elastic line,
  m_c a_c = -(rho_c/2) C_Dc S_c |r_c| r_c - T e - m_c g z^ and
  m_p a_p = -(rho_p/2) (C_D S)_p |r_p| r_p + T e - (dm_p/dt) r_p - m'_p g z^, with r the
  velocity relative to the wind at each body and rho the density there (eqs 2-12 in Cartesian
  form with D1-D6; doc/physics.md).
- The step (:func:`rk_gill`): Runge-Kutta-Gill (D8); the canopy at the stage times t, t + h/2,
  t + h (:mod:`.canopy`, compiled in).
- The events (:func:`step`): the full-open breakpoint of eq 1 (the step is split there; the
  substep that ends at full open sees eq 1's left-hand rate), equilibrium (D7 in the air: the
  line within the band of the vertical, the cargo's air-relative speed below 1.05 V_e) and
  ground contact, each located by 48 bisections of the step's cubic Hermite interpolant.
- The air reaches it as data (:func:`air`, :func:`density_scale`): a drop's wind in slots of
  its parameters (a profile table, the constant wind, a power or log law, a 1-cosine gust, a
  Dryden gust history sampled at the drop's own time offset; any further term in a list) and
  the US Standard Atmosphere 1976. No Python is called from inside the kernel.

The kernel compiles once per installation (``make install`` calls :func:`.engine.warm_up`); where
the
package directory is not writable numba keeps the cache in its user cache directory
(``NUMBA_CACHE_DIR`` or ``~/.cache/numba``), and where nothing is writable the kernel compiles
in each process.
"""

import math
import warnings

import numba
from numba.core.errors import NumbaIRAssumptionWarning
from numba.extending import register_jitable
import numpy as np

from . import canopy
from . import state as layout
from .units import FT

# numba's inliner (inline='always', below) trips a pedantic self-check on branches that bind
# variables; the compiled code is right (test_physics_dynamics and test_golden check it).
warnings.filterwarnings('ignore', category=NumbaIRAssumptionWarning)


def _jit(function):
    """Compile ``function`` with numba, cached on disk where numba can write its cache."""
    try:
        return numba.njit(cache=True, nogil=True, error_model='numpy')(function)
    except RuntimeError:  # no writable cache location at all: compiled in every process
        return numba.njit(nogil=True, error_model='numpy')(function)


jit = _jit
"""numba's ``njit`` as the kernel compiles (cached, no fastmath): for the kernel's helpers."""


# The layout's offsets as module constants (numba freezes them into the compiled code).
_P = layout.PARAMETERS
P_K, P_L, P_MC, P_CARGO_DRAG, P_CDA = (_P[k] for k in (
    'line_stiffness', 'line_length', 'cargo_mass', 'cargo_drag', 'cargo_drag_area'))
P_G, P_CANOPY_WEIGHT, P_HALF_RHO, P_CANOPY_MASS, P_RHO = (_P[k] for k in (
    'gravity', 'canopy_weight', 'half_rho', 'canopy_mass', 'air_density'))
P_S0, P_TF, P_TR, P_OPENING, P_RNOM, P_FLINE, P_CROWN, P_MU, P_CDP, P_CONSERVATIVE = (
    _P[k] for k in ('nominal_area', 'filling_time', 'reef_time', 'opening', 'nominal_radius',
                    'suspension_line_length', 'crown_ratio', 'added_mass_factor',
                    'canopy_drag_coefficient', 'conservative'))
P_STAGES, P_STAGE_AREA, P_STAGE_TF, P_STAGE_N, P_STAGE_LAW, P_STAGE_CUTTER, P_REEFED_AREA, \
    P_FULL_AREA = (_P[k] for k in (
        'stages', 'stage_area', 'stage_fill_time', 'stage_fill_constant', 'stage_law',
        'stage_cutter', 'reefed_area', 'full_area'))
P_VEQ, P_BAND, P_TAN_BAND, P_LIMIT2, P_GROUND = (_P[k] for k in (
    'equilibrium_speed', 'equilibrium_band', 'tan_band', 'limit2', 'ground_z'))
P_COS_H, P_SIN_H, P_AIRSPEED, P_SPEED, P_EX, P_EY, P_EZ, P_X0, P_Y0, P_Z0 = (_P[k] for k in (
    'cos_heading', 'sin_heading', 'aircraft_speed', 'release_speed_air', 'direction_x',
    'direction_y', 'direction_z', 'start_x', 'start_y', 'start_z'))
P_GROUND_TRACK = _P['ground_track']
P_T0 = _P['start_t']
P_ATMOSPHERE, P_ELEVATION, P_WIND_FIRST, P_WIND_COUNT = (_P[k] for k in (
    'atmosphere', 'elevation', 'wind_first', 'wind_count'))
P_WINDY = _P['windy']
P_PROFILE, P_CONSTANT, P_SHEAR, P_SHEAR_TERM, P_GUST, P_GUST_TERM, P_DRYDEN, P_DRYDEN_TERM = (
    _P[k] for k in ('profile', 'constant', 'shear', 'shear_term', 'gust', 'gust_term',
                    'dryden', 'dryden_term'))
_R = layout.RECORD
R_Y, R_CUT, R_OPEN_AT, R_OPENED, R_EQ, R_LANDED, R_FAILED = (_R[k] for k in (
    'y', 'cut', 'open_at', 'opened', 'equilibrium', 'landed', 'failed'))
R_RELEASED_AT, R_STAGE, R_CUT_AT, R_FILLS, R_FILL_START, R_FILL_LAW, R_FILL_TF, R_FILL_TAU, \
    R_FILL_DUR, R_FILL_FROM, R_FILL_TO, R_FILL_TARGET = (_R[k] for k in (
        'released_at', 'stage', 'cut_at', 'fills', 'fill_start', 'fill_law', 'fill_time',
        'fill_tau', 'fill_duration', 'fill_from', 'fill_to', 'fill_target'))
R_LAST_FILL, R_LAST_SINCE, R_LAST_CLOSED, R_LAST_MASS, R_LAST_RATE, R_LAST_DRAG = (
    _R[k] for k in ('last_fill', 'last_since', 'last_closed', 'last_mass', 'last_rate',
                    'last_drag'))
R_LOG_N, R_LOG_KIND, R_LOG_STAGE, R_LOG_T, R_LOG_Y, R_FAIL_T, R_FAIL_REASON, R_FAIL_Y = (
    _R[k] for k in ('log_count', 'log_kind', 'log_stage', 'log_t', 'log_y', 'fail_t',
                    'fail_reason', 'fail_y'))
N = layout.STATE_SIZE
LOG_SIZE = layout.LOG_SIZE
MAX_STAGES = layout.MAX_STAGES
_RES, _CNT, _ST = layout.RESULT, layout.COUNTS, layout.STATES
O_T_FINAL, O_LANDING_T, O_EQ_T, O_PEAK, O_PEAK_T, O_CONTACT, O_THETA_MAX, O_T0, O_PROBE_T, \
    O_FAIL_T, O_OPEN_T, O_STAGE_PEAK, O_STAGE_PEAK_T, O_DISREEF_T = (_RES[k] for k in (
        't_final', 'landing_t', 'equilibrium_t', 'peak_tension', 'peak_tension_t',
        'contact_tension', 'theta_max', 'initial_tension', 'probe_t', 'fail_t', 'full_open_t',
        'stage_peak_tension', 'stage_peak_tension_t', 'disreef_t'))
C_STATUS, C_STEPS, C_PASSED_FAR, C_OSCILLATING, C_FAIL = (_CNT[k] for k in (
    'status', 'steps', 'passed_far', 'oscillating', 'fail_reason'))
S_INITIAL, S_LANDING, S_EQ, S_FINAL, S_PROBE, S_FAIL = (_ST[k] for k in (
    'initial', 'landing', 'equilibrium', 'final', 'probe', 'fail'))
EVENT_FULL_OPEN, EVENT_EQUILIBRIUM, EVENT_GROUND, EVENT_DISREEF, EVENT_STAGE_OPEN = (
    layout.EVENT_FULL_OPEN, layout.EVENT_EQUILIBRIUM, layout.EVENT_GROUND,
    layout.EVENT_DISREEF, layout.EVENT_STAGE_OPEN)
FAIL_NON_FINITE, FAIL_DIVERGING, FAIL_TRACK = (
    layout.FAIL_NON_FINITE, layout.FAIL_DIVERGING, layout.FAIL_TRACK)
STATUS_LANDED, STATUS_T_END, STATUS_FAILED, STATUS_EQUILIBRIUM = (
    layout.STATUS_LANDED, layout.STATUS_T_END, layout.STATUS_FAILED, layout.STATUS_EQUILIBRIUM)
WIND_CONSTANT, WIND_PROFILE, WIND_POWER, WIND_LOG, WIND_GUST, WIND_DRYDEN = (
    layout.WIND_CONSTANT, layout.WIND_PROFILE, layout.WIND_POWER, layout.WIND_LOG,
    layout.WIND_GUST, layout.WIND_DRYDEN)
ATMOSPHERE_STANDARD = layout.ATMOSPHERE_STANDARD

# Runge-Kutta-Gill (D8), the classic fourth-order method the report used (its ref. 10):
#   k1 = f(t, y)
#   k2 = f(t + h/2, y + h/2 k1)
#   k3 = f(t + h/2, y + h ((sqrt2 - 1)/2 k1 + (2 - sqrt2)/2 k2))
#   k4 = f(t + h,   y + h (-sqrt2/2 k2 + (2 + sqrt2)/2 k3))
#   y1 = y + h (k1 + (2 - sqrt2) k2 + (2 + sqrt2) k3 + k4) / 6
_SQRT2 = math.sqrt(2.0)
A31 = (_SQRT2 - 1.0) / 2.0
A32 = (2.0 - _SQRT2) / 2.0
A42 = -_SQRT2 / 2.0
A43 = (2.0 + _SQRT2) / 2.0
B1 = 1.0 / 6.0
B2 = (2.0 - _SQRT2) / 6.0
B3 = (2.0 + _SQRT2) / 6.0
B4 = 1.0 / 6.0

BISECTIONS = 48
"""Bisections of the Hermite interpolant per located event."""

TIME_EPS = 1e-9
"""The time tolerance of breakpoints and ``t_min``, s."""

_HALF_PI = 0.5 * math.pi

# The air: US Standard Atmosphere 1976 (NOAA-S/T 76-1562) and Dryden turbulence (MIL-F-8785C).
G0 = 9.80665
"""Standard gravity g0, m/s^2 (the reference of geopotential height)."""
R_STAR = 8.31432
"""Gas constant R*, J/(mol K), as the 1976 standard defines it (not the CODATA value)."""
M0 = 0.0289644
"""Mean molar mass of sea-level air M0, kg/mol."""
R_EARTH = 6356766.0
"""Effective Earth radius r0 of the geopotential conversion, m."""
P0 = 101325.0
"""Sea-level pressure, Pa."""
T0 = 288.15
"""Sea-level temperature, K."""
H_TOP = 84852.0
"""Top of the model, geopotential m (86 km geometric)."""
Z_BOTTOM = -5000.0
"""Bottom of the tabulated standard, geometric m."""
Z_TOP = R_EARTH * H_TOP / (R_EARTH - H_TOP)
"""Top of the model, geometric m (86 km)."""
GMR = G0 * M0 / R_STAR
"""The hydrostatic constant g0 M0 / R*, K/m."""
LAYERS = ((0.0, -0.0065), (11000.0, 0.0), (20000.0, 0.001), (32000.0, 0.0028),
          (47000.0, 0.0), (51000.0, -0.0028), (71000.0, -0.002))
"""Layers below 86 km geometric: base geopotential height H_b (m), lapse rate L_b (K/m)."""


@register_jitable
def layer_state(dH, L_b, T_b, p_b):
    """Return (T, p) at dH geopotential metres above a layer base (hydrostatic, ideal gas)."""
    if L_b == 0.0:
        return T_b, p_b * math.exp(-GMR * dH / T_b)
    T = T_b + L_b * dH
    return T, p_b * (T_b / T) ** (GMR / L_b)


def _layer_bases():
    """Return each layer's (H_b, L_b, T_b, p_b), from the sea-level values up."""
    bases, T, p = [], T0, P0
    for i, (H_b, L_b) in enumerate(LAYERS):
        bases.append((H_b, L_b, T, p))
        T, p = layer_state((LAYERS[i + 1][0] if i + 1 < len(LAYERS) else H_TOP) - H_b, L_b, T, p)
    return tuple(bases)


LAYER_BASES = _layer_bases()


@register_jitable
def standard_state(z):
    """
    Return (temperature K, pressure Pa, density kg/m^3) at ``z`` m above mean sea level.

    NaN outside the standard's -5 km to 86 km (and for a NaN height): the step that meets it
    fails as non-finite; :class:`.atmosphere.StandardAtmosphere` says why.
    """
    if not (Z_BOTTOM <= z <= Z_TOP):
        return math.nan, math.nan, math.nan
    H = R_EARTH * z / (R_EARTH + z)
    if H < 11000.0:  # the troposphere: where drops fly
        T = T0 - 0.0065 * H
        p = P0 * (T / T0) ** (GMR / 0.0065)
    else:
        i = len(LAYER_BASES) - 1
        while LAYER_BASES[i][0] > H:
            i -= 1
        H_b, L_b, T_b, p_b = LAYER_BASES[i]
        T, p = layer_state(H - H_b, L_b, T_b, p_b)
    return T, p, p * M0 / (R_STAR * T)


TURBULENCE_LEVELS = ('none', 'light', 'moderate', 'severe')
"""Accepted turbulence levels (MIL-F-8785C section 3.7: light, moderate, severe)."""

# MIL-F-8785C Figure 7, medium/high altitude: rms turbulence intensity (ft/s) against altitude
# (ft) for the probabilities of exceedance 1e-2 (light), 1e-3 (moderate) and 1e-5 (severe), as
# tabulated in JSBSim's FGWinds (POE_Table rows 3, 4 and 6); row k - 1 is level k.
HIGH_ALTITUDE_FT = (500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0,
                    55000.0, 65000.0, 75000.0, 80000.0)
HIGH_ALTITUDE_SIGMA_FTPS = (
    (6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0),
    (8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0),
    (15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1),
)
HIGH_ALTITUDE_SCALE_FT = 1750.0
"""MIL-F-8785C medium/high-altitude scale length L_u = L_v = L_w, ft (above 2000 ft)."""
LOW_ALTITUDE_TOP_FT = 1000.0
MEDIUM_ALTITUDE_BOTTOM_FT = 2000.0
LOWEST_SCALE_ALTITUDE_FT = 10.0
"""Below this height the scales and intensities are those at 10 ft (L_w = h -> 0 otherwise)."""


@register_jitable(inline='always')
def high_altitude_sigma(h_ft, level):
    """Return MIL-F-8785C's medium/high-altitude intensity, m/s, at h_ft for level 1, 2, 3."""
    ys = HIGH_ALTITUDE_SIGMA_FTPS[level - 1]
    xs = HIGH_ALTITUDE_FT
    if h_ft <= xs[0]:
        return ys[0] * FT
    if h_ft >= xs[-1]:
        return ys[-1] * FT
    i = 1
    while xs[i] <= h_ft:
        i += 1
    f = (h_ft - xs[i - 1]) / (xs[i] - xs[i - 1])
    return (ys[i - 1] + f * (ys[i] - ys[i - 1])) * FT


@register_jitable(inline='always')
def low_altitude_sigmas(h_ft, w20_mps):
    """Return MIL-F-8785C's low-altitude intensities (sigma_u = sigma_v, sigma_w), m/s."""
    base = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * w20_mps
    return sigma_w / base**0.4, sigma_w


@register_jitable(inline='always')
def dryden_sigmas(altitude_m, w20_mps, level):
    """
    Return the Dryden intensities (sigma_u = sigma_v, sigma_w), m/s, at a height above ground.

    Below 1000 ft the low-altitude model, above 2000 ft the medium/high-altitude table of the
    level (1 light, 2 moderate, 3 severe), linear in height between (MIL-F-8785C 3.7).
    """
    h = altitude_m / FT
    if not h > LOWEST_SCALE_ALTITUDE_FT:  # also NaN: the step flags the state itself
        h = LOWEST_SCALE_ALTITUDE_FT
    if h <= LOW_ALTITUDE_TOP_FT:
        return low_altitude_sigmas(h, w20_mps)
    high = high_altitude_sigma(max(h, MEDIUM_ALTITUDE_BOTTOM_FT), level)
    if h >= MEDIUM_ALTITUDE_BOTTOM_FT:
        return high, high
    uv, w = low_altitude_sigmas(LOW_ALTITUDE_TOP_FT, w20_mps)
    f = (h - LOW_ALTITUDE_TOP_FT) / (MEDIUM_ALTITUDE_BOTTOM_FT - LOW_ALTITUDE_TOP_FT)
    return uv + f * (high - uv), w + f * (high - w)


@register_jitable(inline='always')
def profile_velocity(values, o, hints, slot, z):
    """
    Return a profile term's (east, north) at altitude ``z``: linear in the table, held outside.

    The table's row count is at ``values[o]``, then its altitudes, east and north columns.
    ``hints[slot]`` keeps the row interval of the last query (a body moves centimetres per
    step), so most queries look up no row.
    """
    rows = int(values[o])
    zs = o + 1
    es = zs + rows
    ns = es + rows
    if z <= values[zs]:
        return values[es], values[ns]
    if not z < values[zs + rows - 1]:  # above the table (or NaN: the step flags the state)
        return values[es + rows - 1], values[ns + rows - 1]
    i = hints[slot]
    if not (0 < i < rows and values[zs + i - 1] <= z < values[zs + i]):
        lo, hi = 1, rows - 1  # bisect.bisect_right over the rows above the first
        while lo < hi:
            mid = (lo + hi) // 2
            if z < values[zs + mid]:
                hi = mid
            else:
                lo = mid + 1
        i = lo
        hints[slot] = i
    z0 = values[zs + i - 1]
    f = (z - z0) / (values[zs + i] - z0)
    e0 = values[es + i - 1]
    n0 = values[ns + i - 1]
    return e0 + f * (values[es + i] - e0), n0 + f * (values[ns + i] - n0)


@register_jitable(inline='always')
def gust_factor(values, o, t):
    """Return a 1-cosine gust term's v / v_m at time ``t``: 0 before its start, 1 at its peak."""
    tau = t - values[o + 3]
    rise = values[o + 4]
    if tau <= 0.0:
        return 0.0
    if values[o + 5] == 0.0:  # ramp: rise, then hold
        if tau >= rise:
            return 1.0
    elif tau >= 2.0 * rise:  # pulse: rise and fall back to zero
        return 0.0
    return 0.5 * (1.0 - math.cos(math.pi * tau / rise))


@register_jitable(inline='always')
def dryden_unit(params, o, history, t):
    """
    Return a Dryden term's unit-variance gusts (u, v, w) at time ``t`` plus its time offset.

    The term's floats are at ``params[o:]``: the history's start in ``history`` and its
    samples (u, v, w interleaved on a grid of 1/``params[o + 2]`` s), the rate, w20, the level,
    the axis's cos and sin, the time offset. Interpolated linearly; before the grid's start its
    first sample. A NaN time, or one past the history (which the caller sizes to the flight),
    gives NaN.
    """
    x = (t + params[o + 7]) * params[o + 2]
    if not x > 0.0:
        if x != x:
            return math.nan, math.nan, math.nan
        k, f = 0, 0.0
    elif x == math.inf:
        return math.nan, math.nan, math.nan
    else:
        k = int(x)
        f = x - k
    if k + 1 >= params[o + 1]:
        return math.nan, math.nan, math.nan
    a = int(params[o]) + 3 * k
    return (history[a] + f * (history[a + 3] - history[a]),
            history[a + 1] + f * (history[a + 4] - history[a + 1]),
            history[a + 2] + f * (history[a + 5] - history[a + 2]))


@register_jitable(inline='always')
def dryden_scaled(params, o, u, v, w, z):
    """
    Return unit gusts (u, v, w) as a Dryden term's gust velocity (east, north, up) at ``z``.

    Scaled by the intensities at ``z`` (MIL-F-8785C) and turned from the axis (u) to east and
    north.
    """
    sigma_uv, sigma_w = dryden_sigmas(z, params[o + 3], int(params[o + 4]))
    u *= sigma_uv
    v *= sigma_uv
    cos, sin = params[o + 5], params[o + 6]
    return u * cos - v * sin, u * sin + v * cos, w * sigma_w


@register_jitable(inline='always')
def shear_factor(kind, params, o, z):
    """Return a power-law or log-law term's u(z) / u_ref: 0 at and below its floor."""
    ceiling = params[o + 4]
    if z > ceiling:
        z = ceiling
    if kind == WIND_POWER:
        return 0.0 if z <= 0.0 else (z / params[o + 2]) ** params[o + 3]
    return 0.0 if z <= params[o + 2] else math.log(z / params[o + 2]) / params[o + 3]


@register_jitable
def term_velocity(kind, values, o, hints, slot, z, t):
    """Return one wind term's air velocity (east, north, up), m/s, at altitude z and time t."""
    if kind == WIND_CONSTANT:
        return values[o], values[o + 1], values[o + 2]
    if kind == WIND_PROFILE:
        east, north = profile_velocity(values, o, hints, slot, z)
        return east, north, 0.0
    if kind == WIND_POWER or kind == WIND_LOG:
        f = shear_factor(kind, values, o, z)
        return f * values[o], f * values[o + 1], 0.0
    if kind == WIND_GUST:
        f = gust_factor(values, o, t)
        if f == 0.0:
            return 0.0, 0.0, 0.0
        return f * values[o], f * values[o + 1], f * values[o + 2]
    u, v, w = dryden_unit(values, o, values, t)
    return dryden_scaled(values, o, u, v, w, z)


@register_jitable
def air(P, kinds, starts, values, hints, both, z_c, z_p, t):
    """
    Return the wind (east, north, up) at the cargo's and (``both``) the parachute's altitude.

    The drop's wind slots (:data:`.state.PARAMETERS`), summed in the order profile, constant,
    power or log law, gust, Dryden gusts (interpolated once for both bodies), then the terms
    that found no slot. Without ``both`` the parachute's three are zero.
    """
    e_c = n_c = u_c = e_p = n_p = u_p = 0.0
    o = int(P[P_PROFILE])
    if o >= 0:
        e_c, n_c = profile_velocity(values, o, hints, 0, z_c)
        if both:
            e_p, n_p = profile_velocity(values, o, hints, 1, z_p)
    e_c += P[P_CONSTANT]
    n_c += P[P_CONSTANT + 1]
    u_c += P[P_CONSTANT + 2]
    if both:
        e_p += P[P_CONSTANT]
        n_p += P[P_CONSTANT + 1]
        u_p += P[P_CONSTANT + 2]
    kind = int(P[P_SHEAR])
    if kind:
        f = shear_factor(kind, P, P_SHEAR_TERM, z_c)
        e_c += f * P[P_SHEAR_TERM]
        n_c += f * P[P_SHEAR_TERM + 1]
        if both:
            f = shear_factor(kind, P, P_SHEAR_TERM, z_p)
            e_p += f * P[P_SHEAR_TERM]
            n_p += f * P[P_SHEAR_TERM + 1]
    if P[P_GUST] != 0.0:
        f = gust_factor(P, P_GUST_TERM, t)
        if f != 0.0:
            e_c += f * P[P_GUST_TERM]
            n_c += f * P[P_GUST_TERM + 1]
            u_c += f * P[P_GUST_TERM + 2]
            if both:
                e_p += f * P[P_GUST_TERM]
                n_p += f * P[P_GUST_TERM + 1]
                u_p += f * P[P_GUST_TERM + 2]
    if P[P_DRYDEN] != 0.0:
        u, v, w = dryden_unit(P, P_DRYDEN_TERM, values, t)
        a, b, c = dryden_scaled(P, P_DRYDEN_TERM, u, v, w, z_c)
        e_c += a
        n_c += b
        u_c += c
        if both:
            a, b, c = dryden_scaled(P, P_DRYDEN_TERM, u, v, w, z_p)
            e_p += a
            n_p += b
            u_p += c
    first = int(P[P_WIND_FIRST])
    for j in range(int(P[P_WIND_COUNT])):
        a, b, c = term_velocity(kinds[first + j], values, starts[first + j], hints, 2 + 2 * j,
                                z_c, t)
        e_c += a
        n_c += b
        u_c += c
        if both:
            a, b, c = term_velocity(kinds[first + j], values, starts[first + j], hints,
                                    3 + 2 * j, z_p, t)
            e_p += a
            n_p += b
            u_p += c
    return e_c, n_c, u_c, e_p, n_p, u_p


@register_jitable
def air_velocity(P, kinds, starts, values, hints, z, t):
    """Return the drop's wind (east, north, up) at altitude ``z`` and time ``t`` (one body)."""
    east, north, up, _, _, _ = air(P, kinds, starts, values, hints, False, z, z, t)
    return east, north, up


@register_jitable
def mean_air_velocity(P, kinds, starts, values, hints, z):
    """
    Return the drop's mean wind (east, north, up) at altitude ``z``: its steady terms.

    As :func:`air` for one body without the 1-cosine gusts and the Dryden gusts (what
    ``mean_velocity`` of the wind models gives): in a steady wind, :func:`air_velocity`.
    """
    east = north = up = 0.0
    o = int(P[P_PROFILE])
    if o >= 0:
        east, north = profile_velocity(values, o, hints, 0, z)
    east += P[P_CONSTANT]
    north += P[P_CONSTANT + 1]
    up += P[P_CONSTANT + 2]
    kind = int(P[P_SHEAR])
    if kind:
        f = shear_factor(kind, P, P_SHEAR_TERM, z)
        east += f * P[P_SHEAR_TERM]
        north += f * P[P_SHEAR_TERM + 1]
    first = int(P[P_WIND_FIRST])
    for j in range(int(P[P_WIND_COUNT])):
        kind = kinds[first + j]
        if kind != WIND_GUST and kind != WIND_DRYDEN:
            a, b, c = term_velocity(kind, values, starts[first + j], hints, 2 + 2 * j, z, 0.0)
            east += a
            north += b
            up += c
    return east, north, up


@register_jitable
def track_direction(P, east, north):
    """
    Return the unit vector of the aircraft's air velocity holding its ground track.

    ``aircraft_track`` 'ground' (``P``'s ground_track): the horizontal air velocity a_h of
    magnitude V_a cos(Phi_0) such that a_h + w_h lies along the heading h in the horizontal wind
    w_h = (``east``, ``north``): with n the unit vector left of h,
    a_h = sqrt(|a_h|^2 - (w.n)^2) h - (w.n) n; its vertical part is the flight path's. NaN
    where that cannot be flown (a crosswind w.n of at least |a_h|, or no ground speed along h).
    Without a crosswind (still air too) it is the flight path's ``direction`` of ``P`` exactly;
    'air': always that.
    """
    if P[P_GROUND_TRACK] == 0.0:
        return P[P_EX], P[P_EY], P[P_EZ]
    cos, sin = P[P_COS_H], P[P_SIN_H]
    level = math.sqrt(P[P_EX] * P[P_EX] + P[P_EY] * P[P_EY])  # cos(Phi_0)
    speed = P[P_AIRSPEED]
    cross = (north * cos - east * sin) / speed  # w.n in units of V_a
    if cross == 0.0:
        ex, ey, along = P[P_EX], P[P_EY], level
    else:
        along2 = level * level - cross * cross
        if not along2 > 0.0:
            return math.nan, math.nan, math.nan
        along = math.sqrt(along2)
        ex = along * cos + cross * sin
        ey = along * sin - cross * cos
    if not along * speed + (east * cos + north * sin) > 0.0:  # the ground speed along h
        return math.nan, math.nan, math.nan
    return ex, ey, P[P_EZ]


@register_jitable
def aircraft_velocity(P, kinds, starts, values, hints, z, t, out):
    """
    Write the aircraft's ground velocity at altitude ``z`` and time ``t`` into ``out``.

    'air': its air velocity (V_a along the flight path) plus the wind there; 'ground': V_a along
    :func:`track_direction` in the mean wind there, plus the mean wind (crews hold the track
    against the mean wind: the gusts do not move it; NaN where the track cannot be flown).
    """
    if P[P_GROUND_TRACK] == 0.0:
        wind = air_velocity(P, kinds, starts, values, hints, z, t)
        for a in range(3):
            out[a] = P[P_AIRSPEED] * P[P_EX + a] + wind[a]
    else:
        wind = mean_air_velocity(P, kinds, starts, values, hints, z)
        e = track_direction(P, wind[0], wind[1])
        for a in range(3):
            out[a] = P[P_AIRSPEED] * e[a] + wind[a]


@register_jitable
def density(P, z):
    """Return the air density at altitude ``z`` of ``map``, kg/m^3."""
    if P[P_ATMOSPHERE] != ATMOSPHERE_STANDARD:
        return P[P_RHO]
    return standard_state(P[P_ELEVATION] + z)[2]


@register_jitable
def density_scale(P, z):
    """Return rho(z) / rho_config at altitude ``z`` of ``map`` (1 in the constant density)."""
    if P[P_ATMOSPHERE] != ATMOSPHERE_STANDARD:
        return 1.0
    return density(P, z) / P[P_RHO]


# The canopy.

@register_jitable
def canopy_values(P, since, closed, rho):
    """Return :func:`.canopy.canopy_state` of the drop's canopy at density ``rho``."""
    return canopy.canopy_state(
        since, closed, P[P_S0], P[P_TF], P[P_TR], P[P_RNOM], P[P_FLINE], P[P_CROWN], rho,
        P[P_MU], P[P_CANOPY_MASS], P[P_CDP], P[P_CONSERVATIVE] != 0.0)


@register_jitable(inline='always')
def fill_of(R, t):
    """
    Return the index of the opening in effect at ``t`` (-1: none yet, the reefed area).

    The openings are kept in the order of their cuts; the stepper asks at the time of the last
    one or later (one comparison), a sample of the past searches back.
    """
    f = int(R[R_FILLS]) - 1
    while f >= 0 and not R[R_FILL_START + f] <= t:
        f -= 1
    return f


@register_jitable(inline='always')
def fill_since(R, f, t):
    """
    Return the time since opening ``f``'s cut that its law sees at ``t``.

    From the opening's end on, exactly its duration: t - t_cut can miss it by an ulp either
    way, and the law would then be inflating after its end, or (at the end of the step that
    closes on it) lose its left-hand rate.
    """
    start = R[R_FILL_START + f]
    duration = R[R_FILL_DUR + f]
    if t >= start + duration:
        return duration
    return t - start


@register_jitable
def fill_canopy(P, R, f, since, closed, rho, with_rate):
    """
    Return the canopy of opening ``f`` ``since`` s after its cut, at density ``rho``.

    ``f`` < 0: the reefed area held from release to the first disreef (rate 0). ``closed``:
    the left-hand rate at the opening's end; ``with_rate``: compute dm_p/dt (else 0).
    :returns: ``(area, area_rate, m_ia, m_p, dm_p_dt, drag_area)``, as
    :func:`.canopy.canopy_state`.
    """
    if f < 0:
        area, rate = P[P_REEFED_AREA], 0.0
    else:
        area, rate = canopy.fill_area(since, R[R_FILL_LAW + f], P[P_S0], R[R_FILL_TF + f],
                                      R[R_FILL_TAU + f], R[R_FILL_DUR + f], R[R_FILL_FROM + f],
                                      R[R_FILL_TO + f], closed)
    m_ia, m_p, m_rate = canopy.included_mass(area, rate, P[P_RNOM], P[P_FLINE], P[P_CROWN],
                                             rho, P[P_MU], P[P_CANOPY_MASS], with_rate)
    return area, rate, m_ia, m_p, m_rate, canopy.drag_area(area, P[P_CDP])


@register_jitable
def canopy_at(P, R, t, rho):
    """
    Return the canopy at ``t`` of a drop's record (:func:`fill_canopy`), for samples.

    The right-hand rate, and dm_p/dt in either momentum form.
    """
    f = fill_of(R, t)
    return fill_canopy(P, R, f, fill_since(R, f, t) if f >= 0 else -1.0, False, rho, True)


@register_jitable(inline='always')
def canopy_kept(R, t, closed):
    """Return whether the canopy kept by :func:`stage_canopy` is the one at ``t`` (its test)."""
    f = fill_of(R, t)
    since = fill_since(R, f, t) if f >= 0 else -1.0
    return (f == R[R_LAST_FILL] and since == R[R_LAST_SINCE]
            and (1.0 if closed else 0.0) == R[R_LAST_CLOSED])


@register_jitable(inline='always')
def kept_canopy(R):
    """Return the canopy kept by :func:`stage_canopy`."""
    return R[R_LAST_MASS], R[R_LAST_RATE], R[R_LAST_DRAG]


@register_jitable
def stage_canopy(P, R, t, closed):
    """Return the canopy (m_p, dm_p/dt, (C_D S)_p) the step sees at ``t``; the last is kept."""
    f = fill_of(R, t)
    since = fill_since(R, f, t) if f >= 0 else -1.0
    flag = 1.0 if closed else 0.0
    if f == R[R_LAST_FILL] and since == R[R_LAST_SINCE] and flag == R[R_LAST_CLOSED]:
        return R[R_LAST_MASS], R[R_LAST_RATE], R[R_LAST_DRAG]
    _, _, _, m_p, rate, drag = fill_canopy(P, R, f, since, closed, P[P_RHO],
                                           P[P_CONSERVATIVE] != 0.0)
    R[R_LAST_FILL] = f
    R[R_LAST_SINCE] = since
    R[R_LAST_CLOSED] = flag
    R[R_LAST_MASS] = m_p
    R[R_LAST_RATE] = rate
    R[R_LAST_DRAG] = drag
    return m_p, rate, drag


# The equations of motion and the step.

_STILL = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@register_jitable
def rates(P, kinds, starts, values, hints, y, t, m_p, mass_rate, drag_area, out):
    """
    Write dy/dt of the state ``y`` at time ``t`` into ``out``, for the canopy given.

    ``m_p``, ``mass_rate`` and ``drag_area`` are the canopy at the configuration's density; at
    a local density rho each of m_p's air, the rate and the drag scale by rho / rho_config.
    The air (the wind at both bodies, the density scales) is evaluated here, only where there
    is any, and handed to :func:`motion` as numbers: no array reaches the inlined equations
    but the parameters and the states (an array argument of a call inlined in a branch costs
    numba reference counting on every pass, taken or not: 5x the equations' own time).
    """
    wind = _STILL
    if P[P_WINDY] != 0.0:  # still air: nothing to evaluate, nothing to subtract
        wind = air(P, kinds, starts, values, hints, True, y[2], y[8], t)
    scale_c = scale_p = 1.0
    if P[P_ATMOSPHERE] == ATMOSPHERE_STANDARD:
        scale_c = density_scale(P, y[2])
        scale_p = density_scale(P, y[8])
    motion(P, y, m_p, mass_rate, drag_area, wind, scale_c, scale_p, out)


@register_jitable(inline='always')
def motion(P, y, m_p, mass_rate, drag_area, wind, scale_c, scale_p, out):
    """
    Write dy/dt into ``out``: the equations of motion, given the air at both bodies.

    ``wind``: (east, north, up) at the cargo, then at the parachute (ignored in still air);
    ``scale_c``, ``scale_p``: rho / rho_config at each (used in the standard atmosphere).
    (Compiled inline into the step: it is the kernel's innermost code.)
    """
    x_c, y_c, z_c, u_c, v_c, w_c = y[0], y[1], y[2], y[3], y[4], y[5]
    x_p, y_p, z_p, u_p, v_p, w_p = y[6], y[7], y[8], y[9], y[10], y[11]
    ru_c, rv_c, rw_c, ru_p, rv_p, rw_p = u_c, v_c, w_c, u_p, v_p, w_p
    if P[P_WINDY] != 0.0:
        e_c, n_c, up_c, e_p, n_p, up_p = wind
        ru_c = u_c - e_c
        rv_c = v_c - n_c
        rw_c = w_c - up_c
        ru_p = u_p - e_p
        rv_p = v_p - n_p
        rw_p = w_p - up_p
    dx = x_c - x_p
    dy = y_c - y_p
    dz = z_c - z_p
    distance = math.sqrt(dx * dx + dy * dy + dz * dz)
    stretch = distance - P[P_L]
    force = P[P_K] * stretch / distance if stretch > 0.0 else 0.0  # T / d; 0 when slack
    pull_x = force * dx
    pull_y = force * dy
    pull_z = force * dz
    drag_factor = P[P_HALF_RHO] * drag_area
    speed_c = math.sqrt(ru_c * ru_c + rv_c * rv_c + rw_c * rw_c)
    speed_p = math.sqrt(ru_p * ru_p + rv_p * rv_p + rw_p * rw_p)
    if P[P_ATMOSPHERE] == ATMOSPHERE_STANDARD:
        mass_p = P[P_CANOPY_MASS] + (m_p - P[P_CANOPY_MASS]) * scale_p
        drag_c = P[P_CARGO_DRAG] * scale_c * speed_c
        drag_p = drag_factor * scale_p * speed_p + mass_rate * scale_p
    else:
        mass_p = m_p
        drag_c = P[P_CARGO_DRAG] * speed_c
        drag_p = drag_factor * speed_p + mass_rate
    m_c = P[P_MC]
    out[0] = u_c
    out[1] = v_c
    out[2] = w_c
    out[3] = (-drag_c * ru_c - pull_x) / m_c
    out[4] = (-drag_c * rv_c - pull_y) / m_c
    out[5] = (-drag_c * rw_c - pull_z) / m_c - P[P_G]
    out[6] = u_p
    out[7] = v_p
    out[8] = w_p
    out[9] = (-drag_p * ru_p + pull_x) / mass_p
    out[10] = (-drag_p * rv_p + pull_y) / mass_p
    out[11] = (-drag_p * rw_p + pull_z - P[P_CANOPY_WEIGHT]) / mass_p


SYSTEM_DROP, SYSTEM_AIRCRAFT = 0, 1
"""What :func:`rk_gill` integrates: a drop (STATE_SIZE components) or an aircraft's position."""


@register_jitable
def derivatives(system, P, kinds, starts, values, hints, y, t, c, out):
    """
    Write dy/dt of ``system`` at (``t``, ``y``) into ``out``; ``c``: the canopy of a drop.

    An aircraft's ground velocity is :func:`aircraft_velocity` ('air': V_a along the flight path
    of ``P`` plus the wind at its altitude; 'ground': crabbing into the mean wind there).
    (:func:`rk_gill` calls the same.)
    """
    if system == SYSTEM_AIRCRAFT:
        aircraft_velocity(P, kinds, starts, values, hints, y[2], t, out)
    else:
        rates(P, kinds, starts, values, hints, y, t, c[0], c[1], c[2], out)


@register_jitable
def rk_gill(system, P, kinds, starts, values, hints, y, t, h, c1, c2, c4, W, out):
    """
    Advance ``y`` from ``t`` to ``t + h`` by one Runge-Kutta-Gill step into ``out``.

    ``c1``, ``c2``, ``c4``: a drop's canopy at t, t + h/2 and t + h. ``W`` holds the stages
    (rows 0-3: k1 to k4, k1 = dy/dt at the start, kept for the Hermite interpolant; row 4: the
    stage state). The four stages in one loop (one copy of the equations in the compiled code);
    the air at each stage is evaluated here and handed to :func:`motion` as numbers (see
    :func:`rates`).
    """
    n = y.shape[0]
    s = W[4]
    half = 0.5 * h
    for stage in range(4):
        if stage == 0:
            for i in range(n):
                s[i] = y[i]
            ts, c = t, c1
        elif stage == 1:
            for i in range(n):
                s[i] = y[i] + half * W[0, i]
            ts, c = t + half, c2
        elif stage == 2:
            for i in range(n):
                s[i] = y[i] + h * (A31 * W[0, i] + A32 * W[1, i])
            ts, c = t + half, c2
        else:
            for i in range(n):
                s[i] = y[i] + h * (A42 * W[1, i] + A43 * W[2, i])
            ts, c = t + h, c4
        k = W[stage]
        if system == SYSTEM_AIRCRAFT:
            aircraft_velocity(P, kinds, starts, values, hints, s[2], ts, k)
        else:
            wind = _STILL
            if P[P_WINDY] != 0.0:
                wind = air(P, kinds, starts, values, hints, True, s[2], s[8], ts)
            scale_c = scale_p = 1.0
            if P[P_ATMOSPHERE] == ATMOSPHERE_STANDARD:
                scale_c = density_scale(P, s[2])
                scale_p = density_scale(P, s[8])
            motion(P, s, c[0], c[1], c[2], wind, scale_c, scale_p, k)
    for i in range(n):
        out[i] = y[i] + h * (B1 * W[0, i] + B2 * W[1, i] + B3 * W[2, i] + B4 * W[3, i])


@register_jitable
def hermite(s, h, y0, f0, y1, f1, out):
    """Write the cubic Hermite interpolant of a step at fraction ``s`` into ``out``."""
    s2 = s * s
    s3 = s2 * s
    h00 = 2.0 * s3 - 3.0 * s2 + 1.0
    h10 = (s3 - 2.0 * s2 + s) * h
    h01 = -2.0 * s3 + 3.0 * s2
    h11 = (s3 - s2) * h
    for i in range(N):
        out[i] = h00 * y0[i] + h10 * f0[i] + h01 * y1[i] + h11 * f1[i]


# The events.

@register_jitable(inline='always')
def in_band(P, y):
    """
    Return D7's angle test: the parachute above, the line within the band of the vertical.

    A comparison of squares: |horizontal| < dz tan band. (Inline in the step: no call.)
    """
    dx = y[6] - y[0]
    dy = y[7] - y[1]
    dz = y[8] - y[2]
    reach = dz * P[P_TAN_BAND]
    return dz > 0.0 and dx * dx + dy * dy < reach * reach


@register_jitable
def slow_enough(P, kinds, starts, values, hints, t, y):
    """Return D7's speed test: the cargo's air-relative speed below 1.05 V_e (needs the wind)."""
    east, north, up = air_velocity(P, kinds, starts, values, hints, y[2], t)
    u = y[3] - east
    v = y[4] - north
    w = y[5] - up
    return math.sqrt(u * u + v * v + w * w) < P[P_VEQ]


@register_jitable
def at_equilibrium(P, kinds, starts, values, hints, t, y):
    """Return D7 in the air: :func:`in_band`, then :func:`slow_enough`."""
    return in_band(P, y) and slow_enough(P, kinds, starts, values, hints, t, y)


@register_jitable
def locate(ground, P, kinds, starts, values, hints, t0, h, y0, f0, y1, f1, out):
    """
    Bisect for the first fraction of the step where the event (ground or equilibrium) holds.

    :returns: the fraction; ``out`` holds the interpolated state there.
    """
    lo, hi = 0.0, 1.0
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        hermite(mid, h, y0, f0, y1, f1, out)
        if ground:
            inside = out[2] <= P[P_GROUND]
        else:
            inside = at_equilibrium(P, kinds, starts, values, hints, t0 + mid * h, out)
        if inside:
            hi = mid
        else:
            lo = mid
    hermite(hi, h, y0, f0, y1, f1, out)
    return hi


@register_jitable
def log_event(R, kind, t, y, stage=0):
    """Append an event of ``kind`` (of ``stage``, 0: none) at ``t`` with state ``y`` to the log."""
    k = int(R[R_LOG_N])
    R[R_LOG_KIND + k] = kind
    R[R_LOG_STAGE + k] = stage
    R[R_LOG_T + k] = t
    for i in range(N):
        R[R_LOG_Y + k * N + i] = y[i]
    R[R_LOG_N] = k + 1


@register_jitable
def substep(P, R, W, kinds, starts, values, hints, t0, t1, closing):
    """
    Step from ``t0`` to ``t1``; check the state; locate equilibrium and ground contact in it.

    :returns: False if the step failed (non-finite or diverging: the state stays at ``t0``,
        the reason and the bad state in ``R``).
    """
    if R[R_LANDED] != 0.0:
        return True
    h = t1 - t0
    y = R[R_Y:R_Y + N]
    # The canopy kept from the last stage, checked inline; evaluated only when it changed.
    c1 = kept_canopy(R) if canopy_kept(R, t0, closing) else stage_canopy(P, R, t0, closing)
    t = t0 + 0.5 * h
    c2 = kept_canopy(R) if canopy_kept(R, t, closing) else stage_canopy(P, R, t, closing)
    t = t0 + h
    c4 = kept_canopy(R) if canopy_kept(R, t, closing) else stage_canopy(P, R, t, closing)
    y1, f1, ym = W[5], W[6], W[7]
    y0 = W[8]
    for i in range(N):
        y0[i] = y[i]
    rk_gill(SYSTEM_DROP, P, kinds, starts, values, hints, y0, t0, h, c1, c2, c4, W, y1)
    total = 0.0
    for i in range(N):
        total += y1[i]
    reason = 0
    if not math.isfinite(total):  # any NaN or inf (or an overflowing state)
        reason = FAIL_NON_FINITE
    elif (y1[3] * y1[3] + y1[4] * y1[4] + y1[5] * y1[5] > P[P_LIMIT2]
          or y1[9] * y1[9] + y1[10] * y1[10] + y1[11] * y1[11] > P[P_LIMIT2]):
        reason = FAIL_DIVERGING
    if reason:
        R[R_FAILED] = 1.0
        R[R_FAIL_T] = t0
        R[R_FAIL_REASON] = reason
        for i in range(N):
            R[R_FAIL_Y + i] = y1[i]
        return False
    for i in range(N):
        y[i] = y1[i]
    # (the band test inline, the speed test called only inside the band: a call in the step's
    # own code passes its arrays as they are, one inlined in a branch costs their counting)
    found = (R[R_EQ] == 0.0 and R[R_CUT] == R[R_CUT] and in_band(P, y1)
             and slow_enough(P, kinds, starts, values, hints, t1, y1))
    grounded = y1[2] <= P[P_GROUND]
    if not (found or grounded):
        return True
    # An event in this step: the derivatives at both ends make its Hermite interpolant.
    f0 = W[0]  # k1 of the step
    end = stage_canopy(P, R, t1, False)
    rates(P, kinds, starts, values, hints, y1, t1, end[0], end[1], end[2], f1)
    if found:
        s = locate(False, P, kinds, starts, values, hints, t0, h, y0, f0, y1, f1, ym)
        R[R_EQ] = 1.0
        log_event(R, EVENT_EQUILIBRIUM, t0 + s * h, ym)
    if grounded:
        s = locate(True, P, kinds, starts, values, hints, t0, h, y0, f0, y1, f1, ym)
        log_event(R, EVENT_GROUND, t0 + s * h, ym)
        R[R_LANDED] = 1.0
        # Both bodies hold their positions at rest.
        for i in range(N):
            y[i] = 0.0 if i % 6 >= 3 else ym[i]
    return True


# The stages: disreefs and the ends of openings, the breakpoints of the step.

@register_jitable
def next_cutter(P, R):
    """Return the time the next stage's cutter fires (inf: it has none; NaN: no stage left)."""
    k = int(R[R_STAGE])
    if k >= int(P[P_STAGES]):
        return math.nan
    return R[R_RELEASED_AT] + P[P_STAGE_CUTTER + k]


@register_jitable
def parachute_airspeed(P, kinds, starts, values, hints, t, y):
    """Return the parachute's speed relative to the air at ``t`` in state ``y``, m/s."""
    u, v, w = y[9], y[10], y[11]
    if P[P_WINDY] != 0.0:
        _, _, _, e, n, up = air(P, kinds, starts, values, hints, True, y[2], y[8], t)
        u -= e
        v -= n
        w -= up
    return math.sqrt(u * u + v * v + w * w)


@register_jitable
def disreef(P, R, kinds, starts, values, hints, t):
    """
    Cut the next stage's reefing line at ``t``, and every later one whose cutter has fired.

    Logs a disreef event per stage cut. The canopy opens from its area now (the size it holds,
    or where an opening under way has got to) towards the next stage's size (full open after
    the last) by the law and filling time of the last stage cut; with a fill constant
    t_f = n D0 / v, v the parachute's air-relative speed now. A canopy already at that size
    holds. :returns: the stages cut (0: none was left).
    """
    n = int(P[P_STAGES])
    first = int(R[R_STAGE])
    if first >= n:
        return 0
    k = first + 1
    while k < n and P[P_STAGE_CUTTER + k] + R[R_RELEASED_AT] <= t + TIME_EPS:
        k += 1
    y = R[R_Y:R_Y + N]
    for j in range(first, k):
        R[R_CUT_AT + j] = t
        log_event(R, EVENT_DISREEF, t, y, j + 1)
    R[R_STAGE] = k
    if R[R_CUT] != R[R_CUT]:
        R[R_CUT] = t
    full = P[P_FULL_AREA]
    target = P[P_STAGE_AREA + k] if k < n else full
    f = int(R[R_FILLS]) - 1
    t_open = R[R_OPEN_AT]
    if f >= 0 and t < t_open:  # an opening under way: from where it has got to
        start, _, _, _, _, _ = fill_canopy(P, R, f, fill_since(R, f, t), False, P[P_RHO],
                                           False)
    elif f < 0:
        start = P[P_STAGE_AREA]
    else:  # held at the size the last opening reached
        reached = int(R[R_FILL_TARGET + f])
        start = P[P_STAGE_AREA + reached - 1] if reached <= n else full
    if not target > start:
        return k - first
    law = P[P_STAGE_LAW + k - 1]
    filling_time = P[P_STAGE_TF + k - 1]
    if filling_time != filling_time:  # from the fill constant: t_f = n D0 / v
        filling_time = P[P_STAGE_N + k - 1] * (2.0 * P[P_RNOM]) / parachute_airspeed(
            P, kinds, starts, values, hints, t, y)
        if not (0.0 < filling_time < math.inf):
            return k - first
    tau, duration = canopy.fill_span(law, start, target, full, P[P_S0], filling_time)
    if not duration > TIME_EPS:
        return k - first
    g = f + 1
    R[R_FILLS] = g + 1
    R[R_FILL_START + g] = t
    R[R_FILL_LAW + g] = law
    R[R_FILL_TF + g] = filling_time
    R[R_FILL_TAU + g] = tau
    R[R_FILL_DUR + g] = duration
    R[R_FILL_FROM + g] = start
    R[R_FILL_TO + g] = target
    R[R_FILL_TARGET + g] = k + 1
    R[R_OPEN_AT] = t + duration
    return k - first


@register_jitable
def opening_end(P, R, t_open):
    """Pass the end of the opening under way: full open, or a reefed stage's size reached."""
    f = int(R[R_FILLS]) - 1
    R[R_OPEN_AT] = math.nan
    y = R[R_Y:R_Y + N]
    if R[R_FILL_TO + f] >= P[P_FULL_AREA]:
        R[R_OPENED] = 1.0
        log_event(R, EVENT_FULL_OPEN, t_open, y, R[R_FILL_TARGET + f])
    else:
        log_event(R, EVENT_STAGE_OPEN, t_open, y, R[R_FILL_TARGET + f])


@register_jitable
def breakpoints(P, R, kinds, starts, values, hints, t):
    """Pass every breakpoint due by ``t`` (the state is at ``t``): an opening's end, cutters."""
    t_open = R[R_OPEN_AT]
    if t_open <= t + TIME_EPS:
        opening_end(P, R, t_open)
    if next_cutter(P, R) <= t + TIME_EPS:
        disreef(P, R, kinds, starts, values, hints, t)


@register_jitable
def step(P, R, W, kinds, starts, values, hints, t0, t1):
    """
    Advance a released drop from ``t0`` to ``t1``, split at every breakpoint inside.

    The breakpoints are the end of the opening under way (eq 1 or the power law has a kink
    there; the substep that ends on it sees the law's left-hand rate) and the next cutter.
    One within TIME_EPS of ``t1`` is passed at the step's end. The events go to the log in
    ``R`` in the order they happened. :returns: False if the step failed (see
    :func:`substep`).
    """
    R[R_LOG_N] = 0.0
    t = t0
    for _ in range(2 * MAX_STAGES + 2):
        t_open = R[R_OPEN_AT]
        t_next = math.inf if t_open != t_open else t_open
        t_cut = next_cutter(P, R)
        if t_cut < t_next:
            t_next = t_cut
        if not t_next <= t1 + TIME_EPS:  # nothing (more) in this step
            break
        if t + TIME_EPS < t_next < t1 - TIME_EPS:
            if not substep(P, R, W, kinds, starts, values, hints, t, t_next,
                           t_next == t_open):
                return False
            breakpoints(P, R, kinds, starts, values, hints, t_next)
            t = t_next
        elif t_next > t + TIME_EPS:  # at the step's end
            if not substep(P, R, W, kinds, starts, values, hints, t, t1,
                           t_open <= t1 + TIME_EPS):
                return False
            breakpoints(P, R, kinds, starts, values, hints, t1)
            return True
        else:  # at the start of what is left of the step
            breakpoints(P, R, kinds, starts, values, hints, t)
    return substep(P, R, W, kinds, starts, values, hints, t, t1, False)


# Commands and figures.

@register_jitable
def command_cut(P, R, kinds, starts, values, hints, t):
    """Take a ``reefing_cut`` command at ``t``: disreef the next stage (:func:`disreef`)."""
    return disreef(P, R, kinds, starts, values, hints, t)


@register_jitable
def initial_tension(P, rho):
    """
    Return T_0, the line tension at release, in N (D5), at the density ``rho`` of the release.

    Both bodies have the same acceleration a along the flight path:
    m_c a = -D_c - T_0 + m_c g sin(Phi_0), m_p a = -D_p,reef + T_0 + m'_p g sin(Phi_0).
    """
    speed = P[P_SPEED]
    area = P[P_REEFED_AREA]  # the reefed canopy (D2), as the step sees it before a disreef
    _, m_p, _ = canopy.included_mass(area, 0.0, P[P_RNOM], P[P_FLINE], P[P_CROWN], rho, P[P_MU],
                                     P[P_CANOPY_MASS], False)
    drag = canopy.drag_area(area, P[P_CDP])
    drag_c = 0.5 * rho * P[P_CDA] * speed**2
    drag_p = 0.5 * rho * drag * speed**2
    g_sin = P[P_G] * -P[P_EZ]  # g sin(Phi_0): direction_z is -sin(Phi_0)
    m_c = P[P_MC]
    t0 = (drag_p / m_p - drag_c / m_c + g_sin * (1.0 - P[P_CANOPY_MASS] / m_p)) \
        / (1.0 / m_c + 1.0 / m_p)
    return max(t0, 0.0)


@register_jitable
def release(P, R, kinds, starts, values, hints, t, x, y, z):
    """
    Release the drop at ``t`` from the aircraft at (x, y, z), reefed (D5 in the air).

    The cargo leaves with the air-relative speed V_a - V_r along the aircraft's air velocity
    (the flight path's unit vector ``direction`` of ``P``; with ``aircraft_track`` 'ground',
    :func:`track_direction` in the mean wind at the release); the parachute trails on that line
    at l + T_0/k with the same air-relative velocity; each ground velocity adds the wind at that
    body. A track that cannot be flown there fails the drop (FAIL_TRACK in ``R``).
    """
    e = (P[P_EX], P[P_EY], P[P_EZ])
    if P[P_GROUND_TRACK] != 0.0:
        mean = mean_air_velocity(P, kinds, starts, values, hints, z)
        e = track_direction(P, mean[0], mean[1])
    speed = P[P_SPEED]
    separation = P[P_L] + initial_tension(P, density(P, z)) / P[P_K]
    position = (x, y, z)
    for body in range(2):
        o = R_Y + 6 * body
        for a in range(3):
            R[o + a] = position[a] - separation * e[a] if body else position[a]
        wind = air(P, kinds, starts, values, hints, False, R[o + 2], R[o + 2], t)
        for a in range(3):
            R[o + 3 + a] = speed * e[a] + wind[a]
    R[R_CUT] = math.nan
    R[R_OPEN_AT] = math.nan
    R[R_OPENED] = R[R_EQ] = R[R_LANDED] = R[R_FAILED] = 0.0
    R[R_LAST_SINCE] = math.nan
    R[R_LOG_N] = 0.0
    R[R_RELEASED_AT] = t
    R[R_STAGE] = 0.0
    R[R_FILLS] = 0.0
    for j in range(MAX_STAGES):
        R[R_CUT_AT + j] = math.nan
    if e[0] != e[0]:
        R[R_FAILED] = 1.0
        R[R_FAIL_T] = t
        R[R_FAIL_REASON] = FAIL_TRACK
        for i in range(N):
            R[R_FAIL_Y + i] = R[R_Y + i]
        return
    if next_cutter(P, R) <= t + TIME_EPS:  # a cutter of no delay: disreef at release
        disreef(P, R, kinds, starts, values, hints, t)


@register_jitable
def tension(P, y):
    """Return the line tension T = k (d - l) when taut, 0 when slack, in N."""
    dx = y[6] - y[0]
    dy = y[7] - y[1]
    dz = y[8] - y[2]
    stretch = math.sqrt(dx * dx + dy * dy + dz * dz) - P[P_L]
    return P[P_K] * 0.5 * (stretch + abs(stretch))


@register_jitable
def theta(P, y):
    """Return the report's theta in the vertical plane of the heading (pi/2: parachute above)."""
    forward = (y[0] - y[6]) * P[P_COS_H] + (y[1] - y[7]) * P[P_SIN_H]
    return math.atan2(y[8] - y[2], forward)


@register_jitable
def approach_update(theta_, band, passed_far, oscillating):
    """
    Return ``(passed_far, oscillating)`` after one more theta sample (the approach classes).

    ``asymptotic``: theta never passes the far edge of the band (90 deg + band); ``slight``:
    it does, and never falls back below the near edge after; ``oscillatory``: it does.
    """
    oscillating = oscillating or (passed_far and theta_ < _HALF_PI - band)
    passed_far = passed_far or theta_ > _HALF_PI + band
    return passed_far, oscillating


@_jit
def classify_history(theta_, band):
    """Return the approach class (0 asymptotic, 1 slight, 2 oscillatory) of a theta history."""
    passed_far = oscillating = False
    for value in theta_:
        passed_far, oscillating = approach_update(value, band, passed_far, oscillating)
    return 2 if oscillating else 1 if passed_far else 0


# Entry points.

@_jit
def advance(P, R, W, kinds, starts, values, hints, t_base, n0, dt, count, record):
    """
    Step one released drop ``count`` times from step ``n0`` of its time base (the API's step).

    Step n runs from t_base + n dt to t_base + (n + 1) dt. Stops after a step that logged an
    event or failed, so that the caller sees every event with its state. ``record`` (rows of
    STATE_SIZE, or no rows) takes the state after each step.

    :returns: the steps done (a failed step is not done).
    """
    for k in range(count):
        n = n0 + k
        if not step(P, R, W, kinds, starts, values, hints, t_base + n * dt,
                    t_base + (n + 1) * dt):
            return k
        if record.shape[0] > k:
            for i in range(N):
                record[k, i] = R[R_Y + i]
        if R[R_LOG_N] > 0.0 or R[R_LANDED] != 0.0:
            return k + 1
    return count


@_jit
def release_drop(P, R, kinds, starts, values, hints, t, x, y, z):
    """Release one drop at ``t`` from (x, y, z) (:func:`release`, for the API)."""
    release(P, R, kinds, starts, values, hints, t, x, y, z)


@_jit
def cut_drop(P, R, kinds, starts, values, hints, t):
    """Give one drop a ``reefing_cut`` command at ``t`` (:func:`command_cut`, for the API)."""
    R[R_LOG_N] = 0.0
    return command_cut(P, R, kinds, starts, values, hints, t)


@_jit
def fly(Ps, cut_steps, kinds, starts, values, dt, n_steps, stop_on_equilibrium, t_min,
        probe_step, out, counts, states):
    """
    Fly M drops, each released at its ``start_t`` from its start, cut ``cut_steps`` later.

    ``start_t`` is 0, or a bundle's exit time in a stick: drop i's step n runs from
    start_t + n dt (``0.0 + n dt`` for a drop released at 0, as before stick offsets).

    ``cut_steps[i]`` is the step at whose start drop i gets a ``reefing_cut`` command (-1:
    none; its stages' cutters still fire). The release's sample counts in the stage the
    canopy is in just after the release (a cutter or a command at release included).

    Drop i ends at ground contact, at equilibrium (``stop_on_equilibrium``, once t >= t_min),
    at ``n_steps`` steps or at a failed step. Its figures go to row i of ``out``
    (:data:`.state.RESULT`), ``counts`` (:data:`.state.COUNTS`) and ``states``
    (:data:`.state.STATES` by STATE_SIZE): the figures of merit over the step ends from the
    release on (peak tension without the step of ground contact, whose tension at contact is
    kept apart; theta statistics up to equilibrium; the peak per stage, each step end counted
    in the stage the canopy is in at its end), the states at the events, at the end and at step
    ``probe_step``. Each drop's numbers depend only on its own inputs.
    """
    M = Ps.shape[0]
    R = np.empty(layout.RECORD_SIZE)
    W = np.empty((layout.WORK_ROWS, N))
    hints = np.zeros(2 * (int(Ps[:, P_WIND_COUNT].max()) if M else 0) + 2, dtype=np.int64)
    for d in range(M):
        P = Ps[d]
        hints[:] = 0
        o = out[d]
        o[:] = math.nan
        c = counts[d]
        c[:] = 0
        st = states[d]
        st[:, :] = math.nan
        t_r = P[P_T0]
        release(P, R, kinds, starts, values, hints, t_r, P[P_X0], P[P_Y0], P[P_Z0])
        if R[R_FAILED] != 0.0:  # a ground track that cannot be flown at the release
            o[O_FAIL_T] = t_r
            o[O_T_FINAL] = t_r
            c[C_STATUS] = STATUS_FAILED
            c[C_FAIL] = FAIL_TRACK
            st[S_INITIAL, :] = R[R_Y:R_Y + N]
            st[S_FAIL, :] = R[R_Y:R_Y + N]
            st[S_FINAL, :] = R[R_Y:R_Y + N]
            continue
        if cut_steps[d] == 0:  # a command at release: before the release's figures
            command_cut(P, R, kinds, starts, values, hints, t_r)
        y = R[R_Y:R_Y + N]
        st[S_INITIAL, :] = y
        band = P[P_BAND]
        peak = tension(P, y)
        peak_t = t_r
        o[O_T0] = peak
        o[O_STAGE_PEAK + int(R[R_STAGE])] = peak
        o[O_STAGE_PEAK_T + int(R[R_STAGE])] = t_r
        theta_max = theta(P, y)
        passed_far = theta_max > _HALF_PI + band
        oscillating = False
        if probe_step == 0:
            st[S_PROBE, :] = y
            o[O_PROBE_T] = t_r
        status = STATUS_T_END
        steps = 0
        for n in range(n_steps):
            t0 = t_r + n * dt
            t1 = t_r + (n + 1) * dt
            if n == cut_steps[d] and n > 0:
                command_cut(P, R, kinds, starts, values, hints, t0)
            seeking = R[R_EQ] == 0.0
            if not step(P, R, W, kinds, starts, values, hints, t0, t1):
                status = STATUS_FAILED
                o[O_FAIL_T] = R[R_FAIL_T]
                c[C_FAIL] = int(R[R_FAIL_REASON])
                st[S_FAIL, :] = R[R_FAIL_Y:R_FAIL_Y + N]
                break
            steps = n + 1
            t_eq = math.inf
            for k in range(int(R[R_LOG_N])):
                kind = R[R_LOG_KIND + k]
                at = R[R_LOG_Y + k * N:R_LOG_Y + (k + 1) * N]
                if kind == EVENT_EQUILIBRIUM:
                    t_eq = o[O_EQ_T] = R[R_LOG_T + k]
                    st[S_EQ, :] = at
                elif kind == EVENT_GROUND:
                    o[O_LANDING_T] = R[R_LOG_T + k]
                    st[S_LANDING, :] = at
                elif kind == EVENT_FULL_OPEN:
                    o[O_OPEN_T] = R[R_LOG_T + k]
            landed = R[R_LANDED] != 0.0
            force = tension(P, y)
            if landed:
                o[O_CONTACT] = force
            else:
                if force > peak:
                    peak = force
                    peak_t = t1
                s = int(R[R_STAGE])
                if not force <= o[O_STAGE_PEAK + s]:  # also the stage's first sample (NaN)
                    o[O_STAGE_PEAK + s] = force
                    o[O_STAGE_PEAK_T + s] = t1
            # theta runs to equilibrium; the equilibrium step's own sample when not after it.
            if seeking and t1 <= t_eq:
                value = theta(P, y)
                passed_far, oscillating = approach_update(value, band, passed_far, oscillating)
                if value > theta_max:
                    theta_max = value
            if n + 1 == probe_step:
                st[S_PROBE, :] = y
                o[O_PROBE_T] = t1
            if landed:
                status = STATUS_LANDED
                break
            if stop_on_equilibrium and R[R_EQ] != 0.0 and (
                    n + 1 == n_steps or t1 >= t_min - TIME_EPS):
                status = STATUS_EQUILIBRIUM
                break
        c[C_STATUS] = status
        c[C_STEPS] = steps
        c[C_PASSED_FAR] = passed_far
        c[C_OSCILLATING] = oscillating
        o[O_T_FINAL] = t_r + steps * dt
        o[O_PEAK] = peak
        o[O_PEAK_T] = peak_t
        o[O_THETA_MAX] = theta_max
        for j in range(MAX_STAGES):
            o[O_DISREEF_T + j] = R[R_CUT_AT + j]
        st[S_FINAL, :] = y


@_jit
def aircraft_path(P, kinds, starts, values, hints, t_start, y, n0, n1, grid_step, t_end):
    """
    Integrate an aircraft's position on its own grid: ``y`` from grid step ``n0`` to ``n1``.

    The grid is t_start + n grid_step (so the path does not depend on who asks when). Then,
    when ``t_end`` is not the grid point reached, a part step to it (``y`` keeps the grid
    state). :returns: (position at ``t_end``, ground velocity there). A grid step whose
    position is not finite (a ground track it cannot hold, NaN) stops there: (the last finite
    position, NaN), ``y`` at it.
    """
    W = np.empty((5, 3))
    none = (0.0, 0.0, 0.0)
    y1 = np.empty(3)
    for n in range(n0, n1):
        rk_gill(SYSTEM_AIRCRAFT, P, kinds, starts, values, hints, y, t_start + n * grid_step,
                grid_step, none, none, none, W, y1)
        if not math.isfinite(y1[0] + y1[1] + y1[2]):
            return y.copy(), np.full(3, math.nan)
        y[:] = y1
    t_grid = t_start + n1 * grid_step
    position = y.copy()
    if t_end != t_grid:
        rk_gill(SYSTEM_AIRCRAFT, P, kinds, starts, values, hints, y, t_grid, t_end - t_grid,
                none, none, none, W, position)
    rate = np.empty(3)
    derivatives(SYSTEM_AIRCRAFT, P, kinds, starts, values, hints, position, t_end, none, rate)
    return position, rate
