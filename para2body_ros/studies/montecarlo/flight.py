"""
Flying the drawn drops: a chunk of them on the spatial batch engine, and its results.

:func:`run_chunk` draws and flies drops ``lo`` to ``hi - 1`` of a :class:`.plan.Plan` in one
batch (:func:`fly`) and returns their :class:`Chunk`: inputs, results and JSON objects. A drop's
numbers depend only on the plan and its index, so any split of the drops (any chunking, worker
count and engine, :mod:`..cluster`) gives the same numbers.
"""

import dataclasses
from dataclasses import dataclass
import math

import numpy as np

from .plan import draw, nominal_value, STATUSES, TURBULENCE_WINDOW_S
from .. import cluster
from .. import dispersions as disp
from .. import scans as scanning
from ...physics import InvalidConfigError
from ...physics.engine import crab
from ...physics.reefing import MAX_STAGES, ReefingStage
from ...physics.spatial import air_direction
from ...physics.units import FT, LBF

WIDEST_CHUNK = 5000
"""The widest task by default, drops: the batch engine's cost per drop falls with the width
up to a few thousand (numpy's per-call overhead is spread over more drops), and a chunk's
arrays stay small (doc/studies.md, "Memory")."""


def _turbulence(plan):
    """Return the gust model the drops share (``None``: no turbulence): :attr:`Plan.gusts`."""
    return plan.gusts


def _ensemble(plan, inputs, turbulence):
    """Return the :class:`~..physics.wind_ensemble.WindEnsemble` of drops with ``inputs``."""
    from ...physics.wind_ensemble import WindEnsemble

    def column(name):
        nominal = nominal_value(plan, name)
        return [x.get(name, nominal) for x in inputs]
    layers = {}
    if plan.profile_rows is not None:
        k = len(plan.profile_rows)
        for prefix in disp.LAYER_FIELDS:
            layers[prefix] = np.array([column(f'{prefix}{row}') for row in range(1, k + 1)])
    return WindEnsemble(
        column('wind_east'), column('wind_north'), shear_exponent=column('wind_shear_exponent'),
        reference_height=column('wind_reference_height'), profile_rows=plan.profile_rows,
        layer_scale=layers.get('wind_speed_scale_'),
        layer_turn_deg=layers.get('wind_direction_offset_deg_'),
        speed_scale=column('wind_speed_scale'), turn_deg=column('wind_direction_offset_deg'),
        turbulence=turbulence,
        time_offset=[x.get(disp.TURBULENCE_OFFSET, 0.0) for x in inputs])


def _config_of(plan, inputs):
    changes = {k: v for k, v in inputs.items() if k in plan.config.__dataclass_fields__}
    stages = None
    for name, value in inputs.items():
        staged = disp.stage_field(name)
        if staged is None:
            continue
        if stages is None:  # the nominal stages, or the report's one stage made explicit
            stages = list(plan.config.reefing_stages or (ReefingStage(),))
        prefix, k = staged
        stages[k - 1] = dataclasses.replace(stages[k - 1],
                                            **{disp.STAGE_ATTRIBUTES[prefix]: value})
    if stages is not None:
        changes['reefing_stages'] = tuple(stages)
    return dataclasses.replace(plan.config, **changes) if changes else plan.config


def run_chunk(plan, lo, hi):
    """
    Draw and fly drops ``lo`` to ``hi - 1``; return their :class:`Chunk`.

    A drop's numbers depend only on the plan and its index (every operation of the batch engine
    is element-wise over the drops), so any split of the drops gives the same numbers.
    """
    return fly([(plan, i) for i in range(lo, hi)], lo)


