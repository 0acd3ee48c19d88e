"""
Many configurations at once in the report's plane: the flight kernel's M-drop loop.

:func:`run` integrates a list of :class:`~.config.AirdropConfig` together, each released and cut
at t = 0 as in the report, each to its own end: equilibrium (D7), a ``t_end``, or a failure.
Each case is the kernel's drop of :class:`~.simulator.Simulator` (heading 0, still air, the
constant density, no ground), flown by :func:`.engine.fly` in one call for all the cases, with
the same figures of merit as :func:`.summary.summarize` (altitude loss, peak tension and its
time, the largest theta up to equilibrium, the approach class) and the state at the recorded
step nearest a probe time. A case's numbers do not depend on the other cases of the batch, nor
on the workers (``test/test_batch.py``); they equal the single-case core's.

Chunks of cases run where a :class:`~para2body_ros.studies.cluster.Runner` puts them (the one
fan-out of the package: ``workers`` forked processes, or Dask), by its one chunk rule
(:func:`run_on`); ``workers > 1`` in :func:`run` is such a Runner.
"""

import dataclasses
from dataclasses import dataclass
import math

import numpy as np

from . import engine
from . import state as layout
from .errors import SimulationError
from .simulator import Simulator
from .summary import CLASSES
from ..studies import cluster

DEFAULT_T_END = 300.0
"""Give up on equilibrium after this many seconds unless told otherwise."""

WIDEST = 2000
"""Cases per chunk at most by default (:func:`.cluster.chunk_size`): wide arrays for the
kernel's loop, a few chunks per worker."""

STATUSES = ('equilibrium', 't_end', 'failed')
"""How a case ended: equilibrium reached, ``t_end`` reached without it, or a failed step."""

_EQUILIBRIUM, _T_END, _FAILED = range(3)


@dataclass
class Outcomes:
    """
    What the M-drop entry points report per drop, one element per configuration.

    The figures that :func:`run` and :func:`.spatial_batch.run` share (each in its own frame:
    :class:`BatchResult` the report's, z down; :class:`~.spatial_batch.SpatialBatchResult`
    ``map``, z up). Equilibrium fields are NaN for a case that did not reach it; ``errors`` holds
    the message of a failed case (``None`` otherwise); ``status`` indexes :attr:`statuses`.
    """

    statuses = ()

    configs: list
    dt: float
    t_end: float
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

    def __len__(self):
        """Return the number of cases."""
        return len(self.configs)

    def status_name(self, i):
        """Return the status of case ``i`` as one of :attr:`statuses`."""
        return self.statuses[int(self.status[i])]


_SCALARS = ('t_eq', 'peak_tension', 'peak_tension_time', 'theta_max', 't_final')
_STATES = ('state_eq', 'state_final')


def outcomes(flights, frame, from_kernel):
    """
    Return the :class:`Outcomes` fields of the kernel's ``flights`` but ``status``, as keywords.

    :param frame: ``frame(states)`` gives kernel states (one row per drop) as the result keeps
        them (one column per drop, in its frame).
    :param from_kernel: maps one kernel state into that frame (for the failure messages).
    """
    return {
        't_eq': flights.equilibrium_t, 'state_eq': frame(flights.equilibrium_state),
        't_final': flights.t_final, 'state_final': frame(flights.final_state),
        'steps': flights.steps, 'peak_tension': flights.peak_tension,
        'peak_tension_time': flights.peak_tension_t, 'theta_max': flights.theta_max,
        'initial_tension': flights.initial_tension, 'errors': failures(flights, from_kernel),
        'approach': approach_names(flights.passed_far, flights.oscillating)}


def blank_failed(out, failed, scalars=(), states=()):
    """Set NaN, in place, the figures of the failed drops: the shared ones and those named."""
    for name in _SCALARS + tuple(scalars):
        out[name] = np.where(failed, math.nan, out[name])
    for name in _STATES + tuple(states):
        out[name][:, failed] = math.nan
    return out


def check_run(configs, dt, t_end):
    """Return ``(the configurations as a list, the steps to t_end)``; refuse bad ones in a line."""
    configs = list(configs)
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f'dt = {dt!r} s is out of range: accepted (0, inf) s')
    n_steps = step_count(t_end, dt)
    if not configs:
        raise ValueError('no configurations to run')
    return configs, n_steps


@dataclass
class BatchResult(Outcomes):
    """
    The outcome of :func:`run`, one element per configuration (SI, z down from the release).

    The :class:`Outcomes`, with the run's ``t_min`` and ``probe_time`` and the state at the
    recorded step nearest the probe time.
    """

    statuses = STATUSES

    t_min: float
    probe_time: float
    probe_state: np.ndarray
    probe_t: np.ndarray

    @property
    def altitude_loss(self):
        """Cargo altitude loss to equilibrium, z_c at equilibrium, in m (NaN: not reached)."""
        return self.state_eq[1]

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


