"""
The canopy model: area law (eq 1), reefed start (D2), included air (eq 12, E6) and drag area (D1).

Scalar functions on floats, written once for two callers: Python (the configuration's derived
values, samples) calls them as they are, and the flight kernel (:mod:`.kernel`) compiles them
into its step (``numba.extending.register_jitable``), so both see the same operations in the
same order. :func:`canopy_state` is the chain that the kernel evaluates at each stage time.
Lengths in m, areas in m^2, times in s, masses in kg; ``r`` is the projected radius (the major
semi-axis of the oblate hemispheroid of the report's Fig. 2).
"""

import math

from numba.extending import register_jitable

AREA_LAW_BASE = 118.4
"""The base of eq 1's exponential (Berndt and DeWeese)."""

AREA_LAW_OFFSET = 0.0020
AREA_LAW_GAIN = 0.0034
FULL_OPEN_FRACTION = AREA_LAW_OFFSET + AREA_LAW_GAIN * AREA_LAW_BASE
"""S_p / S0 when fully open: 0.40456, a projected diameter of 0.636 D0 (D1)."""

INLET_SLOPE = 1.32
"""The 1.32 of r_i = f r / (R - 1.32 r + f)."""

_LN_BASE = math.log(AREA_LAW_BASE)


@register_jitable
def _minimum(a, b):
    return (a + b - abs(a - b)) * 0.5


@register_jitable
def _maximum(a, b):
    return (a + b + abs(a - b)) * 0.5


@register_jitable
def nominal_area(diameter):
    """Return the nominal canopy area S0 = pi D0^2 / 4, in m^2."""
    return math.pi * diameter * diameter / 4.0


@register_jitable
def inlet_radius(r, nominal_radius, suspension_line_length):
    """Return the inlet (skirt) radius r_i = f r / (R - 1.32 r + f) for projected radius r."""
    f = suspension_line_length
    return f * r / (nominal_radius - INLET_SLOPE * r + f)


@register_jitable
def radius_from_inlet(r_i, nominal_radius, suspension_line_length):
    """Invert :func:`inlet_radius`: r = r_i (R + f) / (f + 1.32 r_i)."""
    f = suspension_line_length
    return r_i * (nominal_radius + f) / (f + INLET_SLOPE * r_i)


@register_jitable
def reefed_radius(reefing_line_length, diameter, suspension_line_length):
    """
    Return the projected radius of the reefed canopy (D2).

    The reefed skirt's circumference is the reefing line, so r_i = l_r / (2 pi).
    """
    r_i = reefing_line_length / (2.0 * math.pi)
    return radius_from_inlet(r_i, diameter / 2.0, suspension_line_length)


@register_jitable
def unclamped_reef_time(reefed_area, diameter, filling_time):
    """
    Return t_r such that eq 1 starts at the reefed area, before clamping at 0 (D2).

    t_r = t_f log_118.4((S_reef / S0 - 0.002) / 0.0034); NaN where S_reef / S0 <= 0.002.
    """
    fraction = reefed_area / nominal_area(diameter)
    argument = (fraction - AREA_LAW_OFFSET) / AREA_LAW_GAIN
    if argument <= 0.0:
        return math.nan
    return filling_time * math.log(argument) / _LN_BASE


@register_jitable
def reef_tau(area, s0, filling_time):
    """
    Return the time on eq 1's curve of filling time ``filling_time`` at which it has ``area``.

    t_f log_118.4((S / S0 - 0.002) / 0.0034), the D2 inversion (the same operations as
    :func:`unclamped_reef_time`); NaN where S / S0 <= 0.002 (below the curve's asymptote).
    """
    fraction = area / s0
    argument = (fraction - AREA_LAW_OFFSET) / AREA_LAW_GAIN
    if argument <= 0.0:
        return math.nan
    return filling_time * math.log(argument) / _LN_BASE


