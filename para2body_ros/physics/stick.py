"""
A stick of bundles: K two-body drops leaving one aircraft in sequence, on the flight kernel.

One ``release`` (the green light, t = 0) starts the stick: bundle 1 leaves then, bundle k at
the sum of the first k - 1 exit intervals. Each bundle is the kernel's drop of its own
configuration (all the same case, or one case each) released from the one aircraft path
(:class:`~.spatial.Aircraft`) at its exit time, with its own reefing schedule from its own exit,
flying through the air of its own times (a gust history is read at the bundle's sim time): K
rows of the kernel's M-drop loop with exit-time offsets (:func:`.spatial_batch.run`'s
``release_times``), not a new engine. Bundles do not interact (no wake, no collision).

The aircraft flies its run-in as the single drop's does (``aircraft_track``): 'air' drifts with
the wind, 'ground' crabs into the mean wind to hold its ground track along the heading, so the
exits lie on that line and every bundle leaves with the crabbed air velocity (the kernel's
``ground_track`` parameter, as one drop's). The stick's footprint (:func:`footprint`) is
measured in the frame of the aircraft's mean ground track (its air velocity, crabbed on a
ground track, plus the mean wind at the release altitude: the heading on a ground track):
``stick_length`` is the extent of the landing points along the track (first bundle to last in
order of exit), ``stick_width`` their extent across it, and the centre is the centre of that
rectangle.
See doc/physics.md, "A stick of bundles".
"""

from dataclasses import dataclass
import math
import numbers

import numpy as np

from . import engine, spatial_batch
from .errors import InvalidConfigError
from .scenario import Quantity
from .spatial import Aircraft
from .wind import CALM

MAX_BUNDLES = 64
"""The most bundles in a stick (container delivery drops up to 8 in a row, 16 in two)."""

MAX_EXIT_INTERVAL_S = 600.0
"""The longest interval between two exits, s."""

BUNDLES = Quantity('bundles', '', 'bundles in the stick, leaving in sequence from the green '
                   'light', 1, 1, MAX_BUNDLES, integer=True)
EXIT_INTERVAL = Quantity('exit_interval_s', 's', "time from one bundle's exit to the next",
                         0.0, 0.0, MAX_EXIT_INTERVAL_S)


def check_intervals(exit_intervals, bundles=None):
    """
    Return the K - 1 exit intervals of a stick as a tuple of floats, s.

    :param exit_intervals: one interval for every pair of bundles (a number, with
        ``bundles``) or a sequence of K - 1 intervals (``bundles`` ``None`` or K).
    :param bundles: K, the bundles (:data:`BUNDLES`); ``None``: one more than the intervals.
    :raises InvalidConfigError: one line naming the value and the accepted range.
    """
    if bundles is not None:
        bundles = BUNDLES.check(bundles)
    if isinstance(exit_intervals, numbers.Real) and not isinstance(exit_intervals, bool):
        value = EXIT_INTERVAL.check(exit_intervals)
        return (value,) * ((bundles or 1) - 1)
    try:
        values = list(exit_intervals)
    except TypeError:
        raise InvalidConfigError('exit_interval_s', exit_intervals, 's',
                                 'a number or a sequence of intervals in s') from None
    if bundles is not None and len(values) not in (bundles - 1, 1):
        raise InvalidConfigError('exit_interval_s', values, 's',
                                 f'one interval or {bundles - 1} (one per pair of the '
                                 f'{bundles} bundles)')
    if bundles is not None and len(values) == 1:  # one for every pair (none for one bundle)
        EXIT_INTERVAL.check(values[0])
        values = values * (bundles - 1)
    if len(values) + 1 > MAX_BUNDLES:
        raise InvalidConfigError('exit_interval_s', values, 's',
                                 f'at most {MAX_BUNDLES - 1} intervals ({MAX_BUNDLES} bundles)')
    return tuple(EXIT_INTERVAL.check(v, f'exit_interval_s[{i}]') for i, v in enumerate(values))


