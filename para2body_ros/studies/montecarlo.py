"""
``montecarlo``: N drops of one configuration with dispersed inputs, flown to the ground.

Each drop draws its dispersed inputs (:mod:`.dispersions`) from its own generator of the master
seed, so drop i is the same drop however the run is split; the drops are flown from release to
the ground by the vectorised spatial batch engine (:mod:`..physics.spatial_batch`) in chunks, on
local worker processes or on a Dask cluster, and the results stream to the output files chunk
by chunk, in drop order. :func:`summarize` gives the mean point of impact, the CEP50/CEP95 about
the target and about the mean point, the 1/2/3-sigma ellipses and the percentiles of the loads.
README, "Monte Carlo dispersion"; doc/physics.md, "Monte Carlo: dispersions and statistics".
"""

import csv
import dataclasses
from dataclasses import dataclass
import functools
import json
import math
import os
import sys

import numpy as np

from . import cluster, drops, options, streaming
from . import dispersions as disp
from . import scans as scanning
from .. import cli
from ..physics import InvalidConfigError, table1
from ..physics.geodesy import LocalTangentPlane
from ..physics.scenario import DEFAULT as DEFAULT_SCENARIO
from ..physics.scenario import DEFAULT_RELEASE_ALTITUDE_M, DropZone, Scenario, WindSettings
from ..physics.spatial import air_direction
from ..physics.units import FT, LBF
from ..physics.wind import DrydenTurbulence, read_profile_rows, W20_HEIGHT_M

DEFAULT_DT = 0.01
"""The default ``--dt``, s: the landing point within a few cm of a 1 ms run (doc/physics.md)."""

WIDEST_CHUNK = 5000
"""The widest task by default, drops: the batch engine's cost per drop falls with the width
up to a few thousand (numpy's per-call overhead is spread over more drops), and a chunk's
arrays stay small (README, "Monte Carlo dispersion")."""

DEFAULT_RELEASE_ALTITUDE = DEFAULT_RELEASE_ALTITUDE_M
"""The default ``--release-altitude``, m (1500 ft, the scene's)."""

DEFAULT_DROP_ZONE = (DEFAULT_SCENARIO.drop_zone.latitude, DEFAULT_SCENARIO.drop_zone.longitude)
"""The default drop zone origin (latitude, longitude), deg: the scene's, as every tool's."""

TURBULENCE_WINDOW_S = 3600.0
"""Each drop enters the shared gust history at its own time, uniform in [0, this), s."""

MAX_DROPS = 10_000_000
"""The most drops one run accepts."""

ELLIPSE_SIGMAS = (1, 2, 3)
"""The k-sigma ellipses of the summary."""

LOAD_PERCENTILES = (5, 50, 95, 99)
"""The percentiles of the loads in the summary."""

STATUSES = drops.STATUSES


@dataclass(frozen=True)
class Plan:
    """
    Everything a Monte Carlo run needs, small enough to send to every worker.

    :ivar config: the nominal :class:`~..physics.config.AirdropConfig`.
    :ivar dispersions: the :class:`.dispersions.Dispersion` list.
    :ivar n: the number of drops; ``seed`` the master seed.
    :ivar dt: the step, s; ``t_end`` the bound of every drop, s.
    :ivar scenario: the nominal :class:`~..physics.scenario.Scenario`: release altitude,
        heading, wind (its turbulence level and the seed of the shared gust history), target
        (``map``, whose origin is the nominal release point), drop zone.
    :ivar profile_rows: the rows of the scene's wind profile (read once, here), or ``None``.
    :ivar case: the Table I case the configuration comes from (``None``: none), for the output.
    """

    config: object
    dispersions: tuple
    n: int
    seed: int
    dt: float
    t_end: float
    scenario: Scenario = DEFAULT_SCENARIO
    profile_rows: object = None
    case: object = None

    @property
    def release_altitude(self):
        """Return the nominal release altitude above the ground plane, m."""
        return self.scenario.release_altitude

    @property
    def target(self):
        """Return the target in ``map``, ``(x, y)`` in m, or ``None``."""
        return self.scenario.target

    @property
    def turbulence(self):
        """Return the Dryden turbulence level."""
        return self.scenario.wind.turbulence

    @property
    def turbulence_seed(self):
        """Return the seed of the gust history the drops share."""
        return self.scenario.wind.turbulence_seed

    @functools.cached_property
    def flight(self):
        """Return the nominal flight fields (:data:`.scans.FLIGHT_DEFAULTS` keys, SI)."""
        return scanning.flight_of(self.scenario)

    @functools.cached_property
    def gusts(self):
        """
        Return the gust model the drops share (``None``: no turbulence), as build_wind sets it.

        Made once per process that holds the plan (a forked worker, a Dask worker's copy): its
        history depends only on the level, the seed and the axis (drawn lazily, block by block,
        from the seed), so the chunks of one process share it and each drop gets the gusts a
        new model would give it.
        """
        if self.turbulence == 'none':
            return None
        from ..physics.wind_ensemble import WindEnsemble
        f = self.flight
        nominal = WindEnsemble([f['wind_east']], [f['wind_north']],
                               shear_exponent=[f['wind_shear_exponent']],
                               reference_height=[f['wind_reference_height']],
                               profile_rows=self.profile_rows)
        east, north, _ = nominal.member(0).mean_velocity(W20_HEIGHT_M)
        axis = math.atan2(north, east) if east != 0.0 or north != 0.0 else 0.0
        return DrydenTurbulence(self.turbulence, self.turbulence_seed, axis_yaw_rad=axis)

    @property
    def drawn_names(self):
        """Return the names of the inputs each drop draws, in output order."""
        names = [d.name for d in self.dispersions]
        if self.turbulence != 'none':
            names.append(disp.TURBULENCE_OFFSET)
        return names


