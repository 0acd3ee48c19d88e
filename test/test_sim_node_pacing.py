"""``sim_node``'s pure parts: the step scheduler (fake wall clock) and the run tracker."""

import math

from para2body_ros.physics import EventKind, Simulator, table1
from para2body_ros.physics.summary import RunTracker
from para2body_ros.ros import pacing
from para2body_ros.ros.pacing import NS, StepScheduler
import pytest

MS = 1_000_000


def run_ticks(scheduler, start_ns, period_ns, ticks, cost_ns=0):
    """Tick every ``period_ns`` from ``start_ns``; do the due steps (each ``cost_ns``)."""
    wall = start_ns
    done = []
    for _ in range(ticks):
        wall += period_ns
        tick = scheduler.begin(wall)
        now = wall
        steps = 0
        while steps < tick.steps and now < tick.deadline_ns:
            scheduler.stepped()
            steps += 1
            now += cost_ns
        scheduler.end(wall, tick.steps - steps)
        done.append((steps, tick.started_lagging))
    return done


def test_real_time_steps_when_due_and_catches_up():
    scheduler = StepScheduler(0.001, 1.0, 0)
    assert scheduler.timer_period_s == 0.001 and not scheduler.flat_out
    assert scheduler.begin(500_000).steps == 0  # half a step: nothing due
    assert scheduler.begin(MS).steps == 1
    scheduler.stepped()
    assert scheduler.due_ns() == 2 * MS
    # A tick 10 ms late does the 10 due steps (catch-up), no lag warning.
    tick = scheduler.begin(11 * MS)
    assert tick.steps == 10 and not tick.started_lagging
    # Slower than real time: step k due k * dt / rtf.
    slow = StepScheduler(0.01, 0.1, 0)
    assert slow.timer_period_s == pytest.approx(0.1)
    assert slow.begin(99 * MS).steps == 0 and slow.begin(100 * MS).steps == 1


def test_a_batch_is_bounded_by_wall_time():
    scheduler = StepScheduler(0.001, 1.0, 0)
    tick = scheduler.begin(400 * MS)  # 400 steps due, within the lag bound
    assert tick.steps == 400
    assert tick.deadline_ns == 400 * MS + pacing.BATCH_WALL_NS
    # 1 ms per step of wall time: the tick stops after 5 ms with 395 still due.
    (steps, _), = run_ticks(StepScheduler(0.001, 1.0, 0), 399 * MS, MS, 1, cost_ns=MS)
    assert steps == 5


def test_lag_re_anchors_then_clears_after_a_second_on_schedule():
    scheduler = StepScheduler(0.001, 1.0, 0)
    tick = scheduler.begin(600 * MS)  # 0.6 s behind > MAX_LAG_S
    assert tick.steps == 0 and tick.started_lagging and scheduler.lagging
    # Re-anchored at 600 ms: the next tick has one step due; a second stall does not warn
    # again while still lagging.
    assert scheduler.begin(601 * MS).steps == 1
    scheduler.stepped()
    assert not scheduler.begin(1300 * MS).started_lagging and scheduler.lagging
    # On schedule (every due step done) for 1 s of wall time clears the flag, not before.
    results = run_ticks(scheduler, 1300 * MS, MS, 999)
    assert scheduler.lagging and all(steps == 1 for steps, _ in results)
    run_ticks(scheduler, 2299 * MS, MS, 2)
    assert not scheduler.lagging


def test_a_tick_that_leaves_steps_undone_restarts_the_on_schedule_time():
    scheduler = StepScheduler(0.001, 1.0, 0)
    scheduler.begin(600 * MS)
    assert scheduler.lagging
    run_ticks(scheduler, 600 * MS, MS, 900)
    # One slow tick (steps left undone) in between: the second starts again.
    tick = scheduler.begin(1510 * MS)
    scheduler.stepped(tick.steps - 1)
    assert not scheduler.end(1510 * MS, 1)
    run_ticks(scheduler, 1510 * MS, MS, 900)
    assert scheduler.lagging


def test_flat_out_and_tiny_factors():
    flat = StepScheduler(0.001, 0.0, 0)
    assert flat.flat_out and flat.timer_period_s == 0.0
    tick = flat.begin(5)
    assert tick.steps == pacing.NEVER and tick.deadline_ns == 5 + pacing.BATCH_WALL_NS
    assert not flat.end(5, 0)
    # A factor so small that a step is due in 1e10 s, or never (the quotient overflows): the
    # timer period stays one rclpy can create, nothing is due, nothing raises.
    for rtf in (1e-13, 5e-324):
        slow = StepScheduler(1.0, rtf, 0)
        assert slow.timer_period_s == pacing.MAX_TIMER_PERIOD_S
        assert slow.begin(3600 * NS).steps == 0 and not slow.lagging


@pytest.mark.parametrize('rate_hz, step_s, every', [
    (50.0, 0.001, 20), (1000.0, 0.001, 1), (1.0e6, 0.001, 1), (30.0, 0.001, 33),
    (0.01, 0.001, 100_000), (1e-310, 0.001, pacing.NEVER), (1e-310, 1e-6, pacing.NEVER),
    (1.0e6, 1e-6, 1),
])
def test_steps_per_period(rate_hz, step_s, every):
    assert pacing.steps_per_period(rate_hz, step_s) == every


def test_the_tracker_keeps_the_run_figures_from_the_step_events():
    """Fed only with what step() returns and the commands' events, it matches the core."""
    sim = Simulator(table1.case(1), released=False, initial_altitude=457.2)
    tracker = RunTracker()
    assert tracker.summary()['release_time_s'] is None
    dt = 0.01
    peak = (0.0, None)
    while sim.landing is None:
        if sim.release_time is None and sim.t + 0.5 * dt >= 0.5:
            sim.release()
            tracker.add(sim.events[-1])
            sim.reefing_cut()
            tracker.add(sim.events[-1])
        events = sim.step(dt)
        tracker.step(sim.t, sim.tension, events)
        if sim.tension > peak[0]:
            peak = (sim.tension, sim.t)
    summary = tracker.summary(lambda t: t + 100.0)
    by_kind = {e.kind: e for e in sim.events}
    assert summary['release_time_s'] == pytest.approx(100.5)
    assert summary['cut_time_s'] == pytest.approx(100.5)
    release, equilibrium = by_kind[EventKind.RELEASE], by_kind[EventKind.EQUILIBRIUM]
    assert summary['altitude_loss_to_equilibrium_m'] == (
        release.sample.altitude_c - equilibrium.sample.altitude_c)
    assert summary['time_to_equilibrium_s'] == equilibrium.t - release.t
    assert summary['landing_speed_m_s'] == by_kind[EventKind.GROUND].sample.speed_c
    # The peak is the largest step-end or event tension, at its run time.
    event_peak = max((e.sample.tension, e.t) for e in sim.events
                     if e.kind is not EventKind.GROUND)
    expected = max(peak, event_peak)
    assert summary['peak_tension_n'] == expected[0] > 0.0
    assert summary['peak_tension_time_s'] == pytest.approx(expected[1] + 100.0)
    assert math.isfinite(summary['peak_tension_time_s'])
