"""
The two-body simulator: phases, commands, the time base and events, over the flight kernel.

A :class:`Simulator` owns one run of the report's planar model. ``step(dt)`` advances it by one
fixed step (what a ROS node calls from its timer); :meth:`Simulator.run` steps until an event or
a time for batch use and returns a :class:`Trajectory`. Commands (:meth:`Simulator.release`,
:meth:`Simulator.reefing_cut`) apply at the current step boundary and are refused, with the
reason, in a phase where they make no sense.

Phases: ``carried`` (cargo in the aircraft, moving with it at V_a along Phi_0), ``reefed``
(released, canopy at its reefed area), ``inflating`` (after the cut, eq 1), ``open``,
``equilibrium`` (reached; the motion goes on) and ``landed`` (ground contact; the state holds).
The report's t = 0 is release and cut together, which is the default.

The stepping, the full-open breakpoint and the events (equilibrium and ground contact located
by bisection on the step's cubic Hermite interpolant) are the flight kernel's
(:mod:`.kernel`, through :class:`.engine.Flight`): the planar run is the kernel's drop at
heading 0 in still air and the constant density, in ``map`` with its origin at the release
point (the report's z down is -z, exactly). :class:`Sample` objects are built only when an
event happens or :meth:`Simulator.sample` is called. See doc/physics.md.
"""

from dataclasses import dataclass
import enum
import math

import numpy as np

from . import canopy, engine, kernel
from . import state as layout
from .errors import CommandRejectedError, SimulationError

_TIME_EPS = kernel.TIME_EPS
_RECORD_ROWS = 4096
"""The most steps :meth:`Simulator.run` asks the kernel for at once."""

STATE_NAMES = ('x_c', 'z_c', 'u_c', 'w_c', 'x_p', 'z_p', 'u_p', 'w_p')
"""The planar state's components: the report's frame, x forward, z down."""

# The planar state's components in the kernel's state, and their signs (z and w: up is -down).
_PLANAR = np.array([0, 2, 3, 5, 6, 8, 9, 11])
_SIGN = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
_KIND = {layout.EVENT_FULL_OPEN: 'full_open', layout.EVENT_EQUILIBRIUM: 'equilibrium',
         layout.EVENT_GROUND: 'ground', layout.EVENT_DISREEF: 'reefing_cut',
         layout.EVENT_STAGE_OPEN: 'stage_open'}


def tension(distance, line_stiffness, line_length):
    """Return the line tension T = k (d - l) for d > l, else 0 (a slack line carries no load)."""
    stretch = distance - line_length
    return line_stiffness * 0.5 * (stretch + abs(stretch))


class Phase(enum.Enum):
    """The phase of a run (see the module docstring)."""

    CARRIED = 'carried'
    REEFED = 'reefed'
    INFLATING = 'inflating'
    OPEN = 'open'
    EQUILIBRIUM = 'equilibrium'
    LANDED = 'landed'


class EventKind(enum.Enum):
    """Things that happen once in a run."""

    RELEASE = 'release'
    REEFING_CUT = 'reefing_cut'
    FULL_OPEN = 'full_open'
    EQUILIBRIUM = 'equilibrium'
    GROUND = 'ground'
    STAGE_OPEN = 'stage_open'
    """A reefed stage's size reached (staged reefing; the last opening ends in FULL_OPEN)."""


@dataclass(frozen=True)
class LineAndCanopy:
    """
    The line and the canopy at one instant, SI: the part of a sample both frames share.

    ``distance`` between the bodies, its ``stretch`` past the line length and the ``tension``;
    the canopy's projected area, radius r and drag area, its included mass and the parachute's
    mass (:func:`line_and_canopy`).
    """

    distance: float
    stretch: float
    tension: float
    projected_area: float
    canopy_radius: float
    drag_area: float
    included_mass: float
    parachute_mass: float


