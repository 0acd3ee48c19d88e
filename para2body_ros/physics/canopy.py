"""
The canopy model: area law (eq 1), reefed start (D2), included air (eq 12, E6) and drag area (D1).

Every function here uses only arithmetic, ``abs`` and ``**``, so it accepts Python floats and
numpy arrays (batch runs over many cases) alike; :func:`scalar_canopy` is the chain of them for
the single-case simulator, where speed matters, with the same operations in the same order:
change both together (``test/test_physics_config.py`` compares them bit for bit).
Lengths in m, areas in m^2, times in s, masses in kg; ``r`` is the projected radius (the major
semi-axis of the oblate hemispheroid of the report's Fig. 2).
"""

import math

AREA_LAW_BASE = 118.4
"""The base of eq 1's exponential (Berndt and DeWeese)."""

AREA_LAW_OFFSET = 0.0020
AREA_LAW_GAIN = 0.0034
FULL_OPEN_FRACTION = AREA_LAW_OFFSET + AREA_LAW_GAIN * AREA_LAW_BASE
"""S_p / S0 when fully open: 0.40456, a projected diameter of 0.636 D0 (D1)."""

INLET_SLOPE = 1.32
"""The 1.32 of r_i = f r / (R - 1.32 r + f)."""

_LN_BASE = math.log(AREA_LAW_BASE)


def _minimum(a, b):
    return (a + b - abs(a - b)) * 0.5


def _maximum(a, b):
    return (a + b + abs(a - b)) * 0.5


def nominal_area(diameter):
    """Return the nominal canopy area S0 = pi D0^2 / 4, in m^2."""
    return math.pi * diameter * diameter / 4.0


def inlet_radius(r, nominal_radius, suspension_line_length):
    """Return the inlet (skirt) radius r_i = f r / (R - 1.32 r + f) for projected radius r."""
    f = suspension_line_length
    return f * r / (nominal_radius - INLET_SLOPE * r + f)


def radius_from_inlet(r_i, nominal_radius, suspension_line_length):
    """Invert :func:`inlet_radius`: r = r_i (R + f) / (f + 1.32 r_i)."""
    f = suspension_line_length
    return r_i * (nominal_radius + f) / (f + INLET_SLOPE * r_i)


def reefed_radius(reefing_line_length, diameter, suspension_line_length):
    """
    Return the projected radius of the reefed canopy (D2).

    The reefed skirt's circumference is the reefing line, so r_i = l_r / (2 pi).
    """
    r_i = reefing_line_length / (2.0 * math.pi)
    return radius_from_inlet(r_i, diameter / 2.0, suspension_line_length)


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
    opening = filling_time - reef_time
    t = _minimum(_maximum(t_since_cut, 0.0), opening)
    power = AREA_LAW_BASE ** ((t + reef_time) / filling_time)
    area = s0 * (AREA_LAW_OFFSET + AREA_LAW_GAIN * power)
    before_open = t_since_cut <= opening if closed_end else t_since_cut < opening
    inflating = (t_since_cut >= 0.0) * before_open
    rate = inflating * (s0 * AREA_LAW_GAIN * _LN_BASE / filling_time) * power
    return area, rate


def drag_area(area, drag_coefficient):
    """
    Return the canopy drag area (C_D S)_p = C_Dp S0 S_p / (0.40456 S0) for projected area S_p (D1).

    C_Dp is based on the nominal area, so the full-open drag area is C_Dp S0.
    """
    return drag_coefficient * area / FULL_OPEN_FRACTION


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
    height = (f * f - r_i * r_i) ** 0.5
    cube = r * r * r - r_i * r_i * r_i
    frustum = cube / r_i * height
    volume = math.pi / 3.0 * (2.0 * crown_ratio * r * r * r + frustum)
    # d/dr of each factor of the frustum term, r_i being a function of r.
    dcube = 3.0 * r * r - 3.0 * r_i * r_i * dri_dr
    dfrustum = (dcube / r_i - cube * dri_dr / (r_i * r_i)) * height \
        - cube / r_i * r_i * dri_dr / height
    dvolume = math.pi / 3.0 * (6.0 * crown_ratio * r * r + dfrustum)
    return volume, dvolume