def fly(items, lo=0):
    """
    Draw and fly the drops ``items``, ``[(plan, drop index)]``, in one batch; return a Chunk.

    The plans may differ in their configuration (the candidates of a robust optimisation, each
    with the same drops: common random numbers); they share the wind settings, step and bound
    of the first. The chunk's drops are numbered from ``lo``.
    """
    from ...physics import spatial_batch
    first = items[0][0]
    inputs = [draw(plan, i) for plan, i in items]
    configs, errors = [], [None] * len(items)
    for k, ((plan, _), x) in enumerate(zip(items, inputs)):
        try:
            configs.append(_config_of(plan, x))
        except InvalidConfigError as error:
            configs.append(None)
            errors[k] = str(error)
    turbulence = _turbulence(first)
    chunk = Chunk.empty(lo, lo + len(items), inputs, errors, first.bundles)
    if first.bundles > 1:
        return _fly_sticks(items, first, inputs, configs, chunk, turbulence)
    flying, headings, altitudes, starts = [], [], [], []
    # Every drop's wind in one ensemble (a member's numbers do not depend on the others).
    everyone = _ensemble(first, inputs, turbulence)
    track = first.scenario.aircraft_track
    for k, x in enumerate(inputs):
        config = configs[k]
        if config is None:
            continue
        # Released late (or early): the aircraft flew on for the delay at its ground velocity.
        heading, delay, direction = _aircraft(first, x, config)
        altitude = first.release_altitude + delay * config.aircraft_speed * direction[2]
        if not altitude > 0.0:
            chunk.errors[k] = (f'release_altitude = {altitude:g} m after '
                               f'{disp.RELEASE_DELAY} = {delay:g} s is out of range: accepted '
                               '(0, inf) m')
            continue
        try:
            velocity = _ground_velocity(first, config, heading, direction, everyone.member(k))
        except ValueError as error:
            chunk.errors[k] = str(error)
            continue
        flying.append(k)
        headings.append(heading)
        altitudes.append(altitude)
        starts.append(tuple(delay * velocity[a] for a in (0, 1)))
    if flying:
        ensemble = (everyone if len(flying) == len(inputs)
                    else _ensemble(first, [inputs[k] for k in flying], turbulence))
        target = first.target if first.target is not None else (0.0, 0.0)
        result = spatial_batch.run([configs[k] for k in flying], first.dt, headings=headings,
                                   release_altitudes=altitudes, aircraft_starts=starts,
                                   targets=target, winds=ensemble, t_end=first.t_end,
                                   cut_delays=[inputs[k].get(disp.CUT_DELAY)
                                               for k in flying], aircraft_tracks=track)
        chunk.fill(flying, [configs[k] for k in flying], result)
    chunk.configs = configs
    return chunk