def exit_times(exit_intervals):
    """Return each bundle's exit time from the green light, s: 0, then the running sums."""
    times, t = [0.0], 0.0
    for interval in exit_intervals:
        t = t + interval
        times.append(t)
    return times


def bundle_configs(configs, bundles):
    """
    Return one configuration per bundle: one for all, or a sequence of ``bundles``.

    The bundles leave one aircraft: every configuration must have the first one's aircraft
    speed and flight-path angle (what the aircraft flies), else one line says which differs.
    """
    if hasattr(configs, 'aircraft_speed'):
        return [configs] * bundles
    configs = list(configs)
    if len(configs) != bundles:
        raise InvalidConfigError('bundle_cases', len(configs), 'configurations',
                                 f'one for all or one per bundle ({bundles})')
    first = configs[0]
    for k, c in enumerate(configs[1:], start=2):
        for name, unit in (('aircraft_speed', 'm/s'), ('flight_path_angle', 'rad')):
            if getattr(c, name) != getattr(first, name):
                raise InvalidConfigError(
                    f'bundle {k} {name}', getattr(c, name), unit,
                    f"bundle 1's {getattr(first, name)!r} {unit} (one aircraft flies the stick)")
    return configs


def exit_points(config, times, *, heading=0.0, release_altitude=457.2,
                aircraft_start=(0.0, 0.0), wind=None, aircraft_track='air'):
    """
    Return the aircraft's position at each exit time and its mean ground velocity.

    The one aircraft path of :class:`~.spatial.Aircraft` (the single-drop API's, with its
    ``aircraft_track``), from ``aircraft_start`` at the green light (t = 0): ``(points,
    velocity)``, points a list of (x, y, z) in ``map``, velocity the aircraft's air velocity
    (crabbed into the mean wind on a 'ground' track, :func:`.engine.crab`) plus the mean wind
    (``mean_velocity``, without gusts) at the release altitude: its ground velocity in a
    steady wind, and the stick's track (:func:`track_direction`: the heading on a ground
    track).

    :raises ValueError: (one line) for a 'ground' track the mean wind at the release altitude
        does not let the aircraft fly (:func:`.engine.check_flyable`).
    """
    wind = CALM if wind is None else wind
    engine.check_flyable(config, wind, heading, float(release_altitude), aircraft_track)
    aircraft = Aircraft((float(aircraft_start[0]), float(aircraft_start[1]),
                         float(release_altitude)), 0.0, config.aircraft_speed, heading,
                        config.flight_path_angle, wind, track=aircraft_track)
    mean = wind.mean_velocity(float(release_altitude))
    air = aircraft.air_velocity
    if aircraft.track == 'ground':
        air = engine.crab(config, mean[0], mean[1], heading, float(release_altitude)) + (
            air[2],)
    velocity = tuple(a + w for a, w in zip(air, mean))
    return [aircraft.state(t)[0] for t in times], velocity


def track_direction(velocity, heading):
    """Return the unit vector (east, north) of a ground track: the velocity's, else heading's."""
    speed = math.hypot(velocity[0], velocity[1])
    if speed > 0.0:
        return (velocity[0] / speed, velocity[1] / speed)
    return (math.cos(heading), math.sin(heading))


def footprint(points, track):
    """
    Return the stick's ``(length, width, centre_x, centre_y)`` from its landing points, m.

    :param points: the landing points, shape (2, K) (x row, y row), or (2, K, M) for M sticks;
        a stick with a NaN point (a bundle that did not land) gives NaN.
    :param track: the track's unit vector (east, north); shape (2,) or (2, M).
    """
    points = np.asarray(points, dtype=float)
    ux, uy = (np.asarray(v, dtype=float) for v in track)
    x0, y0 = points[0, 0], points[1, 0]  # from the first bundle: exact for equal points
    dx, dy = points[0] - x0, points[1] - y0
    along = dx * ux + dy * uy
    across = dy * ux - dx * uy  # positive to the left of the track
    lo, hi = along.min(axis=0), along.max(axis=0)
    left, right = across.max(axis=0), across.min(axis=0)
    mid_along, mid_across = 0.5 * (lo + hi), 0.5 * (left + right)
    return (hi - lo, left - right, x0 + (mid_along * ux - mid_across * uy),
            y0 + (mid_along * uy + mid_across * ux))