def nominal_value(plan, name):
    """Return the nominal value of a dispersable field."""
    if name in plan.flight:
        return float(plan.flight[name])
    if name in disp.NOMINAL:
        return disp.NOMINAL[name]
    if name.startswith(tuple(disp.LAYER_FIELDS)):
        return 1.0 if name.startswith('wind_speed_scale_') else 0.0
    return float(getattr(plan.config, name))


def check(plan):
    """Refuse dispersions that cannot give values in range (:meth:`.Dispersion.check`)."""
    for d in plan.dispersions:
        d.check(nominal_value(plan, d.name))


def draw(plan, drop):
    """Return drop ``drop``'s drawn inputs, ``{name: value}`` in :attr:`Plan.drawn_names` order."""
    out = {}
    for d in plan.dispersions:
        out[d.name] = d.draw(disp.generator(plan.seed, drop, d.name), nominal_value(plan, d.name))
    if plan.turbulence != 'none':
        rng = disp.generator(plan.seed, drop, disp.TURBULENCE_OFFSET)
        out[disp.TURBULENCE_OFFSET] = float(rng.uniform(0.0, TURBULENCE_WINDOW_S))
    return out


def _turbulence(plan):
    """Return the gust model the drops share (``None``: no turbulence): :attr:`Plan.gusts`."""
    return plan.gusts


def _ensemble(plan, inputs, turbulence):
    """Return the :class:`~..physics.wind_ensemble.WindEnsemble` of drops with ``inputs``."""
    from ..physics.wind_ensemble import WindEnsemble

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
    from ..physics import spatial_batch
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
        flying.append(k)
        headings.append(heading)
        altitudes.append(altitude)
        starts.append(tuple(delay * (config.aircraft_speed * direction[a] + wind[a])
                            for a in (0, 1)))
    if flying:
        ensemble = (everyone if len(flying) == len(inputs)
                    else _ensemble(first, [inputs[k] for k in flying], turbulence))
        target = first.target if first.target is not None else (0.0, 0.0)
        result = spatial_batch.run([configs[k] for k in flying], first.dt, headings=headings,
                                   release_altitudes=altitudes, aircraft_starts=starts,
                                   targets=target, winds=ensemble, t_end=first.t_end,
                                   cut_delays=[inputs[k].get(disp.CUT_DELAY, 0.0)
                                               for k in flying])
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

    @classmethod
    def empty(cls, lo, hi, inputs, errors):
        """Return a chunk of failed drops (each filled in by :meth:`fill`)."""
        n = hi - lo

        def nan():
            return np.full(n, math.nan)
        return cls(lo, hi, inputs, list(errors), np.full(n, 2, dtype=int), nan(), nan(), nan(),
                   nan(), nan(), nan(), nan(), nan(), nan(), nan(), nan(), [None] * n)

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
    """Return the CSV columns: ``drop``, the drawn inputs, the results."""
    results = list(RESULT_COLUMNS)
    if plan.target is not None:
        results.insert(results.index('landing_speed_mps') + 1, 'miss_distance_m')
    return ['drop'] + plan.drawn_names + results


# Running the chunks.

chunk_bounds = cluster.chunk_bounds


def default_chunk_size(n, workers):
    """Return the drops per task of ``n`` drops on ``workers`` workers (the runner's rule)."""
    return cluster.chunk_size(n, workers, WIDEST_CHUNK)


