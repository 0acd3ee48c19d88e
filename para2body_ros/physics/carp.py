"""
The computed air release point (CARP): where to release so that the cargo lands on a target.

The spatial model is invariant under horizontal translations in a wind that depends only on
altitude and time: nothing in its forces depends on x or y. A drop released from (x, y) at a
given altitude therefore lands at (x, y) + offset, with the same offset wherever it is released,
and, in a steady wind, whenever. One simulated drop (:func:`simulate_drop`, from the map origin)
gives that release-to-landing offset; the CARP is the target minus it (:func:`compute_carp`).
The offset is the **forward throw**, the offset of the same drop in still air (the cargo's
travel from its release speed), plus the **wind drift**, what the wind adds to it (in a
constant wind W exactly W times the time of fall, by Galilean invariance; in a sheared wind the
canopy also lags the wind it falls through, and that is drift too).

A wind with unsteady parts (turbulence, a discrete gust) is planned in its mean
(``mean_velocity``): the gusts the drop will meet are not known at planning time, and they add
zero on average; they scatter the landing about the mean-wind point (see doc/physics.md,
"Release point (CARP)"). No ROS.
"""

from dataclasses import dataclass
import math

from . import engine
from .errors import Para2BodyError, SimulationError
from .spatial import air_direction, SpatialSimulator
from .wind import CALM, WindModel
from .. import limits

DEFAULT_DT = 0.005
"""The default step of the planning drop, s (its landing point agrees with 1 ms to mm)."""

FALL_FACTOR = 2.0
"""A planning drop is given up at FALL_FACTOR x (altitude / terminal speed) + FALL_MARGIN_S."""

FALL_MARGIN_S = 60.0
"""See :data:`FALL_FACTOR`, s."""

MIN_GROUND_SPEED = 1e-6
"""Below this ground speed, m/s, the aircraft has no track (no release time, no cross-track)."""


class MeanWind(WindModel):
    """The time-averaged part of a wind model: ``velocity(h, t) = model.mean_velocity(h)``."""

    def __init__(self, model):
        self.model = model

    def terms(self, steady_only=False):
        """Return the model's steady terms: no gusts, no turbulence."""
        return self.model.terms(steady_only=True)

    def __repr__(self):
        return f'MeanWind({self.model!r})'


def planning_wind(wind):
    """Return the wind a release is planned in: ``wind`` if steady, else its :class:`MeanWind`."""
    if wind is None or getattr(wind, 'steady', False):
        return wind
    return MeanWind(wind)


@dataclass(frozen=True)
class Drop:
    """
    One drop's release-to-landing figures, SI, horizontal vectors (east, north) in m.

    :ivar offset: landing point minus the cargo's position at release.
    :ivar time_of_fall: release to ground contact, s.
    :ivar altitude: the release altitude above the ground plane, m.
    :ivar heading: the track's ENU yaw, rad.
    :ivar cut_delay: release to reefing cut, s.
    :ivar landing_velocity: ground-relative cargo velocity at contact (east, north, up), m/s.
    :ivar dt: the step flown, s.
    """

    offset: tuple
    time_of_fall: float
    altitude: float
    heading: float
    cut_delay: float
    landing_velocity: tuple
    dt: float

    @property
    def landing_speed(self):
        """Return the ground-relative landing speed, m/s."""
        return math.hypot(*self.landing_velocity)

    def along_cross(self, vector):
        """Return ``vector`` (east, north) as (along the heading, left of it), m."""
        cos, sin = math.cos(self.heading), math.sin(self.heading)
        return (vector[0] * cos + vector[1] * sin, -vector[0] * sin + vector[1] * cos)


def fall_bound(config, altitude):
    """Return the time, s, after which a planning drop from ``altitude`` (m) is given up."""
    v_t = config.terminal_speed
    if v_t > 0.0 and math.isfinite(v_t):
        return FALL_FACTOR * altitude / v_t + FALL_MARGIN_S
    return 600.0 + FALL_MARGIN_S


