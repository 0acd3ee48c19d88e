"""
Air density models: the report's constant density and the US Standard Atmosphere 1976.

An atmosphere is any object with ``density(altitude_m) -> kg/m^3``, the altitude in m above the
drop-zone ground. See doc/physics.md, "Beyond the report: wind and atmosphere".
"""

import math

import numpy as np

from .errors import InvalidConfigError
from .units import RHO_REPORT

# US Standard Atmosphere 1976 (NOAA-S/T 76-1562), Tables 1-4: sea-level values and constants.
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

# Layers below 86 km geometric: base geopotential height H_b (m), lapse rate L_b (K/m).
_LAYERS = (
    (0.0, -0.0065),
    (11000.0, 0.0),
    (20000.0, 0.001),
    (32000.0, 0.0028),
    (47000.0, 0.0),
    (51000.0, -0.0028),
    (71000.0, -0.002),
)
H_TOP = 84852.0
"""Top of the model, geopotential m (86 km geometric)."""
Z_BOTTOM = -5000.0
"""Bottom of the tabulated standard, geometric m."""
Z_TOP = R_EARTH * H_TOP / (R_EARTH - H_TOP)
"""Top of the model, geometric m (86 km)."""

_GMR = G0 * M0 / R_STAR  # K/m: the hydrostatic constant g0 M0 / R*


def _base_values():
    """Compute base temperature and pressure of each layer from the sea-level values."""
    bases = []
    T, p = T0, P0
    for i, (H_b, L_b) in enumerate(_LAYERS):
        bases.append((H_b, L_b, T, p))
        H_next = _LAYERS[i + 1][0] if i + 1 < len(_LAYERS) else H_TOP
        T, p = _layer_state(H_next - H_b, L_b, T, p)
    return tuple(bases)


def _layer_state(dH, L_b, T_b, p_b):
    """Return (T, p) at dH geopotential metres above a layer base (hydrostatic, ideal gas)."""
    if L_b == 0.0:
        return T_b, p_b * math.exp(-_GMR * dH / T_b)
    T = T_b + L_b * dH
    return T, p_b * (T_b / T) ** (_GMR / L_b)


_BASES = _base_values()


def geopotential_height(z_m):
    """Return the geopotential height H = r0 z / (r0 + z), in m, of the geometric height z."""
    return R_EARTH * z_m / (R_EARTH + z_m)


class ConstantDensity:
    """The report's atmosphere: one density at every altitude (Table I's default)."""

    uniform = True

    def __init__(self, rho=RHO_REPORT):
        """
        Hold a constant density.

        :param rho: air density, kg/m^3 (default: the report's 0.002377 slug/ft^3).
        """
        rho = float(rho)
        if not (math.isfinite(rho) and 0.0 < rho <= 10.0):
            raise InvalidConfigError('air_density', rho, 'kg/m^3', 'in (0, 10]')
        self.rho = rho

    def density(self, altitude_m):
        """Return the density, kg/m^3, whatever the altitude."""
        return self.rho

    def density_array(self, altitude_m):
        """Return the density at many altitudes (an array of the same shape), kg/m^3."""
        return np.full(np.shape(altitude_m), self.rho)

    def __repr__(self):
        """Show the density."""
        return f'ConstantDensity(rho={self.rho!r})'


class StandardAtmosphere:
    """
    US Standard Atmosphere 1976 from -5 km to 86 km geometric height above mean sea level.

    Temperature is piecewise linear in geopotential height, pressure follows from hydrostatic
    balance in each layer and density from the ideal gas law rho = p M0 / (R* T). Altitudes are
    above the drop-zone ground, which lies ``elevation_m`` above mean sea level.
    """

    uniform = False

    def __init__(self, elevation_m=0.0):
        """
        Place the drop zone in the standard atmosphere.

        :param elevation_m: drop-zone ground elevation above mean sea level, m.
        """
        elevation_m = float(elevation_m)
        if not (math.isfinite(elevation_m) and Z_BOTTOM <= elevation_m < Z_TOP):
            raise InvalidConfigError('drop_zone_elevation', elevation_m, 'm',
                                     f'in [{Z_BOTTOM:.0f}, {Z_TOP:.0f})')
        self.elevation_m = elevation_m

    def state(self, altitude_m):
        """
        Return (temperature K, pressure Pa, density kg/m^3) at an altitude above the ground.

        :raises InvalidConfigError: when the point lies outside the standard's -5 km to 86 km
            (a NaN altitude gives NaN values).
        """
        z = self.elevation_m + altitude_m
        if z != z:  # NaN: NaN out, which the simulator reports as a bad state
            return math.nan, math.nan, math.nan
        if not (Z_BOTTOM <= z <= Z_TOP):
            raise InvalidConfigError('altitude above mean sea level', z, 'm',
                                     f'in [{Z_BOTTOM:.0f}, {Z_TOP:.0f}] (US Standard '
                                     'Atmosphere 1976)')
        H = R_EARTH * z / (R_EARTH + z)
        if H < 11000.0:  # the troposphere: where drops fly
            T = T0 - 0.0065 * H
            p = P0 * (T / T0) ** (_GMR / 0.0065)
        else:
            i = len(_BASES) - 1
            while _BASES[i][0] > H:
                i -= 1
            H_b, L_b, T_b, p_b = _BASES[i]
            T, p = _layer_state(H - H_b, L_b, T_b, p_b)
        return T, p, p * M0 / (R_STAR * T)

    def density(self, altitude_m):
        """Return the density, kg/m^3, at an altitude above the drop-zone ground, m."""
        return self.state(altitude_m)[2]

    def state_array(self, altitude_m):
        """Return (temperature K, pressure Pa, density kg/m^3) arrays at many altitudes, m."""
        z = self.elevation_m + np.asarray(altitude_m, dtype=float)
        outside = (z < Z_BOTTOM) | (z > Z_TOP)
        if np.any(outside):
            bad = float(z[outside].flat[0])
            raise InvalidConfigError('altitude above mean sea level', bad, 'm',
                                     f'in [{Z_BOTTOM:.0f}, {Z_TOP:.0f}] (US Standard '
                                     'Atmosphere 1976)')
        H = R_EARTH * z / (R_EARTH + z)
        bases = np.array([b[0] for b in _BASES])
        i = np.clip(np.searchsorted(bases, H, side='right') - 1, 0, len(_BASES) - 1)
        H_b, L_b, T_b, p_b = (np.array([b[j] for b in _BASES])[i] for j in range(4))
        dH = H - H_b
        T = T_b + L_b * dH
        flat = L_b == 0.0
        with np.errstate(divide='ignore', invalid='ignore'):
            p = np.where(flat, p_b * np.exp(-_GMR * dH / T_b),
                         p_b * (T_b / T) ** (_GMR / np.where(flat, 1.0, L_b)))
        return T, p, p * M0 / (R_STAR * T)

    def density_array(self, altitude_m):
        """Return the density at many altitudes (an array of the same shape), kg/m^3."""
        return self.state_array(altitude_m)[2]

    def temperature(self, altitude_m):
        """Return the temperature, K, at an altitude above the drop-zone ground, m."""
        return self.state(altitude_m)[0]

    def pressure(self, altitude_m):
        """Return the pressure, Pa, at an altitude above the drop-zone ground, m."""
        return self.state(altitude_m)[1]

    def __repr__(self):
        """Show the drop-zone elevation."""
        return f'StandardAtmosphere(elevation_m={self.elevation_m!r})'