def in_zone(points, track, target, length, width):
    """
    Return whether every landing point lies in the drop-zone rectangle (edges count).

    The rectangle is ``length`` along the track by ``width`` across it, centred on
    ``target``; ``points`` (2, K) or (2, K, M), ``track`` (2,) or (2, M) as :func:`footprint`.
    A NaN point is outside.
    """
    points = np.asarray(points, dtype=float)
    ux, uy = (np.asarray(v, dtype=float) for v in track)
    dx, dy = points[0] - target[0], points[1] - target[1]
    along = dx * ux + dy * uy
    across = dy * ux - dx * uy
    inside = (np.abs(along) <= 0.5 * length) & (np.abs(across) <= 0.5 * width)
    return inside.all(axis=0)


@dataclass
class StickResult:
    """
    The outcome of :func:`run`: every bundle's drop and the stick's footprint (SI, ``map``).

    ``drops`` is the :class:`~.spatial_batch.SpatialBatchResult` of the K bundles, in order of
    exit (its times are sim times from the green light; ``time_of_fall`` from each exit);
    ``exit_times`` (s) and ``exit_points`` ((x, y, z), m) say where each left the aircraft;
    ``track`` is the unit vector of the aircraft's mean ground track (:func:`exit_points`).
    """

    drops: spatial_batch.SpatialBatchResult
    exit_times: list
    exit_points: list
    track: tuple
    target: tuple

    @property
    def bundles(self):
        """Return K."""
        return len(self.exit_times)

    @property
    def landing_points(self):
        """Return the landing points, shape (2, K), m (NaN: did not land)."""
        landed = self.drops.status == 0
        return np.where(landed, self.drops.landing_point, math.nan)

    @property
    def footprint(self):
        """Return ``(length, width, centre_x, centre_y)`` (:func:`footprint`), m."""
        return tuple(float(v) for v in footprint(self.landing_points, self.track))

    def records(self):
        """Return one dict per bundle: ``bundle`` (1..K), landing point, time of fall, miss."""
        points = self.landing_points
        falls = self.drops.time_of_fall
        out = []
        for k in range(self.bundles):
            x, y = float(points[0, k]), float(points[1, k])
            landed = math.isfinite(x)
            out.append({
                'bundle': k + 1, 'exit_time_s': self.exit_times[k],
                'landing_x_m': x if landed else None, 'landing_y_m': y if landed else None,
                'time_of_fall_s': float(falls[k]) if landed else None,
                'miss_distance_m': (math.dist((x, y), self.target) if landed else None)})
        return out


