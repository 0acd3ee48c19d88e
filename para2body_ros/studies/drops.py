"""
Drops to the ground: each configuration of a sweep flown from release to ground contact.

Used by ``sweep --to-ground``: the spatial batch engine (:mod:`~.physics.spatial_batch`, wide
chunks of drops) or the spatial single-case core (:class:`~.physics.spatial.SpatialSimulator`,
one drop at a time) flies each grid point in its wind, at its heading, from the release
altitude to the ground plane, in worker processes or on Dask. doc/studies.md, "sweep",
"Drops to the ground in the wind".
"""

import array
from dataclasses import dataclass
import math

import numpy as np

from . import scans as scanning
from ..physics import EventKind, Para2BodyError, SimulationError
from ..physics.batch import step_count
from ..physics.scenario import DEFAULT as DEFAULT_SCENARIO
from ..physics.scenario import Scenario, ScenarioView
from ..physics.simulator import tension
from ..physics.spatial import SpatialSimulator
from ..physics.summary import classify, RunTracker
from ..physics.units import FT, LBF
from ..physics.wind import build_wind, DrydenTurbulence, read_profile_rows, W20_HEIGHT_M

FALL_FACTOR = 2.0
"""A run without ``--t-end`` is given up at FALL_FACTOR x (release altitude / V_t) + ...

V_t is the configuration's terminal speed (``AirdropConfig.terminal_speed``), the steady
descent speed in still air at its density."""

FALL_MARGIN_S = 60.0
"""... + FALL_MARGIN_S, in s: room for the deployment, the gusts and a slow start."""

NO_ESTIMATE_T_END = 300.0
"""The bound, in s, of a run whose terminal speed V_t is 0 or infinite (gravity or all drag
off): no time of fall can be estimated, so the planar default of ``--t-end`` holds."""

STATUSES = ('landed', 't_end', 'failed')
"""A drop's status: on the ground, given up at its bound, or failed (error given)."""


@dataclass(frozen=True)
class DropPlan(ScenarioView):
    """
    What every drop of a sweep shares.

    :ivar dt: the fixed step, s.
    :ivar scenario: the :class:`~.physics.scenario.Scenario` of every drop: its release
        altitude, target (``map``, whose origin is the release point), wind profile file and
        turbulence level; each grid point's flight fields (heading, wind) replace its own.
    :ivar t_end: the bound of every run, s; ``None``: each run's :func:`fall_bound`.
    :ivar state_time: the time of the state each object reports (``state_5s``), s.
    """

    dt: float
    scenario: Scenario = DEFAULT_SCENARIO
    t_end: object = None
    state_time: float = 5.0


def fall_bound(config, release_altitude):
    """
    Return the time, in s, at which a drop from ``release_altitude`` (m) is given up.

    FALL_FACTOR x the estimated time of fall (release altitude / terminal speed) plus
    FALL_MARGIN_S; NO_ESTIMATE_T_END when the terminal speed is 0 or infinite.
    """
    v_t = config.terminal_speed
    if v_t > 0.0 and math.isfinite(v_t):
        return FALL_FACTOR * release_altitude / v_t + FALL_MARGIN_S
    return NO_ESTIMATE_T_END


def wind_of(flight, plan):
    """
    Return the wind model of one drop: its flight fields composed as the node composes them.

    :param flight: the flight fields of a grid point (:data:`.scans.FLIGHT_DEFAULTS` keys).
    :raises InvalidConfigError: for a bad value, WindFileError for a bad profile file.
    """
    return build_wind(flight['wind_east'], flight['wind_north'],
                      reference_height_m=flight['wind_reference_height'],
                      shear_exponent=flight['wind_shear_exponent'],
                      profile_file=plan.profile_file, turbulence=plan.turbulence,
                      turbulence_seed=int(flight['turbulence_seed']))


