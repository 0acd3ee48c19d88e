"""
Dryden turbulence: seeded gust histories on a fixed time grid, the same whatever the step.

The shaping filters' exact discretisation generates unit-variance histories (u, v, w) that the
kernel interpolates and scales by the intensities of :mod:`.dryden` at the drop's height.
"""

import array
import math
import operator

import numpy as np

from .base import CALM, finite, WindModel
from .dryden import dryden_parameters, KNOT, TURBULENCE_LEVELS, W20_KNOTS
from .. import kernel
from .. import state as layout
from ..errors import InvalidConfigError
from ..kernel import jit

MAX_HISTORY_S = 1e7
"""The longest gust history generated, s (a run past it sees NaN gusts)."""


@jit
def _first_order(phi, gain, x, z, out):
    """Run x <- phi x + gain z through the noise ``z`` into ``out``; return the last x."""
    for i in range(z.shape[0]):
        x = phi * x + gain * z[i]
        out[i] = x
    return x


@jit
def _second_order(phi, phi_r, l11, l21, l22, c1, c2, x1, x2, z1, z2, out):
    """Run the two lags of :class:`_SecondOrder` through ``z1``, ``z2`` into ``out``."""
    for i in range(z1.shape[0]):
        x1, x2 = phi * x1 + l11 * z1[i], phi_r * x1 + phi * x2 + l21 * z1[i] + l22 * z2[i]
        out[i] = c1 * x1 + c2 * x2
    return x1, x2


COMPILED = (_first_order, _second_order)
"""The compiled filter loops (:func:`.engine.warm_up` compiles or loads them with the kernel)."""


class _FirstOrder:
    """Exact discretisation of the unit-variance Dryden longitudinal filter 1 / (1 + T s)."""

    def __init__(self, T, dt):
        self.phi = math.exp(-dt / T)
        self.gain = math.sqrt(1.0 - self.phi**2)
        self.noise_dims = 1

    def initial(self, z):
        """Draw the state from the stationary distribution (unit variance)."""
        return [z[0]]

    def run(self, state, z, out):
        """Advance the state through the noise rows z ((n, 1)), appending the outputs to out."""
        outputs = np.empty(z.shape[0])
        state[0] = _first_order(self.phi, self.gain, state[0], np.ascontiguousarray(z[:, 0]),
                                outputs)
        out.frombytes(outputs.tobytes())


class _SecondOrder:
    """
    Exact discretisation of the unit-variance Dryden lateral/vertical filter.

    (1 + sqrt(3) T s) / (1 + T s)^2 as two first-order lags in series, x1 = n / (1 + T s),
    x2 = x1 / (1 + T s), output y = sqrt(3) x1 + (1 - sqrt(3)) x2, driven by white noise of
    intensity T (unit output variance). Stationary covariance P = [[1/2, 1/4], [1/4, 1/4]];
    transition e^(A dt) = e^(-dt/T) [[1, 0], [dt/T, 1]]; step noise covariance P - Phi P Phi^T.
    """

    def __init__(self, T, dt):
        phi = math.exp(-dt / T)
        r = dt / T
        self.phi, self.phi_r = phi, phi * r
        # Phi P Phi^T with Phi = phi [[1, 0], [r, 1]], P = [[1/2, 1/4], [1/4, 1/4]].
        q11 = 0.5 - phi**2 * 0.5
        q21 = 0.25 - phi**2 * (0.5 * r + 0.25)
        q22 = 0.25 - phi**2 * (0.5 * r * r + 0.5 * r + 0.25)
        self.l11 = math.sqrt(q11)
        self.l21 = q21 / self.l11
        self.l22 = math.sqrt(max(q22 - self.l21**2, 0.0))
        self.noise_dims = 2

    def initial(self, z):
        """Draw the state from the stationary distribution P (Cholesky factor of P)."""
        a = math.sqrt(0.5)
        x1 = a * z[0]
        x2 = 0.5 * x1 + math.sqrt(0.125) * z[1]  # Cholesky of P: var 1/8 + 1/8, cov 1/4
        return [x1, x2]

    def run(self, state, z, out):
        """Advance the state through the noise rows z ((n, 2)), appending the outputs to out."""
        outputs = np.empty(z.shape[0])
        state[0], state[1] = _second_order(
            self.phi, self.phi_r, self.l11, self.l21, self.l22, math.sqrt(3.0),
            1.0 - math.sqrt(3.0), state[0], state[1], np.ascontiguousarray(z[:, 0]),
            np.ascontiguousarray(z[:, 1]), outputs)
        out.frombytes(outputs.tobytes())

    @staticmethod
    def output(state):
        """Return the filter output of a state."""
        return math.sqrt(3.0) * state[0] + (1.0 - math.sqrt(3.0)) * state[1]


