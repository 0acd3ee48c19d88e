"""A discrete 1-cosine gust (MIL-F-8785C ramp or FAR/CS 25.341 pulse), the same at every height."""

import math

from .base import finite, WindModel
from .. import kernel
from .. import state as layout
from ..errors import InvalidConfigError

GUST_SHAPES = ('ramp', 'pulse')
"""Discrete gust shapes: the MIL-F-8785C ramp to a held value, and the full 1-cosine pulse."""


class DiscreteGust(WindModel):
    """
    A discrete 1-cosine gust, the same at every altitude, starting at a chosen time.

    'ramp' (the discrete gust of MIL-F-8785C section 3.7 and MIL-HDBK-1797): v = (v_m/2) (1 -
    cos(pi tau / t_m)) for 0 <= tau <= t_m, then v_m held, with tau = t - start_s and t_m =
    d_m / V the time to build up over the gust length d_m. 'pulse' (the 1-cosine of FAR/CS
    25.341): v = (v_m/2) (1 - cos(pi tau / t_m)) for 0 <= tau <= 2 t_m, zero after: it peaks
    at t_m (the gust gradient H / V) and dies out. Before start_s the gust is zero.
    """

    steady = False

    def __init__(self, east, north, up=0.0, *, start_s, rise_s, shape='ramp'):
        """
        Define the gust.

        :param east: east component of the peak gust velocity v_m, m/s.
        :param north: north component of v_m, m/s.
        :param up: vertical component of v_m, m/s.
        :param start_s: sim time at which the gust starts, s.
        :param rise_s: time from start to peak t_m, s (> 0).
        :param shape: 'ramp' (rise, then hold) or 'pulse' (rise and fall back to zero).
        """
        self.peak = (finite('gust_east', east, 'm/s'), finite('gust_north', north, 'm/s'),
                     finite('gust_up', up, 'm/s'))
        self.start_s = finite('gust_start', start_s, 's')
        self.rise_s = finite('gust_rise', rise_s, 's')
        if self.rise_s <= 0.0:
            raise InvalidConfigError('gust_rise', self.rise_s, 's', '> 0')
        if shape not in GUST_SHAPES:
            raise InvalidConfigError('gust_shape', shape, '', "one of 'ramp', 'pulse'")
        self.shape = shape
        self.end_s = self.start_s + (2.0 * self.rise_s if shape == 'pulse' else math.inf)

    def terms(self, steady_only=False):
        """Return the gust as one gust term (none when only the steady part is asked for)."""
        if steady_only:
            return []
        return [(layout.WIND_GUST, [*self.peak, self.start_s, self.rise_s,
                                    float(self.shape == 'pulse')])]

    def factor(self, t):
        """Return v / v_m at time t (s): 0 before the start, 1 at the peak."""
        return float(kernel.gust_factor(self.terms()[0][1], 0, t))

    def __repr__(self):
        """Show the gust."""
        e, n, u = self.peak
        return (f'DiscreteGust({e!r}, {n!r}, {u!r}, start_s={self.start_s!r}, '
                f'rise_s={self.rise_s!r}, shape={self.shape!r})')