def run_local(plan, bounds, workers=1):
    """Yield the :class:`Chunk` of each of ``bounds`` in order, on ``workers`` forked processes."""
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


# Statistics.

LOADS = (('peak_tension_n', 'peak_tension'), ('landing_speed_mps', 'landing_speed'),
         ('time_of_fall_s', 'time_of_fall'), ('z_eq_m', 'altitude_loss'))
"""The summary's load figures: (summary key, :class:`Chunk` field)."""


class Accumulator:
    """
    The summary's inputs, taken from the chunks as they stream, in bounded memory.

    The landing points' count, mean and co-moments (:class:`.streaming.PointMoments`), the
    status counts, and a :class:`.streaming.Spool` of the few per-drop figures the order
    statistics, the plots and the GeoJSON need (the landed drops' index and landing point, the
    finite loads): files in a temporary folder, read back in blocks. :meth:`close` removes
    them.
    """

    POINTS = ('drop', 'east', 'north')

    def __init__(self):
        """Start empty."""
        self.counts = dict.fromkeys(STATUSES, 0)
        self.total = 0
        self.moments = streaming.PointMoments()
        self.spool = streaming.Spool(self.POINTS + tuple(field for _, field in LOADS))

    def add(self, chunk):
        """Take a :class:`Chunk`'s numbers (not its objects)."""
        landed = chunk.status == 0
        for k, name in enumerate(STATUSES):
            self.counts[name] += int((chunk.status == k).sum())
        self.total += len(chunk)
        east, north = chunk.east[landed], chunk.north[landed]
        self.moments.add(np.stack([east, north]))
        self.spool.append('drop', np.arange(chunk.lo, chunk.hi, dtype=float)[landed])
        self.spool.append('east', east)
        self.spool.append('north', north)
        flown = chunk.status != 2
        for name, values in (('peak_tension', chunk.peak_tension[flown]),
                             ('landing_speed', chunk.landing_speed[landed]),
                             ('time_of_fall', chunk.time_of_fall[landed]),
                             ('altitude_loss', chunk.altitude_loss[flown])):
            self.spool.append(name, values[np.isfinite(values)])

    @property
    def landed(self):
        """Return the number of landing points."""
        return self.spool.count['east']

    def points(self, size=streaming.BLOCK):
        """Yield the landing points in blocks ``(east, north)``, in drop order."""
        yield from self.spool.zipped(('east', 'north'), size)

    def values(self, field):
        """Return ``(blocks, count, low, high)`` of a load figure (:data:`LOADS` field)."""
        s = self.spool
        return (lambda: s.blocks(field), s.count[field], s.low[field], s.high[field])

    def close(self):
        """Remove the spooled files."""
        self.spool.close()


class _Arrays:
    """The :class:`Accumulator` interface over arrays held in memory (:func:`summarize`)."""

    def __init__(self, points, loads):
        self.points_array = np.asarray(points, dtype=float)
        self.moments = streaming.PointMoments()
        self.moments.add(self.points_array)
        self.loads = {}
        for name, values in (loads or {}).items():
            values = np.asarray(values, dtype=float)
            self.loads[name] = values[np.isfinite(values)]

    @property
    def landed(self):
        return self.points_array.shape[1]

    def points(self, size=streaming.BLOCK):
        p = self.points_array
        for lo in range(0, p.shape[1], size):
            yield p[0, lo:lo + size], p[1, lo:lo + size]

    def values(self, name):
        v = self.loads[name]
        if not v.size:
            return (lambda: iter(()), 0, math.inf, -math.inf)
        step = streaming.BLOCK
        return (lambda: (v[lo:lo + step] for lo in range(0, v.size, step)), v.size,
                float(v.min()), float(v.max()))


def ellipse(covariance, k):
    """
    Return the k-sigma ellipse of a 2-D sample covariance: semi-axes, orientation, probability.

    The semi-axes are k times the square roots of the covariance's eigenvalues; the orientation
    is the major axis's angle, counter-clockwise from east (ENU yaw) and as a bearing
    (clockwise from north); the probability is that of a bivariate normal inside it,
    1 - exp(-k^2 / 2).
    """
    values, vectors = np.linalg.eigh(covariance)
    major = vectors[:, 1]
    yaw = math.degrees(math.atan2(major[1], major[0])) % 180.0
    return {'sigma': k, 'semi_major_m': k * math.sqrt(max(values[1], 0.0)),
            'semi_minor_m': k * math.sqrt(max(values[0], 0.0)),
            'orientation_deg_from_east': yaw, 'bearing_deg': (90.0 - yaw) % 180.0,
            'probability': 1.0 - math.exp(-0.5 * k * k)}


