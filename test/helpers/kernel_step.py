"""
The flight kernel's own step and right-hand side, compiled for the tests that check them.

The kernel compiles :func:`~para2body_ros.physics.kernel.rk_gill` and
:func:`~para2body_ros.physics.kernel.rates` inside its entry points; these wrappers compile
the same functions on their own, so that a test can step a state it chose, with the canopy
and the wind it chose, and compare the bits with a reference. ``python_*`` run the very same
source as Python (numba's ``register_jitable`` leaves it callable as it is).
"""

import numba
import numpy as np
from para2body_ros.physics import engine, kernel, Simulator
from para2body_ros.physics import state as layout
from para2body_ros.physics.wind import hints_for, WindData

N = layout.STATE_SIZE


@numba.njit
def _step(P, kinds, starts, values, hints, y, t, h, c1, c2, c4):
    W = np.empty((layout.WORK_ROWS, N))
    out = np.empty(N)
    kernel.rk_gill(kernel.SYSTEM_DROP, P, kinds, starts, values, hints, y, t, h, c1, c2, c4, W,
                   out)
    return out


@numba.njit
def _rates(P, kinds, starts, values, hints, y, t, c):
    out = np.empty(N)
    kernel.rates(P, kinds, starts, values, hints, y, t, c[0], c[1], c[2], out)
    return out


class Drop:
    """
    A configuration's kernel parameters and a wind's kernel data.

    :param config: an :class:`~para2body_ros.physics.config.AirdropConfig`.
    :param wind: a wind model, or ``None``.
    :param atmosphere: ``None`` or a standard atmosphere.
    """

    def __init__(self, config, wind=None, atmosphere=None, until=600.0):
        self.P = engine.parameters(config, atmosphere=atmosphere)
        data = WindData()
        data.add(wind, self.P, until)
        self.data = data.arrays()

    def _hints(self):
        return hints_for(self.P)

    def step(self, y, t, h, c1, c2, c4):
        """Return the compiled kernel's step of the map state ``y`` (canopies: 3-tuples)."""
        return _step(self.P, *self.data, self._hints(), np.asarray(y, dtype=float), float(t),
                     float(h), tuple(map(float, c1)), tuple(map(float, c2)),
                     tuple(map(float, c4)))

    def python_step(self, y, t, h, c1, c2, c4):
        """Return the same step run by Python (the kernel's source, not compiled)."""
        W = np.empty((layout.WORK_ROWS, N))
        out = np.empty(N)
        kernel.rk_gill(kernel.SYSTEM_DROP, self.P, *self.data, self._hints(),
                       np.asarray(y, dtype=float), float(t), float(h), c1, c2, c4, W, out)
        return out

    def rates(self, y, t, c):
        """Return the compiled kernel's dy/dt of the map state ``y`` with canopy ``c``."""
        return _rates(self.P, *self.data, self._hints(), np.asarray(y, dtype=float), float(t),
                      tuple(map(float, c)))


def planar_to_map(y):
    """Return the kernel's state of a planar state (the report's frame, z down)."""
    return Simulator._to_kernel(y)


def map_to_planar(y):
    """Return the planar state of a kernel state."""
    return Simulator._from_kernel(np.asarray(y)).tolist()


@numba.njit
def _wind(P, kinds, starts, values, hints, z, t):
    out = np.empty((z.size, 3))
    for i in range(z.size):
        out[i] = kernel.air_velocity(P, kinds, starts, values, hints, z[i], t[i])
    return out


def wind_velocities(model, altitudes, times, until=600.0):
    """Return the compiled kernel's wind of ``model`` at each (altitude, time), shape (n, 3)."""
    data = WindData()
    row = np.zeros(layout.PARAMETER_SIZE)
    data.add(model, row, until)
    return _wind(row, *data.arrays(), hints_for(row), np.asarray(altitudes, dtype=float),
                 np.asarray(times, dtype=float))


@numba.njit
def standard_states(z):
    """Return the compiled kernel's (T, p, rho) of the standard atmosphere at each ``z`` MSL."""
    out = np.empty((z.size, 3))
    for i in range(z.size):
        out[i] = kernel.standard_state(z[i])
    return out


@numba.njit
def canopy_state(since, closed, P):
    """Return the compiled kernel's canopy (area, rate, m_ia, m_p, dm_p/dt, drag area)."""
    return kernel.canopy_values(P, since, closed, P[kernel.P_RHO])