class DrydenTurbulence(WindModel):
    """
    Dryden turbulence (MIL-F-8785C / MIL-HDBK-1797), seeded and independent of the step size.

    Three unit-variance gust histories (longitudinal u, lateral v, vertical w) are generated on
    a fixed time grid of ``sample_period_s`` with numpy's ``default_rng(seed)``, by the exact
    discretisation of the Dryden shaping filters (first order for u, second order for v and w),
    with time scales T = L / V taken at ``reference_altitude_m`` and the reference speed V; they
    are generated lazily in blocks as t grows and interpolated linearly in time, so one seed
    gives the same gusts whatever the step that queries them. At a query the unit histories are
    scaled by the intensities sigma_u, sigma_v, sigma_w of MIL-F-8785C at the query altitude;
    u is along ``axis_yaw_rad`` (ENU yaw: the standard aligns u with the mean wind), v 90 deg to
    its left, w up. Its mean is zero.
    """

    steady = False

    def __init__(self, level='moderate', seed=0, *, w20_mps=None, axis_yaw_rad=0.0,
                 reference_speed_mps=7.0, reference_altitude_m=150.0, sample_period_s=0.02,
                 block_size=2048):
        """
        Set up a turbulence field; no gust is drawn before the first query.

        :param level: 'light', 'moderate' or 'severe' (W20 = 15, 30, 45 kt and the
            high-altitude intensities at exceedance 1e-2, 1e-3, 1e-5).
        :param seed: the seed (a non-negative integer) of the gust history.
        :param w20_mps: wind speed at 20 ft, m/s, to use instead of the level's.
        :param axis_yaw_rad: ENU yaw of the longitudinal axis u (0: east), rad.
        :param reference_speed_mps: speed V through the frozen turbulence field, m/s (7: about
            the report's descent speed V_e = 22.8 fps), for the time scales T = L / V.
        :param reference_altitude_m: height at which L is taken for the time scales, m.
        :param sample_period_s: the generation grid's step, s (independent of the sim's dt).
        :param block_size: grid samples generated at a time.
        """
        if level not in W20_KNOTS:
            accepted = ', '.join(repr(v) for v in TURBULENCE_LEVELS[1:])
            raise InvalidConfigError('turbulence', level, '', f'one of {accepted}')
        try:
            whole = operator.index(seed)  # int and numpy integers, not 1.5 or '3'
        except TypeError:
            whole = -1
        if isinstance(seed, bool) or whole < 0:
            raise InvalidConfigError('turbulence_seed', seed, '', 'an integer >= 0')
        self.level = level
        self.seed = whole
        self.w20_mps = (W20_KNOTS[level] * KNOT if w20_mps is None
                        else finite('w20', w20_mps, 'm/s'))
        if self.w20_mps < 0.0:
            raise InvalidConfigError('w20', self.w20_mps, 'm/s', '>= 0')
        self.axis_yaw_rad = finite('axis_yaw', axis_yaw_rad, 'rad')
        self._cos, self._sin = math.cos(self.axis_yaw_rad), math.sin(self.axis_yaw_rad)
        self.reference_speed_mps = finite('reference_speed', reference_speed_mps, 'm/s')
        if self.reference_speed_mps <= 0.0:
            raise InvalidConfigError('reference_speed', self.reference_speed_mps, 'm/s', '> 0')
        self.reference_altitude_m = finite('reference_altitude', reference_altitude_m, 'm')
        self.sample_period_s = finite('sample_period', sample_period_s, 's')
        if not 0.0 < self.sample_period_s <= 1.0:
            raise InvalidConfigError('sample_period', self.sample_period_s, 's', 'in (0, 1]')
        if isinstance(block_size, bool) or not isinstance(block_size, int) or block_size < 1:
            raise InvalidConfigError('block_size', block_size, '', 'an integer >= 1')
        self.block_size = block_size
        L_u, L_v, L_w = dryden_parameters(self.reference_altitude_m, self.w20_mps, level)[:3]
        V = self.reference_speed_mps
        self.time_scales_s = (L_u / V, L_v / V, L_w / V)
        dt = self.sample_period_s
        self._filters = (_FirstOrder(L_u / V, dt), _SecondOrder(L_v / V, dt),
                         _SecondOrder(L_w / V, dt))
        self._rng = None
        self._states = None
        self._series = (array.array('d'), array.array('d'), array.array('d'))  # 24 B/sample
        self._history = np.empty(0)  # the series interleaved (u, v, w) as the kernel reads it
        self._inv_dt = 1.0 / dt

    def _extend(self, count):
        """Generate grid samples until there are at least count of them."""
        if self._rng is None:
            self._rng = np.random.default_rng(np.random.SeedSequence(self.seed))
            dims = [f.noise_dims for f in self._filters]
            z0 = self._rng.standard_normal(sum(dims)).tolist()
            self._states = []
            start = 0
            for f, series in zip(self._filters, self._series):
                state = f.initial(z0[start:start + f.noise_dims])
                start += f.noise_dims
                self._states.append(state)
                series.append(state[0] if f.noise_dims == 1 else _SecondOrder.output(state))
        while len(self._series[0]) < count:
            z = self._rng.standard_normal((self.block_size, 5))
            columns = (z[:, 0:1], z[:, 1:3], z[:, 3:5])
            for f, state, rows, series in zip(self._filters, self._states, columns,
                                              self._series):
                f.run(state, rows, series)

    def grid(self, count):
        """Return the first count grid samples of (u, v, w), unit variance, as numpy arrays."""
        self._extend(count)
        return tuple(np.asarray(s[:count]) for s in self._series)

    def history(self, until):
        """
        Return the gust history interleaved (u0, v0, w0, u1, ...), covering times up to ``until``.

        Generated as far as needed (the same samples whenever they are generated).
        """
        count = int(min(max(until, 0.0), MAX_HISTORY_S) * self._inv_dt) + 3
        if self._history.size < 3 * count:
            self._extend(count)
            n = len(self._series[0])
            history = np.empty(3 * n)
            for i, series in enumerate(self._series):
                history[i::3] = np.frombuffer(series, dtype=float)
            self._history = history
        return self._history

    def terms(self, steady_only=False):
        """Return the gusts as one Dryden term (none when only the steady part is asked for)."""
        if steady_only:
            return []
        return [(layout.WIND_DRYDEN, [0.0, 0.0, self._inv_dt, self.w20_mps,
                                      float(TURBULENCE_LEVELS.index(self.level)), self._cos,
                                      self._sin, 0.0], self)]

    def unit_gusts(self, t):
        """Return the unit-variance gust components (u, v, w) at time t (s), interpolated."""
        row, _, _, values, _ = self._data(t, False)
        return tuple(float(v) for v in kernel.dryden_unit(
            row, layout.PARAMETERS['dryden_term'], values, t))

    def __repr__(self):
        """Show the level and the seed."""
        return (f'DrydenTurbulence({self.level!r}, seed={self.seed!r}, '
                f'w20_mps={self.w20_mps!r})')


def make_turbulence(level, seed=0, **options):
    """Return DrydenTurbulence(level, seed, **options), or CALM for level 'none'."""
    if level == 'none':
        return CALM
    return DrydenTurbulence(level, seed, **options)