@dataclass(frozen=True)
class DropResult:
    """
    One drop's figures, SI; NaN (or ``None``) for what the run did not reach.

    The summary figures are those of :class:`~.physics.summary.RunSummary`, with the line
    angle theta taken in the vertical plane of the track (0: the cargo straight ahead of the
    parachute, 90 deg: below it). ``state`` is the state nearest ``plan.state_time`` in that
    plane (``sweep``'s ``state_5s`` keys, imperial, plus the lateral offsets ``y_c_ft`` and
    ``y_p_ft`` to the left of the track), or ``None``. ``landing`` is the landing point
    (east, north) relative to the cargo's position at release, m. A staged canopy (N
    ``reefing_stages``) adds ``stage_peak_tension`` (each stage's peak, N + 1 of them, N + 1 the
    open canopy; NaN: not flown) and ``stage_cut_time`` (each disreef, from release), s.
    """

    status: str
    error: object
    t_end: float
    initial_tension: float = math.nan
    altitude_loss: float = math.nan
    equilibrium_time: float = math.nan
    peak_tension: float = math.nan
    peak_tension_time: float = math.nan
    theta_max: float = math.nan
    approach: object = None
    state: object = None
    landing: object = None
    time_of_fall: float = math.nan
    landing_speed: float = math.nan
    miss_distance: float = math.nan
    stage_peak_tension: tuple = ()
    stage_cut_time: tuple = ()


def stage_count(config):
    """Return the reefing stages N of a staged canopy (0: the report's single stage)."""
    return len(config.stages) if config.reefing_stages else 0


class _Tracker:
    """The figures of :func:`~.physics.summary.summarize`, kept step by step (no history)."""

    def __init__(self, config, heading, origin, state_time):
        self.config = config
        self.forward = (math.cos(heading), math.sin(heading))
        self.origin = origin
        self.state_time = state_time
        self.peak_tension = -math.inf
        self.peak_tension_time = math.nan
        self.theta = array.array('d')  # theta up to equilibrium, for the approach class
        self.collecting = True
        self.best = None  # (|t - state_time|, t, y, tension) of the step nearest state_time

    def theta_of(self, y):
        cos, sin = self.forward
        dx = (y[0] - y[6]) * cos + (y[1] - y[7]) * sin
        dz = y[8] - y[2]  # down, as the report's z
        return math.atan2(dz, dx)

    def step(self, t, y, tension, equilibrium_time=None):
        """Take a step's end at time ``t`` (from release) with state ``y`` and ``tension``."""
        if tension > self.peak_tension:
            self.peak_tension, self.peak_tension_time = tension, t
        if equilibrium_time is not None:
            self.collecting = t <= equilibrium_time
        if self.collecting:
            self.theta.append(self.theta_of(y))
        if equilibrium_time is not None:
            self.collecting = False
        gap = abs(t - self.state_time)
        if self.best is None or gap < self.best[0]:
            self.best = (gap, t, tuple(float(v) for v in y), tension)

    def state(self, dt):
        """Return the ``state_5s`` object of the step nearest the state time, or ``None``."""
        gap, t, y, tension = self.best
        if gap > 0.5 * dt + 1e-9:
            return None  # the run ended before the state time
        cos, sin = self.forward
        x0, y0, z0 = self.origin

        def along(px, py):
            return (px - x0) * cos + (py - y0) * sin

        def left(px, py):
            return -(px - x0) * sin + (py - y0) * cos
        out = {'t_s': t}
        for body, first in (('c', 0), ('p', 6)):
            px, py, pz, vx, vy, vz = y[first:first + 6]
            u = vx * cos + vy * sin
            w = -vz
            out.update({
                f'x_{body}_ft': along(px, py) / FT, f'z_{body}_ft': (z0 - pz) / FT,
                f'V_{body}_fps': math.hypot(u, w) / FT,
                f'phi_{body}_deg': math.degrees(math.atan2(w, u)),
            })
        ordered = {key: out[key] for key in ('t_s', 'x_c_ft', 'z_c_ft', 'V_c_fps', 'phi_c_deg',
                                             'x_p_ft', 'z_p_ft', 'V_p_fps', 'phi_p_deg')}
        ordered['theta_deg'] = math.degrees(self.theta_of(y))
        ordered['tension_lbf'] = tension / LBF
        ordered['y_c_ft'] = left(y[0], y[1]) / FT
        ordered['y_p_ft'] = left(y[6], y[7]) / FT
        return ordered