def _fly_sticks(items, first, inputs, configs, chunk, turbulence):
    """
    Fly every drop's stick of K bundles (:mod:`...physics.stick`) in one batch; fill ``chunk``.

    Bundle j of a drop leaves at the drop's release (its ``release_delay_s``) plus its first
    j - 1 exit intervals (each drawn, or nominal), where the aircraft is then at its ground
    velocity in the drop's mean wind, and flies from that time on (``release_times``: the gusts
    of its own time); every bundle of a drop has the drop's configuration, wind and cut, and
    the aircraft flies the scene's run-in (``--aircraft-track``, as one drop's: 'ground' crabs
    into the drop's mean wind, so its exits lie on the track along its heading). The
    drop's own figures are bundle 1's; the chunk adds every bundle's landing and the stick's
    length, width and whether all K landed in the drop zone.
    """
    from ...physics import spatial_batch, stick
    k_bundles = first.bundles
    everyone = _ensemble(first, inputs, turbulence)
    flying, rows, headings, altitudes, starts, times, tracks = [], [], [], [], [], [], []
    track = first.scenario.aircraft_track
    for k, x in enumerate(inputs):
        config = configs[k]
        if config is None:
            continue
        heading, delay, direction = _aircraft(first, x, config)
        try:
            velocity = _ground_velocity(first, config, heading, direction, everyone.member(k))
        except ValueError as error:
            chunk.errors[k] = str(error)
            continue
        exits = stick.exit_times([x.get(disp.interval_name(i), nominal) for i, nominal in
                                  enumerate(first.exit_intervals, 1)])
        lowest = first.release_altitude + (delay + exits[-1]) * config.aircraft_speed \
            * direction[2]
        if not min(lowest, first.release_altitude + delay * config.aircraft_speed
                   * direction[2]) > 0.0:
            chunk.errors[k] = (f'release_altitude = {lowest:g} m at the last exit is out of '
                               'range: accepted (0, inf) m')
            continue
        flying.append(k)
        tracks.append(stick.track_direction(velocity, heading))
        for t in exits:
            rows.append(k)
            headings.append(heading)
            altitudes.append(first.release_altitude
                             + (delay + t) * config.aircraft_speed * direction[2])
            starts.append(tuple((delay + t) * velocity[a] for a in (0, 1)))
            times.append(t)
    if flying:
        ensemble = _ensemble(first, [inputs[k] for k in rows], turbulence)
        target = first.target if first.target is not None else (0.0, 0.0)
        result = spatial_batch.run([configs[k] for k in rows], first.dt, headings=headings,
                                   release_altitudes=altitudes, aircraft_starts=starts,
                                   targets=target, winds=ensemble, t_end=first.t_end,
                                   cut_delays=[inputs[k].get(disp.CUT_DELAY) for k in rows],
                                   release_times=times, aircraft_tracks=track)
        m = len(flying)
        lead = np.arange(m) * k_bundles  # bundle 1 of each drop
        chunk.fill(flying, [configs[k] for k in flying], _take(result, lead))
        landed = (result.status == 0).reshape(m, k_bundles)
        points = result.landing_point.reshape(2, m, k_bundles)
        points = np.where(landed[None], points, math.nan)
        falls = np.where(landed, result.time_of_fall.reshape(m, k_bundles), math.nan)
        track = np.array(tracks, dtype=float).T  # (2, m)
        length, width, _, _ = stick.footprint(points.transpose(0, 2, 1), track)
        rows_of = np.asarray(flying)
        chunk.bundle_east[rows_of] = points[0]
        chunk.bundle_north[rows_of] = points[1]
        chunk.bundle_time_of_fall[rows_of] = falls
        chunk.stick_length[rows_of] = length
        chunk.stick_width[rows_of] = width
        if first.drop_zone_size is not None:
            zone_track = np.array(nominal_track(first))[:, None] * np.ones((1, m))
            inside = stick.in_zone(points.transpose(0, 2, 1), zone_track, target,
                                   *first.drop_zone_size)
            chunk.in_zone[rows_of] = inside.astype(float)
        for j, k in enumerate(flying):  # a drop failed if any of its bundles did
            bad = [(b, result.errors[j * k_bundles + b]) for b in range(k_bundles)
                   if result.status[j * k_bundles + b] == 2]
            if bad:
                chunk.status[k] = 2
                chunk.errors[k] = f'bundle {bad[0][0] + 1}: {bad[0][1]}'
            elif not landed[j].all() and chunk.status[k] == 0:
                chunk.status[k] = 1  # a bundle still in the air at --t-end
    chunk.configs = configs
    return chunk


def _aircraft(first, x, config):
    """Return a drop's ``(heading, release delay, unit air direction)`` (its draws ``x``)."""
    heading = x.get('heading', first.flight['heading'])
    return (heading, x.get(disp.RELEASE_DELAY, 0.0),
            air_direction(heading, config.flight_path_angle))


def _ground_velocity(first, config, heading, direction, member):
    """
    Return the aircraft's horizontal ground velocity ``(east, north)`` in a drop's mean wind.

    On a 'ground' run-in it crabs into the drawn wind's mean at the release altitude, holding
    the track along its heading; on an 'air' one it flies along its heading, drifting.

    :raises ValueError: for a wind the aircraft cannot crab against (:func:`.engine.crab`).
    """
    wind = member.mean_velocity(first.release_altitude)
    if first.scenario.aircraft_track == 'ground':
        air = crab(config, wind[0], wind[1], heading, first.release_altitude)
    else:
        air = (config.aircraft_speed * direction[0], config.aircraft_speed * direction[1])
    return tuple(air[a] + wind[a] for a in (0, 1))