def run(configs, dt, *, exit_intervals=(), heading=0.0, release_altitude=457.2,
        aircraft_start=(0.0, 0.0), target=(0.0, 0.0), wind=None, atmosphere=None,
        cut_delays=None, t_end=spatial_batch.DEFAULT_T_END, aircraft_track='air'):
    """
    Fly a stick: K = len(exit_intervals) + 1 bundles from the green light at t = 0.

    :param configs: one :class:`~.config.AirdropConfig` for every bundle, or one per bundle.
    :param exit_intervals: the K - 1 intervals between exits, s (:func:`check_intervals`).
    :param cut_delays: as :func:`.spatial_batch.run`'s, from each bundle's own exit (one for
        all or one per bundle).
    :param t_end: give up on a bundle still in the air this long after its exit, s.
    :param aircraft_track: the aircraft's run-in (:data:`.engine.AIRCRAFT_TRACKS`), for its
        path and every bundle's exit: 'air' (the default here, as the single-drop API) flies
        the airspeed along ``heading`` and drifts; 'ground' holds the ground track along
        ``heading`` by crabbing into the mean wind, so the exit points lie on that line and
        each bundle leaves with the crabbed air velocity. Refused in one line where the mean
        wind at the release altitude cannot be crabbed into.
    The other arguments are :class:`~.spatial.SpatialSimulator`'s, for the aircraft (its start
    at the green light) and every bundle. :returns: a :class:`StickResult`.
    """
    intervals = check_intervals(exit_intervals)
    times = exit_times(intervals)
    configs = bundle_configs(configs, len(times))
    points, velocity = exit_points(configs[0], times, heading=heading,
                                   release_altitude=release_altitude,
                                   aircraft_start=aircraft_start, wind=wind,
                                   aircraft_track=aircraft_track)
    for k, point in enumerate(points):
        if not point[2] > 0.0:
            raise InvalidConfigError(f'bundle {k + 1} exit altitude', point[2], 'm',
                                     '(0, inf) m (the aircraft reaches the ground first)')
    drops = spatial_batch.run(
        configs, dt, headings=heading, release_altitudes=[p[2] for p in points],
        aircraft_starts=[(p[0], p[1]) for p in points], targets=target, winds=wind,
        atmospheres=atmosphere, cut_delays=cut_delays, t_end=t_end, release_times=times,
        aircraft_tracks=aircraft_track)
    return StickResult(drops=drops, exit_times=times, exit_points=points,
                       track=track_direction(velocity, heading),
                       target=tuple(float(v) for v in target))


def stick_drop(config, wind=None, *, altitude, exit_intervals, heading=0.0, cut_delay=0.0,
               atmosphere=None, dt=0.005, t_end=None, aircraft_track='air'):
    """
    Fly a stick from the map origin; return ``(carp.Drop of its centre, StickResult)``.

    The :class:`~.carp.Drop`'s offset is the stick centre's from the green-light point (the
    aircraft's position at the first exit); its time of fall and landing velocity are bundle
    1's. A stick, like one drop, is translation invariant in a wind of altitude and time only,
    so the offset is the same from any green-light point (:func:`compute_stick_carp`).
    ``cut_delay`` applies as :func:`.carp.simulate_drop` applies it (none for a canopy whose
    first stage has a cutter), rounded to a whole step from each bundle's exit.
    ``aircraft_track`` as :func:`run` (and :func:`.carp.simulate_drop`) fly it.

    :raises SimulationError: if a bundle does not reach the ground by ``t_end`` (default
        :func:`.carp.fall_bound`) after its exit.
    """
    from . import carp
    from .errors import SimulationError
    if not (cut_delay >= 0.0 and math.isfinite(cut_delay)):
        raise ValueError(f'reefing cut delay = {cut_delay!r} s is out of range: accepted '
                         '[0, inf) s')
    bound = carp.fall_bound(config, altitude) if t_end is None else t_end
    carp.check_steps(dt, bound, altitude)
    delay = None if math.isfinite(config.stages[0].cut_delay) else cut_delay
    result = run(config, dt, exit_intervals=exit_intervals, heading=heading,
                 release_altitude=altitude, wind=wind, atmosphere=atmosphere, cut_delays=delay,
                 t_end=bound, aircraft_track=aircraft_track)
    drops = result.drops
    for k in range(result.bundles):
        if drops.status[k] != 0:
            error = drops.errors[k]
            raise SimulationError(
                f'bundle {k + 1} of the stick from {altitude:g} m did not reach the ground by '
                f't = {bound:g} s after its exit' + (f' ({error})' if error else ''),
                float(drops.t_final[k]), drops.state_final[:, k].tolist())
    _, _, cx, cy = result.footprint
    velocity = tuple(float(v) for v in drops.landing_velocity[:, 0])
    drop = carp.Drop(offset=(cx, cy), time_of_fall=float(drops.time_of_fall[0]),
                     altitude=float(altitude), heading=float(heading),
                     cut_delay=float(cut_delay), landing_velocity=velocity, dt=float(dt))
    return drop, result


