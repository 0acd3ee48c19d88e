"""
The compiled wrappers of :mod:`helpers.kernel_step`, cached by numba.

Not imported from here: :func:`helpers.kernel_step.load_compiled` imports a copy of this file
from a folder named by a hash of the installed physics package, this file and numba's version,
so numba's cache (which checks only the file of each cached function) is never read for another
kernel than the one installed.
"""

import numba
import numpy as np
from para2body_ros.physics import kernel
from para2body_ros.physics import state as layout

N = layout.STATE_SIZE


@numba.njit(cache=True)
def step(P, kinds, starts, values, hints, y, t, h, c1, c2, c4):
    """Return the kernel's RK-Gill step of ``y`` over ``h`` with the canopies ``c1, c2, c4``."""
    W = np.empty((layout.WORK_ROWS, N))
    out = np.empty(N)
    kernel.rk_gill(kernel.SYSTEM_DROP, P, kinds, starts, values, hints, y, t, h, c1, c2, c4, W,
                   out)
    return out


@numba.njit(cache=True)
def rates(P, kinds, starts, values, hints, y, t, c):
    """Return the kernel's dy/dt of ``y`` with the canopy ``c``."""
    out = np.empty(N)
    kernel.rates(P, kinds, starts, values, hints, y, t, c[0], c[1], c[2], out)
    return out


@numba.njit(cache=True)
def wind(P, kinds, starts, values, hints, z, t):
    """Return the kernel's air velocity at each (altitude, time), shape (n, 3)."""
    out = np.empty((z.size, 3))
    for i in range(z.size):
        out[i] = kernel.air_velocity(P, kinds, starts, values, hints, z[i], t[i])
    return out


@numba.njit(cache=True)
def standard_states(z):
    """Return the kernel's (T, p, rho) of the standard atmosphere at each ``z`` MSL."""
    out = np.empty((z.size, 3))
    for i in range(z.size):
        out[i] = kernel.standard_state(z[i])
    return out


@numba.njit(cache=True)
def canopy_state(since, closed, P):
    """Return the kernel's canopy (area, rate, m_ia, m_p, dm_p/dt, drag area)."""
    return kernel.canopy_values(P, since, closed, P[kernel.P_RHO])
