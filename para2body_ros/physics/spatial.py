"""
The two-body simulator in three dimensions, in moving air, over a drop zone.

:class:`SpatialSimulator` is the planar :class:`~.simulator.Simulator` (its phases, commands,
time base, canopy and event machinery, the same API) on the kernel's 12-component state
(:mod:`.state`) in the drop zone's ENU frame ``map`` (x east, y north, z up = altitude above
the ground plane, origin on the ground). The :class:`Aircraft` flies a straight heading
in the wind before and after the release; the cargo lands on the ground plane z = 0, and the
run reports a :class:`Touchdown` (landing point, velocity, time of fall, miss distance to a
target). With no wind and the constant density it is the planar run, rotated onto the heading
and lifted to the release altitude. See doc/physics.md, "Beyond the report: three dimensions
in moving air".
"""

import dataclasses
from dataclasses import dataclass
import math

import numpy as np

from . import engine, kernel
from . import state as layout
from .engine import air_direction
from .errors import SimulationError
from .simulator import line_and_canopy, LineAndCanopy, Phase, Recording, Simulator
from .wind import CALM, ConstantWind

AIRCRAFT_STEP = 0.01
"""The aircraft's own integration grid, in s (its path is independent of the run's dt)."""


def from_planar(y, heading, origin):
    """
    Return the ``map`` state of a planar state ``[x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p]``.

    The report's frame (x forward, z down, origin at the aircraft at the start) maps onto the
    vertical plane of ``heading``: forward = (cos psi, sin psi, 0), down = -z, and its origin
    onto ``origin`` = (x, y, z) in ``map``.
    """
    cos, sin = math.cos(heading), math.sin(heading)
    x0, y0, z0 = origin
    out = []
    for body in (0, 4):
        x, z, u, w = y[body:body + 4]
        out += [x0 + x * cos, y0 + x * sin, z0 - z, u * cos, u * sin, -w]
    return out


