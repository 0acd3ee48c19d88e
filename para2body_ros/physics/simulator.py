"""
The two-body simulator: phases, commands, the Runge-Kutta-Gill stepper and events.

A :class:`Simulator` owns one run. ``step(dt)`` advances it by one fixed step (what a ROS node
calls from its timer); :meth:`Simulator.run` steps until an event or a time for batch use and
returns a :class:`Trajectory`. Commands (:meth:`Simulator.release`,
:meth:`Simulator.reefing_cut`) apply at the current step boundary and are refused, with the
reason, in a phase where they make no sense.

Phases: ``carried`` (cargo in the aircraft, moving with it at V_a along Phi_0), ``reefed``
(released, canopy at its reefed area), ``inflating`` (after the cut, eq 1), ``open``,
``equilibrium`` (reached; the motion goes on) and ``landed`` (ground contact; the state holds).
The report's t = 0 is release and cut together, which is the default.

Events are located inside the step: equilibrium (D7) and ground contact by bisection on the
step's cubic Hermite interpolant; full open is a step breakpoint (the area law has a kink there,
and stepping across it would cost the method its fourth order).

``step`` is the node's inner loop, so it does no more than it must per step: the unrolled stepper
of :mod:`.stepper`, the canopy from :func:`.canopy.scalar_canopy` (only while it inflates), a
finiteness and a speed check, and the two event tests; derivatives for the interpolant and
:class:`Sample` objects are built only when an event happens or :meth:`Simulator.sample` is
called. See the README section "Physics core".
"""

from dataclasses import dataclass
import enum
import math

import numpy as np

from . import canopy
from .dynamics import constants, derivatives, STATE_NAMES, tension
from .errors import CommandRejectedError, SimulationError
from .integrator import hermite
from .stepper import planar_rk_gill

_BISECTIONS = 48
_TIME_EPS = 1e-9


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


@dataclass(frozen=True)
class Sample:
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
    distance: float
    stretch: float
    tension: float
    projected_area: float
    canopy_radius: float
    drag_area: float
    included_mass: float
    parachute_mass: float
    altitude_c: float
    altitude_p: float

    @property
    def state(self):
        """Return the state vector ``[x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p]``."""
        return np.array([getattr(self, name) for name in STATE_NAMES])


@dataclass(frozen=True)
class Event:
    """One event: its kind, its (located) time and the sample there."""

    kind: EventKind
    t: float
    sample: Sample


