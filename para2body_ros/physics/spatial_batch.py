"""
Many spatial drops at once: :class:`~.spatial.SpatialSimulator`'s stepping, vectorised with numpy.

:func:`run` flies a list of :class:`~.config.AirdropConfig` from release at t = 0 to the
ground, each with its own heading, release altitude, aircraft start, target, wind model (or
member of a :class:`~.wind_ensemble.WindEnsemble`), atmosphere and reefing cut (at release, or
a whole number of steps after it), on a ``(12, M)`` state in the drop zone's ``map`` frame. It
repeats what the single-case spatial core does, with every per-case number an element of a
numpy array:

- the same Runge-Kutta-Gill step (:func:`rk_gill`: :func:`.integrator.rk_gill_step`'s
  operations in the same order, with an array of step lengths, in place) on the same forces as
  :func:`.spatial_stepper.spatial_derivatives`, the operations in the same order; each stage
  calls the wind's ``velocity_array`` once per wind model on the altitudes of both bodies of the
  cases flying in it, or :meth:`.WindEnsemble.velocity_members` once for the members of an
  ensemble (and an atmosphere's ``density_array`` likewise);
- the canopy, the full-open breakpoint and the live masks of :mod:`.batch`, by subclassing its
  chunk (the canopy blocks, the closing substep, compaction as cases finish);
- the same events: equilibrium (D7 in the air: the line within the band of the vertical, the
  cargo's air-relative speed below 1.05 V_e) and ground contact (z_c = 0), each bisected 48
  times on the step's cubic Hermite interpolant; a case ends at ground contact.

Every operation is element-wise, so a case's results do not depend on the other cases of the
batch, nor on how the cases are grouped by wind model or split into chunks; the cases agree with
:class:`~.spatial.SpatialSimulator` to 1e-9 (``test/test_physics_spatial_batch.py``; the wind's
vectorised form equals its scalar one to rounding, not bit for bit). See doc/physics.md, "Beyond
the report: three dimensions in moving air".
"""

from dataclasses import dataclass
import math
import multiprocessing
import numbers
import os

import numpy as np

from .batch import _Chunk, BISECTIONS, stage_arrays, step_count, TIME_EPS
from .dynamics import tension
from .errors import SimulationError
from .integrator import A31, A32, A42, A43, B1, B2, B3, B4, hermite
from .spatial import SpatialSimulator, Touchdown
from .summary import CLASSES
from .wind import CALM
from .wind_ensemble import EnsembleMember, WindEnsemble

DEFAULT_T_END = 3600.0
"""Give up on ground contact after this many seconds unless told otherwise."""

STATUSES = ('landed', 't_end', 'failed')
"""How a case ended: ground contact, ``t_end`` reached in the air, or a failed step."""

_LANDED, _T_END, _FAILED = range(3)

_STAGES = (0, 1, 1, 2)
"""The stage time of each right-hand-side call of :func:`.integrator.rk_gill_step`."""