class Aircraft:
    """
    The aircraft: airspeed V_a along ``air_direction(heading, Phi_0)``, carried by the wind.

    Its ground velocity is that air velocity plus the wind at its altitude ('air'; with
    ``track`` 'ground' the air velocity crabs into the mean wind there so that the ground
    velocity lies along the heading: :func:`.kernel.aircraft_velocity`), so its path is
    integrated (RK-Gill, :func:`.kernel.aircraft_path`) on its own grid of
    :data:`AIRCRAFT_STEP` from the start, whatever steps the run takes: :meth:`state` at a
    time is the same however often it was asked before. Where the ground velocity cannot
    change (a :class:`~.wind.ConstantWind`, still air too; or a steady wind and a level track,
    no vertical air or wind velocity: the altitude and so the wind stay the same) the path is
    in closed form. A new wind (:meth:`set_wind`) starts a new segment at its time.
    """

    def __init__(self, start, t0, airspeed, heading, flight_path_angle, wind,
                 step=AIRCRAFT_STEP, track='air'):
        """
        Start the aircraft at ``start`` = (x, y, z) in ``map`` at time ``t0`` in ``wind``.

        :param airspeed: V_a, m/s; ``heading`` and ``flight_path_angle`` in rad.
        :param track: its run-in (:data:`.engine.AIRCRAFT_TRACKS`): 'air' flies the airspeed
            along the heading, drifting with the wind; 'ground' holds the ground track along
            the heading, crabbing into the mean wind at its altitude
            (:func:`.kernel.aircraft_velocity`).
        """
        self.airspeed = airspeed
        self.heading = heading
        self.track = engine.check_track(track)
        self.direction = air_direction(heading, flight_path_angle)
        self.air_velocity = tuple(airspeed * e for e in self.direction)
        self.step = step
        # Segments (t_start, position, wind), each with its path on the grid (a kernel drop
        # record: the parameters, the wind data, the grid state and its step).
        self._segments = []
        self._paths = []
        self._constant = []
        self._start_segment(t0, tuple(start), wind)

    @property
    def segments(self):
        """Return the path's segments ``(t_start, position, wind)``, one per wind flown."""
        return list(self._segments)

    def _start_segment(self, t, position, wind):
        row = np.zeros(layout.PARAMETER_SIZE)
        row[layout.PARAMETERS['aircraft_speed']] = self.airspeed
        for a, name in enumerate(('direction_x', 'direction_y', 'direction_z')):
            row[layout.PARAMETERS[name]] = self.direction[a]
        row[layout.PARAMETERS['cos_heading']] = math.cos(self.heading)
        row[layout.PARAMETERS['sin_heading']] = math.sin(self.heading)
        row[layout.PARAMETERS['ground_track']] = float(self.track == 'ground')
        self._segments.append((t, tuple(position), wind))
        path = {'flight': engine.Flight(row, wind, t), 'y': np.array(position), 'n': 0}
        self._paths.append(path)
        if self.track == 'ground':
            self._constant.append(self._constant_track(wind, position, t, path['flight']))
        else:
            self._constant.append(self._constant_velocity(wind, position, t))

    def set_wind(self, wind, t):
        """Fly in ``wind`` from time ``t`` on (the path before ``t`` keeps the old wind)."""
        position, _ = self.state(t)
        index = self._segment(t)
        if self._segments[index][0] == t and index > 0:
            index -= 1  # a second change at the same time replaces the first
        del self._segments[index + 1:], self._paths[index + 1:], self._constant[index + 1:]
        self._start_segment(t, position, wind)

    def _constant_velocity(self, wind, start, t0):
        """Return the ground velocity if it stays the same in ``wind`` from ``start``, or None."""
        if not getattr(wind, 'steady', False):
            return None
        air = self.air_velocity
        east, north, up = wind.velocity(start[2], t0)
        if type(wind) is not ConstantWind and air[2] + up != 0.0:
            return None  # climbing or descending through a wind that varies with altitude
        return (air[0] + east, air[1] + north, air[2] + up)

    def _constant_track(self, wind, start, t0, flight):
        """
        Return the ground velocity holding the track if it stays the same, or None.

        It is the kernel's (:func:`.kernel.aircraft_velocity`) at the start; it stays the same
        in a constant wind, or on a level track (the mean wind at one altitude does not change:
        the gusts do not move an aircraft holding its track).
        """
        _, rate = kernel.aircraft_path(flight.P, *flight.data, flight.hints, t0,
                                       np.array(start, dtype=float), 0, 0, self.step, t0)
        velocity = tuple(rate.tolist())
        self._check_track(velocity, t0, start)
        if type(wind) is ConstantWind or velocity[2] == 0.0:
            return velocity
        return None

    def _check_track(self, velocity, t, position):
        if not all(math.isfinite(v) for v in velocity):
            raise SimulationError(
                "the aircraft cannot hold its ground track (aircraft_track 'ground'): the mean "
                f'wind at its altitude {position[2]:.6g} m has a crosswind of at least its '
                'horizontal airspeed, or a headwind that leaves no ground speed', t,
                list(position))

    def state(self, t):
        """
        Return ``(position, velocity)`` at time ``t``, ground-relative, in ``map``.

        :raises SimulationError: where a ground track cannot be flown (it reached a mean wind
            it cannot crab into).
        """
        index = self._segment(t)
        t_start, start, wind = self._segments[index]
        velocity = self._constant[index]
        if velocity is not None:
            # What the grid would integrate, without its rounding, for a few products.
            s = t - t_start
            return (start[0] + s * velocity[0], start[1] + s * velocity[1],
                    start[2] + s * velocity[2]), velocity
        # Whole grid steps from the segment's start to the grid point nearest t (kept), then
        # the part step (either way) to t, not kept.
        path = self._paths[index]
        n = round((t - t_start) / self.step)
        if path['n'] > n:  # asked for an earlier time: from the segment's start again
            path['y'], path['n'] = np.array(start), 0
        flight = path['flight']
        flight.cover(t + self.step)
        position, rate = kernel.aircraft_path(flight.P, *flight.data, flight.hints, t_start,
                                              path['y'], path['n'], n, self.step, t)
        path['n'] = n
        position, rate = tuple(position.tolist()), tuple(rate.tolist())
        if self.track == 'ground' and not all(math.isfinite(v) for v in rate):
            path['y'], path['n'] = np.array(start), 0  # (stopped short of n)
            self._check_track(rate, t, position)
        return position, rate

    def _segment(self, t):
        index = 0
        for i, (t_start, _, _) in enumerate(self._segments):
            if t_start <= t:
                index = i
        return index


