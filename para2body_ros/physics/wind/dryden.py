"""
The Dryden model's tables and spectra (MIL-F-8785C section 3.7): scales, intensities, W20.

The intensities are the kernel's (:func:`..kernel.dryden_sigmas`), which evaluates them inside
its step; the scales, autocorrelations and spectra here set up and check the turbulence
(:mod:`.turbulence`).
"""

import math

from .. import kernel
from ..kernel import (  # noqa: F401 (the Dryden tables, in wind since before the kernel)
    HIGH_ALTITUDE_FT,
    HIGH_ALTITUDE_SCALE_FT,
    LOW_ALTITUDE_TOP_FT,
    LOWEST_SCALE_ALTITUDE_FT,
    MEDIUM_ALTITUDE_BOTTOM_FT,
    TURBULENCE_LEVELS,
)
from ..units import FT

KNOT = 1852.0 / 3600.0
"""Metres per second in one knot (exact)."""

W20_KNOTS = {'light': 15.0, 'moderate': 30.0, 'severe': 45.0}
"""Wind speed at 20 ft of each level, kt (MIL-F-8785C section 3.7, low-altitude model)."""

HIGH_ALTITUDE_SIGMA_FTPS = dict(zip(TURBULENCE_LEVELS[1:], kernel.HIGH_ALTITUDE_SIGMA_FTPS))
"""MIL-F-8785C Figure 7: rms intensity (ft/s) at :data:`HIGH_ALTITUDE_FT` of each level."""

W20_HEIGHT_M = 20.0 * FT
"""The height of the Dryden model's reference wind W20, m (20 ft)."""


def dryden_parameters(altitude_m, w20_mps, level='moderate'):
    """
    Return the Dryden (L_u, L_v, L_w) in m and (sigma_u, sigma_v, sigma_w) in m/s.

    MIL-F-8785C section 3.7 (MIL-HDBK-1797 writes the same spectra with 2 L_v and 2 L_w, and
    halves its L_v and L_w to match): below 1000 ft, with h
    in ft, L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2, sigma_w = 0.1 W20 and sigma_u =
    sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4; above 2000 ft, L = 1750 ft and sigma_u =
    sigma_v = sigma_w from Figure 7 at the level's probability of exceedance; linear in h
    between 1000 ft and 2000 ft. Heights below 10 ft use the values at 10 ft. The intensities
    are the kernel's (:func:`..kernel.dryden_sigmas`).

    :param altitude_m: height above the ground, m.
    :param w20_mps: mean wind speed at 20 ft (6.1 m), m/s.
    :param level: 'light', 'moderate' or 'severe' (selects the high-altitude intensity).
    """
    sigma_uv, sigma_w = kernel.dryden_sigmas(altitude_m, w20_mps,
                                             TURBULENCE_LEVELS.index(level))
    h = altitude_m / FT
    if not h > LOWEST_SCALE_ALTITUDE_FT:
        h = LOWEST_SCALE_ALTITUDE_FT
    L_uv_low = min(h, LOW_ALTITUDE_TOP_FT) / (0.177 + 0.000823 * min(
        h, LOW_ALTITUDE_TOP_FT)) ** 1.2 * FT
    L_w_low = min(h, LOW_ALTITUDE_TOP_FT) * FT
    L_high = HIGH_ALTITUDE_SCALE_FT * FT
    if h <= LOW_ALTITUDE_TOP_FT:
        L_uv, L_w = L_uv_low, L_w_low
    elif h >= MEDIUM_ALTITUDE_BOTTOM_FT:
        L_uv = L_w = L_high
    else:
        f = (h - LOW_ALTITUDE_TOP_FT) / (MEDIUM_ALTITUDE_BOTTOM_FT - LOW_ALTITUDE_TOP_FT)
        L_uv, L_w = L_uv_low + f * (L_high - L_uv_low), L_w_low + f * (L_high - L_w_low)
    return L_uv, L_uv, L_w, float(sigma_uv), float(sigma_uv), float(sigma_w)


def dryden_autocorrelation(kind, lag_s, time_scale_s):
    """
    Return the Dryden autocorrelation of a unit-variance gust component at a time lag.

    'longitudinal' (u): exp(-|tau|/T); 'lateral' or 'vertical' (v, w): (1 - |tau|/(2T))
    exp(-|tau|/T), with T = L / V.
    """
    x = abs(lag_s) / time_scale_s
    if kind == 'longitudinal':
        return math.exp(-x)
    return (1.0 - 0.5 * x) * math.exp(-x)


def dryden_psd(kind, omega, time_scale_s):
    """
    Return the one-sided Dryden power spectral density of a unit-variance gust component.

    MIL-F-8785C, in temporal frequency omega (rad/s) with T = L / V: longitudinal
    (2T/pi) / (1 + (T omega)^2); lateral and vertical (T/pi) (1 + 3 (T omega)^2) / (1 + (T
    omega)^2)^2. Each integrates to 1 over omega in [0, inf).
    """
    x2 = (time_scale_s * omega) ** 2
    if kind == 'longitudinal':
        return 2.0 * time_scale_s / math.pi / (1.0 + x2)
    return time_scale_s / math.pi * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2