def canopy_mass(area, rate, geometry):
    """
    Return the parachute's included-air mass m_ia, total mass m_p and its rate dm_p/dt.

    m_ia = rho Vol(r), r = sqrt(S_p / pi); m_p = m'_p + (1 + mu) m_ia (E5). ``geometry`` is any
    object with ``nominal_radius``, ``suspension_line_length``, ``crown_ratio``, ``air_density``,
    ``added_mass_factor`` and ``canopy_mass`` attributes (an :class:`AirdropConfig`).

    :returns: ``(m_ia, m_p, dm_p_dt)`` in kg and kg/s.
    """
    r = (area / math.pi) ** 0.5
    volume, dvolume = included_volume(
        r, geometry.nominal_radius, geometry.suspension_line_length, geometry.crown_ratio)
    m_ia = geometry.air_density * volume
    apparent = 1.0 + geometry.added_mass_factor
    # dr/dt = dS/dt / (2 pi r)
    dm_dt = apparent * geometry.air_density * dvolume * rate / (2.0 * math.pi * r)
    return m_ia, geometry.canopy_mass + apparent * m_ia, dm_dt


def scalar_canopy(config, with_mass_rate):
    """
    Return ``canopy(since, closed) -> (m_p, dm_p/dt, (C_D S)_p)`` for one configuration, on floats.

    The chain :func:`projected_area` (``since`` and ``closed`` as its ``t_since_cut`` and
    ``closed_end``), :func:`canopy_mass`, :func:`drag_area` in one function, the configuration's
    constants bound once: the single-case core calls it twice per step while the canopy
    inflates. Each value comes from the same floating-point operations in the same order as in
    those functions, so they agree bit for bit (``test/test_physics_config.py``).
    ``with_mass_rate=False`` (the paper's momentum form, D6) returns a rate of 0 and skips
    dVol/dr.

    :param config: an :class:`~.config.AirdropConfig`.
    """
    s0 = config.nominal_area
    filling_time = config.filling_time
    reef_time = config.reef_time
    opening = filling_time - reef_time
    area_rate = s0 * AREA_LAW_GAIN * _LN_BASE / filling_time
    nominal_radius = config.nominal_radius
    f = config.suspension_line_length
    crown_ratio = config.crown_ratio
    rho = config.air_density
    apparent = 1.0 + config.added_mass_factor
    canopy_mass_ = config.canopy_mass
    drag_coefficient = config.canopy_drag_coefficient
    pi = math.pi

    def state(since, closed):
        # Eq 1 (projected_area).
        t = _minimum(_maximum(since, 0.0), opening)
        power = AREA_LAW_BASE ** ((t + reef_time) / filling_time)
        area = s0 * (AREA_LAW_OFFSET + AREA_LAW_GAIN * power)
        # Included air, eq 12 (canopy_mass, included_volume).
        r = (area / pi) ** 0.5
        denominator = nominal_radius - INLET_SLOPE * r + f
        r_i = f * r / denominator
        height = (f * f - r_i * r_i) ** 0.5
        cube = r * r * r - r_i * r_i * r_i
        frustum = cube / r_i * height
        volume = pi / 3.0 * (2.0 * crown_ratio * r * r * r + frustum)
        m_p = canopy_mass_ + apparent * (rho * volume)
        drag = drag_coefficient * area / FULL_OPEN_FRACTION
        if not with_mass_rate:
            return m_p, 0.0, drag
        inflating = since >= 0.0 and (since <= opening if closed else since < opening)
        rate = area_rate * power if inflating else 0.0
        dri_dr = f * (nominal_radius + f) / (denominator * denominator)
        dcube = 3.0 * r * r - 3.0 * r_i * r_i * dri_dr
        dfrustum = (dcube / r_i - cube * dri_dr / (r_i * r_i)) * height \
            - cube / r_i * r_i * dri_dr / height
        dvolume = pi / 3.0 * (6.0 * crown_ratio * r * r + dfrustum)
        return m_p, apparent * rho * dvolume * rate / (2.0 * pi * r), drag

    return state