class StepBudgetError(Para2BodyError, ValueError):
    """A planning drop would take more steps than :data:`~para2body_ros.limits.MAX_STEPS`."""


def check_steps(dt, bound, altitude=None):
    """
    Refuse a planning drop of more than :data:`~para2body_ros.limits.MAX_STEPS` steps.

    The same budget as ``sweep``'s runs, checked before any step: ``bound / dt`` steps, where
    ``bound`` is the drop's :func:`fall_bound` (or its ``t_end``).

    :raises StepBudgetError: naming the step, the step count, the budget and the step that
        would fit.
    """
    steps = limits.steps_of(dt, bound)
    if steps <= limits.MAX_STEPS:
        return
    what = (f'the bound t = {bound:.4g} s of a drop from {altitude:g} m ({FALL_FACTOR:g} x '
            f'altitude / terminal speed + {FALL_MARGIN_S:g} s)' if altitude is not None
            else f't_end {bound:.4g} s')
    raise StepBudgetError(
        f'dt = {dt:g} s makes {limits.shown_steps(steps)} steps to {what}: accepted at most '
        f'{limits.format_count(limits.MAX_STEPS)} steps per drop (dt >= '
        f'{bound / limits.MAX_STEPS:.3g} s, or a lower altitude)')


class PlanningCancelledError(Para2BodyError):
    """A planning drop was given up because its ``cancelled`` callable said so."""


CANCEL_CHECK_STEPS = 1000
"""Steps between two calls of a planning drop's ``cancelled`` callable."""


def simulate_drop(config, wind=None, *, altitude, heading=0.0, cut_delay=0.0, atmosphere=None,
                  dt=DEFAULT_DT, t_end=None, cancelled=None, aircraft_track='air'):
    """
    Fly one drop from the map origin at ``altitude`` to the ground; return its :class:`Drop`.

    The cargo leaves the aircraft (airspeed ``config.aircraft_speed`` at ``heading`` and
    Phi_0) at t = 0 and its reefing is cut ``cut_delay`` s later (at the first step boundary
    at or after it, as ``sim_node`` applies its automatic cut); a staged canopy whose stage 1
    has a cutter is disreefed by its cutters instead, as ``sim_node`` flies it. ``wind`` is
    flown as given: pass :func:`planning_wind` of it to plan in the mean. ``cancelled``: a
    callable asked every :data:`CANCEL_CHECK_STEPS` steps; when it returns true the drop is
    given up (:class:`PlanningCancelledError`: a node shutting down). ``aircraft_track``: the
    aircraft's run-in (:class:`~.spatial.SpatialSimulator`; 'ground': the cargo leaves with the
    air velocity that holds the track along ``heading`` in the mean wind).

    :raises ValueError: for a bad altitude, heading, delay or step (one line);
        :class:`StepBudgetError` for a step that makes more than
        :data:`~para2body_ros.limits.MAX_STEPS` steps to the bound.
    :raises SimulationError: if the drop does not reach the ground by ``t_end`` (default
        :func:`fall_bound`), or diverges.
    """
    if not (cut_delay >= 0.0 and math.isfinite(cut_delay)):
        raise ValueError(f'reefing cut delay = {cut_delay!r} s is out of range: accepted '
                         '[0, inf) s')
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f'dt = {dt!r} s is out of range: accepted (0, inf) s')
    sim = SpatialSimulator(config, heading=heading, release_altitude=altitude, wind=wind,
                           atmosphere=atmosphere, released=False,
                           aircraft_track=aircraft_track)  # (checks the altitude, the track)
    bound = fall_bound(config, altitude) if t_end is None else t_end
    check_steps(dt, bound, altitude)
    sim.release()
    # A whole number of steps to the cut when it is one (to 1e-6 of a step), else the next.
    cut_steps = cut_delay / dt
    cut_steps = round(cut_steps) if abs(cut_steps - round(cut_steps)) < 1e-6 else math.ceil(
        cut_steps)
    if math.isfinite(config.stages[0].cut_delay):
        cut_steps = -1  # its cutters disreef it (sim_node's automatic cut does not apply)
    steps = 0
    while sim.touchdown is None and sim.t < bound:
        if steps == cut_steps:
            sim.reefing_cut()
        sim.step(dt)
        steps += 1
        if cancelled is not None and steps % CANCEL_CHECK_STEPS == 0 and cancelled():
            raise PlanningCancelledError(f'the drop from {altitude:g} m was cancelled at '
                                         f't = {sim.t:g} s')
    touchdown = sim.touchdown
    if touchdown is None:
        raise SimulationError(f'the drop from {altitude:g} m did not reach the ground by '
                              f't = {bound:g} s', sim.t, list(sim.state))
    return Drop(
        offset=tuple(touchdown.point), time_of_fall=touchdown.time_of_fall,
        altitude=float(altitude), heading=float(heading), cut_delay=float(cut_delay),
        landing_velocity=touchdown.velocity, dt=float(dt))


