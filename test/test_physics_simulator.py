"""The simulator: phases and commands, the release state (D5), events, failures, outputs."""

import dataclasses
import math

import numpy as np
from para2body_ros.physics import (
    CommandRejectedError,
    EventKind,
    Phase,
    SimulationError,
    Simulator,
    table1,
)
from para2body_ros.physics.units import FT, LBF
import pytest


def test_release_state_matches_d5_for_case_1():
    cfg = table1.case(1)
    sim = Simulator(cfg)
    sample = sim.sample()
    assert sim.initial_tension() / LBF == pytest.approx(3339, abs=1)
    assert sim.initial_tension() / (cfg.cargo_mass * cfg.gravity) == pytest.approx(1.03, abs=5e-3)
    assert sample.stretch / FT == pytest.approx(3.0, abs=0.01)
    assert sample.tension == pytest.approx(sim.initial_tension(), rel=1e-12)
    assert sample.speed_c / FT == pytest.approx(180.0, rel=1e-12)
    assert sample.speed_p == sample.speed_c
    assert sample.theta == pytest.approx(0.0) and sample.alpha_c == 0.0
    speed = sample.speed_c
    reefed_drag = 0.5 * cfg.air_density * sample.drag_area * speed**2
    cargo_drag = 0.5 * cfg.air_density * cfg.cargo_drag_area * speed**2
    assert reefed_drag / LBF == pytest.approx(4108, abs=2)  # 4106.7: physics.md rounds
    assert cargo_drag / LBF == pytest.approx(2772, abs=1)
    # Both bodies start with the same acceleration along the path.
    trajectory = sim.run(1e-5, t_end=1e-5, stop_on=())
    acc_c = (trajectory.y[2, 1] - trajectory.y[2, 0]) / 1e-5
    acc_p = (trajectory.y[6, 1] - trajectory.y[6, 0]) / 1e-5
    assert acc_c == pytest.approx(acc_p, rel=1e-3)


def test_phases_and_commands_in_order():
    cfg = table1.case(52)
    sim = Simulator(cfg, released=False, initial_altitude=500.0)
    assert sim.phase is Phase.CARRIED
    with pytest.raises(CommandRejectedError, match='not been released'):
        sim.reefing_cut()
    for _ in range(100):
        sim.step(0.01)
    # Carried: the cargo moves with the aircraft at V_a along Phi_0.
    assert sim.state[0] == pytest.approx(cfg.aircraft_speed * 1.0, rel=1e-12)
    assert sim.sample().tension == 0.0
    sim.release()
    assert sim.phase is Phase.REEFED and sim.release_time == pytest.approx(1.0)
    with pytest.raises(CommandRejectedError, match='already released at t = 1.000 s'):
        sim.release()
    before = sim.state
    for _ in range(50):
        sim.step(0.01)
    assert sim.sample().projected_area == pytest.approx(math.pi * cfg.reefed_radius**2)
    assert not np.array_equal(before, sim.state)
    sim.reefing_cut()
    assert sim.phase is Phase.INFLATING
    state = sim.state
    with pytest.raises(CommandRejectedError, match='already cut'):
        sim.reefing_cut()
    assert np.array_equal(state, sim.state)  # a refused command changes nothing
    kinds = []
    while sim.phase is not Phase.LANDED:
        kinds += [event.kind for event in sim.step(0.01)]
        if sim.phase is Phase.OPEN:
            assert sim.sample().projected_area == pytest.approx(cfg.full_open_area)
    assert kinds == [EventKind.FULL_OPEN, EventKind.EQUILIBRIUM, EventKind.GROUND]
    assert [e.kind for e in sim.events][:2] == [EventKind.RELEASE, EventKind.REEFING_CUT]
    assert sim.open_time == pytest.approx(1.5 + cfg.opening_duration)