def fly(config, flight, plan):
    """
    Fly one drop from release to the ground plane; return its :class:`DropResult`.

    The cargo leaves the aircraft at the start (t = 0) at ``plan.release_altitude`` above the
    ground plane, at the map point (0, 0); the run ends at ground contact or at its bound
    (``plan.t_end``, else :func:`fall_bound`).

    :param config: an :class:`~.physics.config.AirdropConfig`.
    :param flight: the flight fields (:data:`.scans.FLIGHT_DEFAULTS` keys, SI).
    """
    dt = plan.dt
    t_end = plan.t_end if plan.t_end is not None else fall_bound(config, plan.release_altitude)
    heading = flight['heading']
    target = plan.target if plan.target is not None else (0.0, 0.0)
    try:
        sim = SpatialSimulator(config, heading=heading, release_altitude=plan.release_altitude,
                               target=target, wind=wind_of(flight, plan),
                               aircraft_track=plan.scenario.aircraft_track)
    except (Para2BodyError, ValueError) as error:
        return DropResult('failed', str(error), t_end)
    release = next(e for e in sim.events if e.kind is EventKind.RELEASE).sample
    tracker = _Tracker(config, heading, release.position_c, plan.state_time)
    tracker.step(sim.t, sim.state, sim.tension)
    stages = RunTracker(max(stage_count(config), 1))
    for event in sim.events:
        stages.add(event)
    equilibrium = None
    try:
        for _ in range(step_count(t_end, dt)):
            events = sim.step(dt)
            t_eq = None
            for event in events:
                if event.kind is EventKind.EQUILIBRIUM:
                    equilibrium = event
                    t_eq = event.t
            tracker.step(sim.t, sim.state, sim.tension, t_eq)
            stages.step(sim.t, sim.tension, events)
            if sim.touchdown is not None:
                break
    except SimulationError as error:
        return DropResult('failed', str(error), t_end)
    theta = np.frombuffer(tracker.theta, dtype=float)
    touchdown = sim.touchdown
    landed = {}
    if touchdown is not None:
        landed = {
            'landing': tuple(p - o for p, o in zip(touchdown.point, release.position_c[:2])),
            'time_of_fall': touchdown.time_of_fall, 'landing_speed': touchdown.speed,
            'miss_distance': touchdown.miss_distance if plan.target is not None else math.nan,
        }
    return DropResult(
        status='landed' if touchdown is not None else 't_end', error=None, t_end=t_end,
        initial_tension=release.tension,
        altitude_loss=(release.altitude_c - equilibrium.sample.altitude_c
                       if equilibrium is not None else math.nan),
        equilibrium_time=equilibrium.t - sim.release_time if equilibrium else math.nan,
        peak_tension=tracker.peak_tension, peak_tension_time=tracker.peak_tension_time,
        theta_max=float(theta.max()), approach=classify(theta, config.equilibrium_band),
        state=tracker.state(dt), **_stage_figures(config, stages, sim.release_time), **landed)


def _stage_figures(config, tracker, release_time):
    """Return a staged canopy's ``stage_peak_tension`` and ``stage_cut_time`` of a run."""
    if not stage_count(config):
        return {}
    summary = tracker.summary()
    return {
        'stage_peak_tension': tuple(math.nan if v is None else v
                                    for v in summary['stage_peak_tension_n']),
        'stage_cut_time': tuple(math.nan if v is None else v - release_time
                                for v in summary['stage_cut_times_s'])}


DEFAULT_CHUNK = 2000
"""Drops per chunk of the batch engine by default: wide arrays, a few chunks per worker."""

ENGINES = ('auto', 'batch', 'single')
"""The engines of :func:`fly_all`: by group size, the spatial batch engine, the single core."""

BATCH_MIN_DROPS = 32
"""The fewest drops of a batch group that ``auto`` flies on the batch engine (measured: a batch
of case 1 from 457.2 m at dt = 10 ms costs about 2.5 s whatever its width up to hundreds of
drops, a single-case drop 0.07 to 0.12 s, on this machine)."""


WIND_FIELDS = ('wind_east', 'wind_north', 'wind_reference_height', 'wind_shear_exponent',
               'turbulence_seed')
"""The flight fields a drop's wind is built from."""


def _wind_key(flight):
    return tuple(float(flight[name]) for name in WIND_FIELDS)


def _state_step(plan):
    """Return the step whose end is nearest ``plan.state_time`` (the earlier one on a tie)."""
    below = math.floor(plan.state_time / plan.dt)
    gaps = [(abs(k * plan.dt - plan.state_time), k) for k in (below, below + 1) if k >= 0]
    return min(gaps)[1]