@register_jitable
def eq1_area(t_since_cut, s0, filling_time, reef_time, opening, closed_end=False):
    """
    Return eq 1's area and rate ``t_since_cut`` after a cut, for an opening of ``opening`` s.

    :func:`projected_area` with the opening given: eq 1's curve from its time ``reef_time`` on,
    held after ``opening`` s (the opening to full open is t_f - t_r; a reefed stage's is
    shorter, to the time its curve reaches the next stage's size).
    """
    t = _minimum(_maximum(t_since_cut, 0.0), opening)
    power = AREA_LAW_BASE ** ((t + reef_time) / filling_time)
    area = s0 * (AREA_LAW_OFFSET + AREA_LAW_GAIN * power)
    before_open = t_since_cut <= opening if closed_end else t_since_cut < opening
    inflating = (t_since_cut >= 0.0) * before_open
    rate = inflating * (s0 * AREA_LAW_GAIN * _LN_BASE / filling_time) * power
    return area, rate


@register_jitable
def power_area(t_since_cut, start_area, end_area, filling_time, exponent, closed_end=False):
    """
    Return the power law's area and rate ``t_since_cut`` after a cut (Knacke's form).

    S = S_start + (S_end - S_start) (t / t_f)^e over 0 <= t <= t_f, then S_end held; before the
    cut S_start with rate 0. e = 2 solid cloth, 1 ribbon, 0.5 reefed extended skirt. The rate
    at t = 0 is infinite for e < 1 (the paper's momentum form does not use it).
    """
    t = _minimum(_maximum(t_since_cut, 0.0), filling_time)
    x = t / filling_time
    growth = end_area - start_area
    area = start_area + growth * x ** exponent
    before_open = t_since_cut <= filling_time if closed_end else t_since_cut < filling_time
    if not (t_since_cut >= 0.0 and before_open):
        return area, 0.0
    if x == 0.0:
        return area, (growth / filling_time if exponent == 1.0 else
                      (math.inf if exponent < 1.0 else 0.0))
    return area, growth * exponent * x ** (exponent - 1.0) / filling_time


@register_jitable
def fill_span(law, start_area, end_area, full_area, s0, filling_time):
    """
    Return ``(tau_0, duration)`` of an opening from ``start_area`` to ``end_area``.

    ``law`` 0 is eq 1: tau_0 is the time on its curve of filling time t_f at the start area
    (clamped at 0 where the curve cannot start there, D2), and the opening lasts until the
    curve reaches the end area (t_f itself when that is the full-open area, so that one stage
    is the report's t_f - t_r exactly). ``law`` > 0 is the power law of that exponent: the
    opening lasts t_f. A duration of 0: nothing to open.
    """
    if law > 0.0:
        return 0.0, filling_time
    tau = reef_tau(start_area, s0, filling_time)
    if not tau >= 0.0:
        tau = 0.0
    if end_area >= full_area:
        end = filling_time
    else:
        end = reef_tau(end_area, s0, filling_time)
        if not end >= 0.0:
            end = 0.0
    return tau, _maximum(end - tau, 0.0)


@register_jitable
def fill_area(since, law, s0, filling_time, tau, duration, start_area, end_area, closed_end):
    """Return ``(area, rate)`` of an opening (:func:`fill_span`) ``since`` s after its cut."""
    if law > 0.0:
        return power_area(since, start_area, end_area, duration, law, closed_end)
    return eq1_area(since, s0, filling_time, tau, duration, closed_end)


@register_jitable
def projected_area(t_since_cut, s0, filling_time, reef_time, closed_end=False):
    """
    Return the projected area S_p and its rate dS_p/dt at ``t_since_cut`` after the reefing cut.

    Eq 1 with S_p0 = S0 (D1) and the reefed offset t_r (D2):
    S_p = S0 [0.0020 + 0.0034 * 118.4^((min(t, t_f - t_r) + t_r) / t_f)]. Before the cut
    (``t_since_cut < 0``) the canopy holds its reefed area and the rate is 0; at the cut the
    rate is eq 1's right-hand derivative; from ``t_f - t_r`` on the canopy holds its full-open
    area. ``closed_end`` gives the left-hand rate at the full-open instant itself, for a step
    that ends there.

    :returns: ``(area, rate)`` in m^2 and m^2/s.
    """
    return eq1_area(t_since_cut, s0, filling_time, reef_time, filling_time - reef_time,
                    closed_end)


@register_jitable
def drag_area(area, drag_coefficient):
    """
    Return the canopy drag area (C_D S)_p = C_Dp S0 S_p / (0.40456 S0) for projected area S_p (D1).

    C_Dp is based on the nominal area, so the full-open drag area is C_Dp S0.
    """
    return drag_coefficient * area / FULL_OPEN_FRACTION