def test_delayed_release_is_the_report_run_shifted():
    cfg = table1.case(1)
    report = Simulator(cfg).run(1e-3, t_end=3.0, stop_on=())
    sim = Simulator(cfg, released=False)
    sim.run(1e-3, t_end=2.0, stop_on=())
    sim.release()
    sim.reefing_cut()
    shifted = sim.run(1e-3, t_end=5.0, stop_on=())
    offset = cfg.aircraft_speed * 2.0
    assert shifted.t[0] == pytest.approx(2.0)
    np.testing.assert_allclose(shifted['x_c'] - offset, report['x_c'], rtol=0, atol=1e-8)
    np.testing.assert_allclose(shifted['z_c'], report['z_c'], rtol=0, atol=1e-8)
    np.testing.assert_allclose(shifted.tension, report.tension, rtol=1e-9)


def test_equilibrium_is_located_inside_the_step():
    cfg = table1.case(1)
    times = []
    for dt in (4e-3, 1e-3):
        trajectory = Simulator(cfg).run(dt, t_end=100.0)
        event = trajectory.event(EventKind.EQUILIBRIUM)
        s = event.sample
        band = abs(s.theta - math.pi / 2) - cfg.equilibrium_band
        speed = s.speed_c - cfg.equilibrium_speed_factor * cfg.equilibrium_speed
        # At the located instant one condition is exactly at its boundary, the other inside.
        assert max(band, speed) == pytest.approx(0.0, abs=1e-9)
        assert band <= 1e-9 and speed <= 1e-9
        assert trajectory.t[-2] < event.t <= trajectory.t[-1]
        times.append(event.t)
    assert times[0] == pytest.approx(times[1], abs=1e-6)  # not quantised to the step


def test_ground_contact_is_located_and_holds():
    cfg = table1.case(1)
    sim = Simulator(cfg, initial_altitude=200.0)
    trajectory = sim.run(0.01, t_end=100.0, stop_on=(EventKind.GROUND,))
    ground = trajectory.event(EventKind.GROUND)
    assert ground.sample.altitude_c == pytest.approx(0.0, abs=1e-9)
    assert ground.sample.speed_c > 0
    assert sim.phase is Phase.LANDED and sim.landing == ground.t
    held = sim.state
    sim.step(0.01)
    assert np.array_equal(held, sim.state) and sim.sample().tension == 0.0
    assert sim.sample().speed_c == 0.0


def test_diverging_state_raises_with_time_and_state():
    sim = Simulator(table1.case(1))
    with pytest.raises(SimulationError, match=r'at t = \d+\.\d+ s; state = \[') as caught:
        for _ in range(200):
            sim.step(1.0)  # omega dt ~ 10: far outside RK4's stability region
    error = caught.value
    assert len(error.state) == 8 and error.t >= 0
    good = sim.state
    assert np.all(np.isfinite(good))
    with pytest.raises(SimulationError):
        sim.step(1e-3)  # refuses to go on
    assert np.array_equal(good, sim.state)


def test_non_finite_state_raises():
    # Zero line length: the bodies can meet, and the direction of the line is then undefined.
    cfg = dataclasses.replace(table1.case(1), line_length=1e-9, line_stiffness=1e9)
    sim = Simulator(cfg)
    with pytest.raises(SimulationError, match='non-finite|diverging'):
        for _ in range(10000):
            sim.step(1e-2)


@pytest.mark.parametrize('dt', [0.0, -1e-3, math.nan, math.inf])
def test_bad_step_sizes_are_refused(dt):
    sim = Simulator(table1.case(1))
    with pytest.raises(ValueError, match=r'dt = .* s is out of range: accepted \(0, inf\) s'):
        sim.step(dt)
    assert sim.t == 0.0


def test_samples_are_consistent_at_every_step():
    cfg = table1.case(1)
    sim = Simulator(cfg)
    for _ in range(700):
        sim.step(0.01)
        s = sim.sample()
        assert s.tension == pytest.approx(cfg.line_stiffness * max(s.stretch, 0.0), abs=1e-9)
        assert s.distance == pytest.approx(math.hypot(s.x_c - s.x_p, s.z_c - s.z_p))
        assert s.canopy_radius == pytest.approx(math.sqrt(s.projected_area / math.pi))
        assert s.drag_area == pytest.approx(0.7 * s.projected_area / 0.40456)
        assert s.parachute_mass == pytest.approx(cfg.canopy_mass + s.included_mass)
        assert s.alpha_c == pytest.approx(math.remainder(s.phi_c - s.theta, 2 * math.pi))
        np.testing.assert_array_equal(s.state, sim.state)
    assert sim.phase is Phase.OPEN


