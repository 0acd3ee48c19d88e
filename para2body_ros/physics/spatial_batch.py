"""
Many spatial drops at once: :class:`~.spatial.SpatialSimulator`'s drops on the kernel's loop.

:func:`run` flies a list of :class:`~.config.AirdropConfig` from release at t = 0 to the
ground, each with its own heading, release altitude, aircraft start, target, wind model (or
member of a :class:`~.wind_ensemble.WindEnsemble`), atmosphere and reefing cut (at release, or
a whole number of steps after it), in the drop zone's ``map`` frame. Each drop is the kernel's
drop of the single-case core, flown by :func:`.engine.fly` (the kernel's M-drop loop): the
same equations, step, canopy, full-open breakpoint and events (equilibrium, D7 in the air, and
ground contact, a drop ending there), and the figures of merit of the planar batch. A drop's
numbers do not depend on the other drops, nor on how they are split into chunks or workers;
they equal :class:`~.spatial.SpatialSimulator`'s (``test/test_physics_spatial_batch.py``).
See doc/physics.md, "Beyond the report: three dimensions in moving air".
"""

import dataclasses
from dataclasses import dataclass
import math
import numbers

import numpy as np

from . import engine
from . import state as layout
from .batch import blank_failed, check_run, Outcomes, outcomes, WIDEST
from .spatial import Touchdown
from .wind_ensemble import WindEnsemble
from ..studies import cluster

DEFAULT_T_END = 3600.0
"""Give up on ground contact after this many seconds unless told otherwise."""

STATUSES = ('landed', 't_end', 'failed')
"""How a case ended: ground contact, ``t_end`` reached in the air, or a failed step."""

_LANDED, _T_END, _FAILED = range(3)


@dataclass
class SpatialBatchResult(Outcomes):
    """
    The outcome of :func:`run`, one element per configuration (SI, ``map``: z up, altitude).

    The :class:`~.batch.Outcomes` and the landing: ``landing_state`` is the 12-component state
    at ground contact (velocities ground-relative, just before contact), ``state_final`` the
    state where the case ended (at rest on the ground after contact, as the single-case core
    holds it). Landing fields are NaN for a case that did not land. ``theta_max`` and
    ``approach`` are those of the planar batch for the line angle from the horizontal in the
    vertical plane of the heading (the report's theta in still air), up to equilibrium.
    ``stage_peak_tension`` and its ``_time`` have one row per reefing stage j = 1 .. N + 1
    (:data:`.state.MAX_STAGES` + 1 rows; stage j: the canopy held by line j or opening towards
    its size; N + 1: no line left), NaN for a stage not flown (skipped, or shorter than a step:
    the peaks are over step ends); ``disreef_time`` one row per stage, the time its line was cut
    (NaN: never).
    """

    statuses = STATUSES

    headings: np.ndarray
    release_altitudes: np.ndarray
    targets: np.ndarray
    landing_time: np.ndarray
    landing_state: np.ndarray
    stage_peak_tension: np.ndarray = None
    stage_peak_tension_time: np.ndarray = None
    disreef_time: np.ndarray = None
    release_times: np.ndarray = None
    """Each case's release time, s (0; a later bundle's exit in a stick, :mod:`.stick`): its
    times (``landing_time``, ``t_eq``, peaks, disreefs) are sim times from the green light."""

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
        """Release to ground contact, s."""
        if self.release_times is None:
            return self.landing_time
        return self.landing_time - self.release_times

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
        """Release to equilibrium, s (NaN: not reached)."""
        if self.release_times is None:
            return self.t_eq
        return self.t_eq - self.release_times

    def touchdown(self, i):
        """Return case ``i``'s :class:`~.spatial.Touchdown`, or ``None`` if it did not land."""
        if self.status[i] != _LANDED:
            return None
        point = tuple(float(v) for v in self.landing_point[:, i])
        velocity = tuple(float(v) for v in self.landing_velocity[:, i])
        target = tuple(float(v) for v in self.targets[:, i])
        t = float(self.landing_time[i])
        fall = t if self.release_times is None else t - float(self.release_times[i])
        return Touchdown(t=t, time_of_fall=fall, point=point, velocity=velocity,
                         speed=math.hypot(*velocity), target=target,
                         miss_distance=math.dist(point, target))

    @staticmethod
    def merge(parts):
        """Concatenate the results of consecutive chunks of cases into one."""
        first = parts[0]
        arrays = {}
        for name in ('headings', 'status', 'landing_time', 't_eq', 't_final', 'steps',
                     'peak_tension', 'peak_tension_time', 'theta_max', 'initial_tension',
                     'release_altitudes', 'release_times'):
            arrays[name] = np.concatenate([getattr(p, name) for p in parts])
        for name in ('targets', 'landing_state', 'state_eq', 'state_final',
                     'stage_peak_tension', 'stage_peak_tension_time', 'disreef_time'):
            arrays[name] = np.concatenate([getattr(p, name) for p in parts], axis=1)
        return SpatialBatchResult(
            configs=[c for p in parts for c in p.configs], dt=first.dt, t_end=first.t_end,
            errors=[e for p in parts for e in p.errors],
            approach=[a for p in parts for a in p.approach], **arrays)