def nearest_step(t, dt, n_steps):
    """Return the step whose end is nearest ``t`` (as ``Trajectory.index``: the first on a tie)."""
    n = min(max(int(math.floor(t / dt)), 0), n_steps)
    candidates = [k for k in (n - 1, n, n + 1, n + 2) if 0 <= k <= n_steps]
    return min(candidates, key=lambda k: (abs((0.0 + k * dt) - t), k))


def approach_names(passed_far, oscillating):
    """Return the approach class names of the kernel's two flags per case."""
    return [CLASSES[2] if o else CLASSES[1] if f else CLASSES[0]
            for f, o in zip(passed_far, oscillating)]


def failures(flights, from_kernel):
    """Return each drop's failure message (``None``: none), states in ``from_kernel``'s frame."""
    out = []
    for i in range(flights.out.shape[0]):
        failure = flights.failure(i)
        if failure is None:
            out.append(None)
        else:
            t, reason, y = failure
            out.append(str(SimulationError(reason, t, from_kernel(np.array(y)))))
    return out


@dataclass(frozen=True)
class Plan:
    """What every chunk of a batch shares (forked workers inherit it, Dask sends it once)."""

    configs: list
    dt: float
    t_end: float = DEFAULT_T_END
    t_min: object = None
    probe_time: object = None


def run(configs, dt, *, t_end=DEFAULT_T_END, t_min=None, probe_time=None, workers=1,
        progress=None):
    """
    Run every configuration of ``configs`` to equilibrium (or ``t_end``) with step ``dt``.

    :param configs: a sequence of :class:`~.config.AirdropConfig`.
    :param dt: the fixed step, in s, for every case.
    :param t_end: the latest time, in s (as :meth:`.simulator.Simulator.run`).
    :param t_min: do not stop a case on equilibrium before this time, in s.
    :param probe_time: also keep the state at the recorded step nearest this time, in s.
    :param workers: processes to use (``0``: one per CPU), through a
        :class:`~para2body_ros.studies.cluster.Runner` (:func:`run_on`).
    :param progress: ``progress(done, total)``, called as chunks of cases finish.
    :returns: a :class:`BatchResult`.
    """
    configs, _ = check_run(configs, dt, t_end)
    with cluster.Runner(workers) as runner:
        return run_on(runner, Plan(configs, dt, t_end, t_min, probe_time), progress=progress)


def run_on(runner, plan, chunk_size=None, progress=None, name='batch', widest=WIDEST):
    """
    Return the :class:`BatchResult` of a :class:`Plan`, its chunks run by ``runner``.

    Chunks of :meth:`.cluster.Runner.chunk_size` cases (``chunk_size`` when given, else at most
    ``widest``), each taking every k-th case (:func:`.cluster.interleaved`: a grid sorted by a
    field spreads its long runs over the chunks), merged back into the plan's order. A case's
    numbers do not depend on the others of its chunk, so any runner and chunking gives the same
    numbers bit for bit.

    :param runner: an entered :class:`~para2body_ros.studies.cluster.Runner`.
    :param progress: ``progress(done, total)``, called as the chunks finish.
    :raises cluster.DaskError: when the scheduler is lost.
    """
    configs, _ = check_run(plan.configs, plan.dt, plan.t_end)
    n = len(configs)
    order, bounds = cluster.interleaved(n, runner.chunk_size(n, widest, chunk_size))
    shared = dataclasses.replace(plan, configs=[configs[k] for k in order])
    parts, done = [], 0
    for (lo, hi), part in zip(bounds, runner.chunks(run_chunk, shared, bounds, name)):
        parts.append(part)
        done += hi - lo
        if progress:
            progress(done, n)
    if len(parts) == 1:
        return parts[0]
    return BatchResult.merge(parts, [np.asarray(order[lo:hi]) for lo, hi in bounds], configs)


def run_chunk(plan, lo, hi):
    """Run cases ``lo`` to ``hi - 1`` of a :class:`Plan`; return their :class:`BatchResult`."""
    configs = plan.configs[lo:hi]
    dt, t_end, t_min, probe_time = plan.dt, plan.t_end, plan.t_min, plan.probe_time
    n_steps = step_count(t_end, dt)
    probe = -1 if probe_time is None else nearest_step(probe_time, dt, n_steps)
    rows = np.array([engine.parameters(c) for c in configs])
    flights = engine.fly(rows, [engine.release_cut_step(c) for c in configs], None, dt, n_steps,
                         stop_on_equilibrium=True, t_min=t_min, probe_step=probe)
    planar = Simulator._from_kernel
    status = flights.status
    failed = status == layout.STATUS_FAILED
    out = blank_failed({
        'status': np.where(failed, _FAILED, np.where(
            status == layout.STATUS_EQUILIBRIUM, _EQUILIBRIUM, _T_END)),
        **outcomes(flights, lambda states: planar(states).T, planar),
        'probe_state': planar(flights.probe_state).T, 'probe_t': flights.probe_t,
    }, failed, states=('probe_state',))
    return BatchResult(configs=configs, dt=dt, t_end=t_end, t_min=t_min, probe_time=probe_time,
                       **out)