def cep(source, centre):
    """
    Return (CEP50, CEP95), m: the median and 95th percentile of the distances to ``centre``.

    :param source: an :class:`Accumulator` (or its in-memory form); the distances are
        computed block by block on each pass of :func:`.streaming.percentiles`.
    """
    cx, cy = float(centre[0]), float(centre[1])

    def distances():
        for east, north in source.points():
            yield np.hypot(east - cx, north - cy)
    low, high = math.inf, -math.inf
    for r in distances():
        low, high = min(low, float(r.min())), max(high, float(r.max()))
    p = streaming.percentiles(distances, source.landed, (50.0, 95.0), low, high)
    return p[50.0], p[95.0]


def _percentiles(blocks, count, low, high):
    if not count:
        return None
    out = {f'p{p}': v for p, v in zip(LOAD_PERCENTILES, streaming.percentiles(
        blocks, count, LOAD_PERCENTILES, low, high).values())}
    out.update(mean=math.fsum(float(b.sum()) for b in blocks()) / count, max=high)
    return out


def summary_of(source, target=None, counts=None, loads=None):
    """
    Return the summary of an :class:`Accumulator`'s drops (README, "Monte Carlo dispersion").

    The mean point and the covariance of the ellipses come from the streamed moments; the CEPs
    and the load percentiles are exact order statistics of the spooled figures (numpy's
    ``linear`` percentiles), found in a few passes over them in bounded memory.

    :param loads: ``{summary key: field}`` of the loads to give (default :data:`LOADS`).
    """
    n = source.landed
    out = {'drops': counts, 'landed': int(n)}
    if n >= 2:
        mean = source.moments.mean
        cep50, cep95 = cep(source, mean)
        out['mean_point_of_impact_m'] = {'east': float(mean[0]), 'north': float(mean[1])}
        out['cep_about_mean_m'] = {'cep50': cep50, 'cep95': cep95}
        if target is not None:
            t50, t95 = cep(source, target)
            out['target_m'] = {'east': float(target[0]), 'north': float(target[1])}
            out['cep_about_target_m'] = {'cep50': t50, 'cep95': t95}
            out['mean_miss_m'] = float(math.hypot(mean[0] - target[0], mean[1] - target[1]))
        covariance = source.moments.covariance
        out['ellipses'] = [ellipse(covariance, k) for k in ELLIPSE_SIGMAS]
    for name, field in (dict(LOADS) if loads is None else loads).items():
        out[name] = _percentiles(*source.values(field))
    return out


def summarize(points, target=None, loads=None, counts=None):
    """
    Return the summary of landing points ``points`` (2, N), m, in ``map``, held in memory.

    The same statistics as :func:`summary_of` on a streamed run.

    :param target: the target (east, north), m, or ``None`` (no CEP about it).
    :param loads: ``{name: values}`` whose percentiles to give.
    :param counts: ``{status: drops}``.
    """
    source = _Arrays(points, loads)
    return summary_of(source, target, counts, {name: name for name in (loads or {})})


def _ellipse_ring(centre, e, steps=72):
    """Return the (east, north) ring of an :func:`ellipse` about ``centre``, closed."""
    a = np.radians(e['orientation_deg_from_east'])
    s = np.linspace(0.0, 2.0 * math.pi, steps + 1)
    u = e['semi_major_m'] * np.cos(s)
    v = e['semi_minor_m'] * np.sin(s)
    return (centre[0] + u * math.cos(a) - v * math.sin(a),
            centre[1] + u * math.sin(a) + v * math.cos(a))