def compute_stick_carp(config, wind=None, *, altitude, exit_intervals, heading=0.0,
                       target=(0.0, 0.0), aircraft=None, cut_delay=0.0, atmosphere=None,
                       dt=0.005, aircraft_track='air'):
    """
    Return ``(plan, stick)``: the green-light point that puts the stick's centre on ``target``.

    ``plan`` is :func:`.carp.compute_carp`'s :class:`~.carp.ReleasePlan` for the stick's
    :func:`stick_drop` (planned in the mean wind, :func:`.carp.planning_wind`): its ``point``
    is the green-light point (bundle 1's exit), its ``release_time`` when the aircraft is
    abeam it; ``stick`` the :class:`StickResult` flown from the map origin (every bundle's
    landing relative to the green-light point, the stick's length and width). With no exit
    interval (one bundle) use :func:`.carp.compute_carp` itself: today's plan, bit for bit.
    ``aircraft_track``: the run-in the stick is flown and planned with (:func:`run`,
    :func:`.carp.compute_carp`; 'ground': the green light on the track along the heading).
    """
    from . import carp
    planned = carp.planning_wind(wind)
    kwargs = {'altitude': altitude, 'exit_intervals': exit_intervals, 'heading': heading,
              'cut_delay': cut_delay, 'atmosphere': atmosphere, 'dt': dt,
              'aircraft_track': aircraft_track}
    drop, result = stick_drop(config, planned, **kwargs)
    still_air = drop if planned is None or planned is CALM else stick_drop(config, None,
                                                                           **kwargs)[0]
    plan = carp.compute_carp(config, wind, altitude=altitude, heading=heading, target=target,
                             aircraft=aircraft, cut_delay=cut_delay, atmosphere=atmosphere,
                             dt=dt, drop=drop, still_air=still_air,
                             aircraft_track=aircraft_track)
    return plan, result


