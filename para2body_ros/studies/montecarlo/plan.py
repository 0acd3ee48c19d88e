"""
The plan of a Monte Carlo run: what every drop shares, and what each drop draws.

Each drop draws its dispersed inputs (:mod:`..dispersions`) from its own generator of the master
seed (:func:`draw`), so drop i is the same drop however the run is split.
"""

from dataclasses import dataclass
import functools
import math

from .. import dispersions as disp
from .. import drops
from .. import scans as scanning
from ...physics.scenario import DEFAULT as DEFAULT_SCENARIO
from ...physics.scenario import DEFAULT_RELEASE_ALTITUDE_M, Scenario, ScenarioView
from ...physics.wind import DrydenTurbulence, W20_HEIGHT_M

DEFAULT_DT = 0.01
"""The default ``--dt``, s: the landing point within a few cm of a 1 ms run (doc/physics.md)."""

DEFAULT_RELEASE_ALTITUDE = DEFAULT_RELEASE_ALTITUDE_M
"""The default ``--release-altitude``, m (1500 ft, the scene's)."""

DEFAULT_DROP_ZONE = (DEFAULT_SCENARIO.drop_zone.latitude, DEFAULT_SCENARIO.drop_zone.longitude)
"""The default drop zone origin (latitude, longitude), deg: the scene's, as every tool's."""

TURBULENCE_WINDOW_S = 3600.0
"""Each drop enters the shared gust history at its own time, uniform in [0, this), s."""

MAX_DROPS = 10_000_000
"""The most drops one run accepts."""

STATUSES = drops.STATUSES
"""A drop's status: on the ground, given up at its bound, or failed (error given)."""


@dataclass(frozen=True)
class Plan(ScenarioView):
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
    :ivar exit_intervals: a stick's K - 1 nominal exit intervals, s (``()``: one bundle).
    :ivar drop_zone_size: the drop-zone rectangle ``(length, width)`` in m, centred on the
        target along the nominal track, for the stick's in-zone probability (``None``: none).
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
    exit_intervals: tuple = ()
    drop_zone_size: object = None

    @property
    def bundles(self):
        """Return K, the bundles of each drop's stick (1: a single drop)."""
        return len(self.exit_intervals) + 1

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
        from ...physics.wind_ensemble import WindEnsemble
        f = self.flight
        nominal = WindEnsemble([f['wind_east']], [f['wind_north']],
                               shear_exponent=[f['wind_shear_exponent']],
                               reference_height=[f['wind_reference_height']],
                               profile_rows=self.profile_rows)
        east, north, _ = nominal.member(0).mean_velocity(W20_HEIGHT_M)
        axis = math.atan2(north, east) if east != 0.0 or north != 0.0 else 0.0
        return DrydenTurbulence(self.turbulence, self.turbulence_seed, axis_yaw_rad=axis)

    @property
    def stage_count(self):
        """Return the reefing stages N of a staged canopy (0: the report's single stage)."""
        return len(self.config.stages) if self.config.reefing_stages else 0

    @property
    def drawn_names(self):
        """Return the names of the inputs each drop draws, in output order."""
        names = []
        for d in self.dispersions:
            if d.name == disp.EXIT_INTERVAL:  # each interval draws its own
                names += [disp.interval_name(i) for i in range(1, self.bundles)]
            else:
                names.append(d.name)
        if self.turbulence != 'none':
            names.append(disp.TURBULENCE_OFFSET)
        return names


def nominal_value(plan, name):
    """Return the nominal value of a dispersable field."""
    if name == disp.EXIT_INTERVAL:
        return plan.exit_intervals[0] if plan.exit_intervals else math.nan
    if name in plan.flight:
        return float(plan.flight[name])
    if name in disp.NOMINAL:
        return disp.NOMINAL[name]
    if name.startswith(tuple(disp.LAYER_FIELDS)):
        return 1.0 if name.startswith('wind_speed_scale_') else 0.0
    staged = disp.stage_field(name)
    if staged is not None:
        return stage_nominal(plan.config, *staged)
    return float(getattr(plan.config, name))


def stage_nominal(config, prefix, stage):
    """
    Return reefing stage ``stage``'s nominal value of a per-stage field (NaN: it has none).

    Its area ratio (stage 1's from the reefing line when it gives none), filling time (NaN
    with a fill constant), fill constant (NaN without one) or cutter delay (inf: no cutter).
    """
    s = config.stages[stage - 1]
    return {'reefing_stage_ratio_': s.area / config.full_open_area,
            'reefing_stage_fill_time_': s.fill_time,
            'reefing_stage_fill_constant_': s.fill_constant,
            'reefing_stage_cut_delay_': s.cut_delay}[prefix]


def check(plan):
    """Refuse dispersions that cannot give values in range (:meth:`.Dispersion.check`)."""
    for d in plan.dispersions:
        if d.name == disp.EXIT_INTERVAL:
            if not plan.exit_intervals:
                raise disp.DispersionError(f'{d.name} disperses the exit intervals of a stick, '
                                           'which needs --bundles K > 1')
            for nominal in plan.exit_intervals:
                d.check(nominal)
            continue
        nominal = nominal_value(plan, d.name)
        staged = disp.stage_field(d.name)
        if staged is not None and not math.isfinite(nominal):
            what = {'reefing_stage_fill_time_': 'filling time (it has a fill constant)',
                    'reefing_stage_fill_constant_': 'fill constant (it has a filling time)',
                    'reefing_stage_cut_delay_': 'cutter (it is cut by command)'}
            raise disp.DispersionError(f'{d.name}: reefing stage {staged[1]} has no '
                                       f'{what[staged[0]]} to disperse')
        d.check(nominal)


def draw(plan, drop):
    """Return drop ``drop``'s drawn inputs, ``{name: value}`` in :attr:`Plan.drawn_names` order."""
    out = {}
    for d in plan.dispersions:
        if d.name == disp.EXIT_INTERVAL:  # each interval its own stream
            for i, nominal in enumerate(plan.exit_intervals, 1):
                name = disp.interval_name(i)
                out[name] = d.draw(disp.generator(plan.seed, drop, name), nominal)
            continue
        out[d.name] = d.draw(disp.generator(plan.seed, drop, d.name), nominal_value(plan, d.name))
    if plan.turbulence != 'none':
        rng = disp.generator(plan.seed, drop, disp.TURBULENCE_OFFSET)
        out[disp.TURBULENCE_OFFSET] = float(rng.uniform(0.0, TURBULENCE_WINDOW_S))
    return out