def _per_case(name, value, n, width=None):
    """Return ``value`` as one entry per case: a scalar (or pair) for all, or a sequence of n."""
    if width is None:
        if value is None or isinstance(value, numbers.Real):
            return [None if value is None else float(value)] * n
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
        targets=(0.0, 0.0), winds=None, atmospheres=None, cut_delays=None,
        t_end=DEFAULT_T_END, chunk_size=None, workers=1, aircraft_tracks='air',
        release_times=0.0):
    """
    Fly every configuration of ``configs`` from release to the ground with step ``dt``.

    Each of ``headings`` (rad), ``release_altitudes`` (m), ``aircraft_starts`` ((x, y), m),
    ``targets`` ((x, y), m), ``winds`` (wind models, ``None``: still air) and ``atmospheres``
    (``None``: the configuration's constant density) is one value for all cases or a sequence
    with one per case, as :class:`~.spatial.SpatialSimulator` takes them; a
    :class:`.wind_ensemble.WindEnsemble` of n members gives case i member i's wind.

    :param dt: the fixed step, in s, for every case.
    :param cut_delays: the delay after release of a ``reefing_cut`` command, in s, one for all
        or one per case; rounded to whole steps, as the single-case core applies a command at
        a step boundary (it cuts the next stage: the first, unless a cutter has fired). The
        reefed canopy holds its area until then. ``None`` (or a ``None`` entry): as the
        single-case core starts a released drop, a command at release (the report's cut) for
        a canopy whose first stage has no cutter, none for one whose cutters disreef it.
    :param t_end: give up on a case still in the air at this time after its release, in s.
    :param release_times: when each case leaves the aircraft, s (one for all or one per case;
        default 0): a later bundle of a stick (:mod:`.stick`), which flies from then on
        through the air of then (a gust history's time). Its ``aircraft_starts`` and
        ``release_altitudes`` are where the aircraft is then.
    :param aircraft_tracks: the aircraft's run-in (:data:`.engine.AIRCRAFT_TRACKS`), one for
        all or one per case: 'ground' releases with the air velocity that holds the track
        along the heading in the mean wind at the release (a case whose mean wind it cannot
        crab into fails, with that reason).
    :param chunk_size: run the cases in consecutive chunks of at most this many (memory);
        ``None``: the one chunk rule (:func:`.cluster.chunk_size`, at most
        :data:`.batch.WIDEST`). The results do not depend on it.
    :param workers: processes to run the chunks on (``0``: one per CPU), forked by a
        :class:`~para2body_ros.studies.cluster.Runner`. The results do not depend on it.
    :returns: a :class:`SpatialBatchResult`.
    """
    configs, n_steps = check_run(configs, dt, t_end)
    n = len(configs)
    if isinstance(winds, WindEnsemble):
        if len(winds) != n:
            raise ValueError(f'winds is an ensemble of {len(winds)} members: accepted one '
                             f'member per configuration ({n})')
    else:
        winds = [engine.check_wind(w) for w in _models('winds', winds, n, 'velocity')]
    atmospheres = [engine.check_atmosphere(a) if not getattr(a, 'uniform', False) else a
                   for a in _models('atmospheres', atmospheres, n, 'density')]
    cases = list(zip(
        configs, _per_case('headings', headings, n),
        _per_case('release_altitudes', release_altitudes, n),
        _per_case('aircraft_starts', aircraft_starts, n, 2),
        _per_case('targets', targets, n, 2), atmospheres,
        [_cut_steps(d, dt, c)
         for d, c in zip(_per_case('cut_delays', cut_delays, n), configs)],
        _per_case('release_times', release_times, n)))
    for _, heading, altitude, start, target, _, _, t_release in cases:
        _check_scene(heading, altitude, start, target)
        if not (t_release >= 0.0 and math.isfinite(t_release)):
            raise ValueError(f'release time = {t_release!r} s is out of range: accepted '
                             '[0, inf) s')
    tracks = [aircraft_tracks] * n if isinstance(aircraft_tracks, str) else list(
        aircraft_tracks)
    if len(tracks) != n:
        raise ValueError(f'aircraft_tracks has {len(tracks)} entries: accepted one, or one per '
                         f'configuration ({n})')
    for track in tracks:
        engine.check_track(track)
    if not (chunk_size is None or isinstance(chunk_size, numbers.Integral) and chunk_size >= 1):
        raise ValueError(f'chunk_size = {chunk_size!r} is out of range: accepted an integer '
                         '>= 1 or None')
    plan = Plan(cases, winds, dt, t_end, n_steps, tracks)
    with cluster.Runner(workers) as runner:
        parts = list(runner.chunks(run_chunk, plan, runner.bounds(n, WIDEST, chunk_size),
                                   'spatial_batch'))
    return parts[0] if len(parts) == 1 else SpatialBatchResult.merge(parts)


