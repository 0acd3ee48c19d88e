"""
The step schedule of ``sim_node``: when steps are due on the wall clock, and how many per tick.

Pure Python (no rclpy), so it is tested on its own with a fake wall clock. See doc/sim_node.md,
"Time".
"""

from dataclasses import dataclass
import math

NS = 1_000_000_000

BATCH_WALL_NS = 5_000_000
"""Wall time one timer tick may step for (as fast as possible, or catching up), in ns."""

MIN_TIMER_PERIOD_S = 0.001
"""Shortest period of the stepping timer in real-time mode; faster schedules step in batches."""

MAX_TIMER_PERIOD_S = 3600.0
"""Longest period of the stepping timer: a slower schedule (a tiny ``real_time_factor``) is
checked once per this wall time, so every accepted factor gives a timer rclpy can create."""

MAX_LAG_S = 0.5
"""Wall time the real-time schedule may lag before it is re-anchored (with a warning)."""

ON_SCHEDULE_S = 1.0
"""Wall time the schedule must be kept (every due step done in its tick) to clear the lag
warning."""

NEVER = 2 ** 62
"""Steps between two publishes of a rate so low that it never comes round in a run."""


def steps_per_period(rate_hz, step_s):
    """
    Return the number of steps between two publishes at ``rate_hz`` of sim time (at least 1).

    A rate whose period does not fit (``rate_hz * step_s`` underflows) gives :data:`NEVER`.
    """
    per_step = rate_hz * step_s
    if not per_step * NEVER > 1.0:
        return NEVER
    return max(1, min(NEVER, round(1.0 / per_step)))


@dataclass
class Tick:
    """
    What one tick of the stepping timer may do.

    :ivar steps: steps due now (:data:`NEVER` when flat out: as many as fit).
    :ivar deadline_ns: wall time (``time.monotonic_ns``) at which the tick must stop stepping.
    :ivar started_lagging: the schedule was just re-anchored because it lagged too far.
    """

    steps: int
    deadline_ns: int
    started_lagging: bool = False


class StepScheduler:
    """
    The wall-clock schedule of the steps: real time (catching up), or flat out.

    With ``real_time_factor`` > 0, step k after the anchor is due ``k * step_s /
    real_time_factor`` of wall time after it. Each tick does the due steps, at most
    :data:`BATCH_WALL_NS` of wall time of them; if the schedule lags by more than
    :data:`MAX_LAG_S` it is re-anchored (and :attr:`lagging` set) rather than caught up, and
    the flag clears once every tick has done all its due steps for :data:`ON_SCHEDULE_S`. With
    0 every tick steps flat out for :data:`BATCH_WALL_NS`.

    :param step_s: the physics step, in s of sim time.
    :param real_time_factor: sim time per wall time; 0 for as fast as possible.
    :param now_ns: the wall time of the anchor, in ns.
    """

    def __init__(self, step_s, real_time_factor, now_ns):
        self.step_s = step_s
        self.real_time_factor = real_time_factor
        self.lagging = False
        self._on_schedule_since_ns = None
        self.anchor(now_ns)

    @property
    def flat_out(self):
        """Whether the node steps as fast as it can (``real_time_factor`` 0)."""
        return self.real_time_factor == 0.0

    @property
    def step_wall_ns(self):
        """Return the wall time between two steps in ns (``inf`` for a tiny factor)."""
        if self.flat_out:
            return 0.0
        try:
            return self.step_s * NS / self.real_time_factor
        except OverflowError:
            return math.inf

    @property
    def timer_period_s(self):
        """Return the stepping timer's period: 0 flat out, else the step's wall time, clamped."""
        if self.flat_out:
            return 0.0
        return min(max(self.step_wall_ns / NS, MIN_TIMER_PERIOD_S), MAX_TIMER_PERIOD_S)

    def anchor(self, now_ns):
        """Start the schedule at ``now_ns``: step 1 is due one step's wall time later."""
        self._anchor_ns = now_ns
        self._steps = 0

    def restart(self, now_ns):
        """Re-anchor at ``now_ns`` and forget any lag (a resume, a new rate)."""
        self.anchor(now_ns)
        self.lagging = False
        self._on_schedule_since_ns = None

    def due_ns(self):
        """Return the wall time at which the next step is due, in ns."""
        return self._anchor_ns + (self._steps + 1) * self.step_wall_ns

    def begin(self, now_ns):
        """Return the :class:`Tick` for a timer tick at wall time ``now_ns``."""
        deadline = now_ns + BATCH_WALL_NS
        if self.flat_out:
            return Tick(NEVER, deadline)
        step_ns = self.step_wall_ns
        behind = int((now_ns - self._anchor_ns) / step_ns) - self._steps
        if behind > 0 and behind * step_ns > MAX_LAG_S * NS:
            started = not self.lagging
            self.lagging = True
            self._on_schedule_since_ns = None
            self.anchor(now_ns)
            return Tick(0, deadline, started_lagging=started)
        return Tick(max(behind, 0), deadline)

    def stepped(self, count=1):
        """Count ``count`` steps done on the schedule."""
        self._steps += count

    def end(self, now_ns, left):
        """
        End a tick that began at ``now_ns`` with ``left`` due steps not done.

        :returns: ``True`` if this tick clears the lag (back on schedule for
            :data:`ON_SCHEDULE_S`).
        """
        if not self.lagging or self.flat_out:
            return False
        if left > 0:
            self._on_schedule_since_ns = None
        elif self._on_schedule_since_ns is None:
            self._on_schedule_since_ns = now_ns
        elif now_ns - self._on_schedule_since_ns >= ON_SCHEDULE_S * NS:
            self.lagging = False
            self._on_schedule_since_ns = None
            return True
        return False