def fly_batch(jobs, plan):
    """
    Fly the drops ``jobs`` (``[(config, flight)]``) on the spatial batch engine.

    Returns the :class:`DropResult` of each, as :func:`fly` gives it (to 1e-9). The drops that
    share a bound and a gust history fly as one batch (:func:`.physics.spatial_batch.run`) in
    one :class:`~.physics.wind_ensemble.WindEnsemble` of their winds (one numpy pass per stage
    for all of them); ``state`` is read from a second batch flown to the step nearest
    ``plan.state_time``. A drop whose batch peak tension comes after its ground contact (the
    engine counts the step end past contact, the core does not) is flown by :func:`fly`. Every
    operation of the engine is element-wise over the drops, so a drop's numbers do not depend
    on the other drops of ``jobs``. A batch the engine refuses as a whole is flown drop by drop
    by :func:`fly`, which names each drop's error.
    """
    results = [None] * len(jobs)
    rows = read_profile_rows(plan.profile_file) if plan.profile_file else None
    for key, members in batch_groups(jobs, plan).items():
        group = [jobs[k] for k in members]
        try:
            if key is None:
                raise ValueError('wind fields the node refuses')
            t_end, gusts = key
            flown = _fly_group(group, _ensemble(group, plan, rows, gusts), plan, t_end)
        except (Para2BodyError, ValueError):
            flown = [fly(config, flight, plan) for config, flight in group]
        for k, result in zip(members, flown):
            results[k] = result
    return results


def _ensemble(jobs, plan, rows, gusts):
    """Return the WindEnsemble of the drops ``jobs``' winds (their gusts: ``gusts``' model)."""
    from ..physics.wind_ensemble import WindEnsemble

    def column(name):
        return [f[name] for _, f in jobs]
    turbulence = None
    if gusts is not None:
        seed, axis = gusts
        turbulence = DrydenTurbulence(plan.turbulence, seed, axis_yaw_rad=axis)
    return WindEnsemble(column('wind_east'), column('wind_north'),
                        shear_exponent=column('wind_shear_exponent'),
                        reference_height=column('wind_reference_height'), profile_rows=rows,
                        turbulence=turbulence)


def _gusts_key(flight, plan, rows):
    """
    Return ``(seed, axis)`` of a drop's gust history (``None``: no turbulence), as build_wind.

    The longitudinal axis is along the mean wind at 20 ft (east when that is calm).
    """
    if plan.turbulence == 'none':
        return None
    mean = _ensemble([(None, flight)], plan, rows, None).member(0).mean_velocity(W20_HEIGHT_M)
    axis = math.atan2(mean[1], mean[0]) if mean[0] != 0.0 or mean[1] != 0.0 else 0.0
    return int(flight['turbulence_seed']), axis


def _fly_group(jobs, winds, plan, t_end):
    """Fly drops of one bound ``t_end`` in the wind(s) ``winds``; return their DropResults."""
    from ..physics import spatial_batch
    configs = [c for c, _ in jobs]
    headings = [f['heading'] for _, f in jobs]
    target = plan.target if plan.target is not None else (0.0, 0.0)

    def run(until):
        return spatial_batch.run(configs, plan.dt, headings=headings,
                                 release_altitudes=plan.release_altitude, targets=target,
                                 winds=winds, t_end=until,
                                 aircraft_tracks=plan.scenario.aircraft_track)
    full = run(t_end)
    k_state = _state_step(plan)
    probe = run(k_state * plan.dt) if 0 < k_state * plan.dt <= t_end else None
    origin = (0.0, 0.0, plan.release_altitude)  # the cargo at release, below the aircraft
    out = []
    for i, (config, heading) in enumerate(zip(configs, headings)):
        status = full.status_name(i)
        if status == 'failed':
            out.append(DropResult('failed', full.errors[i], t_end))
            continue
        state = None
        if probe is not None and probe.status_name(i) == 't_end':
            # Still in the air at the state step: its end state, as the core's tracker sees it.
            y = probe.state_final[:, i]
            tracker = _Tracker(config, heading, origin, plan.state_time)
            tracker.step(float(probe.t_final[i]), y,
                         tension(math.hypot(y[6] - y[0], y[7] - y[1], y[8] - y[2]),
                                 config.line_stiffness, config.line_length))
            state = tracker.state(plan.dt)
        landed = {}
        if status == 'landed' and full.peak_tension_time[i] > full.time_of_fall[i]:
            # The engine's peak is the tension at the end of the step of ground contact, where
            # the core reads none (the cargo is down): a drop that lands in its opening shock.
            # The core flies it; the core's peak is the largest tension before contact.
            out.append(fly(config, jobs[i][1], plan))
            continue
        if status == 'landed':
            landed = {
                'landing': tuple(float(v) for v in full.landing_point[:, i]),
                'time_of_fall': float(full.time_of_fall[i]),
                'landing_speed': float(full.landing_speed[i]),
                'miss_distance': (float(full.miss_distance[i]) if plan.target is not None
                                  else math.nan),
            }
        out.append(DropResult(
            status=status, error=None, t_end=t_end,
            initial_tension=float(full.initial_tension[i]),
            altitude_loss=float(full.altitude_loss[i]),
            equilibrium_time=float(full.equilibrium_time[i]),
            peak_tension=float(full.peak_tension[i]),
            peak_tension_time=float(full.peak_tension_time[i]),
            theta_max=float(full.theta_max[i]), approach=full.approach[i], state=state,
            **_batch_stage_figures(config, full, i), **landed))
    return out


