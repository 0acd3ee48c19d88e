"""
Many configurations at once: the single-case core's stepping, vectorised over cases with numpy.

:func:`run` integrates a list of :class:`~.config.AirdropConfig` together, each released and cut
at t = 0 as in the report, each to its own end: equilibrium (D7), a ``t_end``, or a failure. It
repeats exactly what :meth:`.simulator.Simulator.run` does for one case, with every per-case
number an element of a numpy array:

- the same Runge-Kutta-Gill step (:func:`.integrator.rk_gill_step`, here on one ``(8, M)``
  component, with an array of step lengths) on the same right-hand side
  (:func:`fused_derivatives` is :func:`.dynamics.derivatives` with the two bodies done together,
  bit for bit the same; the canopy comes from :mod:`.canopy`, precomputed for blocks of steps);
- the same full-open breakpoint: a case whose full-open time ``t_f - t_r`` falls inside the step
  takes two substeps, to and from the breakpoint, with its own step lengths, and the substep
  that ends at full open sees eq 1's left-hand rate there; the other cases take one step;
- the same event location: equilibrium is bisected 48 times on the step's cubic Hermite
  interpolant. The bisections of all cases are done together after the run (each case's depends
  only on its own step), so they cost one vectorised loop per run;
- the same figures of merit as :func:`.summary.summarize` (altitude loss, peak tension and its
  time, the largest theta up to equilibrium, the approach class) and the state at the recorded
  step nearest a probe time.

Every operation is element-wise, so a case's results do not depend on the other cases in the
batch; ``test/test_batch.py`` shows that they equal the single-case core's to 1e-9 on all 58
Table I cases, alone or together. There is no ground in a batch run (no ``initial_altitude``).

``workers > 1`` splits the cases over forked processes (a pool started once per call; fork, so
that a worker does not start a new interpreter).
"""

from dataclasses import dataclass
import math
import multiprocessing
import os
import time
import types

import numpy as np

from . import canopy
from .dynamics import CanopyState, Constants, constants, tension
from .errors import SimulationError
from .integrator import hermite, rk_gill_step
from .simulator import Simulator
from .summary import CLASSES

BISECTIONS = 48
"""Bisections of the Hermite interpolant per located event, as in the single-case core."""

TIME_EPS = 1e-9
"""The single-case core's time tolerance for breakpoints and ``t_min``, in s."""

DEFAULT_T_END = 300.0
"""Give up on equilibrium after this many seconds unless told otherwise."""

STATUSES = ('equilibrium', 't_end', 'failed')
"""How a case ended: equilibrium reached, ``t_end`` reached without it, or a failed step."""

_EQUILIBRIUM, _T_END, _FAILED = range(3)

_GEOMETRY = ('nominal_radius', 'suspension_line_length', 'crown_ratio', 'air_density',
             'added_mass_factor', 'canopy_mass')


@dataclass
class BatchResult:
    """
    The outcome of :func:`run`, one element per configuration (SI, z down from the release).

    Equilibrium fields are NaN for a case that did not reach it; ``errors`` holds the message of
    a failed case (``None`` otherwise).
    """

    configs: list
    dt: float
    t_end: float
    t_min: float
    probe_time: float
    status: np.ndarray
    errors: list
    t_eq: np.ndarray
    state_eq: np.ndarray
    t_final: np.ndarray
    state_final: np.ndarray
    steps: np.ndarray
    peak_tension: np.ndarray
    peak_tension_time: np.ndarray
    theta_max: np.ndarray
    approach: list
    initial_tension: np.ndarray
    probe_state: np.ndarray
    probe_t: np.ndarray

    def __len__(self):
        """Return the number of cases."""
        return len(self.configs)

    @property
    def altitude_loss(self):
        """Cargo altitude loss to equilibrium, z_c at equilibrium, in m (NaN: not reached)."""
        return self.state_eq[1]

    def status_name(self, i):
        """Return the status of case ``i`` as one of :data:`STATUSES`."""
        return STATUSES[int(self.status[i])]

    @staticmethod
    def merge(parts, order, configs):
        """Concatenate chunk results ``parts`` run on ``configs[order[k]]`` into input order."""
        n = len(configs)
        position = np.empty(n, dtype=int)
        position[np.concatenate(order)] = np.arange(n)
        arrays = {}
        for name in ('status', 't_eq', 't_final', 'steps', 'peak_tension', 'peak_tension_time',
                     'theta_max', 'initial_tension', 'probe_t'):
            arrays[name] = np.concatenate([getattr(p, name) for p in parts])[position]
        for name in ('state_eq', 'state_final', 'probe_state'):
            arrays[name] = np.concatenate([getattr(p, name) for p in parts], axis=1)[:, position]
        errors = [e for p in parts for e in p.errors]
        approach = [a for p in parts for a in p.approach]
        first = parts[0]
        return BatchResult(
            configs=list(configs), dt=first.dt, t_end=first.t_end, t_min=first.t_min,
            probe_time=first.probe_time, errors=[errors[k] for k in position],
            approach=[approach[k] for k in position], **arrays)