def line_and_canopy(config, distance, taut, area, included_mass, parachute_mass):
    """Return the :class:`LineAndCanopy` fields of a sample as keywords (no tension if slack)."""
    return {
        'distance': distance, 'stretch': distance - config.line_length,
        'tension': tension(distance, config.line_stiffness, config.line_length) if taut else 0.0,
        'projected_area': area, 'canopy_radius': math.sqrt(area / math.pi),
        'drag_area': canopy.drag_area(area, config.canopy_drag_coefficient),
        'included_mass': included_mass, 'parachute_mass': parachute_mass}


@dataclass(frozen=True)
class Sample(LineAndCanopy):
    """
    Everything the model knows at one instant, in SI and the report's frame (z down).

    Angles in rad; ``theta`` is the angle from the horizontal of the line from parachute to
    cargo (pi/2: parachute straight above), ``phi_*`` the flight-path angles below the
    horizontal, ``alpha_* = phi_* - theta``. ``altitude_c``/``altitude_p`` are above ground
    (NaN when the run has no ground). ``canopy_radius`` is the projected radius r.
    """

    t: float
    phase: Phase
    x_c: float
    z_c: float
    u_c: float
    w_c: float
    x_p: float
    z_p: float
    u_p: float
    w_p: float
    speed_c: float
    speed_p: float
    phi_c: float
    phi_p: float
    theta: float
    alpha_c: float
    alpha_p: float
    altitude_c: float
    altitude_p: float
    stage: int = 1
    """The reefing stage the canopy is in: 1 + the disreefs so far (N + 1: no line left)."""

    @property
    def state(self):
        """Return the state vector ``[x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p]``."""
        return np.array([getattr(self, name) for name in STATE_NAMES])


@dataclass(frozen=True)
class Event:
    """
    One event: its kind, its (located) time and the sample there.

    ``stage``: the reefing stage a ``reefing_cut`` disreefs, or a ``stage_open`` or
    ``full_open`` reaches (N + 1: full open); ``None`` for the others.
    """

    kind: EventKind
    t: float
    sample: Sample
    stage: int | None = None