def test_state_at_5_s_regression_for_case_1():
    """Pinned trajectory (dt = 1 ms) — trajectories at fixed times are robust (physics.md)."""
    trajectory = Simulator(table1.case(1)).run(1e-3, t_end=5.0, stop_on=())
    s = trajectory.sample(-1)
    assert s.t == pytest.approx(5.0)
    assert (s.x_c / FT, s.z_c / FT, s.speed_c / FT) == (
        pytest.approx(363.048455, rel=1e-7), pytest.approx(252.223035, rel=1e-7),
        pytest.approx(58.1312653, rel=1e-7))
    assert s.tension / LBF == pytest.approx(5195.13601, rel=1e-7)
    assert math.degrees(s.theta) == pytest.approx(65.2650428, rel=1e-7)


def test_a_run_can_start_at_any_time():
    cfg = table1.case(1)
    zero = Simulator(cfg).run(1e-3, t_end=2.0, stop_on=())
    later = Simulator(cfg, t0=100.0).run(1e-3, t_end=102.0, stop_on=())
    assert later.t[0] == 100.0 and later.t[-1] == pytest.approx(102.0)
    assert later.event(EventKind.RELEASE).t == 100.0
    np.testing.assert_allclose(later.y, zero.y, rtol=1e-9, atol=1e-9)
    carried = Simulator(cfg, released=False, t0=50.0)
    carried.step(0.5)
    assert carried.state[0] == pytest.approx(0.5 * cfg.aircraft_speed)


def test_no_reefing_cut_after_landing():
    sim = Simulator(table1.case(1), released=False, initial_altitude=30.0)
    sim.release()
    while sim.phase is not Phase.LANDED:
        sim.step(0.01)
    with pytest.raises(CommandRejectedError, match='landed at t = '):
        sim.reefing_cut()
    assert sim.cut_time is None


def test_tension_property_matches_the_sample():
    sim = Simulator(table1.case(1), released=False)
    assert sim.tension == 0.0
    sim.release()
    for _ in range(300):
        sim.step(0.01)
        assert sim.tension == sim.sample().tension


@pytest.mark.parametrize('form', ['paper', 'conservative'])
def test_a_late_start_is_the_same_run_through_full_open(form):
    """A cut time an ulp off full open neither leaves eq 1 inflating nor loses its left rate."""
    cfg = table1.case(1, momentum_form=form)
    zero = Simulator(cfg).run(1e-3, t_end=12.0, stop_on=())
    for t0 in (100.0, 37.3):
        sim = Simulator(cfg, t0=t0)
        later = sim.run(1e-3, t_end=t0 + 12.0, stop_on=())
        assert sim.open_time is not None and sim.canopy_at(sim.t)[4] == 0.0  # no mass rate
        np.testing.assert_allclose(later.y, zero.y, rtol=1e-9, atol=1e-8)


def test_full_open_event_carries_the_state_at_full_open():
    sim = Simulator(table1.case(1))
    trajectory = sim.run(1e-3, t_end=7.0, stop_on=())
    event = trajectory.event(EventKind.FULL_OPEN)
    assert event.t == pytest.approx(table1.case(1).opening_duration)
    i = int(np.searchsorted(trajectory.t, event.t))
    before, after = trajectory.y[:, i - 1], trajectory.y[:, i]
    assert np.all((event.sample.state - before) * (event.sample.state - after) <= 1e-12)


def test_time_is_counted_in_steps_not_summed():
    """Sim time is t_base + n dt (a new dt starts a new base): small steps do not drift."""
    sim = Simulator(table1.case(1), released=False, t0=10.0)
    for _ in range(1000):
        sim.step(1e-3)
    assert sim.t == 10.0 + 1000 * 1e-3
    for _ in range(2500):
        sim.step(0.1)
    assert sim.t == (10.0 + 1000 * 1e-3) + 2500 * 0.1
    summed = 10.0
    for _ in range(1000):
        summed += 1e-3
    assert summed != 10.0 + 1000 * 1e-3  # what accumulating would give instead