def step_count(t_end, dt):
    """Return the number of steps the single-case core takes to reach ``t_end`` from 0."""
    remaining = t_end / dt
    if not math.isfinite(remaining):
        raise ValueError(f't_end = {t_end!r} s is out of range: accepted (0, inf) s')
    whole = round(remaining)
    return whole if abs(remaining - whole) < 1e-6 else math.ceil(remaining)


def run(configs, dt, *, t_end=DEFAULT_T_END, t_min=None, probe_time=None, workers=1,
        progress=None):
    """
    Run every configuration of ``configs`` to equilibrium (or ``t_end``) with step ``dt``.

    :param configs: a sequence of :class:`~.config.AirdropConfig`.
    :param dt: the fixed step, in s, for every case.
    :param t_end: the latest time, in s (as :meth:`.simulator.Simulator.run`).
    :param t_min: do not stop a case on equilibrium before this time, in s.
    :param probe_time: also keep the state at the recorded step nearest this time, in s.
    :param workers: processes to use (``0``: one per CPU).
    :param progress: ``progress(done, total)``, called now and then with finished case counts.
    :returns: a :class:`BatchResult`.
    """
    configs = list(configs)
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f'dt = {dt!r} s is out of range: accepted (0, inf) s')
    n_steps = step_count(t_end, dt)
    if not configs:
        raise ValueError('no configurations to run')
    workers = (os.cpu_count() or 1) if workers == 0 else int(workers)
    workers = max(1, min(workers, len(configs)))
    args = (dt, t_end, n_steps, t_min, probe_time)
    if workers == 1:
        return _Chunk(configs, *args).run(progress, len(configs))
    # Interleave the cases over the chunks so that each gets a mix of short and long runs.
    n_chunks = workers
    order = [np.arange(k, len(configs), n_chunks) for k in range(n_chunks)]
    global _SHARED
    context = multiprocessing.get_context('fork')
    counter = context.Value('q', 0)
    _SHARED = (configs, args, counter)
    try:
        with context.Pool(workers) as pool:
            pending = pool.map_async(_run_shared, order)
            while not pending.ready():
                pending.wait(0.2)
                if progress:
                    progress(min(counter.value, len(configs)), len(configs))
            parts = pending.get()
    finally:
        _SHARED = None
    if progress:
        progress(len(configs), len(configs))
    return BatchResult.merge(parts, order, configs)


_SHARED = None
"""What forked workers inherit: the configurations, the run arguments and a done counter."""


def _run_shared(index):
    configs, args, counter = _SHARED
    reported = [0]

    def progress(done, total):
        with counter.get_lock():
            counter.value += done - reported[0]
        reported[0] = done
    return _Chunk([configs[i] for i in index], *args).run(progress, len(index))


def _stack(configs, getter):
    return np.array([getter(c) for c in configs], dtype=float)


def stage_arrays(c, state):
    """
    Return the per-stage inputs of :func:`fused_derivatives` from constants and a canopy state.

    :returns: ``(mass, drag_coefficient, mass_rate)``: the masses ``[m_c, m_p]`` and the drag
        factors ``[(rho/2) C_Dc S_c, (rho/2) (C_D S)_p]``, each shaped ``(2, M)``, and the
        parachute's dm_p/dt term (``None`` when it is zero everywhere: the paper's form).
    """
    shape = np.broadcast_shapes(np.shape(c.cargo_mass), np.shape(state.mass),
                                np.shape(state.drag_area))
    mass = np.stack(np.broadcast_arrays(c.cargo_mass, state.mass))
    drag = np.stack(np.broadcast_arrays(c.cargo_drag, c.half_rho * state.drag_area))
    rate = state.mass_rate
    rate = None if not np.any(rate) else np.broadcast_to(rate, shape).copy()
    return mass, drag, rate