@dataclass(frozen=True)
class SpatialSample(LineAndCanopy):
    """
    Everything the spatial model knows at one instant, SI, in ``map`` (z up = altitude).

    Positions and velocities are (x, y, z) tuples, ground-relative; ``air_velocity_*`` are
    relative to ``wind_*``, the wind at each body. ``line_angle`` is the angle of the line from
    the cargo to the parachute from the vertical (0: parachute straight above), D7's test.
    ``included_mass`` and ``parachute_mass`` are at the parachute's local density.
    """

    t: float
    phase: Phase
    position_c: tuple
    velocity_c: tuple
    position_p: tuple
    velocity_p: tuple
    wind_c: tuple
    wind_p: tuple
    air_velocity_c: tuple
    air_velocity_p: tuple
    speed_c: float
    air_speed_c: float
    air_speed_p: float
    density_c: float
    density_p: float
    line_angle: float
    stage: int = 1
    """The reefing stage the canopy is in: 1 + the disreefs so far (N + 1: no line left)."""

    @property
    def altitude_c(self):
        """Return the cargo's altitude above the ground plane, in m."""
        return self.position_c[2]

    @property
    def state(self):
        """Return the 12 components as a vector (:data:`.state.STATE_NAMES`)."""
        return np.array(self.position_c + self.velocity_c + self.position_p + self.velocity_p)


@dataclass(frozen=True)
class Touchdown:
    """
    The cargo's ground contact: where, when, how fast, and how far from the target.

    ``point`` is the landing point (x, y) in ``map``; ``velocity`` the ground-relative cargo
    velocity (east, north, up) just before contact and ``speed`` its norm, m/s;
    ``time_of_fall`` runs from release to contact, s; ``miss_distance`` is the horizontal
    distance from the landing point to the target, m.
    """

    t: float
    time_of_fall: float
    point: tuple
    velocity: tuple
    speed: float
    target: tuple
    miss_distance: float


