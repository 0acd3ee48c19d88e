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
    chunk = Chunk.empty(lo, lo + len(items), inputs, errors)
    flying, headings, altitudes, starts = [], [], [], []
    # Every drop's wind in one ensemble (a member's numbers do not depend on the others).
    everyone = _ensemble(first, inputs, turbulence)
    track = first.scenario.aircraft_track
    for k, x in enumerate(inputs):
        config = configs[k]
        if config is None:
            continue
        heading = x.get('heading', first.flight['heading'])
        delay = x.get(disp.RELEASE_DELAY, 0.0)
        # Released late (or early): the aircraft flew on for the delay at its ground velocity.
        direction = air_direction(heading, config.flight_path_angle)
        wind = everyone.member(k).mean_velocity(first.release_altitude)
        altitude = first.release_altitude + delay * config.aircraft_speed * direction[2]
        if not altitude > 0.0:
            chunk.errors[k] = (f'release_altitude = {altitude:g} m after '
                               f'{disp.RELEASE_DELAY} = {delay:g} s is out of range: accepted '
                               '(0, inf) m')
            continue
        air = (config.aircraft_speed * direction[0], config.aircraft_speed * direction[1])
        if track == 'ground':  # its drawn wind's mean: the crab that holds the track
            try:
                air = crab(config, wind[0], wind[1], heading, first.release_altitude)
            except ValueError as error:
                chunk.errors[k] = str(error)
                continue
        flying.append(k)
        headings.append(heading)
        altitudes.append(altitude)
        starts.append(tuple(delay * (air[a] + wind[a]) for a in (0, 1)))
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

    @classmethod
    def empty(cls, lo, hi, inputs, errors):
        """Return a chunk of failed drops (each filled in by :meth:`fill`)."""
        n = hi - lo

        def nan():
            return np.full(n, math.nan)
        chunk = cls(lo, hi, inputs, list(errors), np.full(n, 2, dtype=int), nan(), nan(),
                    nan(), nan(), nan(), nan(), nan(), nan(), nan(), nan(), nan(), [None] * n)
        chunk.stage_peak_tension = np.full((n, MAX_STAGES + 1), math.nan)
        chunk.disreef_time = np.full((n, MAX_STAGES), math.nan)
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
    n = plan.stage_count
    if n:
        results += [f'stage_{j}_cut_time_s' for j in range(1, n + 1)]
        results += [f'stage_{j}_peak_tension_n' for j in range(1, n + 2)]
    return ['drop'] + plan.drawn_names + results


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