def nominal_track(plan):
    """
    Return the unit vector of the nominal ground track: the drop zone's length axis.

    The heading on a 'ground' track (``--aircraft-track``); the airspeed along the heading
    plus the nominal mean wind at the release altitude on an 'air' track.
    """
    from ...physics import stick
    if plan.scenario.aircraft_track == 'ground':
        return (math.cos(plan.flight['heading']), math.sin(plan.flight['heading']))
    from ...physics.wind_ensemble import WindEnsemble
    f = plan.flight
    nominal = WindEnsemble([f['wind_east']], [f['wind_north']],
                           shear_exponent=[f['wind_shear_exponent']],
                           reference_height=[f['wind_reference_height']],
                           profile_rows=plan.profile_rows)
    wind = nominal.member(0).mean_velocity(plan.release_altitude)
    direction = air_direction(f['heading'], plan.config.flight_path_angle)
    speed = plan.config.aircraft_speed
    return stick.track_direction((speed * direction[0] + wind[0],
                                  speed * direction[1] + wind[1]), f['heading'])


def _take(result, index):
    """Return the drops ``index`` of a :class:`~...physics.spatial_batch.SpatialBatchResult`."""
    fields = {}
    for field in dataclasses.fields(result):
        value = getattr(result, field.name)
        if isinstance(value, np.ndarray):
            value = value[..., index] if value.ndim > 1 else value[index]
        elif isinstance(value, list):
            value = [value[i] for i in index]
        fields[field.name] = value
    return type(result)(**fields)