def geojson_features(summary, impacts, origin, target=None):
    """
    Yield the GeoJSON features: impact points, ellipses, mean point, target, release point.

    :param impacts: an iterable of blocks ``(drop, east, north)`` of the landed drops, ``map``.
    :param origin: the drop zone origin (latitude, longitude), deg, and its height above the
        ellipsoid (m, 0 when not given): ``map``'s origin.
    """
    # The tangent plane of sim_node's NavSatFix topics and of carp: a point lands where the
    # node's fix would put it.
    plane = LocalTangentPlane((origin[0], origin[1], origin[2] if len(origin) > 2 else 0.0))

    def lonlat(east, north):
        return [[round(lon, 9), round(lat, 9)] for lat, lon, _ in
                (plane.geodetic(float(x), float(y)) for x, y in zip(east, north))]

    for drops_landed, east, north in impacts:
        for drop, x, y, xy in zip(drops_landed, east, north, lonlat(east, north)):
            yield {'type': 'Feature', 'geometry': {'type': 'Point', 'coordinates': xy},
                   'properties': {'kind': 'impact', 'drop': int(drop), 'east_m': float(x),
                                  'north_m': float(y)}}
    centre = summary.get('mean_point_of_impact_m')
    if centre:
        c = (centre['east'], centre['north'])
        for e in summary['ellipses']:
            ring = lonlat(*_ellipse_ring(c, e))
            yield {'type': 'Feature', 'geometry': {'type': 'Polygon', 'coordinates': [ring]},
                   'properties': dict(kind='ellipse', **e)}
        yield {'type': 'Feature', 'geometry': {
            'type': 'Point', 'coordinates': lonlat(np.array([c[0]]), np.array([c[1]]))[0]},
            'properties': {'kind': 'mean_point_of_impact'}}
    marks = [('release_point', (0.0, 0.0))]
    if target is not None:
        marks.append(('target', target))
    for kind, (east, north) in marks:
        yield {'type': 'Feature', 'geometry': {
            'type': 'Point', 'coordinates': lonlat(np.array([east]), np.array([north]))[0]},
            'properties': {'kind': kind}}


def geojson(summary, drops_landed, points, origin, target=None):
    """
    Return a GeoJSON FeatureCollection of :func:`geojson_features`, held in memory.

    :param drops_landed: the drop index of each point; ``points`` (2, N) in ``map``, m.
    """
    impacts = [(drops_landed, points[0], points[1])]
    return {'type': 'FeatureCollection',
            'features': list(geojson_features(summary, impacts, origin, target))}


def write_geojson(stream, summary, impacts, origin, target=None):
    """Write the FeatureCollection of :func:`geojson_features` to ``stream``, one by one."""
    stream.write('{"type": "FeatureCollection", "features": [')
    for k, feature in enumerate(geojson_features(summary, impacts, origin, target)):
        stream.write((', ' if k else '') + json.dumps(feature))
    stream.write(']}')


# Plots.

MAX_PLOTTED = 20000
"""Impact points drawn in the scatter at most (an even subsample of the landed drops)."""


def _every(source, step):
    """Return the landing points of every ``step``-th landed drop, (2, k), from the blocks."""
    parts, seen = [], 0
    for east, north in source.points():
        first = (-seen) % step
        parts.append(np.stack([east[first::step], north[first::step]]))
        seen += east.size
    return np.concatenate(parts, axis=1) if parts else np.zeros((2, 0))