def _batch_stage_figures(config, full, i):
    """Return a staged canopy's stage figures of drop ``i`` of a spatial batch result."""
    n = stage_count(config)
    if not n:
        return {}
    return {'stage_peak_tension': tuple(float(v) for v in full.stage_peak_tension[:n + 1, i]),
            'stage_cut_time': tuple(float(v) for v in full.disreef_time[:n, i])}


def fly_chunk(shared, lo, hi):
    """
    Fly the drops at positions ``lo`` to ``hi - 1`` of a run's order; a chunk task.

    ``shared`` is ``(jobs, plan, order, engines)``: the drops, the :class:`DropPlan`, the
    permutation that puts the drops of one batch group side by side, and the engine of each
    position (one for the whole chunk).
    """
    jobs, plan, order, engines = shared
    chunk = [jobs[k] for k in order[lo:hi]]
    if engines[lo] == 'single':
        return [fly(config, flight, plan) for config, flight in chunk]
    return fly_batch(chunk, plan)


def batch_groups(jobs, plan):
    """
    Return the drops of ``jobs`` by batch group: ``{(bound, gust history): [index]}``.

    The drops of a group can fly as one batch in one wind ensemble; a drop whose wind fields
    the node would refuse has the group ``None`` (:func:`fly` reports its error).
    """
    rows = read_profile_rows(plan.profile_file) if plan.profile_file else None
    groups, checked = {}, {}
    for k, (config, flight) in enumerate(jobs):
        key = _wind_key(flight)
        if key not in checked:
            try:
                wind_of(flight, plan)
                checked[key] = _gusts_key(flight, plan, rows)
            except (Para2BodyError, ValueError):
                checked[key] = ValueError
        if checked[key] is ValueError:
            groups.setdefault(None, []).append(k)
            continue
        t_end = plan.t_end if plan.t_end is not None else fall_bound(config,
                                                                     plan.release_altitude)
        groups.setdefault((t_end, checked[key]), []).append(k)
    return groups


def fly_all(points, plan, *, workers=1, progress=None, engine='auto',
            chunk_size=None, runner=None):
    """
    Fly every grid point (:class:`.scans.Point`) to the ground; return their DropResults.

    The one place where the engine of the drops is chosen. The drops are grouped by bound and
    gust history (:func:`batch_groups`); ``'batch'`` flies every group on the spatial batch
    engine in chunks of ``chunk_size`` drops (``None``: :meth:`.cluster.Runner.chunk_size`, at
    most :data:`DEFAULT_CHUNK`) (:func:`fly_batch`), ``'single'`` every
    drop on the single-case core (:func:`fly`), ``'auto'`` a group of at least
    :data:`BATCH_MIN_DROPS` drops on the batch engine and a smaller one on the single-case
    core (a batch costs about as much as that many single drops). A drop's engine depends on
    the grid alone, and the batch engine's numbers not on the other drops of a batch, so the
    results do not depend on the workers or the chunking. The chunks run on ``workers``
    forked processes (``0``: one per CPU), or on the :class:`.cluster.Runner` ``runner``.

    :param progress: ``progress(done, total)``, called as the chunks finish.
    """
    from . import cluster
    if engine not in ENGINES:
        raise ValueError(f'engine {engine!r} is unknown: accepted {", ".join(ENGINES)}')
    jobs = [(p.config, p.flight) for p in points]
    total = len(jobs)
    if runner is None:
        runner = cluster.Runner(workers)
    order, engines, bounds = [], [], []
    for key, members in batch_groups(jobs, plan).items():
        batched = key is not None and (engine == 'batch' or (
            engine == 'auto' and len(members) >= BATCH_MIN_DROPS))
        if batched or runner.client is not None:
            size = runner.chunk_size(len(members), DEFAULT_CHUNK, chunk_size)
        else:
            size = 1  # the single-case core gains nothing from wide chunks: one drop a task
        first = len(order)
        order.extend(members)
        engines.extend(['batch' if batched else 'single'] * len(members))
        bounds.extend((lo, min(lo + size, len(order))) for lo in range(first, len(order), size))
    results = [None] * total
    done = 0
    parts = runner.chunks(fly_chunk, (jobs, plan, order, engines), bounds, 'drops')
    for (lo, hi), part in zip(bounds, parts):
        for k, result in zip(order[lo:hi], part):
            results[k] = result
        done += hi - lo
        if progress:
            progress(done, total)
    return results


