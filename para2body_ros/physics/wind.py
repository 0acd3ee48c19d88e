"""
Wind models: constant, altitude profile, boundary layer, Dryden turbulence, discrete gust.

A wind model is any object with ``velocity(altitude_m, t) -> (east, north, up)``: the velocity
of the air (where it moves to), m/s, in the drop zone's ENU frame (``map``), at ``altitude_m``
above the drop-zone ground and sim time ``t`` (s). Models add up with ``+``. See
doc/physics.md, "Beyond the report: wind and atmosphere".
"""

import math

from .errors import InvalidConfigError


def _finite(field, value, unit):
    """Return value as a float, or raise InvalidConfigError when it is not a finite number."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InvalidConfigError(field, value, unit, 'a finite number') from None
    if not math.isfinite(value):
        raise InvalidConfigError(field, value, unit, 'a finite number')
    return value


class WindModel:
    """
    Base of the wind models: composition with ``+`` and the steady flag.

    ``steady`` is True when the velocity does not depend on time; then ``mean_velocity`` is the
    velocity itself. Subclasses implement ``velocity(altitude_m, t)`` and
    ``mean_velocity(altitude_m)``.
    """

    steady = True

    def velocity(self, altitude_m, t):
        """Return the air velocity (east, north, up), m/s, at altitude_m (m) and time t (s)."""
        raise NotImplementedError

    def mean_velocity(self, altitude_m):
        """Return the time-averaged air velocity (east, north, up), m/s, at altitude_m (m)."""
        raise NotImplementedError

    def __add__(self, other):
        """Sum two wind models."""
        if not hasattr(other, 'velocity'):
            return NotImplemented
        return CompositeWind([self, other])

    def __radd__(self, other):
        """Let sum() start from 0."""
        if other == 0:
            return self
        return NotImplemented


class ConstantWind(WindModel):
    """The same air velocity at every altitude and time."""

    def __init__(self, east, north, up=0.0):
        """
        Hold one air velocity.

        :param east: east component, m/s (positive: the air moves east).
        :param north: north component, m/s.
        :param up: vertical component, m/s (0 for horizontal wind).
        """
        self.east = _finite('wind_east', east, 'm/s')
        self.north = _finite('wind_north', north, 'm/s')
        self.up = _finite('wind_up', up, 'm/s')
        self._v = (self.east, self.north, self.up)

    def velocity(self, altitude_m, t):
        """Return the constant velocity (east, north, up), m/s."""
        return self._v

    def mean_velocity(self, altitude_m):
        """Return the constant velocity (east, north, up), m/s."""
        return self._v

    def __repr__(self):
        """Show the components."""
        return f'ConstantWind(east={self.east!r}, north={self.north!r}, up={self.up!r})'


CALM = ConstantWind(0.0, 0.0, 0.0)
"""Still air: the report's case."""


class CompositeWind(WindModel):
    """The sum of several wind models (e.g. a profile plus turbulence plus a gust)."""

    def __init__(self, parts):
        """
        Sum the given models; nested composites are flattened.

        :param parts: wind models (objects with ``velocity`` and ``mean_velocity``).
        """
        flat = []
        for part in parts:
            if isinstance(part, CompositeWind):
                flat.extend(part.parts)
            elif hasattr(part, 'velocity'):
                flat.append(part)
            else:
                raise TypeError(f'not a wind model: {part!r}')
        self.parts = tuple(flat)
        self.steady = all(getattr(p, 'steady', False) for p in self.parts)

    def velocity(self, altitude_m, t):
        """Return the sum of the parts' velocities (east, north, up), m/s."""
        e = n = u = 0.0
        for part in self.parts:
            de, dn, du = part.velocity(altitude_m, t)
            e += de
            n += dn
            u += du
        return e, n, u

    def mean_velocity(self, altitude_m):
        """Return the sum of the parts' mean velocities (east, north, up), m/s."""
        e = n = u = 0.0
        for part in self.parts:
            de, dn, du = part.mean_velocity(altitude_m)
            e += de
            n += dn
            u += du
        return e, n, u

    def __repr__(self):
        """Show the parts."""
        return f'CompositeWind({list(self.parts)!r})'