class SpatialSimulator(Simulator):
    """
    One run of the two-body model in three dimensions, in the wind, over a drop zone.

    :param config: an :class:`~.config.AirdropConfig`.
    :param heading: ENU yaw of the aircraft's air velocity, rad (0 east, pi/2 north).
    :param release_altitude: the aircraft's altitude above the ground plane at the start, m
        (the release altitude when the cargo leaves at the start).
    :param aircraft_start: the aircraft's (x, y) in ``map`` at the start, m.
    :param target: the target point (x, y) in ``map``, m (for the miss distance).
    :param wind: a wind model (``velocity(altitude_m, t)``); ``None`` for still air.
    :param atmosphere: an atmosphere (``density(altitude_m)``); ``None`` for the
        configuration's constant density (the report's). One with a true ``uniform``
        attribute (a constant density) becomes the configuration's ``air_density``.
    :param ground: whether the ground plane ends the run (ground contact) at z = 0.
    :param aircraft_track: the aircraft's run-in (:data:`.engine.AIRCRAFT_TRACKS`): 'air'
        (the default here: the model's original flight) flies the airspeed along ``heading``
        and drifts; 'ground' holds the ground track along ``heading`` by crabbing into the mean
        wind at its altitude, and the cargo leaves with that air velocity. Refused (one line)
        where the mean wind at the start cannot be crabbed into.
    :param released, divergence_speed, t0: as for :class:`~.simulator.Simulator`.
    """

    def __init__(self, config, *, heading=0.0, release_altitude=457.2, aircraft_start=(0.0, 0.0),
                 target=(0.0, 0.0), wind=None, atmosphere=None, ground=True, released=True,
                 divergence_speed=None, t0=0.0, aircraft_track='air'):
        if not math.isfinite(heading):
            raise ValueError(f'heading = {heading!r} rad is out of range: accepted a finite '
                             'number')
        if not (release_altitude > 0.0 and math.isfinite(release_altitude)):
            raise ValueError(f'release_altitude = {release_altitude!r} m is out of range: '
                             'accepted (0, inf) m')
        for name, point in (('aircraft_start', aircraft_start), ('target', target)):
            if len(point) != 2 or not all(math.isfinite(v) for v in point):
                raise ValueError(f'{name} = {tuple(point)!r} m is out of range: accepted '
                                 '(x, y), two finite numbers in m')
        if atmosphere is not None and getattr(atmosphere, 'uniform', False):
            # One density everywhere: the configuration's constant density, the fast path.
            config = dataclasses.replace(config, air_density=atmosphere.density(0.0))
            atmosphere = None
        engine.check_flyable(config, wind, heading, release_altitude, aircraft_track)
        self.aircraft_track = aircraft_track
        self.heading = heading
        self.release_altitude = release_altitude
        self.target = tuple(float(v) for v in target)
        self.ground = ground
        self.atmosphere = atmosphere
        self._wind = CALM if engine.check_wind(wind) is None else wind
        engine.check_atmosphere(atmosphere)
        self.aircraft = Aircraft(
            (float(aircraft_start[0]), float(aircraft_start[1]), release_altitude), t0,
            config.aircraft_speed, heading, config.flight_path_angle, self._wind,
            track=aircraft_track)
        self.wind_changes = []
        self.touchdown = None
        super().__init__(config, released=False, initial_altitude=None,
                         divergence_speed=divergence_speed, t0=t0)
        if released:
            self._start_released()

    def _make_flight(self):
        """Return the kernel's drop: the heading, the wind, the atmosphere, the ground z = 0."""
        row = engine.parameters(self.config, heading=self.heading,
                                ground_z=0.0 if self.ground else -math.inf,
                                atmosphere=self.atmosphere,
                                divergence_speed=self.divergence_speed,
                                track=self.aircraft_track)
        return engine.Flight(row, self._wind, self.t0)

    # The frame: the kernel's own.

    @staticmethod
    def _from_kernel(y):
        return np.asarray(y)

    @staticmethod
    def _to_kernel(y):
        return np.array(y, dtype=float)

    def _user_state(self):
        return self._flight.y.tolist()

    def _error_state(self, y):
        return list(y)

    # Air.

    @property
    def wind(self):
        """Return the wind model in effect."""
        return self._wind

    def set_wind(self, wind):
        """
        Fly in ``wind`` from the next step on (``None``: still air); the aircraft too.

        Each change is kept in :attr:`wind_changes` as ``(t, wind)``.

        :raises ValueError: (one line, nothing changed) if the aircraft holds a ground track
            that the new wind's mean at its altitude does not let it fly.
        """
        wind = CALM if engine.check_wind(wind) is None else wind
        engine.check_flyable(self.config, wind, self.heading, self.aircraft.state(self.t)[0][2],
                             self.aircraft_track)
        self._wind = wind
        self._flight.set_wind(wind, self.t)
        self.aircraft.set_wind(wind, self.t)
        self.wind_changes.append((self.t, wind))

    def density_at(self, altitude):
        """Return the air density at ``altitude`` (m above the ground plane), kg/m^3."""
        if self.atmosphere is None:
            return self.config.air_density
        return self.atmosphere.density(altitude)

    # State.

    @property
    def state(self):
        """Return a copy of the 12 components (:data:`.state.STATE_NAMES`)."""
        return np.array(self._y, dtype=float)

    def aircraft_state(self, t=None):
        """Return the aircraft's ``(position, velocity)`` in ``map`` at ``t`` (default now)."""
        return self.aircraft.state(self.t if t is None else t)

    def _carried_state(self, t):
        position, velocity = self.aircraft.state(t)
        return list(position + velocity + position + velocity)

    # Commands.

    def release(self):
        """
        Release the cargo from the aircraft now (D5 in the air), reefed.

        The cargo leaves the aircraft's position with the air-relative speed V_a - V_r along
        the flight path; the parachute trails on the flight-path line at l + T_0/k, with the
        same air-relative velocity; each ground velocity adds the wind at that body.

        :raises CommandRejectedError: if the cargo has already been released.
        """
        super().release()

    def _release_position(self, t):
        return self.aircraft.state(t)[0]

    def _release_z(self):
        return self.aircraft.state(self.t)[0][2]

    def initial_tension(self):
        """Return T_0 (D5), in N, with the density at the aircraft's altitude."""
        return super().initial_tension()

    # Stepping.

    def run(self, dt, **kwargs):
        """Step as :meth:`Simulator.run`; return a :class:`SpatialTrajectory`."""
        return super().run(dt, **kwargs)

    def _trajectory(self, t, y):
        return SpatialTrajectory(self.config, t, y.T, list(self.events), self)

    def _touch_down(self, t, y):
        velocity = tuple(float(v) for v in y[3:6])
        point = (float(y[0]), float(y[1]))
        self.touchdown = Touchdown(
            t=t, time_of_fall=t - self.release_time, point=point, velocity=velocity,
            speed=math.hypot(*velocity), target=self.target,
            miss_distance=math.dist(point, self.target))

    # Samples.

    def _sample(self, t, y, phase):
        cfg = self.config
        area, _, m_ia, m_p, _ = self.canopy_at(t)
        y = [float(v) for v in y]
        position_c, velocity_c = tuple(y[0:3]), tuple(y[3:6])
        position_p, velocity_p = tuple(y[6:9]), tuple(y[9:12])
        wind_c = tuple(self._wind.velocity(position_c[2], t))
        wind_p = tuple(self._wind.velocity(position_p[2], t))
        air_c = tuple(v - w for v, w in zip(velocity_c, wind_c))
        air_p = tuple(v - w for v, w in zip(velocity_p, wind_p))
        rho_c, rho_p = self.density_at(position_c[2]), self.density_at(position_p[2])
        scale = rho_p / cfg.air_density
        dx, dy, dz = (p - c for p, c in zip(position_p, position_c))
        distance = math.sqrt(dx * dx + dy * dy + dz * dz)  # as the kernel's tension
        taut = self.release_time is not None and phase is not Phase.LANDED
        return SpatialSample(
            t=t, phase=phase, position_c=position_c, velocity_c=velocity_c,
            position_p=position_p, velocity_p=velocity_p, wind_c=wind_c, wind_p=wind_p,
            air_velocity_c=air_c, air_velocity_p=air_p, speed_c=math.hypot(*velocity_c),
            air_speed_c=math.hypot(*air_c), air_speed_p=math.hypot(*air_p),
            density_c=rho_c, density_p=rho_p,
            line_angle=math.atan2(math.hypot(dx, dy), dz), **line_and_canopy(
                cfg, distance, taut, area, m_ia * scale,
                cfg.canopy_mass + (m_p - cfg.canopy_mass) * scale), stage=self.stage_at(t))


class SpatialTrajectory(Recording):
    """
    A recorded spatial run (:class:`~.simulator.Recording`) in ``map``.

    ``y`` has the 12 rows of :data:`.state.STATE_NAMES`; its samples are :class:`SpatialSample`.
    """

    names = layout.STATE_NAMES

    @property
    def distance(self):
        """Distance between the bodies, in m."""
        return np.linalg.norm(self.y[0:3] - self.y[6:9], axis=0)

    @property
    def line_angle(self):
        """Angle of the line (cargo to parachute) from the vertical, in rad."""
        d = self.y[6:9] - self.y[0:3]
        return np.arctan2(np.hypot(d[0], d[1]), d[2])