def fused_derivatives(y, c, stage):
    """
    Return :func:`.dynamics.derivatives` of an ``(8, M)`` state, in about half the numpy calls.

    The cargo and the parachute are done together on ``(2, M)`` and ``(2, 2, M)`` arrays, every
    element with the same floating-point operations in the same order as
    :func:`.dynamics.derivatives`, so the two agree bit for bit (``test/test_batch.py`` checks
    it). ``stage`` is :func:`stage_arrays`.
    """
    mass, coefficient, rate = stage
    body = y.reshape(2, 4, -1)
    d = body[0, 0:2] - body[1, 0:2]
    dd = d * d
    distance = (dd[0] + dd[1]) ** 0.5
    force = tension(distance, c.line_stiffness, c.line_length) / distance
    velocity = body[:, 2:4]
    vv = velocity * velocity
    drag = coefficient * (vv[:, 0] + vv[:, 1]) ** 0.5
    if rate is not None:
        drag[1] += rate
    pull = force * d
    net = (-drag)[:, None, :] * velocity
    net[0] -= pull
    net[1] += pull
    net[1, 1] += c.canopy_weight
    out = np.empty_like(body)
    out[:, 0:2] = velocity
    np.divide(net, mass[:, None, :], out=out[:, 2:4])
    out[0, 3] += c.gravity
    return out.reshape(y.shape)


_STAGES = (0, 1, 1, 2)
"""The stage time of each right-hand-side call of :func:`.integrator.rk_gill_step`:
t, t + h/2 (twice), t + h."""

_BLOCK_ELEMENTS = 200_000
"""About how many canopy values to precompute at once (cases times steps times 3 stages)."""


