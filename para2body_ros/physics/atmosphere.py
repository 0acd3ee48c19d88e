"""
Air density models: the report's constant density and the US Standard Atmosphere 1976.

An atmosphere is any object with ``density(altitude_m) -> kg/m^3``, the altitude in m above the
drop-zone ground. See doc/physics.md, "Beyond the report: wind and atmosphere".
"""

import math

from . import kernel
from . import state as layout
from .errors import InvalidConfigError
from .units import RHO_REPORT

# US Standard Atmosphere 1976 (NOAA-S/T 76-1562): the constants and layers are the kernel's.
G0, R_STAR, M0, R_EARTH, P0, T0 = (kernel.G0, kernel.R_STAR, kernel.M0, kernel.R_EARTH,
                                   kernel.P0, kernel.T0)
H_TOP, Z_BOTTOM, Z_TOP = kernel.H_TOP, kernel.Z_BOTTOM, kernel.Z_TOP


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

    kernel_kind = layout.ATMOSPHERE_STANDARD
    """The kernel's atmosphere code (:mod:`.state`); the elevation is its parameter."""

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
        return tuple(float(v) for v in kernel.standard_state(z))

    def density(self, altitude_m):
        """Return the density, kg/m^3, at an altitude above the drop-zone ground, m."""
        return self.state(altitude_m)[2]

    def temperature(self, altitude_m):
        """Return the temperature, K, at an altitude above the drop-zone ground, m."""
        return self.state(altitude_m)[0]

    def pressure(self, altitude_m):
        """Return the pressure, Pa, at an altitude above the drop-zone ground, m."""
        return self.state(altitude_m)[1]

    def __repr__(self):
        """Show the drop-zone elevation."""
        return f'StandardAtmosphere(elevation_m={self.elevation_m!r})'