@register_jitable
def included_volume(r, nominal_radius, suspension_line_length, crown_ratio):
    """
    Return the canopy volume and its derivative with respect to r (eq 12 with E6, D3).

    Vol = (pi/3) [2 r^2 b + ((r^3 - r_i^3) / r_i) sqrt(f^2 - r_i^2)], b = crown_ratio r:
    an oblate hemispheroid on a conical frustum whose slant runs to the suspension-line
    confluence.

    :returns: ``(volume, dvolume_dr)`` in m^3 and m^2.
    """
    f = suspension_line_length
    denominator = nominal_radius - INLET_SLOPE * r + f
    r_i = f * r / denominator
    dri_dr = f * (nominal_radius + f) / (denominator * denominator)
    height = math.sqrt(f * f - r_i * r_i)
    cube = r * r * r - r_i * r_i * r_i
    frustum = cube / r_i * height
    volume = math.pi / 3.0 * (2.0 * crown_ratio * r * r * r + frustum)
    # d/dr of each factor of the frustum term, r_i being a function of r.
    dcube = 3.0 * r * r - 3.0 * r_i * r_i * dri_dr
    dfrustum = (dcube / r_i - cube * dri_dr / (r_i * r_i)) * height \
        - cube / r_i * r_i * dri_dr / height
    dvolume = math.pi / 3.0 * (6.0 * crown_ratio * r * r + dfrustum)
    return volume, dvolume


@register_jitable
def included_mass(area, rate, nominal_radius, suspension_line_length, crown_ratio, air_density,
                  added_mass_factor, canopy_mass_, with_rate=True):
    """
    Return the parachute's included-air mass m_ia, total mass m_p and its rate dm_p/dt.

    m_ia = rho Vol(r), r = sqrt(S_p / pi); m_p = m'_p + (1 + mu) m_ia (E5); dr/dt = dS/dt /
    (2 pi r). ``with_rate=False`` (the paper's momentum form, D6) returns a rate of 0 and
    skips dVol/dr.

    :returns: ``(m_ia, m_p, dm_p_dt)`` in kg and kg/s.
    """
    r = math.sqrt(area / math.pi)
    volume, dvolume = included_volume(r, nominal_radius, suspension_line_length, crown_ratio)
    m_ia = air_density * volume
    apparent = 1.0 + added_mass_factor
    m_p = canopy_mass_ + apparent * m_ia
    if not with_rate:
        return m_ia, m_p, 0.0
    return m_ia, m_p, apparent * air_density * dvolume * rate / (2.0 * math.pi * r)


def canopy_mass(area, rate, geometry):
    """
    Return :func:`included_mass` ``(m_ia, m_p, dm_p_dt)`` of ``geometry``'s canopy.

    ``geometry`` is any object with ``nominal_radius``, ``suspension_line_length``,
    ``crown_ratio``, ``air_density``, ``added_mass_factor`` and ``canopy_mass`` attributes (an
    :class:`~.config.AirdropConfig`).
    """
    return included_mass(area, rate, geometry.nominal_radius, geometry.suspension_line_length,
                         geometry.crown_ratio, geometry.air_density,
                         geometry.added_mass_factor, geometry.canopy_mass)


@register_jitable
def canopy_state(since, closed, s0, filling_time, reef_time, nominal_radius,
                 suspension_line_length, crown_ratio, air_density, added_mass_factor,
                 canopy_mass_, drag_coefficient, with_rate):
    """
    Return the canopy ``since`` s after the reefing cut: the chain the kernel steps with.

    :func:`projected_area` (``since < 0``: reefed; ``closed``: the left-hand rate at full
    open), :func:`included_mass` and :func:`drag_area`, for one configuration's values.

    :returns: ``(area, area_rate, m_ia, m_p, dm_p_dt, drag_area)``.
    """
    area, rate = projected_area(since, s0, filling_time, reef_time, closed)
    m_ia, m_p, m_rate = included_mass(area, rate, nominal_radius, suspension_line_length,
                                      crown_ratio, air_density, added_mass_factor, canopy_mass_,
                                      with_rate)
    return area, rate, m_ia, m_p, m_rate, drag_area(area, drag_coefficient)