def _check_scene(heading, altitude, start, target):
    """Refuse a heading, altitude or point that the single-case core refuses (one line)."""
    if not math.isfinite(heading):
        raise ValueError(f'heading = {heading!r} rad is out of range: accepted a finite number')
    if not (altitude > 0.0 and math.isfinite(altitude)):
        raise ValueError(f'release_altitude = {altitude!r} m is out of range: accepted '
                         '(0, inf) m')
    for name, point in (('aircraft_start', start), ('target', target)):
        if not all(math.isfinite(v) for v in point):
            raise ValueError(f'{name} = {tuple(point)!r} m is out of range: accepted (x, y), '
                             'two finite numbers in m')


def _cut_steps(delay, dt, config):
    """Return the whole steps from release to a reefing cut ``delay`` s after it (-1: none)."""
    if delay is None:
        return engine.release_cut_step(config)
    if not (delay >= 0.0 and math.isfinite(delay)):
        raise ValueError(f'cut delay = {delay!r} s is out of range: accepted [0, inf) s')
    return round(delay / dt)


@dataclass(frozen=True)
class Plan:
    """What every chunk of a :func:`run` shares: the checked cases, their winds, the step."""

    cases: list
    winds: object
    dt: float
    t_end: float
    n_steps: int
    tracks: list = None


def run_chunk(plan, lo, hi):
    """Fly cases ``lo`` to ``hi - 1`` of a :class:`Plan`; return a :class:`SpatialBatchResult`."""
    winds = plan.winds
    winds = (winds, np.arange(lo, hi)) if isinstance(winds, WindEnsemble) else winds[lo:hi]
    cases, dt, t_end, n_steps = plan.cases[lo:hi], plan.dt, plan.t_end, plan.n_steps
    rows, flown = [], []
    tracks = ['air'] * (hi - lo) if plan.tracks is None else plan.tracks[lo:hi]
    for (config, heading, altitude, start, _, atmosphere, _, t_release), track in zip(cases,
                                                                                      tracks):
        if atmosphere is not None and getattr(atmosphere, 'uniform', False):
            # One density everywhere: the configuration's constant density, as the core has it.
            config = dataclasses.replace(config, air_density=atmosphere.density(0.0))
            atmosphere = None
        flown.append(config)
        rows.append(engine.parameters(config, heading=heading,
                                      start=(start[0], start[1], altitude), ground_z=0.0,
                                      atmosphere=atmosphere, track=track, start_t=t_release))
    flights = engine.fly(np.array(rows), [c[6] for c in cases], winds, dt, n_steps)
    status = flights.status
    failed = status == layout.STATUS_FAILED
    landed = status == layout.STATUS_LANDED
    # The peak counts the tension at the contact point at the end of the step of contact.
    contact = landed & (flights.contact_tension > flights.peak_tension)
    out = outcomes(flights, lambda states: states.T.copy(), np.asarray)
    out.update({
        'status': np.where(failed, _FAILED, np.where(landed, _LANDED, _T_END)),
        'landing_time': flights.landing_t, 'landing_state': flights.landing_state.T.copy(),
        'peak_tension': np.where(contact, flights.contact_tension, flights.peak_tension),
        'peak_tension_time': np.where(contact, flights.t_final, flights.peak_tension_t),
        'stage_peak_tension': flights.stage_peak_tension.T.copy(),
        'stage_peak_tension_time': flights.stage_peak_tension_t.T.copy(),
        'disreef_time': flights.disreef_t.T.copy()})
    # The contact tension counts in the stage the canopy is in at contact, as in the peak.
    final = np.sum(np.isfinite(out['disreef_time']), axis=0)
    drops = np.arange(len(rows))
    held = out['stage_peak_tension'][final, drops]
    higher = landed & ~(flights.contact_tension <= held)
    out['stage_peak_tension'][final[higher], drops[higher]] = flights.contact_tension[higher]
    out['stage_peak_tension_time'][final[higher], drops[higher]] = flights.t_final[higher]
    blank_failed(out, failed, ('landing_time',), ('landing_state', 'stage_peak_tension',
                                                  'stage_peak_tension_time'))
    return SpatialBatchResult(
        configs=[c[0] for c in cases], dt=dt, t_end=t_end,
        headings=np.array([c[1] for c in cases], dtype=float),
        release_altitudes=np.array([c[2] for c in cases], dtype=float),
        release_times=np.array([c[7] for c in cases], dtype=float),
        targets=np.array([c[4] for c in cases], dtype=float).T.copy(), **out)