@dataclass
class Chunk:
    """
    The drops ``lo`` to ``hi - 1`` of a run: their inputs and results, one entry per drop.

    Arrays in SI (NaN where a drop did not reach it); ``status`` indexes :data:`STATUSES`.
    """

    lo: int
    hi: int
    inputs: list
    errors: list
    status: np.ndarray
    east: np.ndarray
    north: np.ndarray
    time_of_fall: np.ndarray
    landing_speed: np.ndarray
    peak_tension: np.ndarray
    peak_tension_time: np.ndarray
    altitude_loss: np.ndarray
    equilibrium_time: np.ndarray
    theta_max: np.ndarray
    initial_tension: np.ndarray
    weight: np.ndarray
    approach: list
    configs: list = None
    stage_peak_tension: np.ndarray = None
    disreef_time: np.ndarray = None
    bundle_east: np.ndarray = None
    bundle_north: np.ndarray = None
    bundle_time_of_fall: np.ndarray = None
    stick_length: np.ndarray = None
    stick_width: np.ndarray = None
    in_zone: np.ndarray = None

    @classmethod
    def empty(cls, lo, hi, inputs, errors, bundles=1):
        """Return a chunk of failed drops (each filled in by :meth:`fill`)."""
        n = hi - lo

        def nan():
            return np.full(n, math.nan)
        chunk = cls(lo, hi, inputs, list(errors), np.full(n, 2, dtype=int), nan(), nan(),
                    nan(), nan(), nan(), nan(), nan(), nan(), nan(), nan(), nan(), [None] * n)
        chunk.stage_peak_tension = np.full((n, MAX_STAGES + 1), math.nan)
        chunk.disreef_time = np.full((n, MAX_STAGES), math.nan)
        if bundles > 1:  # a stick's: every bundle's landing, the footprint, in the zone
            chunk.bundle_east = np.full((n, bundles), math.nan)
            chunk.bundle_north = np.full((n, bundles), math.nan)
            chunk.bundle_time_of_fall = np.full((n, bundles), math.nan)
            chunk.stick_length, chunk.stick_width, chunk.in_zone = nan(), nan(), nan()
        return chunk

    def fill(self, rows, configs, result):
        """Take the :class:`~..physics.spatial_batch.SpatialBatchResult` of drops ``rows``."""
        rows = np.asarray(rows)
        self.status[rows] = result.status
        landed = result.status == 0
        point = result.landing_point
        self.east[rows] = np.where(landed, point[0], math.nan)
        self.north[rows] = np.where(landed, point[1], math.nan)
        self.time_of_fall[rows] = result.time_of_fall
        self.landing_speed[rows] = result.landing_speed
        self.peak_tension[rows] = result.peak_tension
        self.peak_tension_time[rows] = result.peak_tension_time
        self.altitude_loss[rows] = result.altitude_loss
        self.equilibrium_time[rows] = result.equilibrium_time
        self.theta_max[rows] = result.theta_max
        self.initial_tension[rows] = result.initial_tension
        self.stage_peak_tension[rows] = result.stage_peak_tension.T
        self.disreef_time[rows] = result.disreef_time.T
        self.weight[rows] = [c.cargo_mass * c.gravity for c in configs]
        for j, k in enumerate(rows):
            self.errors[k] = result.errors[j]
            self.approach[k] = (result.approach[j] if math.isfinite(result.t_eq[j]) else None)

    def __len__(self):
        """Return the number of drops."""
        return self.hi - self.lo

    def records(self, plan):
        """Return the JSON object of each drop: ``drop``, the drawn inputs, the results."""
        finite = scanning.finite
        out = []
        for k in range(len(self)):
            landed = self.status[k] == 0
            east, north = float(self.east[k]), float(self.north[k])
            weight = self.weight[k]
            obj = {'drop': self.lo + k}
            obj.update(self.inputs[k])
            config = self.configs[k] if self.configs else None
            s_de = config.penetration if config is not None else math.nan
            obj.update({
                'status': STATUSES[int(self.status[k])],
                'error': self.errors[k],
                'case': plan.case,
                'L': finite(config.line_length / s_de) if config else None,
                't_f_s': config.filling_time if config else None,
                'momentum_form': config.momentum_form if config else None,
                'dt_s': plan.dt,
                'S_De_ft': finite(s_de, FT),
                'V_e_fps': finite(config.model_equilibrium_speed, FT) if config else None,
                'reef_time_s': config.reef_time if config else None,
                'reef_time_clamped': config.reef_time_clamped if config else None,
                'release_altitude_m': plan.release_altitude,
                'landing_east_m': finite(east) if landed else None,
                'landing_north_m': finite(north) if landed else None,
                'time_of_fall_s': finite(self.time_of_fall[k]) if landed else None,
                'landing_speed_mps': finite(self.landing_speed[k]) if landed else None,
            })
            if plan.target is not None:
                obj['miss_distance_m'] = (finite(math.hypot(east - plan.target[0],
                                                            north - plan.target[1]))
                                          if landed else None)
            obj.update({
                'z_eq_m': finite(self.altitude_loss[k]),
                'z_eq_ft': finite(self.altitude_loss[k], FT),
                'z_eq_over_SDe': finite(self.altitude_loss[k], s_de),
                't_eq_s': finite(self.equilibrium_time[k]),
                'theta_max_deg': finite(math.degrees(self.theta_max[k])),
                'peak_tension_n': finite(self.peak_tension[k]),
                'peak_tension_lbf': finite(self.peak_tension[k], LBF),
                'peak_tension_time_s': finite(self.peak_tension_time[k]),
                'initial_tension_over_W_c': (finite(self.initial_tension[k] / weight)
                                             if weight > 0.0 else None),
                'class': self.approach[k],
            })
            if plan.bundles > 1:  # a stick: every bundle's landing, the footprint
                for b in range(plan.bundles):
                    down = math.isfinite(self.bundle_east[k, b])
                    obj[f'bundle_{b + 1}_landing_east_m'] = (
                        finite(self.bundle_east[k, b]) if down else None)
                    obj[f'bundle_{b + 1}_landing_north_m'] = (
                        finite(self.bundle_north[k, b]) if down else None)
                    obj[f'bundle_{b + 1}_time_of_fall_s'] = (
                        finite(self.bundle_time_of_fall[k, b]) if down else None)
                obj['stick_length_m'] = finite(self.stick_length[k])
                obj['stick_width_m'] = finite(self.stick_width[k])
                if plan.drop_zone_size is not None:
                    inside = self.in_zone[k]
                    obj['stick_in_zone'] = bool(inside) if math.isfinite(inside) else None
            for j in range(1, plan.stage_count + 1):  # a staged canopy's stages
                obj[f'stage_{j}_cut_time_s'] = finite(self.disreef_time[k, j - 1])
            for j in range(1, plan.stage_count + 2 if plan.stage_count else 1):
                obj[f'stage_{j}_peak_tension_n'] = finite(self.stage_peak_tension[k, j - 1])
            out.append(obj)
        return out


