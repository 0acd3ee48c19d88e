"""
The wind model: evaluation through the kernel, the sum of models, still and constant air.

A wind model gives ``velocity(altitude_m, t) -> (east, north, up)``, m/s, and lists its kernel
terms (:meth:`WindModel.terms`); models add up with ``+`` (:class:`CompositeWind`).
"""

import math

import numpy as np

from .data import hints_for, WindData
from .. import kernel
from .. import state as layout
from ..errors import InvalidConfigError


def finite(field, value, unit):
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
    Base of the wind models: evaluation, composition with ``+`` and the steady flag.

    ``steady`` is True when the velocity does not depend on time; then ``mean_velocity`` is the
    velocity itself. Subclasses implement :meth:`terms`.
    """

    steady = True
    _cached = None

    def terms(self, steady_only=False):
        """
        Return the model's kernel terms: ``[(kind, [floats])]`` (a gust history's: + model).

        :param steady_only: only the time-averaged part (no gusts, no turbulence).
        """
        raise NotImplementedError

    def _data(self, t, steady_only):
        """Return this model's kernel data as ``velocity`` evaluates it, covering time ``t``."""
        cached = self._cached or {}
        entry = cached.get(steady_only)
        if entry is None or t > entry[0]:
            until = max(2.0 * t, 60.0) if math.isfinite(t) else 60.0
            if self.steady or steady_only:
                until = math.inf
            data = WindData()
            row = np.zeros(layout.PARAMETER_SIZE)
            data.add(self, row, 0.0 if until == math.inf else until, steady_only)
            entry = (until, (row, *data.arrays(), hints_for(row)))
            cached[steady_only] = entry
            self._cached = cached
        return entry[1]

    def velocity(self, altitude_m, t):
        """Return the air velocity: (east, north, up), m/s, at altitude_m (m) and time t (s)."""
        return tuple(float(v) for v in kernel.air_velocity(*self._data(t, False),
                                                           float(altitude_m), float(t)))

    def mean_velocity(self, altitude_m):
        """Return the time-averaged air velocity: (east, north, up), m/s, at altitude_m (m)."""
        return tuple(float(v) for v in kernel.air_velocity(*self._data(0.0, True),
                                                           float(altitude_m), 0.0))

    def __add__(self, other):
        """Sum two wind models."""
        if not isinstance(other, WindModel):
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
        self.east = finite('wind_east', east, 'm/s')
        self.north = finite('wind_north', north, 'm/s')
        self.up = finite('wind_up', up, 'm/s')
        self._v = (self.east, self.north, self.up)

    def terms(self, steady_only=False):
        """Return one constant term (none for still air)."""
        if self._v == (0.0, 0.0, 0.0):
            return []
        return [(layout.WIND_CONSTANT, list(self._v))]

    def velocity(self, altitude_m, t):
        """Return the constant velocity: (east, north, up), m/s."""
        return self._v

    def mean_velocity(self, altitude_m):
        """Return the constant velocity: (east, north, up), m/s."""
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

        :param parts: wind models of this module.
        """
        flat = []
        for part in parts:
            if isinstance(part, CompositeWind):
                flat.extend(part.parts)
            elif isinstance(part, WindModel):
                flat.append(part)
            else:
                raise TypeError(f'not a wind model: {part!r} (accepted the models of '
                                'para2body_ros.physics.wind and their sums)')
        self.parts = tuple(flat)
        self.steady = all(getattr(p, 'steady', False) for p in self.parts)

    def terms(self, steady_only=False):
        """Return the parts' terms, in order."""
        return [term for part in self.parts for term in part.terms(steady_only)]

    def __repr__(self):
        """Show the parts."""
        return f'CompositeWind({list(self.parts)!r})'
