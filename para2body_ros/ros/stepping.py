"""
When ``sim_node`` steps: the pacing, following ``/clock``, pause and the ``step`` service.

:class:`Stepping` owns the stepping timer (on the steady clock: the node must not drive its
steps from the clock it publishes) and hands each tick's steps to the run
(:meth:`~.run.Runs.advance`): as many as the wall-clock schedule of :mod:`.pacing` says are due
(``real_time_factor``), as many as fit in a batch flat out, as many as ``/clock`` is ahead
(``clock_mode: follow``), or a ``step`` call's ``steps_per_trigger`` while paused, in slices
so that other callbacks are served meanwhile. doc/sim_node.md ("Time").
"""

import collections
import dataclasses
import time

from para2body_ros.ros import guards, pacing
from para2body_ros.ros.conversions import NS
from rclpy.clock import Clock, ClockType
from rclpy.task import Future

LATENCY_WINDOW = 4096
"""Number of recent real-time steps whose lateness ``/diagnostics`` summarises."""


@dataclasses.dataclass
class _StepCall:
    """A ``step`` service call in progress: stepped in slices by the stepping timer."""

    wanted: int
    future: Future
    done: int = 0


class Stepping:
    """
    The stepping of a node's runs (see the module docstring).

    :param node: the node (its ``settings``, timers and logger).
    :param runs: the node's :class:`~.run.Runs`.

    The node connects :attr:`diagnostics` (:class:`~.diagnostics.Diagnostics`) before the
    first tick. Attributes: ``paused``, whether stepping is paused (lockstep);
    ``scheduler``, the :class:`~.pacing.StepScheduler`; ``lateness_ns``, the lateness of recent
    real-time steps against their schedule.
    """

    def __init__(self, node, runs):
        self._node = node
        self._logger = node.get_logger()
        self._runs = runs
        settings = node.settings
        self._follow = settings.clock_mode == 'follow'
        self.paused = settings.start_paused
        self.diagnostics = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = None
        self._call = None
        self.lateness_ns = collections.deque(maxlen=LATENCY_WINDOW)
        self._clock_target_ns = None
        self._clock_went_back = False
        self.scheduler = pacing.StepScheduler(
            settings.step_size_s, settings.real_time_factor, time.monotonic_ns())

    def _stopped(self):
        runs = self._runs
        return self.paused or runs.failure is not None or runs.finished or runs.number == 0

    def reschedule(self):
        """(Re)create the stepping timer for the current mode and rate, anchoring it now."""
        node = self._node
        if self._timer is not None:
            node.destroy_timer(self._timer)
            self._timer = None
        settings = node.settings
        self.scheduler = pacing.StepScheduler(
            settings.step_size_s, settings.real_time_factor, time.monotonic_ns())
        if self._call is not None or self._follow:
            # Slices of a step call, or catching up with /clock: ready at once, while needed.
            self._timer = node.create_timer(0.0, self.on_timer, clock=self._steady)
            if self._call is None and not self._behind_clock():
                self._timer.cancel()
        elif not self.paused:
            self._timer = node.create_timer(
                self.scheduler.timer_period_s, self.on_timer, clock=self._steady)

    def on_timer(self):
        """Step what is due now (the stepping timer's callback)."""
        if self._call is not None:
            self._continue_call()
            return
        if self._stopped():
            return
        if self._follow:
            self._follow_clock()
            return
        runs = self._runs
        now = time.monotonic_ns()
        scheduler = self.scheduler
        tick = scheduler.begin(now)
        if tick.started_lagging:
            self._logger.warning(
                f'cannot keep up with real_time_factor {scheduler.real_time_factor:g} '
                f'(step {runs.dt:g} s): the schedule is re-anchored and sim time runs slower')
        if scheduler.flat_out:
            runs.advance(pacing.NEVER, tick.deadline_ns)
            return
        left = tick.steps
        while left > 0 and not self.paused:
            self.lateness_ns.append(time.monotonic_ns() - scheduler.due_ns())
            if runs.advance(1) < 1:
                break
            scheduler.stepped()
            left -= 1
            if runs.stop_batch or time.monotonic_ns() >= tick.deadline_ns:
                break
        if scheduler.end(now, left):
            self._logger.info(
                f'back on schedule with real_time_factor {scheduler.real_time_factor:g} '
                f'for {pacing.ON_SCHEDULE_S:g} s of wall time')

    # clock_mode follow.

    def on_clock(self, msg):
        """Step with a ``/clock`` message (``clock_mode: follow``; the first starts run 1)."""
        runs = self._runs
        target = guards.stamp_ns(msg.clock, 'clock')  # (guarded: below zero is dropped)
        if runs.number == 0:
            runs.start('start', start_ns=target)
            self._logger.info(f'following /clock from t = {target / NS:.3f} s')
        previous, self._clock_target_ns = self._clock_target_ns, target
        if previous is not None and target < previous:
            if not self._clock_went_back:
                self._logger.warning(
                    f'/clock went back from {previous / NS:.3f} s to {target / NS:.3f} s: sim '
                    f'time never goes back, the node holds at {runs.now_ns / NS:.3f} s until '
                    '/clock passes it')
            self._clock_went_back = True
        elif self._clock_went_back and target >= runs.now_ns:
            self._clock_went_back = False
        self._follow_clock()

    def _behind_clock(self):
        runs = self._runs
        return (self._clock_target_ns is not None and runs.number > 0
                and self._clock_target_ns - runs.now_ns >= runs.dt_ns)

    def _follow_clock(self):
        """Step until the next step would pass ``/clock`` (a wall-time bounded batch)."""
        if self._stopped() or self._call is not None:
            return
        runs = self._runs
        behind = (self._clock_target_ns - runs.now_ns) // runs.dt_ns
        if behind > 0:
            runs.advance(behind, time.monotonic_ns() + pacing.BATCH_WALL_NS)
        timer = self._timer
        if timer is not None:
            if self._behind_clock() and not self.paused and runs.failure is None:
                if timer.is_canceled():
                    timer.reset()
            elif not timer.is_canceled():
                timer.cancel()

    # The step and pause services.

    async def on_step(self, _request, response):
        """
        Advance ``steps_per_trigger`` steps while paused, then answer (the ``step`` service).

        The steps run in slices of at most :data:`~.pacing.BATCH_WALL_NS` of wall time from the
        stepping timer, so that other requests are served while a long call runs.
        """
        runs = self._runs
        refusal = None
        if self._follow:
            refusal = ('step refused: clock_mode follow steps with the external /clock; '
                       'advance that clock')
        elif not self.paused:
            refusal = ('step refused: the simulation is running; pause it first (service '
                       'pause, data: true)')
        elif runs.failure is not None:
            refusal = f'step refused: the simulation failed ({runs.failure}); call reset'
        elif self._call is not None:
            call = self._call
            refusal = (f'step refused: the previous step call is still running ({call.done} '
                       f'of {call.wanted} steps done)')
        if refusal is not None:
            response.success, response.message = False, refusal
            return response
        call = _StepCall(self._node.settings.steps_per_trigger, Future())
        self._call = call
        self._continue_call()
        if not call.future.done():
            self.reschedule()
            await call.future
        response.success = True
        response.message = (f'advanced {call.done} of {call.wanted} step(s) to t = '
                            f'{runs.now_ns / NS:.6f} s (phase {runs.sim.phase.value})')
        return response

    def _continue_call(self):
        call, runs = self._call, self._runs
        deadline = time.monotonic_ns() + pacing.BATCH_WALL_NS
        call.done += runs.advance(call.wanted - call.done, deadline)
        if call.done >= call.wanted or runs.stop_batch or runs.failure is not None:
            self.end_call()

    def end_call(self):
        """End a ``step`` call in progress, if any: it answers with the steps done so far."""
        call, self._call = self._call, None
        if call is None:
            return
        self._runs.publish_clock()
        call.future.set_result(call.done)
        if self._timer is not None:
            self._timer.cancel()  # (not destroyed: this may run in its own callback)

    def on_pause(self, request, response):
        """Answer the ``pause`` service (``data``: pause, or resume)."""
        t = self._runs.now_ns / NS
        response.success = True
        if bool(request.data) == self.paused:
            state = 'paused' if self.paused else 'running'
            response.message = f'already {state} at t = {t:.6f} s'
            return response
        self.set_paused(bool(request.data))
        state = 'paused' if self.paused else 'resumed'
        response.message = f'{state} at t = {t:.6f} s'
        return response

    def set_paused(self, paused):
        """Pause (the current batch ends, ``/clock`` shows where) or resume stepping."""
        self.paused = paused
        if paused:
            self._runs.stop_batch = True
            if self._timer is not None and self._call is None:
                self._timer.cancel()
            self._runs.publish_clock()
            self.diagnostics.publish_once()
        else:
            self.end_call()
            self.reschedule()
            if self._follow:
                self._follow_clock()