RESULT_COLUMNS = ('status', 'error', 'case', 'L', 't_f_s', 'momentum_form', 'dt_s', 'S_De_ft',
                  'V_e_fps', 'reef_time_s', 'reef_time_clamped', 'release_altitude_m',
                  'landing_east_m', 'landing_north_m', 'time_of_fall_s', 'landing_speed_mps',
                  'z_eq_m', 'z_eq_ft', 'z_eq_over_SDe', 't_eq_s', 'theta_max_deg',
                  'peak_tension_n', 'peak_tension_lbf', 'peak_tension_time_s',
                  'initial_tension_over_W_c', 'class')
"""The result keys of every drop's object (``miss_distance_m`` too, with a target)."""


def columns(plan):
    """
    Return the CSV columns: ``drop``, the drawn inputs, the results.

    A staged canopy adds each stage's disreef time and peak tension (``stage_K_cut_time_s``,
    K = 1 .. N; ``stage_K_peak_tension_n``, K = 1 .. N + 1, N + 1 the open canopy).
    """
    results = list(RESULT_COLUMNS)
    if plan.target is not None:
        results.insert(results.index('landing_speed_mps') + 1, 'miss_distance_m')
    results += stick_columns(plan)
    n = plan.stage_count
    if n:
        results += [f'stage_{j}_cut_time_s' for j in range(1, n + 1)]
        results += [f'stage_{j}_peak_tension_n' for j in range(1, n + 2)]
    return ['drop'] + plan.drawn_names + results


def stick_columns(plan):
    """Return a stick's columns (K > 1): every bundle's landing and fall, the footprint."""
    if plan.bundles == 1:
        return []
    out = [f'bundle_{b}_{key}' for b in range(1, plan.bundles + 1)
           for key in ('landing_east_m', 'landing_north_m', 'time_of_fall_s')]
    out += ['stick_length_m', 'stick_width_m']
    return out + (['stick_in_zone'] if plan.drop_zone_size is not None else [])


# Running the chunks (studies/cluster.py splits them).

chunk_bounds = cluster.chunk_bounds


def default_chunk_size(n, workers):
    """Return the drops per task of ``n`` drops on ``workers`` workers (the runner's rule)."""
    return cluster.chunk_size(n, workers, WIDEST_CHUNK)


def share_gusts(plan):
    """
    Draw the gust history the drops share, in this process, as far as any drop reads it.

    Before local workers fork, so that they inherit it instead of each drawing it again (the
    history of the turbulence window, some 180,000 samples, is seconds of Python); the samples
    are the same whoever draws them. A Dask worker draws its own from its copy of the plan.
    """
    if plan.gusts is not None:
        plan.gusts.history(TURBULENCE_WINDOW_S + plan.t_end)


def run_local(plan, bounds, workers=1):
    """Yield the :class:`Chunk` of each of ``bounds`` in order, on ``workers`` forked processes."""
    share_gusts(plan)
    yield from cluster.run_local(run_chunk, plan, bounds, workers)


DaskError = cluster.DaskError
dask_client = cluster.dask_client


def run_dask(plan, bounds, client):
    """
    Yield the :class:`Chunk` of each of ``bounds`` in order, computed on a Dask cluster.

    One task per chunk, retried on another worker if its worker dies; a window of chunks in
    flight (:func:`.cluster.run_dask`), written in drop order as they come back.
    """
    yield from cluster.run_dask(run_chunk, plan, bounds, client, name='montecarlo')