def ground_velocity(config, wind, altitude, heading, aircraft_track='air'):
    """
    Return the aircraft's horizontal ground velocity (east, north), m/s, at ``altitude``.

    Its air velocity plus the mean wind there, as :class:`~.spatial.Aircraft` flies it: with
    ``aircraft_track`` 'air' the airspeed V_a along the heading and Phi_0, without crab; with
    'ground' the crab that holds the track (:func:`.engine.crab`), so the ground velocity lies
    along the heading.
    """
    w = (0.0, 0.0, 0.0) if wind is None else wind.mean_velocity(altitude)
    if engine.check_track(aircraft_track) == 'ground':
        a = engine.crab(config, w[0], w[1], heading, altitude)
        return (a[0] + w[0], a[1] + w[1])
    e = air_direction(heading, config.flight_path_angle)
    return (config.aircraft_speed * e[0] + w[0], config.aircraft_speed * e[1] + w[1])


@dataclass(frozen=True)
class ReleasePlan:
    """
    A computed air release point and when the aircraft reaches it, SI, in ``map``.

    :ivar point: the CARP (x, y), m: releasing there lands the cargo on the target.
    :ivar target: the target (x, y), m.
    :ivar drop: the :class:`Drop` that gives the release-to-landing offset.
    :ivar still_air: the same drop in still air (its offset is the forward throw).
    :ivar aircraft: the aircraft's position (x, y) now, m, or ``None`` (no track given).
    :ivar ground_velocity: its horizontal ground velocity (east, north), m/s, or ``None``.
    :ivar release_time: s from now until the aircraft is abeam the CARP (negative: passed),
        NaN without a track.
    :ivar cross_track: the CARP's distance to the left of the track, m (0: the track passes
        over it), NaN without a track.
    :ivar release_point: where the aircraft is at ``release_time``, (x, y), m (the CARP itself
        when the track passes over it); ``None`` without a track.
    :ivar landing: where a release at ``release_point`` lands, (x, y), m; ``None`` without a
        track.
    """

    point: tuple
    target: tuple
    drop: Drop
    still_air: Drop
    aircraft: object = None
    ground_velocity: object = None
    release_time: float = math.nan
    cross_track: float = math.nan
    release_point: object = None
    landing: object = None

    @property
    def forward_throw(self):
        """Return the forward throw (east, north), m: the still-air drop's offset."""
        return self.still_air.offset

    @property
    def drift(self):
        """Return what the wind adds to the forward throw: (east, north), m."""
        return (self.drop.offset[0] - self.still_air.offset[0],
                self.drop.offset[1] - self.still_air.offset[1])

    @property
    def ballistic_wind(self):
        """Return the drift over the time of fall (east, north), m/s: the wind's mean effect."""
        return (self.drift[0] / self.drop.time_of_fall, self.drift[1] / self.drop.time_of_fall)

    @property
    def miss_distance(self):
        """Return the miss distance of a release at ``release_point``, m (NaN without a track)."""
        if self.landing is None:
            return math.nan
        return math.dist(self.landing, self.target)