class _Chunk:
    """The arrays of one batch run over ``M`` cases, compacted as cases finish."""

    def __init__(self, configs, dt, t_end, n_steps, t_min, probe_time, cut_times=None):
        self.configs = configs
        self.dt = dt
        self.t_end = t_end
        self.n_steps = n_steps
        self.t_min = t_min
        self.probe_time = probe_time
        n = len(configs)
        sims = [Simulator(c) for c in configs]
        self.y = np.array([s.state for s in sims], dtype=float).T.copy()
        self.c = Constants(*(np.array(v, dtype=float)
                             for v in zip(*(constants(c) for c in configs))))
        p = {name: _stack(configs, lambda c, name=name: getattr(c, name))
             for name in _GEOMETRY}
        p.update({
            's0': _stack(configs, lambda c: c.nominal_area),
            'filling_time': _stack(configs, lambda c: c.filling_time),
            'reef_time': _stack(configs, lambda c: c.reef_time),
            'opening': _stack(configs, lambda c: c.opening_duration),
            # The reefing cut of each case (t = 0 as in the report unless given), on a step
            # boundary, and the full-open breakpoint after it.
            'cut': (np.zeros(n) if cut_times is None
                    else np.array(cut_times, dtype=float).reshape(n)),
            'drag_coefficient': _stack(configs, lambda c: c.canopy_drag_coefficient),
            'conservative': np.array([c.momentum_form == 'conservative' for c in configs]),
            'v_eq': _stack(configs, lambda c: c.equilibrium_speed_factor
                           * c.equilibrium_test_speed),
            'band': _stack(configs, lambda c: c.equilibrium_band),
            'limit2': np.array([s.divergence_speed for s in sims], dtype=float) ** 2,
        })
        p['open_at'] = p['cut'] + p['opening']
        self.p = p
        # The canopy fully open: the same formulas at t - t_cut = t_f - t_r.
        with np.errstate(all='ignore'):
            _, _, m_p, dm, drag = self._canopy_formula(p['opening'], None)
        p['open_mass'] = m_p
        p['open_rate'] = dm
        p['open_drag_area'] = drag
        self.index = np.arange(n)
        self.opened = np.zeros(n, dtype=bool)
        self.eq_found = np.zeros(n, dtype=bool)
        self.live = np.ones(n, dtype=bool)
        self.block = None
        self.all_open = False
        self.settled = False
        self._open = None
        dx = self.y[0] - self.y[4]
        dz = self.y[1] - self.y[5]
        theta = np.arctan2(dz, dx)
        self.stats = {
            'peak': tension(np.hypot(dx, dz), self.c.line_stiffness, self.c.line_length),
            'peak_t': np.zeros(n), 'theta_max': theta,
            'passed_far': theta > 0.5 * math.pi + p['band'],
            'oscillating': np.zeros(n, dtype=bool),
        }
        nan = np.full(n, math.nan)
        self.out = {
            'status': np.full(n, _T_END, dtype=int), 't_final': nan.copy(),
            'state_final': np.full((8, n), math.nan), 'steps': np.zeros(n, dtype=int),
            'peak_tension': nan.copy(), 'peak_tension_time': nan.copy(),
            'theta_max': nan.copy(), 'passed_far': np.zeros(n, dtype=bool),
            'oscillating': np.zeros(n, dtype=bool), 't_eq': nan.copy(),
            'state_eq': np.full((8, n), math.nan),
            'initial_tension': np.array([
                tension(math.hypot(s.state[0] - s.state[4], s.state[1] - s.state[5]),
                        c.line_stiffness, c.line_length) for s, c in zip(sims, configs)]),
            'probe_state': np.full((8, n), math.nan), 'probe_t': nan.copy(),
        }
        self.errors = [None] * n
        self.pending = []
        self.probe_step = None
        if probe_time is not None:
            self.probe_step = self._nearest_step(probe_time)
            if self.probe_step == 0:
                self.out['probe_state'][:] = self.y
                self.out['probe_t'][:] = 0.0

    def _nearest_step(self, t):
        # As Trajectory.index: the first recorded time nearest t (times are 0.0 + n dt).
        n = min(max(int(math.floor(t / self.dt)), 0), self.n_steps)
        candidates = [k for k in (n - 1, n, n + 1, n + 2) if 0 <= k <= self.n_steps]
        return min(candidates, key=lambda k: (abs((0.0 + k * self.dt) - t), k))

    # The canopy.

    def _canopy_formula(self, since, sel, closed=False):
        """
        Return (area, rate, m_p, mass rate, drag area) at ``since`` after the cut.

        ``closed``: the left-hand rate at the full-open instant (a substep that ends there).
        """
        p = self.p
        if sel is None:
            def pick(a):
                return a
        else:
            def pick(a):
                return a[sel]
        # From full open on, exactly the opening duration, as the single-case core has it: eq 1's
        # clamp min(t, t_f - t_r) is done with arithmetic and can miss it by an ulp, and a case
        # would then see another canopy inside a precomputed block (whose length depends on the
        # other cases of the chunk) than from the full-open constants.
        opening = pick(p['opening'])
        since = np.where(since >= opening, opening, since)
        area, rate = canopy.projected_area(since, pick(p['s0']), pick(p['filling_time']),
                                           pick(p['reef_time']), closed)
        geometry = types.SimpleNamespace(**{k: pick(p[k]) for k in _GEOMETRY})
        _, m_p, dm = canopy.canopy_mass(area, rate, geometry)
        drag = canopy.drag_area(area, pick(p['drag_coefficient']))
        # The paper's momentum form has no dm_p/dt term (D6).
        dm = np.where(pick(p['conservative']), dm, 0.0)
        return area, rate, m_p, dm, drag

    def _canopy_at(self, t, sel, closed=False):
        """Return the canopy of rows ``sel`` at time(s) ``t``, as the single-case core has it."""
        since = t - (self.p['cut'] if sel is None else self.p['cut'][sel])
        _, _, m_p, dm, drag = self._canopy_formula(since, sel, closed)
        return CanopyState(m_p, dm, drag)

    def _make_block(self, n, t0):
        """Precompute the canopy of the cases still inflating at the stage times of some steps."""
        cols = np.flatnonzero((self.p['open_at'] > t0) & self.live)
        size = max(8, min(256, _BLOCK_ELEMENTS // (3 * max(cols.size, 1))))
        k = np.arange(n, min(n + size, self.n_steps))
        t0 = 0.0 + k * self.dt
        t1 = 0.0 + (k + 1) * self.dt
        h = t1 - t0
        times = np.stack([t0, t0 + 0.5 * h, t0 + h])
        _, _, m_p, dm, drag = self._canopy_formula(times[:, :, None] - self.p['cut'][cols], cols)
        p = self.p
        shape = (3, k.size, self.index.size)
        full = []
        for open_value, value in ((p['open_mass'], m_p), (p['open_rate'], dm),
                                  (p['open_drag_area'], drag)):
            array = np.broadcast_to(open_value, shape).copy()
            array[:, :, cols] = value
            full.append(array)
        mass, coefficient, rate = stage_arrays(self.c, CanopyState(*full))
        # stage_arrays stacks along the first axis: move the body axis next to the cases.
        self.block = {'start': n, 'stop': n + k.size,
                      'mass': np.moveaxis(mass, 0, -2), 'coefficient':
                      np.moveaxis(coefficient, 0, -2), 'rate': rate}

    def _open_stage(self):
        if self._open is None:
            p = self.p
            self._open = stage_arrays(self.c, CanopyState(
                p['open_mass'], p['open_rate'], p['open_drag_area']))
        return self._open

    def _stage_canopy(self, n, t0):
        """
        Return the three stage inputs of step ``n`` for every row, without the breakpoint.

        A case whose full-open time is at or before ``t0`` has the constant full-open canopy at
        every stage time; the others come from a block precomputed with eq 1.
        """
        if self.settled:
            stage = self._open_stage()
            return [stage, stage, stage]
        block = self.block
        if block is None or not block['start'] <= n < block['stop']:
            self._make_block(n, t0)
            block = self.block
        j = n - block['start']
        rate = block['rate']
        return [(block['mass'][s, j], block['coefficient'][s, j],
                 None if rate is None else rate[s, j]) for s in range(3)]

    # Steps.

    def _rhs_rows(self, t, y, sel):
        c = Constants(*(v[sel] for v in self.c))
        return fused_derivatives(y, c, stage_arrays(c, self._canopy_at(t, sel)))

    def _override(self, stage, rows, t, c_rows):
        """Return ``stage`` with columns ``rows`` replaced by their closing canopy at ``t``."""
        mass, coefficient, rate = stage
        mine = stage_arrays(c_rows, self._canopy_at(t, rows, closed=True))
        mass = mass.copy()
        coefficient = coefficient.copy()
        mass[:, rows] = mine[0]
        coefficient[:, rows] = mine[1]
        if rate is not None or mine[2] is not None:
            rate = np.zeros(self.index.size) if rate is None else rate.copy()
            rate[rows] = 0.0 if mine[2] is None else mine[2]
        return mass, coefficient, rate

    def _step(self, n, t0, t1):
        p = self.p
        bp = p['open_at']
        any_split = any_closing = False
        if not self.all_open:
            pending_open = ~self.opened & self.live
            # The substep that ends at full open sees eq 1's left-hand rate there ("closing").
            closing = pending_open & (bp <= t1 + TIME_EPS)
            any_closing = closing.any()
            if any_closing:
                split = closing & (t0 + TIME_EPS < bp) & (bp < t1 - TIME_EPS)
                any_split = split.any()
        stages = self._stage_canopy(n, t0)
        if any_split:
            t_mid = np.where(split, bp, t1)
            h = t_mid - t0
        else:
            t_mid = t1
            h = t1 - t0
        if any_closing:
            rows = np.flatnonzero(closing)
            h_rows = np.broadcast_to(h, closing.shape)[rows]
            own = (t0, t0 + 0.5 * h_rows, t0 + h_rows)
            c_rows = Constants(*(v[rows] for v in self.c))
            stages = [self._override(stages[s], rows, own[s], c_rows) for s in range(3)]
        calls = iter(_STAGES)
        c = self.c
        y0 = self.y
        (y1,), (f0,) = rk_gill_step(
            lambda t, s: [fused_derivatives(s[0], c, stages[next(calls)])], t0, [y0], h)
        theta, dx, dz = self._check(n, t0, t_mid, y0, f0, y1, h, None, t1)
        self.y = y1
        if any_split:
            rows = np.flatnonzero(split & self.live)
            if rows.size:
                t_b = bp[rows]
                h2 = t1 - t_b
                y0 = y1[:, rows]
                (y2,), (f0,) = rk_gill_step(
                    lambda t, s: [self._rhs_rows(t, s[0], rows)], t_b, [y0], h2)
                self._check(n, t_b, t1, y0, f0, y2, h2, rows, t1)
                self.y[:, rows] = y2
            y = self.y
            dx = y[0] - y[4]
            dz = y[1] - y[5]
            theta = np.arctan2(dz, dx)
        if any_closing:
            self.opened |= closing
            self.all_open = bool((self.opened | ~self.live).all())
        if not self.settled:
            self.settled = bool(((bp <= t1) | ~self.live).all())
        return theta, dx, dz

    def _check(self, n, t_sub, t_sub_end, y0, f0, y1, h, sel, t1):
        """Fail diverging cases and queue those that reach equilibrium in this substep."""
        p = self.p
        rows = slice(None) if sel is None else sel
        speed2_c = y1[2] * y1[2] + y1[3] * y1[3]
        speed2_p = y1[6] * y1[6] + y1[7] * y1[7]
        live = self.live[rows]
        too_fast = np.maximum(speed2_c, speed2_p) > p['limit2'][rows]
        bad = (~np.isfinite(y1).all(axis=0) | too_fast) & live
        if bad.any():
            where = np.flatnonzero(bad)
            for k in where:
                row = k if sel is None else sel[k]
                state = y1[:, k]
                if not np.isfinite(state).all():
                    reason = 'non-finite state after the step'
                else:
                    reason = (f'diverging state (a body faster than '
                              f"{math.sqrt(p['limit2'][row]):.6g} m/s) after the step")
                t_fail = float(np.broadcast_to(t_sub, bad.shape)[k])
                self.live[row] = False
                i = self.index[row]
                self.out['status'][i] = _FAILED
                self.errors[i] = str(SimulationError(reason, t_fail, state))
            live = live & ~bad
        dx = y1[0] - y1[4]
        dz = y1[1] - y1[5]
        theta = np.arctan2(dz, dx)
        candidate = live & ~self.eq_found[rows] & (p['cut'][rows] <= t_sub) \
            & (np.abs(theta - 0.5 * math.pi) < p['band'][rows]) \
            & (speed2_c ** 0.5 < p['v_eq'][rows])
        if candidate.any():
            k = np.flatnonzero(candidate)
            which = k if sel is None else sel[k]
            t_end = np.broadcast_to(t_sub_end, candidate.shape)[k]
            y_new = y1[:, k]
            f1 = self._rhs_rows(t_end, y_new, which)
            self.eq_found[which] = True
            self.pending.append({
                'index': self.index[which], 'rows': which,
                't0': np.broadcast_to(t_sub, candidate.shape)[k],
                'h': np.broadcast_to(h, candidate.shape)[k], 'y0': y0[:, k], 'f0': f0[:, k],
                'y1': y_new, 'f1': f1, 't_step_end': np.full(k.size, t1)})
        return theta, dx, dz

    def _record(self, n, t1, theta, dx, dz):
        """Update the run statistics with the step-end sample."""
        s = self.stats
        force = tension(np.hypot(dx, dz), self.c.line_stiffness, self.c.line_length)
        higher = force > s['peak']
        s['peak'] = np.where(higher, force, s['peak'])
        s['peak_t'] = np.where(higher, t1, s['peak_t'])
        # theta statistics run to equilibrium; the equilibrium step's sample is settled later.
        counting = ~self.eq_found
        band = self.p['band']
        s['oscillating'] |= counting & s['passed_far'] & (theta < 0.5 * math.pi - band)
        s['passed_far'] |= counting & (theta > 0.5 * math.pi + band)
        s['theta_max'] = np.where(counting & (theta > s['theta_max']), theta, s['theta_max'])
        for entry in reversed(self.pending):
            if 'theta_end' in entry:
                break
            entry['theta_end'] = theta[entry['rows']]
        if n == self.probe_step:
            live = self.live
            self.out['probe_state'][:, self.index[live]] = self.y[:, live]
            self.out['probe_t'][self.index[live]] = t1

    def run(self, progress, total):
        """Step every case to its end and return the :class:`BatchResult` of this chunk."""
        dt = self.dt
        last_report = time.monotonic()
        with np.errstate(all='ignore'):
            for n in range(self.n_steps):
                t0 = 0.0 + n * dt
                t1 = 0.0 + (n + 1) * dt
                theta, dx, dz = self._step(n, t0, t1)
                self._record(n + 1, t1, theta, dx, dz)
                if n + 1 == self.n_steps:
                    finished = self.live.copy()
                elif self.t_min is None or t1 >= self.t_min - TIME_EPS:
                    finished = self.live & self.eq_found
                else:
                    finished = None
                if finished is not None and finished.any():
                    self._retire(finished, n + 1, t1)
                if (~self.live).sum() * 8 >= self.live.size or self.live.size <= 64:
                    self._compact()
                if progress and time.monotonic() - last_report > 0.1:
                    progress(total - int(self.live.sum()), total)
                    last_report = time.monotonic()
                if not self.live.any():
                    break
            self._locate()
        if progress:
            progress(total, total)
        return self._result()

    def _retire(self, finished, steps, t1):
        rows = np.flatnonzero(finished)
        index = self.index[rows]
        out = self.out
        out['status'][index] = np.where(self.eq_found[rows], _EQUILIBRIUM, _T_END)
        out['t_final'][index] = t1
        out['state_final'][:, index] = self.y[:, rows]
        out['steps'][index] = steps
        out['peak_tension'][index] = self.stats['peak'][rows]
        out['peak_tension_time'][index] = self.stats['peak_t'][rows]
        for name in ('theta_max', 'passed_far', 'oscillating'):
            out[name][index] = self.stats[name][rows]
        self.live[rows] = False

    def _compact(self):
        keep = self.live
        if keep.all():
            return
        renumber = np.full(keep.size, -1)
        renumber[keep] = np.arange(int(keep.sum()))
        for entry in self.pending:
            entry['rows'] = renumber[entry['rows']]
        self.y = self.y[:, keep]
        self.c = Constants(*(v[keep] for v in self.c))
        self.p = {k: v[keep] for k, v in self.p.items()}
        self.stats = {k: v[keep] for k, v in self.stats.items()}
        self.index = self.index[keep]
        self.opened = self.opened[keep]
        self.eq_found = self.eq_found[keep]
        self.live = self.live[keep]
        self.block = None
        self._open = None

    def _locate(self):
        """Bisect every queued equilibrium step at once, as the single-case core does."""
        if not self.pending:
            return
        cat = {k: np.concatenate([e[k] for e in self.pending], axis=-1)
               for k in ('index', 't0', 'h', 'y0', 'f0', 'y1', 'f1', 't_step_end', 'theta_end')}
        index = cat['index']
        chosen = [self.configs[i] for i in index]
        v_eq = _stack(chosen, lambda c: c.equilibrium_speed_factor * c.equilibrium_test_speed)
        band = _stack(chosen, lambda c: c.equilibrium_band)
        h = cat['h']
        ends = ([cat['y0']], [cat['f0']], [cat['y1']], [cat['f1']])
        lo = np.zeros(index.size)
        hi = np.ones(index.size)
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            (y,) = hermite(mid, h, *ends)
            theta = np.arctan2(y[1] - y[5], y[0] - y[4])
            inside = (np.abs(theta - 0.5 * math.pi) < band) \
                & ((y[2] * y[2] + y[3] * y[3]) ** 0.5 < v_eq)
            hi = np.where(inside, mid, hi)
            lo = np.where(inside, lo, mid)
        (y_eq,) = hermite(hi, h, *ends)
        t_eq = cat['t0'] + hi * h
        out = self.out
        out['t_eq'][index] = t_eq
        out['state_eq'][:, index] = y_eq
        # The equilibrium step's own sample counts when it is not after equilibrium.
        last = cat['t_step_end'] <= t_eq
        theta = cat['theta_end']
        out['oscillating'][index] |= last & out['passed_far'][index] \
            & (theta < 0.5 * math.pi - band)
        out['passed_far'][index] |= last & (theta > 0.5 * math.pi + band)
        higher = last & (theta > out['theta_max'][index])
        out['theta_max'][index] = np.where(higher, theta, out['theta_max'][index])

    def _result(self):
        out = self.out
        failed = out['status'] == _FAILED
        for name in ('t_eq', 'peak_tension', 'peak_tension_time', 'theta_max', 't_final'):
            out[name][failed] = math.nan
        for name in ('state_eq', 'state_final', 'probe_state'):
            out[name][:, failed] = math.nan
        approach = [CLASSES[2] if o else CLASSES[1] if f else CLASSES[0]
                    for f, o in zip(out['passed_far'], out['oscillating'])]
        return BatchResult(
            configs=self.configs, dt=self.dt, t_end=self.t_end, t_min=self.t_min,
            probe_time=self.probe_time, status=out['status'], errors=self.errors,
            t_eq=out['t_eq'], state_eq=out['state_eq'], t_final=out['t_final'],
            state_final=out['state_final'], steps=out['steps'],
            peak_tension=out['peak_tension'], peak_tension_time=out['peak_tension_time'],
            theta_max=out['theta_max'], approach=approach,
            initial_tension=out['initial_tension'], probe_state=out['probe_state'],
            probe_t=out['probe_t'])