def _wrap(angle):
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class Simulator:
    """
    One run of the two-body model.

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
        self.divergence_speed = divergence_speed or 20.0 * max(
            config.aircraft_speed, config.equilibrium_test_speed)
        self._c = constants(config)
        self._planar_step = planar_rk_gill(self._c)
        self._canopy_formula = canopy.scalar_canopy(
            config, config.momentum_form == 'conservative')
        self._v_eq = config.equilibrium_speed_factor * config.equilibrium_test_speed
        # Time is t_base + n dt, never accumulated, so a long run does not drift; a new dt
        # starts a new base. _t is that time, kept for the readers of t.
        self._t_base = t0
        self._n = 0
        self._dt = None
        self._t = t0
        self._y = self._carried_state(t0)
        self._cache = {}
        # The canopy of the stepper: one state while it does not change (reefed, open), else
        # evaluated at the stage times, the last step's end kept for the next step's start.
        self._steady = None
        self._last_stage = None
        self._opening = config.opening_duration
        self._t_open = None  # the full-open breakpoint, from the cut until it is passed
        self._failed = None
        self.release_time = None
        self.cut_time = None
        self.open_time = None
        self.equilibrium = None
        self.landing = None
        self.events = []
        if released:
            self.release()
            self.reefing_cut()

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
            return Phase.INFLATING
        if self.equilibrium is not None and t >= self.equilibrium:
            return Phase.EQUILIBRIUM
        return Phase.OPEN

    @property
    def state(self):
        """Return a copy of the state ``[x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p]`` (m, m/s)."""
        return np.array(self._y, dtype=float)

    @property
    def tension(self):
        """Return the line tension now, in N (cheaper than :meth:`sample`)."""
        if self.release_time is None or self.landing is not None:
            return 0.0
        y = self._y
        return tension(math.hypot(y[0] - y[4], y[1] - y[5]), self.config.line_stiffness,
                       self.config.line_length)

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
        cfg = self.config
        x, z, _, _, _, _, _, _ = self._carried_state(t)
        speed = cfg.aircraft_speed - cfg.release_speed
        cos, sin = math.cos(cfg.flight_path_angle), math.sin(cfg.flight_path_angle)
        separation = cfg.line_length + self.initial_tension() / cfg.line_stiffness
        self._y = [x, z, speed * cos, speed * sin,
                   x - separation * cos, z - separation * sin, speed * cos, speed * sin]
        self.release_time = t
        self._invalidate()
        self._record(EventKind.RELEASE, t)

    def reefing_cut(self):
        """
        Cut the reefing line now: the canopy inflates from its reefed area by eq 1.

        :raises CommandRejectedError: before release, or if the line was already cut.
        """
        if self.release_time is None:
            raise CommandRejectedError(
                f'reefing_cut refused at t = {self.t:.3f} s: the cargo has not been released '
                '(phase carried)')
        if self.landing is not None:
            raise CommandRejectedError(
                f'reefing_cut refused at t = {self.t:.3f} s: the cargo landed at '
                f't = {self.landing:.3f} s (phase landed)')
        if self.cut_time is not None:
            raise CommandRejectedError(
                f'reefing_cut refused at t = {self.t:.3f} s: the reefing line was already cut '
                f'at t = {self.cut_time:.3f} s (phase {self.phase.value})')
        self.cut_time = self.t
        self._t_open = self.cut_time + self._opening
        self._invalidate()
        self._record(EventKind.REEFING_CUT, self.t)

    def initial_tension(self):
        """
        Return T_0, the line tension at release, in N (D5).

        Both bodies have the same acceleration a along the flight path:
        m_c a = -D_c - T_0 + m_c g sin(Phi_0), m_p a = -D_p,reef + T_0 + m'_p g sin(Phi_0).
        """
        cfg = self.config
        speed = cfg.aircraft_speed - cfg.release_speed
        area, _ = canopy.projected_area(0.0, cfg.nominal_area, cfg.filling_time, cfg.reef_time)
        _, m_p, _ = canopy.canopy_mass(area, 0.0, cfg)
        drag_c = self._c.cargo_drag * speed**2
        drag_p = self._c.half_rho * canopy.drag_area(area, cfg.canopy_drag_coefficient) * speed**2
        g_sin = cfg.gravity * math.sin(cfg.flight_path_angle)
        m_c = cfg.cargo_mass
        t0 = (drag_p / m_p - drag_c / m_c + g_sin * (1.0 - cfg.canopy_mass / m_p)) \
            / (1.0 / m_c + 1.0 / m_p)
        return max(t0, 0.0)

    # Stepping.

    def step(self, dt):
        """
        Advance the run by ``dt`` seconds and return the events that happened in the step.

        :raises SimulationError: if the state becomes non-finite or diverges; the simulator
            keeps its last good state and refuses further steps.
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f'dt = {dt!r} s is out of range: accepted (0, inf) s')
        if self._failed is not None:
            raise self._failed
        if dt != self._dt:
            self._t_base = self._t
            self._n = 0
            self._dt = dt
        n = self._n
        t1 = self._t_base + (n + 1) * dt
        events = self.events
        before = len(events)
        if self.release_time is None:
            self._y = self._carried_state(t1)
        elif self.landing is None:
            if self._t_open is None:
                self._substep(self._t_base + n * dt, t1)
            else:
                self._step_to_full_open(self._t_base + n * dt, t1)
        self._n = n + 1
        self._t = t1
        return events[before:]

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
        stop = set(stop_on)
        times = [self.t]
        states = [list(self._y)]
        remaining = (t_end - self.t) / dt
        if math.isfinite(remaining):
            whole = round(remaining)
            n_steps = whole if abs(remaining - whole) < 1e-6 else math.ceil(remaining)
        else:
            n_steps = math.inf
        stopping = False
        count = 0
        while count < n_steps:
            events = self.step(dt)
            count += 1
            times.append(self.t)
            states.append(list(self._y))
            if events and not stopping:
                stopping = any(event.kind in stop for event in events)
            if stopping and (t_min is None or self.t >= t_min - _TIME_EPS):
                break
        return Trajectory(self.config, np.array(times), np.array(states).T, list(self.events),
                          self)

    def _step_to_full_open(self, t0, t1):
        """Step from ``t0`` to ``t1`` while the canopy inflates: full open may be inside."""
        t_open = self._t_open
        # The step (or part of it) that ends at full open sees the left-hand rate of eq 1; the
        # canopy is open, with its steady full-open state, from the breakpoint on.
        if t0 + _TIME_EPS < t_open < t1 - _TIME_EPS:
            self._substep(t0, t_open, closing=True)
            self._open(t_open)
            self._substep(t_open, t1)
        else:
            closing = t_open <= t1 + _TIME_EPS
            self._substep(t0, t1, closing=closing)
            if closing:
                self._open(t_open)

    def _open(self, t_open):
        self.open_time = t_open
        self._t_open = None
        self._invalidate()
        self._record(EventKind.FULL_OPEN, t_open)

    def _substep(self, t0, t1, closing=False):
        if self.landing is not None:
            return
        h = t1 - t0
        y0 = self._y
        p1 = p2 = p4 = self._steady
        if p1 is None:
            # Inflating: the canopy at the stage times t, t + h/2 and t + h of rk_gill_step.
            p1 = self._stage_canopy(t0, closing)
            p2 = self._stage_canopy(t0 + 0.5 * h, closing)
            p4 = self._stage_canopy(t0 + h, closing)
            self._last_stage = (t0 + h, closing, p4)
        y1 = self._planar_step(y0, h, p1, p2, p4)
        self._check(t0, y1)
        self._y = y1
        at_equilibrium = (self.equilibrium is None and self.cut_time is not None
                          and self._at_equilibrium(y1))
        grounded = self.initial_altitude is not None and y1[1] >= self.initial_altitude
        if not (at_equilibrium or grounded):
            return
        # An event in this step: the derivatives at both ends make its Hermite interpolant.
        f0 = derivatives(y0, self._c, p1)
        p_end = self._steady if self._steady is not None else self._stage_canopy(t1, False)
        f1 = derivatives(y1, self._c, p_end)
        if at_equilibrium:
            s = self._first_true(self._at_equilibrium, h, y0, f0, y1, f1)
            t_eq = t0 + s * h
            self.equilibrium = t_eq
            self._record(EventKind.EQUILIBRIUM, t_eq, hermite(s, h, y0, f0, y1, f1))
        if grounded:
            s = self._first_true(lambda y: y[1] >= self.initial_altitude, h, y0, f0, y1, f1)
            y_ground = hermite(s, h, y0, f0, y1, f1)
            t_ground = t0 + s * h
            self.landing = t_ground
            self._record(EventKind.GROUND, t_ground, y_ground, Phase.LANDED)
            self._y = y_ground[:2] + [0.0, 0.0] + y_ground[4:6] + [0.0, 0.0]

    @staticmethod
    def _first_true(predicate, h, y0, f0, y1, f1):
        """Bisect for the first fraction of the step where ``predicate`` turns true."""
        lo, hi = 0.0, 1.0
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if predicate(hermite(mid, h, y0, f0, y1, f1)):
                hi = mid
            else:
                lo = mid
        return hi

    def _at_equilibrium(self, y):
        # D7: V_c < 1.05 V_e and |theta - 90 deg| < 5 deg; the cheaper test first.
        return ((y[2] * y[2] + y[3] * y[3]) ** 0.5 < self._v_eq
                and abs(math.atan2(y[1] - y[5], y[0] - y[4]) - 0.5 * math.pi)
                < self.config.equilibrium_band)

    def _check(self, t0, y):
        if not math.isfinite(sum(y)):  # any NaN or inf (or an overflowing state)
            self._failed = SimulationError('non-finite state after the step', t0, y)
            raise self._failed
        limit = self.divergence_speed
        limit2 = limit * limit
        if y[2] * y[2] + y[3] * y[3] > limit2 or y[6] * y[6] + y[7] * y[7] > limit2:
            self._failed = SimulationError(
                f'diverging state (a body faster than {limit:.6g} m/s) after the step', t0, y)
            raise self._failed

    # The right-hand side and the canopy.

    def _invalidate(self):
        """Forget cached canopy values: the canopy's phase has changed."""
        self._cache.clear()
        self._last_stage = None
        # Reefed and fully open, the canopy does not change: one state serves every step.
        self._steady = None
        if self.release_time is not None and self.cut_time is None:
            self._steady = self._stage_canopy(self.t, False)
        elif self.open_time is not None:
            self._steady = self._stage_canopy(self.open_time, False)

    def canopy_at(self, t):
        """
        Return the canopy at time ``t`` of this run (up to the current time).

        :returns: ``(area, area_rate, included_mass, parachute_mass, mass_rate)``: S_p (m^2),
            dS_p/dt (m^2/s), m_ia (kg), m_p (kg) and dm_p/dt (kg/s).
        """
        return self._canopy(t, False)

    def _since_cut(self, t):
        """Return the time since the reefing cut that eq 1 sees at ``t``."""
        # Before the cut: any negative time holds the reefed area (canopy.projected_area). From
        # the full-open breakpoint on, exactly the opening duration: t - t_cut can miss it by an
        # ulp either way, and eq 1 would then be inflating after full open, or (at the end of
        # the step that closes on it) lose its left-hand rate.
        cut = self.cut_time
        if cut is None or t < cut:
            return -1.0
        if t >= cut + self._opening:
            return self._opening
        return t - cut

    def _canopy(self, t, closing):
        # Keyed by the time since the cut: reefed and open, every t hits the same entry.
        key = (self._since_cut(t), closing)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        cfg = self.config
        since = key[0]
        area, rate = canopy.projected_area(since, cfg.nominal_area, cfg.filling_time,
                                           cfg.reef_time, closing)
        values = (area, rate) + canopy.canopy_mass(area, rate, cfg)
        if len(self._cache) > 4:
            self._cache.clear()
        self._cache[key] = values
        return values

    def _stage_canopy(self, t, closing):
        """
        Return the canopy ``(m_p, dm_p/dt, (C_D S)_p)`` that the stepper sees at ``t``.

        A :class:`~.dynamics.CanopyState` as a plain tuple; the rate is 0 for the paper's
        momentum form (D6). ``closing``: the left-hand rate of eq 1 at full open.
        """
        last = self._last_stage
        if last is not None and last[0] == t and last[1] == closing:
            return last[2]
        return self._canopy_formula(self._since_cut(t), closing)

    def _carried_state(self, t):
        cfg = self.config
        cos, sin = math.cos(cfg.flight_path_angle), math.sin(cfg.flight_path_angle)
        s = cfg.aircraft_speed * (t - self.t0)
        v = cfg.aircraft_speed
        return [s * cos, s * sin, v * cos, v * sin, s * cos, s * sin, v * cos, v * sin]

    def _record(self, kind, t, y=None, phase=None):
        y = self._y if y is None else y
        self.events.append(Event(kind, t, self._sample(t, y, phase or self.phase)))

    def _sample(self, t, y, phase):
        cfg = self.config
        area, _, m_ia, m_p, _ = self.canopy_at(t)
        x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p = (float(v) for v in y)
        dx, dz = x_c - x_p, z_c - z_p
        distance = math.hypot(dx, dz)
        theta = math.atan2(dz, dx)
        phi_c = math.atan2(w_c, u_c)
        phi_p = math.atan2(w_p, u_p)
        h0 = math.nan if self.initial_altitude is None else self.initial_altitude
        return Sample(
            t=t, phase=phase, x_c=x_c, z_c=z_c, u_c=u_c, w_c=w_c, x_p=x_p, z_p=z_p, u_p=u_p,
            w_p=w_p, speed_c=math.hypot(u_c, w_c), speed_p=math.hypot(u_p, w_p), phi_c=phi_c,
            phi_p=phi_p, theta=theta, alpha_c=_wrap(phi_c - theta), alpha_p=_wrap(phi_p - theta),
            distance=distance, stretch=distance - cfg.line_length,
            tension=tension(distance, cfg.line_stiffness, cfg.line_length)
            if self.release_time is not None and phase is not Phase.LANDED else 0.0,
            projected_area=area, canopy_radius=math.sqrt(area / math.pi),
            drag_area=canopy.drag_area(area, cfg.canopy_drag_coefficient),
            included_mass=m_ia, parachute_mass=m_p, altitude_c=h0 - z_c, altitude_p=h0 - z_p)