def compute_carp(config, wind=None, *, altitude, heading=0.0, target=(0.0, 0.0),
                 aircraft=None, ground_velocity_mps=None, cut_delay=0.0, atmosphere=None,
                 dt=DEFAULT_DT, drop=None, still_air=None, cancelled=None, aircraft_track='air'):
    """
    Return the :class:`ReleasePlan` that puts the cargo on ``target``.

    :param config: an :class:`~.config.AirdropConfig` (its ``aircraft_speed`` is the airspeed).
    :param wind: a wind model, or ``None`` for still air; planned in :func:`planning_wind`.
    :param altitude: the aircraft's altitude above the ground plane at release, m.
    :param heading: the ENU yaw of its air velocity, rad.
    :param target: the target (x, y) in ``map``, m.
    :param aircraft: the aircraft's position (x, y) now, m, for the release time and the
        cross-track offset; ``None``: not computed.
    :param ground_velocity_mps: its horizontal ground velocity (east, north), m/s; ``None``:
        :func:`ground_velocity` (airspeed plus the mean wind at ``altitude``).
    :param drop: a :class:`Drop` already flown for this configuration, wind, altitude, heading
        and delay (it is translation invariant); ``None``: :func:`simulate_drop`.
    :param still_air: likewise the drop in still air (the forward throw).
    :param cancelled: see :func:`simulate_drop`.
    :param aircraft_track: the aircraft's run-in, as it flies (:func:`simulate_drop`,
        :func:`ground_velocity`): 'ground' plans the release with the crabbed air velocity and
        the track along the heading; 'air' (the default here) with the drifting one.
    :raises ValueError: for a bad input; :class:`SimulationError` from the drop.
    """
    for name, point in (('target', target), ('aircraft', aircraft)):
        if point is not None and (len(point) != 2
                                  or not all(math.isfinite(float(v)) for v in point)):
            raise ValueError(f'{name} = {tuple(point)!r} m is out of range: accepted (x, y), '
                             'two finite numbers in m')
    planned = planning_wind(wind)
    if drop is None:
        drop = simulate_drop(config, planned, altitude=altitude, heading=heading,
                             cut_delay=cut_delay, atmosphere=atmosphere, dt=dt,
                             cancelled=cancelled, aircraft_track=aircraft_track)
    if still_air is None:
        still_air = drop if planned is None or planned is CALM else simulate_drop(
            config, None, altitude=altitude, heading=heading, cut_delay=cut_delay,
            atmosphere=atmosphere, dt=dt, cancelled=cancelled)
    target = (float(target[0]), float(target[1]))
    point = (target[0] - drop.offset[0], target[1] - drop.offset[1])
    if aircraft is None:
        return ReleasePlan(point=point, target=target, drop=drop, still_air=still_air)
    if ground_velocity_mps is None:
        ground_velocity_mps = ground_velocity(config, planned, altitude, heading,
                                              aircraft_track)
    vx, vy = (float(v) for v in ground_velocity_mps)
    speed = math.hypot(vx, vy)
    aircraft = (float(aircraft[0]), float(aircraft[1]))
    if speed < MIN_GROUND_SPEED:
        return ReleasePlan(point=point, target=target, drop=drop, still_air=still_air,
                           aircraft=aircraft, ground_velocity=(vx, vy))
    dx, dy = point[0] - aircraft[0], point[1] - aircraft[1]
    release_time = (dx * vx + dy * vy) / (speed * speed)
    cross_track = (-dx * vy + dy * vx) / speed
    release_point = (aircraft[0] + vx * release_time, aircraft[1] + vy * release_time)
    # Translation invariance: a release off the CARP lands off the target by the same vector.
    landing = (release_point[0] + drop.offset[0], release_point[1] + drop.offset[1])
    return ReleasePlan(point=point, target=target, drop=drop, still_air=still_air,
                       aircraft=aircraft, ground_velocity=(vx, vy), release_time=release_time,
                       cross_track=cross_track, release_point=release_point, landing=landing)
