"""
The flight kernel's own step and right-hand side, compiled for the tests that check them.

The kernel compiles :func:`~para2body_ros.physics.kernel.rk_gill` and
:func:`~para2body_ros.physics.kernel.rates` inside its entry points; these wrappers compile
the same functions on their own, so that a test can step a state it chose, with the canopy
and the wind it chose, and compare the bits with a reference. ``python_*`` run the very same
source as Python (numba's ``register_jitable`` leaves it callable as it is).

The wrappers themselves are :mod:`helpers.kernel_jit`, compiled once and kept in numba's cache
(:func:`load_compiled`): a change of the installed kernel compiles them anew.
"""

import hashlib
import importlib.util
import os
from pathlib import Path
import shutil
import sys
import tempfile

import numba
import numpy as np
import para2body_ros.physics
from para2body_ros.physics import engine, kernel, Simulator
from para2body_ros.physics import state as layout
from para2body_ros.physics.wind import hints_for, WindData

N = layout.STATE_SIZE


def load_compiled():
    """
    Import :mod:`helpers.kernel_jit` from a folder of its own kernel, its numba cache beside it.

    numba checks a cached function against its own file only, so a cache of these wrappers in
    the test tree would be read after the kernel they inline has changed. The copy's folder is
    named by a hash of every source file of the installed physics package, of ``kernel_jit.py``
    and of numba's version, under the venv (``sys.prefix``; a temporary folder where that is not
    writable): a new kernel is a new folder, and the folders of other kernels go.
    """
    source = Path(__file__).with_name('kernel_jit.py')
    digest = hashlib.sha256(numba.__version__.encode())
    physics = Path(para2body_ros.physics.__file__).parent
    for path in [source, *sorted(physics.rglob('*.py'))]:
        digest.update(path.name.encode() + b'\0' + path.read_bytes())
    name = digest.hexdigest()[:16]
    root = Path(sys.prefix) / '.para2body_ros-test-cache'
    if not os.access(sys.prefix, os.W_OK):  # (a system Python's prefix)
        root = Path(tempfile.gettempdir()) / f'para2body_ros-test-cache-{os.getuid()}'
    folder = root / name
    copy = folder / 'kernel_jit.py'
    if not copy.exists():
        folder.mkdir(parents=True, exist_ok=True)
        part = folder / f'.kernel_jit.{os.getpid()}.tmp'
        part.write_bytes(source.read_bytes())
        try:  # never replaces a copy another process made: its cache keys on the copy's mtime
            os.link(part, copy)
        except FileExistsError:
            pass
        finally:
            part.unlink(missing_ok=True)
        for old in root.iterdir():  # the wrappers of kernels installed before (never this one)
            if old.name != name:
                shutil.rmtree(old, ignore_errors=True)
    spec = importlib.util.spec_from_file_location('p2b_test_kernel_jit', copy)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # numba's cache imports it by name on loading
    spec.loader.exec_module(module)
    return module


_jit = load_compiled()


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
        return _jit.step(self.P, *self.data, self._hints(), np.asarray(y, dtype=float),
                         float(t), float(h), tuple(map(float, c1)), tuple(map(float, c2)),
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
        return _jit.rates(self.P, *self.data, self._hints(), np.asarray(y, dtype=float),
                          float(t), tuple(map(float, c)))


def planar_to_map(y):
    """Return the kernel's state of a planar state (the report's frame, z down)."""
    return Simulator._to_kernel(y)


def map_to_planar(y):
    """Return the planar state of a kernel state."""
    return Simulator._from_kernel(np.asarray(y)).tolist()


def wind_velocities(model, altitudes, times, until=600.0):
    """Return the compiled kernel's wind of ``model`` at each (altitude, time), shape (n, 3)."""
    data = WindData()
    row = np.zeros(layout.PARAMETER_SIZE)
    data.add(model, row, until)
    return _jit.wind(row, *data.arrays(), hints_for(row), np.asarray(altitudes, dtype=float),
                     np.asarray(times, dtype=float))


standard_states = _jit.standard_states
"""The kernel's (T, p, rho) of the standard atmosphere at each altitude MSL of an array."""
canopy_state = _jit.canopy_state
"""The kernel's canopy (area, rate, m_ia, m_p, dm_p/dt, drag area) at ``(since, closed, P)``."""