class Trajectory:
    """
    A recorded run: times, states and events, with derived quantities computed on demand.

    :ivar t: times, shape (N,), in s.
    :ivar y: states, shape (8, N) (see :mod:`.dynamics`).
    :ivar events: the run's :class:`Event` list.
    """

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
        return self.y[STATE_NAMES.index(name)]

    @property
    def distance(self):
        """Distance between the bodies, in m."""
        return np.hypot(self['x_c'] - self['x_p'], self['z_c'] - self['z_p'])

    @property
    def tension(self):
        """Line tension, in N."""
        cfg = self.config
        return tension(self.distance, cfg.line_stiffness, cfg.line_length)

    @property
    def theta(self):
        """Line angle from the horizontal, in rad (pi/2: parachute straight above the cargo)."""
        return np.arctan2(self['z_c'] - self['z_p'], self['x_c'] - self['x_p'])

    @property
    def speed_c(self):
        """Cargo speed, in m/s."""
        return np.hypot(self['u_c'], self['w_c'])

    def index(self, t):
        """Return the index of the recorded time nearest ``t``."""
        return int(np.argmin(np.abs(self.t - t)))

    def sample(self, index):
        """Return the :class:`Sample` at recorded step ``index``."""
        t = float(self.t[index])
        sim = self.simulator
        return sim._sample(t, self.y[:, index], sim.phase_at(t))