@dataclass
class SpatialBatchResult:
    """
    The outcome of :func:`run`, one element per configuration (SI, ``map``: z up, altitude).

    ``landing_state`` is the 12-component state at ground contact (velocities ground-relative,
    just before contact), ``state_final`` the state where the case ended (at rest on the ground
    after contact, as the single-case core holds it). Equilibrium and landing fields are NaN for
    a case that did not reach them; ``errors`` holds the message of a failed case (``None``
    otherwise). ``theta_max`` and ``approach`` are those of the planar batch for the line angle
    from the horizontal in the vertical plane of the heading (the report's theta in still air),
    up to equilibrium.
    """

    configs: list
    dt: float
    t_end: float
    headings: np.ndarray
    release_altitudes: np.ndarray
    targets: np.ndarray
    status: np.ndarray
    errors: list
    landing_time: np.ndarray
    landing_state: np.ndarray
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

    def __len__(self):
        """Return the number of cases."""
        return len(self.configs)

    def status_name(self, i):
        """Return the status of case ``i`` as one of :data:`STATUSES`."""
        return STATUSES[int(self.status[i])]

    @property
    def landing_point(self):
        """Landing points (x, y) in ``map``, shape (2, N), m."""
        return self.landing_state[0:2]

    @property
    def landing_velocity(self):
        """Ground-relative cargo velocities (east, north, up) at contact, shape (3, N), m/s."""
        return self.landing_state[3:6]

    @property
    def landing_speed(self):
        """Ground-relative cargo speeds at contact, m/s."""
        v = self.landing_velocity
        return np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])

    @property
    def time_of_fall(self):
        """Release (t = 0) to ground contact, s."""
        return self.landing_time

    @property
    def miss_distance(self):
        """Horizontal distance from each landing point to its target, m."""
        d = self.landing_point - self.targets
        return np.hypot(d[0], d[1])

    @property
    def altitude_loss(self):
        """Cargo altitude lost from release to equilibrium, m (NaN: not reached)."""
        return self.release_altitudes - self.state_eq[2]

    @property
    def equilibrium_time(self):
        """Release (t = 0) to equilibrium, s (NaN: not reached)."""
        return self.t_eq

    def touchdown(self, i):
        """Return case ``i``'s :class:`~.spatial.Touchdown`, or ``None`` if it did not land."""
        if self.status[i] != _LANDED:
            return None
        point = tuple(float(v) for v in self.landing_point[:, i])
        velocity = tuple(float(v) for v in self.landing_velocity[:, i])
        target = tuple(float(v) for v in self.targets[:, i])
        t = float(self.landing_time[i])
        return Touchdown(t=t, time_of_fall=t, point=point, velocity=velocity,
                         speed=math.hypot(*velocity), target=target,
                         miss_distance=math.dist(point, target))

    @staticmethod
    def merge(parts):
        """Concatenate the results of consecutive chunks of cases into one."""
        first = parts[0]
        arrays = {}
        for name in ('headings', 'status', 'landing_time', 't_eq', 't_final', 'steps',
                     'peak_tension', 'peak_tension_time', 'theta_max', 'initial_tension',
                     'release_altitudes'):
            arrays[name] = np.concatenate([getattr(p, name) for p in parts])
        for name in ('targets', 'landing_state', 'state_eq', 'state_final'):
            arrays[name] = np.concatenate([getattr(p, name) for p in parts], axis=1)
        return SpatialBatchResult(
            configs=[c for p in parts for c in p.configs], dt=first.dt, t_end=first.t_end,
            errors=[e for p in parts for e in p.errors],
            approach=[a for p in parts for a in p.approach], **arrays)


def _per_case(name, value, n, width=None):
    """Return ``value`` as one entry per case: a scalar (or pair) for all, or a sequence of n."""
    if width is None:
        if isinstance(value, numbers.Real):
            return [float(value)] * n
    elif len(value) == width and all(isinstance(v, numbers.Real) for v in value):
        return [tuple(float(v) for v in value)] * n
    values = list(value)
    if len(values) != n:
        raise ValueError(f'{name} has {len(values)} entries: accepted one value for all or '
                         f'one per configuration ({n})')
    return values


def _models(name, value, n, attribute):
    """Return one model (or ``None``) per case from one model for all or a sequence of n."""
    if value is None or hasattr(value, attribute):
        return [value] * n
    values = list(value)
    if len(values) != n:
        raise ValueError(f'{name} has {len(values)} entries: accepted one model for all or '
                         f'one per configuration ({n})')
    return values


