"""
The single-case core's step as it was before the unrolled stepper, kept to measure against.

:class:`ReferenceSimulator` is :class:`~para2body_ros.physics.Simulator` with its stepping
methods replaced by the earlier ones, verbatim: :func:`~para2body_ros.physics.integrator
.rk_gill_step` on :func:`~para2body_ros.physics.dynamics.derivatives` through a right-hand-side
method, the canopy of every stage from the ``projected_area``/``canopy_mass``/``drag_area``
chain through a small dict cache, and the phase from a closure. ``bench_physics.py`` times it
beside the current core and checks that both give the same states, bit for bit. Not part of
the package.
"""

import math

from para2body_ros.physics import canopy, EventKind, Phase, SimulationError, Simulator
from para2body_ros.physics.dynamics import CanopyState, derivatives, tension
from para2body_ros.physics.integrator import hermite, rk_gill_step

_BISECTIONS = 48
_TIME_EPS = 1e-9


class ReferenceSimulator(Simulator):
    """:class:`Simulator` stepping the way it did before the unrolled stepper."""

    def __init__(self, config, *, released=True, **kwargs):
        super().__init__(config, released=False, **kwargs)
        self._conservative = config.momentum_form == 'conservative'
        self._k1 = None
        self._closing = False
        if released:
            self.release()
            self.reefing_cut()

    @property
    def t(self):
        """Return the simulated time, in s."""
        return self._t_base + self._n * self._dt if self._dt else self._t_base

    def phase_at(self, t):
        """Return the :class:`Phase` of this run at time ``t`` (up to the current time)."""
        def before(event_time):
            return event_time is None or t < event_time
        if not before(self.landing):
            return Phase.LANDED
        if before(self.release_time):
            return Phase.CARRIED
        if before(self.cut_time):
            return Phase.REEFED
        if before(self.open_time):
            return Phase.INFLATING
        if not before(self.equilibrium):
            return Phase.EQUILIBRIUM
        return Phase.OPEN

    @property
    def tension(self):
        """Return the line tension now, in N (cheaper than :meth:`sample`)."""
        if self.release_time is None or self.landing is not None:
            return 0.0
        y = self._y
        return tension(math.hypot(y[0] - y[4], y[1] - y[5]), self.config.line_stiffness,
                       self.config.line_length)

    def step(self, dt):
        """Advance the run by ``dt`` seconds and return the events that happened in the step."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f'dt = {dt!r} s is out of range: accepted (0, inf) s')
        if self._failed is not None:
            raise self._failed
        if dt != self._dt:
            self._t_base = self.t
            self._n = 0
            self._dt = dt
        t0 = self._t_base + self._n * dt
        t1 = self._t_base + (self._n + 1) * dt
        before = len(self.events)
        if self.release_time is None:
            self._y = self._carried_state(t1)
        elif self.landing is None:
            self._integrate(t0, t1)
        self._n += 1
        return self.events[before:]

    def _integrate(self, t0, t1):
        t_open = self._breakpoint()
        if t_open is not None and t0 + _TIME_EPS < t_open < t1 - _TIME_EPS:
            self._substep(t0, t_open, closing=True)
            self._open(t_open)
            self._substep(t_open, t1)
        else:
            closing = t_open is not None and t_open <= t1 + _TIME_EPS
            self._substep(t0, t1, closing=closing)
            if closing:
                self._open(t_open)

    def _open(self, t_open):
        self.open_time = t_open
        self._invalidate()
        self._record(EventKind.FULL_OPEN, t_open)

    def _substep(self, t0, t1, closing=False):
        if self.landing is not None:
            return
        h = t1 - t0
        y0 = self._y
        self._closing = closing
        y1, f0 = rk_gill_step(self._rhs, t0, y0, h, self._k1)
        self._closing = False
        self._check(t0, y1)
        self._y = y1
        self._k1 = None
        if self.equilibrium is None and self.cut_time is not None and self._at_equilibrium(y1):
            f1 = self._k1 = self._rhs(t1, y1)
            s = self._first_true(self._at_equilibrium, h, y0, f0, y1, f1)
            t_eq = t0 + s * h
            self.equilibrium = t_eq
            self._record(EventKind.EQUILIBRIUM, t_eq, hermite(s, h, y0, f0, y1, f1))
        if self.initial_altitude is not None and y1[1] >= self.initial_altitude:
            f1 = self._k1 if self._k1 is not None else self._rhs(t1, y1)
            s = self._first_true(lambda y: y[1] >= self.initial_altitude, h, y0, f0, y1, f1)
            y_ground = hermite(s, h, y0, f0, y1, f1)
            t_ground = t0 + s * h
            self.landing = t_ground
            self._record(EventKind.GROUND, t_ground, y_ground, Phase.LANDED)
            self._y = y_ground[:2] + [0.0, 0.0] + y_ground[4:6] + [0.0, 0.0]
            self._k1 = None

    @staticmethod
    def _first_true(predicate, h, y0, f0, y1, f1):
        lo, hi = 0.0, 1.0
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if predicate(hermite(mid, h, y0, f0, y1, f1)):
                hi = mid
            else:
                lo = mid
        return hi

    def _at_equilibrium(self, y):
        theta = math.atan2(y[1] - y[5], y[0] - y[4])
        return (abs(theta - 0.5 * math.pi) < self.config.equilibrium_band
                and (y[2] * y[2] + y[3] * y[3]) ** 0.5 < self._v_eq)

    def _check(self, t0, y):
        if not math.isfinite(sum(y)):
            self._failed = SimulationError('non-finite state after the step', t0, y)
            raise self._failed
        limit = self.divergence_speed
        if max(y[2] * y[2] + y[3] * y[3], y[6] * y[6] + y[7] * y[7]) > limit * limit:
            self._failed = SimulationError(
                f'diverging state (a body faster than {limit:.6g} m/s) after the step', t0, y)
            raise self._failed

    def _breakpoint(self):
        if self.cut_time is None or self.open_time is not None:
            return None
        return self.cut_time + self.config.opening_duration

    def _invalidate(self):
        self._cache.clear()
        self._k1 = None
        self._steady = None
        if self.release_time is not None and self.cut_time is None:
            self._steady = self._canopy_state(self.t)
        elif self.open_time is not None:
            self._steady = self._canopy_state(self.open_time)

    def _rhs(self, t, y):
        state = self._steady
        if state is None:
            state = self._canopy_state(t)
        return derivatives(y, self._c, state)

    def _canopy_state(self, t):
        area, _, _, m_p, m_rate = self._canopy(t, self._closing)
        return CanopyState(m_p, m_rate if self._conservative else 0.0,
                           canopy.drag_area(area, self.config.canopy_drag_coefficient))