class StickSimulator:
    """
    A stick on the single-drop API: K :class:`~.spatial.SpatialSimulator` stepped together.

    What ``sim_node`` steps for a stick: one simulator per bundle (its own configuration, the
    one aircraft path of the scene), carried until the green light (:meth:`release`), then
    bundle k released at the first step boundary at or after green light + its exit time
    (half a step early counts, as the node's automatic commands), each with its own reefing
    (its stage cutters, and the report's cut ``cut_delay`` after its own exit for a canopy whose
    first stage has none; ``None``: by command, :meth:`reefing_cut`). Every bundle steps every
    step (a landed one holds), so all share one time. With K = 1 it is one
    :class:`~.spatial.SpatialSimulator` driven as the node drives it.

    :param configs: one configuration for all or one per bundle (:func:`bundle_configs`).
    :param exit_intervals: the K - 1 intervals (:func:`check_intervals`).
    :param cut_delay: the report's cut after each exit, s, or ``None``.
    :param scene: :class:`~.spatial.SpatialSimulator`'s keywords (heading, release altitude,
        aircraft start, target, wind, atmosphere, t0, ``aircraft_track``: every bundle's
        simulator flies the one aircraft's track).
    """

    def __init__(self, configs, *, exit_intervals=(), cut_delay=0.0, **scene):
        from .spatial import SpatialSimulator
        self.exit_offsets = exit_times(check_intervals(exit_intervals))
        configs = bundle_configs(configs, len(self.exit_offsets))
        scene['released'] = False
        self.sims = [SpatialSimulator(c, **scene) for c in configs]
        self.cut_delay = cut_delay
        self.green_light = None
        self._track = None  # the stick's track, fixed at the green light
        self._cut_at = [None] * len(self.sims)

    @property
    def t(self):
        """Return the run time, s."""
        return self.sims[0].t

    @property
    def bundles(self):
        """Return K."""
        return len(self.sims)

    @property
    def landed(self):
        """Return whether every bundle is on the ground."""
        return all(s.touchdown is not None for s in self.sims)

    def exit_time(self, k):
        """Return bundle ``k``'s (0-based) due exit time, s, or ``None`` before the green light."""
        return None if self.green_light is None else self.green_light + self.exit_offsets[k]

    def release(self):
        """
        Give the green light now: bundle 1 (and any of zero exit offset) leaves; the rest follow.

        :returns: ``[(bundle index, event)]`` of the exits now.
        :raises CommandRejectedError: if the stick has already been given it.
        """
        from .errors import CommandRejectedError
        if self.green_light is not None:
            raise CommandRejectedError(
                f'release refused at t = {self.t:.3f} s: the stick was already released at '
                f't = {self.green_light:.3f} s')
        self._track = self._track_now()  # (first: it may raise, and nothing is released)
        self.green_light = self.t
        return self._exits(0.0)

    def _exits(self, half_step):
        out = []
        for k, sim in enumerate(self.sims):
            due = self.exit_time(k)
            if sim.release_time is None and due is not None and sim.t + half_step >= due - 1e-9:
                before = len(sim.events)
                sim.release()
                if self.cut_delay is not None and not math.isfinite(
                        sim.config.stages[0].cut_delay):
                    self._cut_at[k] = sim.t + self.cut_delay
                out += [(k, e) for e in sim.events[before:]]
            out += self._cuts(k, sim, half_step)
        return out

    def _cuts(self, k, sim, half_step):
        at = self._cut_at[k]
        if at is None or sim.t + half_step < at - 1e-9 or sim.landing is not None:
            return []
        self._cut_at[k] = None
        before = len(sim.events)
        sim.reefing_cut()
        return [(k, e) for e in sim.events[before:]]

    def reefing_cut(self):
        """
        Cut the next stage of every released bundle in the air now (a ``reefing_cut`` command).

        :returns: ``[(bundle index, event)]``.
        :raises CommandRejectedError: if no bundle has a stage left to cut.
        """
        from .errors import CommandRejectedError
        out, reasons = [], []
        for k, sim in enumerate(self.sims):
            before = len(sim.events)
            try:
                sim.reefing_cut()
            except CommandRejectedError as error:
                reasons.append(f'bundle {k + 1}: {error}')
                continue
            self._cut_at[k] = None
            out += [(k, e) for e in sim.events[before:]]
        if not out:
            raise CommandRejectedError('; '.join(reasons))
        return out

    def set_wind(self, wind):
        """Fly every bundle (and the aircraft) in ``wind`` from the next step on."""
        for sim in self.sims:
            sim.set_wind(wind)

    def step(self, dt):
        """
        Step every bundle by ``dt`` (the exits and cuts due at this boundary first).

        :returns: ``[(bundle index, event)]`` in bundle order, exits and cuts first.
        """
        out = self._exits(0.5 * dt)
        for k, sim in enumerate(self.sims):
            out += [(k, e) for e in sim.step(dt)]
        return out

    def touchdowns(self):
        """Return each bundle's :class:`~.spatial.Touchdown` (``None``: in the air)."""
        return [s.touchdown for s in self.sims]

    def footprint(self):
        """
        Return the stick's ``(length, width, centre_x, centre_y)`` of the landings so far.

        In the frame of the aircraft's mean ground track at the green light (:func:`exit_points`:
        a wind set later moves the bundles, not the track they were laid along); NaN while a
        bundle is in the air.
        """
        track = self._track if self._track is not None else self._track_now()
        points = np.array([t.point if t is not None else (math.nan, math.nan)
                           for t in self.touchdowns()]).T
        return tuple(float(v) for v in footprint(points, track))

    def _track_now(self):
        """Return the unit vector of the aircraft's mean ground track in the wind it flies now."""
        first = self.sims[0]
        _, velocity = exit_points(first.config, [0.0], heading=first.heading,
                                  release_altitude=first.release_altitude,
                                  aircraft_start=(0.0, 0.0), wind=first.wind,
                                  aircraft_track=first.aircraft_track)
        return track_direction(velocity, first.heading)