def run(configs, dt, *, headings=0.0, release_altitudes=457.2, aircraft_starts=(0.0, 0.0),
        targets=(0.0, 0.0), winds=None, atmospheres=None, cut_delays=0.0,
        t_end=DEFAULT_T_END, chunk_size=None, workers=1):
    """
    Fly every configuration of ``configs`` from release to the ground with step ``dt``.

    Each of ``headings`` (rad), ``release_altitudes`` (m), ``aircraft_starts`` ((x, y), m),
    ``targets`` ((x, y), m), ``winds`` (wind models, ``None``: still air) and ``atmospheres``
    (``None``: the configuration's constant density) is one value for all cases or a sequence
    with one per case, as :class:`~.spatial.SpatialSimulator` takes them. Cases that share a
    wind model object are evaluated together (one ``velocity_array`` call per stage); a
    :class:`.wind_ensemble.WindEnsemble` of n members gives case i member i's wind, all of them
    evaluated in one pass per stage.

    :param dt: the fixed step, in s, for every case.
    :param cut_delays: the reefing cut's delay after release, in s, one for all or one per case
        (0: cut at release, as the report has it); rounded to whole steps, as the single-case
        core applies a command at a step boundary. The reefed canopy holds its area until then.
    :param t_end: give up on a case still in the air at this time, in s.
    :param chunk_size: run the cases in consecutive chunks of at most this many (memory);
        ``None``: all at once (one chunk per worker). The results do not depend on it.
    :param workers: processes to run the chunks on (``0``: one per CPU), forked as in
        :func:`.batch.run`. The results do not depend on it.
    :returns: a :class:`SpatialBatchResult`.
    """
    configs = list(configs)
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f'dt = {dt!r} s is out of range: accepted (0, inf) s')
    n_steps = step_count(t_end, dt)
    if not configs:
        raise ValueError('no configurations to run')
    n = len(configs)
    if isinstance(winds, WindEnsemble):
        if len(winds) != n:
            raise ValueError(f'winds is an ensemble of {len(winds)} members: accepted one '
                             f'member per configuration ({n})')
        winds = [winds.member(i) for i in range(n)]
    cases = list(zip(
        configs, _per_case('headings', headings, n),
        _per_case('release_altitudes', release_altitudes, n),
        _per_case('aircraft_starts', aircraft_starts, n, 2),
        _per_case('targets', targets, n, 2),
        _models('winds', winds, n, 'velocity'),
        _models('atmospheres', atmospheres, n, 'density'),
        [_cut_steps(d, dt) for d in _per_case('cut_delays', cut_delays, n)]))
    if not (isinstance(workers, numbers.Integral) and workers >= 0):
        raise ValueError(f'workers = {workers!r} is out of range: accepted an integer >= 0 '
                         '(0: one per CPU)')
    workers = (os.cpu_count() or 1) if workers == 0 else int(workers)
    workers = min(workers, n)
    if chunk_size is None:
        chunk_size = -(-n // workers)
    if not (isinstance(chunk_size, numbers.Integral) and chunk_size >= 1):
        raise ValueError(f'chunk_size = {chunk_size!r} is out of range: accepted an integer '
                         '>= 1 or None')
    bounds = [(k, min(k + chunk_size, n)) for k in range(0, n, chunk_size)]
    args = (dt, t_end, n_steps)
    workers = min(workers, len(bounds))
    if workers == 1:
        parts = [_SpatialChunk(cases[lo:hi], *args).run() for lo, hi in bounds]
    else:
        global _SHARED
        _SHARED = (cases, args)
        try:
            with multiprocessing.get_context('fork').Pool(workers) as pool:
                parts = pool.map(_run_shared, bounds, chunksize=1)
        finally:
            _SHARED = None
    return parts[0] if len(parts) == 1 else SpatialBatchResult.merge(parts)


def rk_gill(fun, t, y, h):
    """
    Return :func:`.integrator.rk_gill_step` ``(y1, k1)`` of one array ``y``, in place where it can.

    The same floating-point operations in the same order (so the same numbers), with the
    stage states built in one buffer instead of a new array per operation.
    """
    half = 0.5 * h
    k1 = fun(t, y)
    s = np.multiply(half, k1)
    s += y
    k2 = fun(t + half, s)
    tmp = np.multiply(A32, k2)
    np.multiply(A31, k1, out=s)
    s += tmp
    s *= h
    s += y
    k3 = fun(t + half, s)
    np.multiply(A43, k3, out=tmp)
    np.multiply(A42, k2, out=s)
    s += tmp
    s *= h
    s += y
    k4 = fun(t + h, s)
    np.multiply(B1, k1, out=s)
    s += np.multiply(B2, k2, out=tmp)
    s += np.multiply(B3, k3, out=tmp)
    s += np.multiply(B4, k4, out=tmp)
    s *= h
    s += y
    return s, k1


def _cut_steps(delay, dt):
    """Return the whole steps from release to a reefing cut ``delay`` s after it."""
    if not (delay >= 0.0 and math.isfinite(delay)):
        raise ValueError(f'cut delay = {delay!r} s is out of range: accepted [0, inf) s')
    return round(delay / dt)


_SHARED = None
"""What forked workers inherit: the cases and the run arguments."""


def _run_shared(bounds):
    cases, args = _SHARED
    lo, hi = bounds
    return _SpatialChunk(cases[lo:hi], *args).run()


class _Air:
    """The wind models and atmospheres of a chunk's cases, evaluated in groups of one model."""

    def __init__(self, winds, atmospheres):
        self.ensemble = None
        if winds and all(isinstance(w, EnsembleMember) for w in winds):
            # Members of one ensemble: evaluated together, each column by its member number.
            ensembles = {id(w.ensemble) for w in winds}
            if len(ensembles) != 1:
                raise ValueError('the winds are members of several ensembles: accepted one')
            self.ensemble = winds[0].ensemble
            winds = [w.index for w in winds]
            self.winds, wind_id = [self.ensemble], winds
        else:
            self.winds, wind_id = self._number(
                [None if w is None or w is CALM else w for w in winds])
        self.atmospheres, atmosphere_id = self._number(atmospheres)
        self.varying = any(m is not None for m in self.atmospheres)
        self.wind_id = np.array(wind_id)
        self.atmosphere_id = np.array(atmosphere_id)

    @staticmethod
    def _number(models):
        """Return the distinct models (by identity) and each case's number among them."""
        distinct, number, ids = [], {}, []
        for m in models:
            key = id(m)
            if key not in number:
                number[key] = len(distinct)
                distinct.append(m)
            ids.append(number[key])
        return distinct, ids

    @staticmethod
    def _groups(ids):
        """Return ``[(model number, columns or None for all)]`` of the rows numbered ``ids``."""
        first = ids[0] if ids.size else 0
        if ids.size == 0 or (ids == first).all():
            return [(int(first), None)]
        return [(int(k), np.flatnonzero(ids == k)) for k in np.unique(ids)]

    def wind(self, ids, z, t):
        """
        Return the wind at altitudes ``z`` (shape (..., M)) and time(s) ``t``, (3, ...) or None.

        ``ids`` are the wind numbers of the M columns; ``t`` is a scalar or shape (M,).
        ``None``: still air everywhere (nothing to subtract).
        """
        if self.ensemble is not None:
            return self.ensemble.velocity_members(ids, z, t)
        groups = self._groups(ids)
        if len(groups) == 1:
            model = self.winds[groups[0][0]]
            return None if model is None else model.velocity_array(z, t)
        out = np.zeros((3,) + np.shape(z))
        array_t = np.ndim(t) > 0
        for k, cols in groups:
            model = self.winds[k]
            if model is not None:
                out[..., cols] = model.velocity_array(z[..., cols], t[cols] if array_t else t)
        return out

    def scale(self, ids, rho0, z):
        """
        Return ``[(columns or None, rho(z) / rho0)]`` for the columns in a varying atmosphere.

        Columns in the constant density (``None`` atmosphere) are left out: the single-case core
        takes its uniform path there, with no scaling at all.
        """
        out = []
        for k, cols in self._groups(ids):
            model = self.atmospheres[k]
            if model is None:
                continue
            if cols is None:
                out.append((None, model.density_array(z) / rho0))
            else:
                out.append((cols, model.density_array(z[..., cols]) / rho0[cols]))
        return out


class _SpatialChunk(_Chunk):
    """
    The arrays of one spatial batch run over ``M`` cases, compacted as cases finish.

    The canopy (blocks of eq 1 at the stage times, the closing substep at full open, the
    full-open constants), the live masks and the compaction are the planar chunk's
    (:class:`.batch._Chunk`); the state, the forces, the events and the statistics are the
    spatial core's.
    """

    def __init__(self, cases, dt, t_end, n_steps):
        sims = [SpatialSimulator(cfg, heading=psi, release_altitude=h0, aircraft_start=start,
                                 target=target, wind=wind, atmosphere=atm)
                for cfg, psi, h0, start, target, wind, atm, _ in cases]
        # The reefing cut n steps after release: at a step boundary, where the single-case
        # core takes commands, at the time it reaches there (0.0 + n dt).
        cuts = [0.0 + case[-1] * dt for case in cases]
        # The planar chunk's canopy and constants of each case's effective configuration (a
        # uniform atmosphere is folded into its density, as the single-case core does).
        super().__init__([s.config for s in sims], dt, t_end, n_steps, None, None, cuts)
        self.configs = [case[0] for case in cases]  # as given, for the result
        n = len(sims)
        self.air = _Air([s.wind for s in sims], [s.atmosphere for s in sims])
        self.y = np.array([s.state for s in sims], dtype=float).T.copy()
        p = self.p
        p['wind_id'] = self.air.wind_id.copy()
        p['atmosphere_id'] = self.air.atmosphere_id.copy()
        p['tan_band'] = np.tan(p['band'])
        p['half_stiffness'] = self.c.line_stiffness * 0.5
        headings = np.array([s.heading for s in sims], dtype=float)
        p['cos'] = np.cos(headings)
        p['sin'] = np.sin(headings)
        self.headings = headings
        self.release_altitudes = np.array([s.release_altitude for s in sims], dtype=float)
        self.targets = np.array([s.target for s in sims], dtype=float).T.copy()
        self.landed = np.zeros(n, dtype=bool)
        theta = self._theta(self.y)
        self.stats = {
            'peak': self._tension(self.y), 'peak_t': np.zeros(n), 'theta_max': theta,
            'passed_far': theta > 0.5 * math.pi + p['band'],
            'oscillating': np.zeros(n, dtype=bool),
        }
        nan = np.full(n, math.nan)
        self.out = {
            'status': np.full(n, _T_END, dtype=int), 't_final': nan.copy(),
            'state_final': np.full((12, n), math.nan), 'steps': np.zeros(n, dtype=int),
            'peak_tension': nan.copy(), 'peak_tension_time': nan.copy(),
            'theta_max': nan.copy(), 'passed_far': np.zeros(n, dtype=bool),
            'oscillating': np.zeros(n, dtype=bool), 't_eq': nan.copy(),
            'state_eq': np.full((12, n), math.nan), 'landing_time': nan.copy(),
            'landing_state': np.full((12, n), math.nan),
            'initial_tension': self._tension(self.y),
        }
        self.errors = [None] * n
        self.pending = []

    # Geometry.

    def _tension(self, y, rows=slice(None)):
        d = y[0:3] - y[6:9]
        distance = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        return tension(distance, self.c.line_stiffness[rows], self.c.line_length[rows])

    def _theta(self, y, rows=slice(None)):
        """Return the report's theta in each heading's vertical plane (pi/2: parachute above)."""
        p = self.p
        forward = (y[0] - y[6]) * p['cos'][rows] + (y[1] - y[7]) * p['sin'][rows]
        return np.arctan2(y[8] - y[2], forward)

    # The right-hand side.

    def _derivatives(self, t, y, stage, rows=None):
        """
        Return :func:`.spatial_stepper.spatial_derivatives` of a ``(12, M)`` state at ``t``.

        The same floating-point operations in the same order as the single-case core's stage
        (``spatial_rk_gill``), the two bodies together on ``(2, 3, M)`` arrays. ``stage`` is
        :func:`.batch.stage_arrays` at the configuration's density; ``rows`` the chunk rows of
        the columns (``None``: all).
        """
        mass, coefficient, rate = stage
        p = self.p
        sel = slice(None) if rows is None else rows
        c = self.c
        body = y.reshape(2, 6, -1)
        z = body[:, 2]
        scales = (self.air.scale(p['atmosphere_id'][sel], p['air_density'][sel], z)
                  if self.air.varying else None)
        if scales:
            # rho(z) / rho_config on the cargo drag, and on m_p's air, (C_D S)_p and dm_p/dt.
            mass = mass.copy()
            coefficient = coefficient.copy()
            rate = None if rate is None else rate.copy()
            canopy_mass = p['canopy_mass'][sel]
            for cols, scale in scales:
                cols = slice(None) if cols is None else cols
                coefficient[:, cols] = coefficient[:, cols] * scale
                own = canopy_mass[cols]
                mass[1, cols] = own + (mass[1, cols] - own) * scale[1]
                if rate is not None:
                    rate[cols] = rate[cols] * scale[1]
        velocity = body[:, 3:6]
        wind = self.air.wind(p['wind_id'] if rows is None else p['wind_id'][rows], z, t)
        if wind is None:
            relative = velocity.copy()
        elif self.air.ensemble is not None:
            # The ensemble's answer is a new array: the air-relative velocity replaces it.
            relative = np.subtract(velocity, np.swapaxes(wind, 0, 1),
                                   out=np.swapaxes(wind, 0, 1))
        else:
            relative = velocity - np.swapaxes(wind, 0, 1)
        # In place where a temporary would do: the same operations in the same order.
        d = np.subtract(body[0, 0:3], body[1, 0:3])
        distance = d[0] * d[0]
        distance += d[1] * d[1]
        distance += d[2] * d[2]
        np.sqrt(distance, out=distance)
        force = distance - c.line_length[sel]
        force += abs(force)
        force *= p['half_stiffness'][sel]
        force /= distance
        pull = np.multiply(force, d, out=d)
        rr = relative * relative
        drag = rr[:, 0]
        drag += rr[:, 1]
        drag += rr[:, 2]
        np.sqrt(drag, out=drag)
        drag *= coefficient
        if rate is not None:
            drag[1] += rate
        np.negative(drag, out=drag)
        net = np.multiply(relative, drag[:, None, :], out=relative)
        net[0] -= pull
        net[1] += pull
        net[1, 2] -= c.canopy_weight[sel]
        out = np.empty_like(body)
        out[:, 0:3] = velocity
        np.divide(net, mass[:, None, :], out=out[:, 3:6])
        out[0, 5] -= c.gravity[sel]
        return out.reshape(y.shape)

    def _rhs_rows(self, t, y, sel):
        c = type(self.c)(*(v[sel] for v in self.c))
        return self._derivatives(t, y, stage_arrays(c, self._canopy_at(t, sel)), sel)

    # Steps.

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
            c_rows = type(self.c)(*(v[rows] for v in self.c))
            stages = [self._override(stages[s], rows, own[s], c_rows) for s in range(3)]
        calls = iter(_STAGES)
        y0 = self.y
        y1, f0 = rk_gill(lambda t, s: self._derivatives(t, s, stages[next(calls)]), t0, y0, h)
        self.y = y1
        self._check(t0, t_mid, y0, f0, y1, h, None, t1)
        if any_split:
            # The second substep, from full open, for the cases still flying.
            rows = np.flatnonzero(split & self.live & ~self.landed)
            if rows.size:
                t_b = bp[rows]
                h2 = t1 - t_b
                y0 = self.y[:, rows]
                y2, f0 = rk_gill(lambda t, s: self._rhs_rows(t, s, rows), t_b, y0, h2)
                self.y[:, rows] = y2
                self._check(t_b, t1, y0, f0, y2, h2, rows, t1)
        if any_closing:
            self.opened |= closing
            self.all_open = bool((self.opened | ~self.live).all())
        if not self.settled:
            self.settled = bool(((bp <= t1) | ~self.live).all())

    def _check(self, t_sub, t_sub_end, y0, f0, y1, h, sel, t1):
        """Fail diverging cases; queue equilibria and land the cases that touch the ground."""
        p = self.p
        rows = slice(None) if sel is None else sel
        speed2_c = y1[3] * y1[3] + y1[4] * y1[4] + y1[5] * y1[5]
        speed2_p = y1[9] * y1[9] + y1[10] * y1[10] + y1[11] * y1[11]
        live = self.live[rows] & ~self.landed[rows]
        too_fast = np.maximum(speed2_c, speed2_p) > p['limit2'][rows]
        bad = (~np.isfinite(y1).all(axis=0) | too_fast) & live
        if bad.any():
            for k in np.flatnonzero(bad):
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
        # D7 in the air: the line within the band of the vertical (parachute above), then the
        # cargo's air-relative speed below 1.05 V_e.
        seeking = live & ~self.eq_found[rows]
        candidate = np.zeros_like(seeking)
        if seeking.any():
            dx, dy, dz = y1[6] - y1[0], y1[7] - y1[1], y1[8] - y1[2]
            reach = dz * p['tan_band'][rows]
            # No equilibrium before the reefing cut, as in the single-case core.
            upright = seeking & (p['cut'][rows] <= t_sub) & (dz > 0.0) \
                & (dx * dx + dy * dy < reach * reach)
        else:
            upright = seeking  # every live case has found its equilibrium
        if upright.any():
            k = np.flatnonzero(upright)
            candidate[k] = self._slow(k if sel is None else sel[k], y1[:, k],
                                      np.broadcast_to(t_sub_end, upright.shape)[k])
        grounded = live & (y1[2] <= 0.0)
        if not (candidate.any() or grounded.any()):
            return
        event = candidate | grounded
        k = np.flatnonzero(event)
        which = k if sel is None else sel[k]
        t_end = np.broadcast_to(t_sub_end, event.shape)[k]
        t_start = np.broadcast_to(t_sub, event.shape)[k]
        h_k = np.broadcast_to(h, event.shape)[k]
        y_new = y1[:, k]
        f1 = self._rhs_rows(t_end, y_new, which)
        ends = (y0[:, k], f0[:, k], y_new, f1)
        eq = candidate[k]
        if eq.any():
            j = np.flatnonzero(eq)
            self.eq_found[which[j]] = True
            self.pending.append({
                'index': self.index[which[j]], 'rows': which[j], 't0': t_start[j],
                'h': h_k[j], 'y0': ends[0][:, j], 'f0': ends[1][:, j], 'y1': ends[2][:, j],
                'f1': ends[3][:, j], 't_step_end': np.full(j.size, t1)})
        down = grounded[k]
        if down.any():
            j = np.flatnonzero(down)
            lo = np.zeros(j.size)
            hi = np.ones(j.size)
            part = [e[:, j] for e in ends]
            for _ in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                (y,) = hermite(mid, h_k[j], *([e] for e in part))
                inside = y[2] <= 0.0
                hi = np.where(inside, mid, hi)
                lo = np.where(inside, lo, mid)
            (y_ground,) = hermite(hi, h_k[j], *([e] for e in part))
            rows_j = which[j]
            index = self.index[rows_j]
            self.out['landing_time'][index] = t_start[j] + hi * h_k[j]
            self.out['landing_state'][:, index] = y_ground
            # Both bodies then hold their positions at rest, as in the single-case core.
            rest = y_ground.copy()
            rest[3:6] = 0.0
            rest[9:12] = 0.0
            self.y[:, rows_j] = rest
            self.landed[rows_j] = True

    def _slow(self, rows, y, t):
        """Return whether the cargo's air-relative speed is below 1.05 V_e (rows ``rows``)."""
        wind = self.air.wind(self.p['wind_id'][rows], y[2], t)
        u, v, w = y[3:6] if wind is None else y[3:6] - wind
        return (u * u + v * v + w * w) ** 0.5 < self.p['v_eq'][rows]

    def _record(self, t1):
        """Update the run statistics with the step-end sample (at contact for a landed case)."""
        s = self.stats
        force = self._tension(self.y)
        higher = force > s['peak']
        s['peak'] = np.where(higher, force, s['peak'])
        s['peak_t'] = np.where(higher, t1, s['peak_t'])
        counting = ~self.eq_found
        if not counting.any():
            # Every case past equilibrium: theta only for the steps that found one.
            for entry in reversed(self.pending):
                if 'theta_end' in entry:
                    break
                rows = entry['rows']
                entry['theta_end'] = self._theta(self.y[:, rows], rows)
            return
        theta = self._theta(self.y)
        band = self.p['band']
        s['oscillating'] |= counting & s['passed_far'] & (theta < 0.5 * math.pi - band)
        s['passed_far'] |= counting & (theta > 0.5 * math.pi + band)
        s['theta_max'] = np.where(counting & (theta > s['theta_max']), theta, s['theta_max'])
        for entry in reversed(self.pending):
            if 'theta_end' in entry:
                break
            entry['theta_end'] = theta[entry['rows']]

    def run(self):
        """Fly every case to the ground (or ``t_end``); return this chunk's result."""
        dt = self.dt
        with np.errstate(all='ignore'):
            for n in range(self.n_steps):
                t0 = 0.0 + n * dt
                t1 = 0.0 + (n + 1) * dt
                self._step(n, t0, t1)
                self._record(t1)
                finished = self.live & self.landed
                if n + 1 == self.n_steps:
                    finished = self.live.copy()
                if finished.any():
                    self._retire(finished, n + 1, t1)
                if (~self.live).sum() * 8 >= self.live.size or self.live.size <= 64:
                    self._compact()
                if not self.live.any():
                    break
            self._locate()
        return self._result()

    def _retire(self, finished, steps, t1):
        rows = np.flatnonzero(finished)
        index = self.index[rows]
        out = self.out
        out['status'][index] = np.where(self.landed[rows], _LANDED, _T_END)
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
        self.landed = self.landed[keep]
        super()._compact()

    def _locate(self):
        """Bisect every queued equilibrium step at once, as the single-case core does."""
        if not self.pending:
            return
        cat = {k: np.concatenate([e[k] for e in self.pending], axis=-1)
               for k in ('index', 't0', 'h', 'y0', 'f0', 'y1', 'f1', 't_step_end', 'theta_end')}
        index = cat['index']
        tan_band = np.tan(np.array([self.configs[i].equilibrium_band for i in index]))
        v_eq = np.array([c.equilibrium_speed_factor * c.equilibrium_test_speed
                         for c in (self.configs[i] for i in index)])
        wind_id = self.air.wind_id[index]
        h = cat['h']
        ends = ([cat['y0']], [cat['f0']], [cat['y1']], [cat['f1']])
        lo = np.zeros(index.size)
        hi = np.ones(index.size)
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            (y,) = hermite(mid, h, *ends)
            dx, dy, dz = y[6] - y[0], y[7] - y[1], y[8] - y[2]
            reach = dz * tan_band
            wind = self.air.wind(wind_id, y[2], cat['t0'] + mid * h)
            u, v, w = y[3:6] if wind is None else y[3:6] - wind
            inside = (dz > 0.0) & (dx * dx + dy * dy < reach * reach) \
                & ((u * u + v * v + w * w) ** 0.5 < v_eq)
            hi = np.where(inside, mid, hi)
            lo = np.where(inside, lo, mid)
        (y_eq,) = hermite(hi, h, *ends)
        t_eq = cat['t0'] + hi * h
        out = self.out
        out['t_eq'][index] = t_eq
        out['state_eq'][:, index] = y_eq
        # The equilibrium step's own sample counts when it is not after equilibrium.
        band = np.array([self.configs[i].equilibrium_band for i in index])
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
        for name in ('t_eq', 'peak_tension', 'peak_tension_time', 'theta_max', 't_final',
                     'landing_time'):
            out[name][failed] = math.nan
        for name in ('state_eq', 'state_final', 'landing_state'):
            out[name][:, failed] = math.nan
        approach = [CLASSES[2] if o else CLASSES[1] if f else CLASSES[0]
                    for f, o in zip(out['passed_far'], out['oscillating'])]
        return SpatialBatchResult(
            configs=self.configs, dt=self.dt, t_end=self.t_end, headings=self.headings,
            release_altitudes=self.release_altitudes, targets=self.targets,
            status=out['status'], errors=self.errors, landing_time=out['landing_time'],
            landing_state=out['landing_state'], t_eq=out['t_eq'], state_eq=out['state_eq'],
            t_final=out['t_final'], state_final=out['state_final'], steps=out['steps'],
            peak_tension=out['peak_tension'], peak_tension_time=out['peak_tension_time'],
            theta_max=out['theta_max'], approach=approach,
            initial_tension=out['initial_tension'])