GROUND_COLUMNS = ('landing_east_m', 'landing_north_m', 'time_of_fall_s', 'landing_speed_mps')
"""The keys a drop adds to ``sweep``'s JSON objects (``miss_distance_m`` too, with a target)."""


def record(point, scans, result, plan, reference=None):
    """
    Return the JSON object of one drop: the keys of :func:`.scans.record`, then the landing.

    :param result: the point's :class:`DropResult`.
    :param reference: the table's ``(S_De ft, V_e fps)`` to report, or ``None``.
    """
    config = point.config
    s_de = config.penetration
    finite = scanning.finite
    landed = result.status == 'landed'
    east, north = result.landing if result.landing is not None else (math.nan, math.nan)
    obj = {
        'case': point.case,
        'scan': {s.label: v for s, v in zip(scans, point.values)},
        'status': result.status,
        'error': result.error,
        'L': finite(config.line_length / s_de),
        't_f_s': config.filling_time,
        'momentum_form': config.momentum_form,
        'dt_s': plan.dt,
        'S_De_ft': finite(s_de, FT),
        'V_e_fps': finite(config.model_equilibrium_speed, FT),
        'S_De_table_ft': reference[0] if reference else None,
        'V_e_table_fps': reference[1] if reference else None,
        'reef_time_s': config.reef_time,
        'reef_time_clamped': config.reef_time_clamped,
        'initial_tension_over_W_c': scanning.per_weight(result.initial_tension, config),
        'z_eq_ft': finite(result.altitude_loss, FT),
        'z_eq_over_SDe': finite(result.altitude_loss, s_de),
        't_eq_s': finite(result.equilibrium_time),
        'theta_max_deg': finite(math.degrees(result.theta_max)),
        'peak_tension_lbf': finite(result.peak_tension, LBF),
        'peak_tension_time_s': finite(result.peak_tension_time),
        'class': result.approach if math.isfinite(result.equilibrium_time) else None,
        'state_5s': result.state,
        'release_altitude_m': plan.release_altitude,
        'landing_east_m': finite(east) if landed else None,
        'landing_north_m': finite(north) if landed else None,
        'time_of_fall_s': finite(result.time_of_fall) if landed else None,
        'landing_speed_mps': finite(result.landing_speed) if landed else None,
    }
    if plan.target is not None:
        obj['miss_distance_m'] = finite(result.miss_distance) if landed else None
    for j, t in enumerate(result.stage_cut_time, 1):  # a staged canopy's stages
        obj[f'stage_{j}_cut_time_s'] = finite(t)
    for j, peak in enumerate(result.stage_peak_tension, 1):
        obj[f'stage_{j}_peak_tension_lbf'] = finite(peak, LBF)
    return obj


def stage_columns(configs):
    """
    Return the CSV columns of the stages of the most-staged canopy of ``configs``.

    ``stage_K_cut_time_s``, K = 1 .. N, and ``stage_K_peak_tension_lbf``, K = 1 .. N + 1 (N + 1
    the open canopy); none for the report's single stage. A drop of fewer stages leaves the
    cells of the stages it has not empty.
    """
    n = max((stage_count(c) for c in configs), default=0)
    if not n:
        return ()
    return (tuple(f'stage_{j}_cut_time_s' for j in range(1, n + 1))
            + tuple(f'stage_{j}_peak_tension_lbf' for j in range(1, n + 2)))