def _wrap(angle):
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class Simulator:
    """
    One run of the two-body model in the report's plane.

    :param config: an :class:`~.config.AirdropConfig`.
    :param released: start released with the reefing line cut at the start, as the report does;
        ``False`` starts ``carried`` and waits for :meth:`release` and :meth:`reefing_cut`.
    :param initial_altitude: altitude above ground of the aircraft (and the cargo in it) at
        the start, in m; ``None`` for no ground.
    :param divergence_speed: a speed, in m/s, that no body can reach in a sane run; the step
        that exceeds it raises. Default 20 times the larger of V_a and V_e.
    :param t0: the simulated time at the start, in s (a node's clock keeps running across
        runs); the frame's origin is the aircraft's position then.
    """

    def __init__(self, config, *, released=True, initial_altitude=None, divergence_speed=None,
                 t0=0.0):
        self.config = config
        self.initial_altitude = initial_altitude
        self.t0 = t0
        self.divergence_speed = divergence_speed or engine.default_divergence_speed(config)
        self._flight = self._make_flight()
        # Time is t_base + n dt, never accumulated, so a long run does not drift; a new dt
        # starts a new base. _t is that time, kept for the readers of t.
        self._t_base = t0
        self._n = 0
        self._dt = None
        self._t = t0
        self._y = self._carried_state(t0)
        self._failed = None
        self.release_time = None
        self.cut_time = None
        self.cut_times = [None] * len(config.stages)
        self.open_time = None
        self.equilibrium = None
        self.landing = None
        self.events = []
        if released:
            self._start_released()

    def _start_released(self):
        """Release now; cut now too when stage 1 has no cutter (the report's t = 0)."""
        self.release()
        if self.cut_time is None and not math.isfinite(self.config.stages[0].cut_delay):
            self.reefing_cut()

    def _make_flight(self):
        """Return the kernel's drop: heading 0, still air, the ground at z = -h0."""
        ground = -math.inf if self.initial_altitude is None else -self.initial_altitude
        return engine.Flight(engine.parameters(self.config, ground_z=ground,
                                               divergence_speed=self.divergence_speed))

    # The frame: the report's planar state and the kernel's.

    @staticmethod
    def _from_kernel(y):
        """Return the planar state of kernel states ``y`` (the last axis is the state)."""
        return np.asarray(y)[..., _PLANAR] * _SIGN

    @staticmethod
    def _to_kernel(y):
        """Return the kernel's state of a planar state."""
        out = np.zeros(layout.STATE_SIZE)
        out[_PLANAR] = np.asarray(y, dtype=float) * _SIGN
        return out

    # Time, phase and state.

    @property
    def t(self):
        """Return the simulated time, in s."""
        return self._t

    @property
    def phase(self):
        """Return the current :class:`Phase`."""
        return self.phase_at(self.t)

    def phase_at(self, t):
        """Return the :class:`Phase` of this run at time ``t`` (up to the current time)."""
        # Each phase starts at its event's time; an event still to come is None.
        if self.landing is not None and t >= self.landing:
            return Phase.LANDED
        if self.release_time is None or t < self.release_time:
            return Phase.CARRIED
        if self.cut_time is None or t < self.cut_time:
            return Phase.REEFED
        if self.open_time is None or t < self.open_time:
            return Phase.INFLATING if self._opening_at(t) else Phase.REEFED
        if self.equilibrium is not None and t >= self.equilibrium:
            return Phase.EQUILIBRIUM
        return Phase.OPEN

    def _opening_at(self, t):
        """Return whether an opening is under way at ``t`` (else held at a stage's size)."""
        fills = self._flight.fills()
        if len(self.cut_times) == 1:
            return True  # one stage: from the cut to full open
        for fill in reversed(fills):
            if fill['start'] <= t:
                return t < fill['start'] + fill['duration']
        return False

    def stage_at(self, t):
        """Return the reefing stage at ``t``: 1 + the disreefs by then (N + 1: none left)."""
        return 1 + sum(1 for cut in self.cut_times if cut is not None and cut <= t)

    @property
    def state(self):
        """Return a copy of the state ``[x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p]`` (m, m/s)."""
        return np.array(self._y, dtype=float)

    @property
    def tension(self):
        """Return the line tension now, in N (cheaper than :meth:`sample`)."""
        if self.release_time is None or self.landing is not None:
            return 0.0
        return self._flight.tension()

    def sample(self):
        """Return the :class:`Sample` at the current time."""
        return self._sample(self.t, self._y, self.phase)

    # Commands.

    def release(self):
        """
        Release the cargo from the aircraft now (D5), reefed.

        The cargo leaves at V_a - V_r along Phi_0; the parachute trails on the flight-path line,
        at the separation l + T_0/k where both bodies have the same acceleration.

        :raises CommandRejectedError: if the cargo has already been released.
        """
        if self.release_time is not None:
            raise CommandRejectedError(
                f'release refused at t = {self.t:.3f} s: the cargo was already released at '
                f't = {self.release_time:.3f} s (phase {self.phase.value})')
        t = self.t
        self._flight.release(t, self._release_position(t))
        failure = self._flight.failure
        if failure is not None:  # a ground track that cannot be flown at the release
            self._flight.clear_failure()
            raise SimulationError(failure[1], failure[0], self._error_state(failure[2]))
        self._y = self._user_state()
        self.release_time = t
        self._record(EventKind.RELEASE, t)
        self._take_log(t)  # stages whose cutters have no delay, disreefed at release

    def _release_position(self, t):
        """Return the aircraft's position in the kernel's frame at ``t``."""
        y = self._to_kernel(self._carried_state(t))
        return y[0:3]

    def reefing_cut(self):
        """
        Cut the next stage's reefing line now: the canopy opens towards the next size.

        With one stage (the report's) it inflates from its reefed area by eq 1 to full open.
        Stages after it whose cutters have already fired are cut with it (skipped).

        :raises CommandRejectedError: before release, after landing, or if every stage's
            line was already cut.
        """
        if self.release_time is None:
            raise CommandRejectedError(
                f'reefing_cut refused at t = {self.t:.3f} s: the cargo has not been released '
                '(phase carried)')
        if self.landing is not None:
            raise CommandRejectedError(
                f'reefing_cut refused at t = {self.t:.3f} s: the cargo landed at '
                f't = {self.landing:.3f} s (phase landed)')
        if self.cut_times[-1] is not None:
            if len(self.cut_times) == 1:
                raise CommandRejectedError(
                    f'reefing_cut refused at t = {self.t:.3f} s: the reefing line was already '
                    f'cut at t = {self.cut_time:.3f} s (phase {self.phase.value})')
            raise CommandRejectedError(
                f'reefing_cut refused at t = {self.t:.3f} s: every reefing stage '
                f'({len(self.cut_times)}) was already cut, the last at '
                f't = {self.cut_times[-1]:.3f} s (phase {self.phase.value})')
        self._flight.cut(self.t)
        self._take_log(self.t)

    def initial_tension(self):
        """
        Return T_0, the line tension at release, in N (D5).

        Both bodies have the same acceleration a along the flight path:
        m_c a = -D_c - T_0 + m_c g sin(Phi_0), m_p a = -D_p,reef + T_0 + m'_p g sin(Phi_0).
        """
        return float(kernel.initial_tension(self._flight.P, self.density_at(self._release_z())))

    def _release_z(self):
        return 0.0

    def density_at(self, altitude):
        """Return the air density at ``altitude`` (m above the ground plane), kg/m^3."""
        return self.config.air_density

    # Stepping.

    def step(self, dt):
        """
        Advance the run by ``dt`` seconds and return the events that happened in the step.

        :raises SimulationError: if the state becomes non-finite or diverges; the simulator
            keeps its last good state and refuses further steps.
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f'dt = {dt!r} s is out of range: accepted (0, inf) s')
        before = len(self.events)
        self._advance(dt, 1)
        return self.events[before:]

    def advance(self, dt, count, record):
        """
        Take up to ``count`` steps of ``dt``, fewer when a step has events (it is the last).

        For a caller that steps in batches (``sim_node``): :meth:`step` ``count`` times, with
        the state after each step in the first rows of ``record`` (``count`` rows or more of
        :data:`.state.STATE_SIZE`, the kernel's layout) and its line tension from
        :meth:`tensions`. The events are those of :attr:`events` after the call.

        :returns: the run time at the end of each step taken (as :attr:`t` after it).
        :raises SimulationError: as :meth:`step`; its ``steps_done`` is the steps taken before
            the failed one (their states are in ``record``).
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f'dt = {dt!r} s is out of range: accepted (0, inf) s')
        return self.step_times(self._advance(dt, int(count), record))

    def step_times(self, steps):
        """Return the run time at the end of each of the last ``steps`` steps (as :attr:`t`)."""
        base, n0, dt = self._t_base, self._n - steps, self._dt
        return [base + (n0 + k + 1) * dt for k in range(steps)]

    def tensions(self, record, steps):
        """Return the line tension after each of :meth:`advance`'s ``steps`` (a numpy array)."""
        if self.release_time is None or (self.landing is not None and steps == 1):
            return np.zeros(steps)
        out = self._flight.tensions(record[:steps])
        if self.landing is not None:
            out[-1] = 0.0  # the step of ground contact: the cargo is down, as :attr:`tension`
        return out

    def _advance(self, dt, count, record=None):
        """Take up to ``count`` steps (fewer after an event); return the steps taken."""
        if self._failed is not None:
            raise self._failed
        if dt != self._dt:
            self._t_base = self._t
            self._n = 0
            self._dt = dt
        n = self._n
        if self.release_time is None or self.landing is not None:
            count = 1
            if self.release_time is None:
                self._y = self._carried_state(self._t_base + (n + 1) * dt)
            if record is not None:
                record[0] = self._to_kernel(self._y)
        else:
            count = self._flight.advance(self._t_base, n, dt, count, record)
            failure = self._flight.failure
            # The events are those of the last step tried; phases as at its start.
            self._take_log(self._t_base + (n + count - (failure is None)) * dt)
            if failure is not None:
                t, reason, y = failure
                self._failed = SimulationError(reason, t, self._error_state(y))
                self._failed.steps_done = count
                self._n = n + count
                self._t = self._t_base + self._n * dt
                raise self._failed
            self._y = self._user_state()
        self._n = n + count
        self._t = self._t_base + self._n * dt
        return count

    def _user_state(self):
        """Return the kernel's state now in this API's frame, as a list."""
        return self._from_kernel(self._flight.y).tolist()

    def _error_state(self, y):
        return self._from_kernel(y).tolist()

    def _take_log(self, t_before):
        """Record the events the kernel logged in the last step (or command), in their order."""
        for (kind, t, y), stage in zip(self._flight.log(), self._flight.log_stages()):
            if kind == layout.EVENT_FULL_OPEN:
                self.open_time = t
            elif kind == layout.EVENT_EQUILIBRIUM:
                self.equilibrium = t
            elif kind == layout.EVENT_GROUND:
                self.landing = t
            elif kind == layout.EVENT_DISREEF:
                self.cut_times[stage - 1] = t
                if self.cut_time is None:
                    self.cut_time = t
            if kind == layout.EVENT_GROUND:
                phase = Phase.LANDED
            elif kind == layout.EVENT_DISREEF:
                phase = self.phase_at(t)  # the disreef's own phase: the opening it starts
            else:
                phase = self.phase_at(t_before)
            self._record(EventKind(_KIND[kind]), t, self._from_kernel(y).tolist(), phase,
                         stage if stage else None)
            if kind == layout.EVENT_GROUND:
                self._touch_down(t, y)

    def _touch_down(self, t, y):
        """Take ground contact at ``t`` (the kernel's state ``y`` there)."""

    def run(self, dt, *, t_end=math.inf, stop_on=(EventKind.EQUILIBRIUM,), t_min=None):
        """
        Step until ``t_end``, or until an event of a kind in ``stop_on``, recording every step.

        :param dt: the fixed step, in s.
        :param t_end: the latest time to run to, in s (reached exactly when it is a whole
            number of steps away, else passed by less than one step).
        :param stop_on: event kinds that end the run, after the step in which they occur.
        :param t_min: do not stop on an event before this time, in s.
        :returns: a :class:`Trajectory` of the steps of this call.
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f'dt = {dt!r} s is out of range: accepted (0, inf) s')
        stop = set(stop_on)
        times = [self.t]
        states = [self._to_kernel(self._y)]
        remaining = (t_end - self.t) / dt
        if math.isfinite(remaining):
            whole = round(remaining)
            n_steps = whole if abs(remaining - whole) < 1e-6 else math.ceil(remaining)
        else:
            n_steps = math.inf
        record = np.empty((_RECORD_ROWS, layout.STATE_SIZE))
        stopping = False
        count = 0
        while count < n_steps:
            before = len(self.events)
            chunk = min(n_steps - count, _RECORD_ROWS)
            if stopping:  # waiting for t_min: no step past it
                chunk = min(chunk, max(1, math.floor((t_min - _TIME_EPS - self.t) / dt)))
            steps = self._advance(dt, int(chunk), record)
            base, n0 = self._t_base, self._n - steps
            count += steps
            times.extend(base + (n0 + k + 1) * dt for k in range(steps))
            states.append(record[:steps].copy())
            if len(self.events) > before and not stopping:
                stopping = any(event.kind in stop for event in self.events[before:])
            if stopping and (t_min is None or self.t >= t_min - _TIME_EPS):
                break
        y = np.concatenate([np.atleast_2d(s) for s in states])
        return self._trajectory(np.array(times), y)

    def _trajectory(self, t, y):
        return Trajectory(self.config, t, self._from_kernel(y).T, list(self.events), self)

    # The canopy.

    def canopy_at(self, t):
        """
        Return the canopy at time ``t`` of this run (up to the current time).

        :returns: ``(area, area_rate, included_mass, parachute_mass, mass_rate)``: S_p (m^2),
            dS_p/dt (m^2/s), m_ia (kg), m_p (kg) and dm_p/dt (kg/s).
        """
        area, rate, m_ia, m_p, m_rate, _ = kernel.canopy_at(
            self._flight.P, self._flight.R, t, self.config.air_density)
        return area, rate, m_ia, m_p, m_rate

    def _carried_state(self, t):
        cfg = self.config
        cos, sin = math.cos(cfg.flight_path_angle), math.sin(cfg.flight_path_angle)
        s = cfg.aircraft_speed * (t - self.t0)
        v = cfg.aircraft_speed
        return [s * cos, s * sin, v * cos, v * sin, s * cos, s * sin, v * cos, v * sin]

    def _record(self, kind, t, y=None, phase=None, stage=None):
        y = self._y if y is None else y
        self.events.append(Event(kind, t, self._sample(t, y, phase or self.phase), stage))

    def _sample(self, t, y, phase):
        cfg = self.config
        area, _, m_ia, m_p, _ = self.canopy_at(t)
        x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p = (float(v) for v in y)
        dx, dz = x_c - x_p, z_c - z_p
        distance = math.sqrt(dx * dx + dz * dz)  # as the kernel's tension
        theta = math.atan2(dz, dx)
        phi_c = math.atan2(w_c, u_c)
        phi_p = math.atan2(w_p, u_p)
        h0 = math.nan if self.initial_altitude is None else self.initial_altitude
        return Sample(
            t=t, phase=phase, x_c=x_c, z_c=z_c, u_c=u_c, w_c=w_c, x_p=x_p, z_p=z_p, u_p=u_p,
            w_p=w_p, speed_c=math.hypot(u_c, w_c), speed_p=math.hypot(u_p, w_p), phi_c=phi_c,
            phi_p=phi_p, theta=theta, alpha_c=_wrap(phi_c - theta), alpha_p=_wrap(phi_p - theta),
            altitude_c=h0 - z_c, altitude_p=h0 - z_p, **line_and_canopy(
                cfg, distance, self.release_time is not None and phase is not Phase.LANDED,
                area, m_ia, m_p), stage=self.stage_at(t))


class Recording:
    """
    A recorded run: times, states and events (:class:`Trajectory`, the spatial one).

    :ivar t: times, shape (N,), in s.
    :ivar y: states, one row per component of :attr:`names`, shape (len(names), N).
    :ivar events: the run's :class:`Event` list.
    """

    names = STATE_NAMES

    def __init__(self, config, t, y, events, simulator):
        self.config = config
        self.t = t
        self.y = y
        self.events = events
        self.simulator = simulator

    def event(self, kind):
        """Return the first event of ``kind``, or ``None``."""
        return next((e for e in self.events if e.kind is kind), None)

    def __getitem__(self, name):
        """Return a state component by name (``'x_c'`` ... ``'w_p'``)."""
        return self.y[self.names.index(name)]

    @property
    def tension(self):
        """Line tension, in N."""
        cfg = self.config
        return tension(self.distance, cfg.line_stiffness, cfg.line_length)

    def index(self, t):
        """Return the index of the recorded time nearest ``t``."""
        return int(np.argmin(np.abs(self.t - t)))

    def sample(self, index):
        """Return the sample at recorded step ``index``."""
        t = float(self.t[index])
        sim = self.simulator
        return sim._sample(t, self.y[:, index], sim.phase_at(t))


class Trajectory(Recording):
    """
    A recorded planar run (:class:`Recording`): ``y`` has the 8 rows of :data:`STATE_NAMES`.

    Its samples are :class:`Sample` objects.
    """

    @property
    def distance(self):
        """Distance between the bodies, in m."""
        return np.hypot(self['x_c'] - self['x_p'], self['z_c'] - self['z_p'])

    @property
    def theta(self):
        """Line angle from the horizontal, in rad (pi/2: parachute straight above the cargo)."""
        return np.arctan2(self['z_c'] - self['z_p'], self['x_c'] - self['x_p'])

    @property
    def speed_c(self):
        """Cargo speed, in m/s."""
        return np.hypot(self['u_c'], self['w_c'])