def _histogram(blocks, count, low, high, scale):
    """Return ``(counts, edges)``: the histogram matplotlib's ``hist`` would draw, by blocks."""
    bins = min(60, max(10, count // 20))
    edges = np.histogram_bin_edges(np.array([low * scale, high * scale]), bins=bins)
    counts = np.zeros(bins)
    for block in blocks():
        counts += np.histogram(block * scale, bins=edges)[0]
    return counts, edges


def plot(directory, summary, source, target=None):
    """
    Write landing_scatter.png, peak_tension.png and landing_speed.png to ``directory``.

    :param source: the run's :class:`Accumulator` (read back in blocks).
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    from matplotlib.patches import Ellipse
    os.makedirs(directory, exist_ok=True)
    written = []
    fig, ax = plt.subplots(figsize=(7, 7))
    landed = source.landed
    step = max(1, landed // MAX_PLOTTED)
    points = _every(source, step)
    ax.scatter(points[0], points[1], s=4, alpha=0.4, color='tab:blue',
               label=f'impact points ({landed}'
                     f'{", every " + str(step) + "th shown" if step > 1 else ""})')
    centre = summary.get('mean_point_of_impact_m')
    if centre:
        c = (centre['east'], centre['north'])
        for e, colour in zip(summary['ellipses'], ('tab:green', 'tab:orange', 'tab:red')):
            ax.add_patch(Ellipse(c, 2 * e['semi_major_m'], 2 * e['semi_minor_m'],
                                 angle=e['orientation_deg_from_east'], fill=False,
                                 color=colour, lw=1.5, label=f"{e['sigma']} sigma ellipse"))
        ax.plot(*c, 'k+', ms=12, mew=2, label='mean point of impact')
    ax.plot(0.0, 0.0, 'k^', ms=8, label='release point (the CARP if released there)')
    if target is not None:
        ax.plot(*target, 'rx', ms=12, mew=2, label='target')
    ax.set_xlabel('east, m (map)')
    ax.set_ylabel('north, m (map)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    ax.set_title('Landing dispersion')
    path = os.path.join(directory, 'landing_scatter.png')
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    for name, field, scale, label in (
            ('peak_tension', 'peak_tension', 1e-3, 'peak line tension, kN'),
            ('landing_speed', 'landing_speed', 1.0, 'landing speed, m/s')):
        blocks, count, low, high = source.values(field)
        fig, ax = plt.subplots(figsize=(7, 4))
        if count:
            counts, edges = _histogram(blocks, count, low, high, scale)
            ax.hist(edges[:-1], bins=edges, weights=counts, color='tab:blue')
        ax.set_xlabel(label)
        ax.set_ylabel('drops')
        ax.grid(True, alpha=0.3)
        path = os.path.join(directory, f'{name}.png')
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


# The command line.

def build_parser():
    """Return the command-line parser."""
    parser = cli.Parser(prog='montecarlo', description='Fly N drops of one configuration with '
                        'dispersed inputs from release to the ground; report the landing '
                        'dispersion (CEP, ellipses) and the loads. No ROS.')
    options.add_cases(parser, one=True)
    parser.add_argument('--params-file', metavar='FILE',
                        help='start from a ROS params file of sim_node or a YAML of SI fields '
                             'instead of --cases')
    options.add_release_altitude(parser, default=DEFAULT_RELEASE_ALTITUDE)
    parser.add_argument('--n', type=cli.integer_in(1, MAX_DROPS), default=1000, metavar='COUNT',
                        help='number of drops (default 1000)')
    parser.add_argument('--seed', type=cli.integer_in(0, 2**63 - 1), default=0, metavar='S',
                        help='master seed (default 0)')
    parser.add_argument('--disperse', action='append', default=[], metavar='NAME=DIST',
                        help='disperse a field: normal:SIGMA, uniform:LOW:HIGH or '
                             'triangular:LOW:MODE:HIGH (a number with %% is relative to the '
                             'nominal); repeat for more fields')
    parser.add_argument('--dispersions', metavar='FILE',
                        help='a YAML file of NAME: DIST (or mappings); --disperse adds to it')
    options.add_wind(parser, defaults=True, turbulence_help='Dryden turbulence; each drop '
                     'enters the gust history at its own time (default none)')
    options.add_heading(parser, default=DEFAULT_SCENARIO.heading)
    parser.add_argument('--turbulence-seed', type=options.quantity_type('turbulence_seed'),
                        default=DEFAULT_SCENARIO.wind.turbulence_seed, metavar='SEED',
                        help='seed of the shared gust history (default 0)')
    options.add_target(parser, geodetic=True, old_relative=True,
                       note=' (the nominal release point is the map origin; adds '
                            'miss_distance_m and the CEP about the target)')
    parser.add_argument('--dt', type=cli.step_size, default=DEFAULT_DT,
                        help=f'integration step, s (default {DEFAULT_DT:g})')
    parser.add_argument('--t-end', type=cli.positive_float('s'), default=None,
                        help='give up on a drop still in the air after this many s (default '
                             'twice the nominal time of fall + 60 s)')
    parser.add_argument('--json', metavar='PATH', help='write one JSON object per drop per line')
    parser.add_argument('--csv', metavar='PATH', help='write a CSV table of the drops')
    parser.add_argument('--parquet', metavar='PATH',
                        help='write the same table as Parquet, one row group per chunk')
    parser.add_argument('--geojson', metavar='PATH',
                        help='write the impact points and the ellipses as GeoJSON')
    parser.add_argument('--summary', metavar='PATH', help='write the summary as JSON')
    parser.add_argument('--plots', metavar='DIR', help='write the scatter and histograms here')
    options.add_drop_zone(parser, defaults=True, use=', for --geojson and --target-lat/-lon')
    parser.add_argument('--chunk-size', type=cli.positive_int, default=None,
                        help='drops per task (default: two tasks per worker, at most '
                             f'{WIDEST_CHUNK} drops each); the results do not depend on it')
    cluster.add_options(parser, 'local processes')
    parser.add_argument('--progress', choices=('auto', 'on', 'off'), default='auto',
                        help='progress bar on stderr (auto: on a terminal)')
    return parser


def _plan(parser, args):
    """Build the :class:`Plan` of the command line, refusing bad input in one line."""
    if args.params_file and args.cases is not None:
        parser.error('--cases and --params-file exclude each other: give one')
    if args.params_file:
        try:
            case, config = scanning.base_from_params(args.params_file)
        except scanning.ScanError as error:
            parser.error(f'--params-file: {error}')
    else:
        case = args.cases or 1
        config = table1.case(case)
    rows = None
    if args.wind_profile:
        try:
            rows = read_profile_rows(args.wind_profile)
        except InvalidConfigError as error:
            parser.error(f'--wind-profile: {error}')
    count = len(rows) if rows else 0
    dispersions = []
    try:
        if args.dispersions:
            dispersions.extend(disp.load(args.dispersions, count))
        for text in args.disperse:
            try:
                dispersions.append(disp.parse(text, count))
            except disp.DispersionError as error:
                raise disp.DispersionError(f'--disperse: {error}') from None
    except disp.DispersionError as error:
        parser.error(str(error))
    seen = set()
    for d in dispersions:
        if d.name in seen:
            parser.error(f'{d.name} is dispersed twice: accepted one distribution per field')
        seen.add(d.name)
    try:
        zone = DropZone(args.drop_zone_latitude, args.drop_zone_longitude,
                        args.drop_zone_elevation)
        scene = Scenario(
            heading=args.heading, release_altitude=args.release_altitude,
            target=options.target_of(parser, args, zone.plane()),
            wind=WindSettings(args.wind_east, args.wind_north, args.wind_reference_height,
                              args.wind_shear_exponent, profile_file=args.wind_profile or '',
                              turbulence=args.turbulence, turbulence_seed=args.turbulence_seed),
            drop_zone=zone)
    except InvalidConfigError as error:
        parser.error(str(error))
    t_end = args.t_end
    if t_end is None:
        t_end = drops.fall_bound(config, scene.release_altitude)
    plan = Plan(config=config, dispersions=tuple(dispersions), n=args.n, seed=args.seed,
                dt=args.dt, t_end=t_end, scenario=scene, profile_rows=rows, case=case)
    try:
        check(plan)
    except disp.DispersionError as error:
        parser.error(str(error))
    try:
        cli.check_steps(args.dt, t_end, args.n, t_end_name='--t-end')
    except ValueError as error:
        parser.error(str(error))
    return plan


def _parquet_columns(plan):
    """Return the Parquet columns ``[(name, kind)]``: :func:`columns`, each with its type."""
    kinds = {'drop': 'int', 'case': 'int', 'reef_time_clamped': 'bool', 'status': 'string',
             'error': 'string', 'momentum_form': 'string', 'class': 'string'}
    return [(name, kinds.get(name, 'float')) for name in columns(plan)]


OUTPUT_OPTIONS = ('--json', '--csv', '--parquet')
"""The per-drop outputs, streamed chunk by chunk."""


def _open_outputs(parser, args, plan):
    """Open the per-drop outputs and check the others' folders; refuse in one line."""
    outputs = {}

    def refuse(message):
        _discard(outputs, args)
        parser.error(message)
    for option in OUTPUT_OPTIONS:
        path = getattr(args, option[2:])
        if not path:
            continue
        mode, newline = {'--json': ('w', None), '--csv': ('w', ''), '--parquet': ('wb', None)}[
            option]
        try:
            outputs[option] = open(path, mode, newline=newline)
        except OSError as error:
            refuse(f'{option}: cannot write {path!r}: {error.strerror}')
        if option == '--parquet':
            from .parquet import ParquetTable, ParquetUnavailableError
            try:
                outputs[option] = ParquetTable(outputs[option], _parquet_columns(plan))
            except ParquetUnavailableError as error:
                refuse(f'--parquet: {error} (pip install -r requirements.txt)')
    for option, path in (('--geojson', args.geojson), ('--summary', args.summary)):
        if path:
            folder = os.path.dirname(os.path.abspath(path))
            if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
                refuse(f'{option}: cannot write {path!r}: no writable folder {folder!r}')
    return outputs


def format_summary(summary):
    """Return the summary as lines of text."""
    lines = []
    counts = summary['drops']
    lines.append('drops: ' + ', '.join(f'{v} {k}' for k, v in counts.items()))
    mpi = summary.get('mean_point_of_impact_m')
    if mpi:
        lines.append(f"mean point of impact: east {mpi['east']:.2f} m, north "
                     f"{mpi['north']:.2f} m")
        c = summary['cep_about_mean_m']
        lines.append(f"CEP50 / CEP95 about the mean point: {c['cep50']:.2f} / {c['cep95']:.2f} m")
        if 'cep_about_target_m' in summary:
            c = summary['cep_about_target_m']
            lines.append(f"CEP50 / CEP95 about the target: {c['cep50']:.2f} / {c['cep95']:.2f} "
                         f"m (mean point {summary['mean_miss_m']:.2f} m from it)")
        for e in summary['ellipses']:
            lines.append(f"{e['sigma']} sigma ellipse ({100 * e['probability']:.1f} %): semi-axes "
                         f"{e['semi_major_m']:.2f} x {e['semi_minor_m']:.2f} m, major axis "
                         f"{e['orientation_deg_from_east']:.1f} deg from east (bearing "
                         f"{e['bearing_deg']:.1f} deg)")
    for name, unit in (('peak_tension_n', 'N'), ('landing_speed_mps', 'm/s'),
                       ('time_of_fall_s', 's'), ('z_eq_m', 'm')):
        p = summary.get(name)
        if p:
            parts = ', '.join(f'{k} {v:.4g}' for k, v in p.items())
            lines.append(f'{name} ({unit}): {parts}')
    return lines


def main(argv=None):
    """Run the command line; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    plan = _plan(parser, args)
    outputs = _open_outputs(parser, args, plan)
    try:
        runner = cluster.Runner.from_args(args).__enter__()
    except DaskError as error:
        _discard(outputs, args)
        print(f'montecarlo: error: --dask-scheduler: {error}', file=sys.stderr)
        return 2
    try:
        bounds = _bounds(plan, args, runner)
        chunks = runner.chunks(run_chunk, plan, bounds, 'montecarlo')
        return _stream(args, plan, chunks, outputs)
    finally:
        for stream in outputs.values():
            try:
                stream.close()
            except OSError:
                pass
        runner.__exit__(None, None, None)


def _bounds(plan, args, runner):
    """Return the chunks of the run: ``--chunk-size`` drops each, or the default width."""
    return runner.bounds(plan.n, WIDEST_CHUNK, args.chunk_size)


def _discard(outputs, args):
    """Close and remove the output files opened before a refusal (nothing written half)."""
    for option, stream in list(outputs.items()):
        try:
            stream.close()
        except OSError:
            pass
        try:
            os.remove(getattr(args, option[2:]))
        except OSError:
            pass
    outputs.clear()


def _stream(args, plan, chunks, outputs):
    from .sweep import ProgressBar
    show = args.progress == 'on' or (args.progress == 'auto' and sys.stderr.isatty())
    bar = ProgressBar(sys.stderr, show)
    json_out = outputs.get('--json')
    table = outputs.get('--parquet')
    writer = None
    header = columns(plan)
    if '--csv' in outputs:
        writer = csv.writer(outputs['--csv'])
        writer.writerow(header)
    acc = Accumulator()
    try:
        return _write(args, plan, chunks, outputs, acc, bar, (json_out, writer, table, header))
    finally:
        acc.close()


def _write(args, plan, chunks, outputs, acc, bar, sinks):
    json_out, writer, table, header = sinks
    first_failure = None
    try:
        for chunk in chunks:
            acc.add(chunk)
            failed = np.flatnonzero(chunk.status == 2)
            if first_failure is None and failed.size:
                first_failure = (chunk.lo + int(failed[0]), chunk.errors[int(failed[0])])
            if outputs:
                records = chunk.records(plan)
                for obj in records:
                    if json_out:
                        json_out.write(json.dumps(obj) + '\n')
                    if writer:
                        writer.writerow(['' if obj.get(c) is None else obj.get(c)
                                         for c in header])
                if table:
                    table.write(records)
            for stream in outputs.values():
                stream.flush()
            bar(acc.total, plan.n)
    except OSError as error:
        bar.close()
        print(f'montecarlo: error: cannot write the outputs: {error.strerror or error}',
              file=sys.stderr)
        return 1
    bar.close()
    summary = summary_of(acc, plan.target, acc.counts)
    summary['n'] = plan.n
    summary['seed'] = plan.seed
    summary['dispersions'] = {d.name: d.text() for d in plan.dispersions}
    for line in format_summary(summary):
        print(line)
    try:
        if args.summary:
            with open(args.summary, 'w') as stream:
                json.dump(summary, stream, indent=1)
        if args.geojson:
            impacts = acc.spool.zipped(Accumulator.POINTS)
            with open(args.geojson, 'w') as stream:
                write_geojson(stream, summary, impacts,
                              dataclasses.astuple(plan.scenario.drop_zone), plan.target)
        if args.plots:
            plot(args.plots, summary, acc, plan.target)
    except OSError as error:
        print(f'montecarlo: error: cannot write the outputs: {error.strerror or error}',
              file=sys.stderr)
        return 1
    if first_failure is not None:
        print(f"montecarlo: {acc.counts['failed']} of {plan.n} drops failed; first: drop "
              f'{first_failure[0]}: {first_failure[1]}', file=sys.stderr)
        return 1
    if acc.counts['t_end']:
        print(f"montecarlo: note: {acc.counts['t_end']} of {plan.n} drops did not reach the "
              f'ground by --t-end {plan.t_end:g} s: their landing keys are null',
              file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
