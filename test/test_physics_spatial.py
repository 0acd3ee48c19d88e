"""The spatial simulator: the planar run in still air, Galilean invariance, wind, ground."""

import dataclasses
import math
import random
import re

from helpers.kernel_step import Drop
from oracles import spatial as reference
from oracles.dynamics import CanopyState
from oracles.integrator import rk_gill_step
from para2body_ros.physics import atmosphere, canopy, EventKind, Phase, Simulator, table1, wind
from para2body_ros.physics.spatial import (
    air_direction,
    Aircraft,
    from_planar,
    SpatialSimulator,
)
from para2body_ros.physics.summary import RunTracker
import pytest

TIMES = (0.0, 2.0, 5.0, 10.0, 20.0)
HEADINGS = (0.0, 1.0, math.pi, -2.5)
ConstantWind = wind.ConstantWind


def sheared_wind(base, gradient, gust=None):
    """
    Return a wind linear in altitude (east and north) with a constant vertical part.

    ``base`` and ``gradient`` per component: a two-row profile far outside every drop (so
    linear throughout, no kink), plus the constant up component and, if given, a pulse gust
    ``(start_s, rise_s)`` of a fifth of the base wind (it starts and ends on step boundaries).
    """
    rows = [(z, base[0] + gradient[0] * z, base[1] + gradient[1] * z) for z in (-1e4, 1e5)]
    parts = [wind.ProfileWind(rows), ConstantWind(0.0, 0.0, base[2])]
    if gust is not None:
        parts.append(wind.DiscreteGust(0.2 * base[0], 0.2 * base[1], 0.2 * base[2],
                                       start_s=gust[0], rise_s=gust[1], shape='pulse'))
    return sum(parts)


def _close(actual, expected, rel=1e-9):
    """Vectors equal to ``rel`` of the expected vector's size (components may be zero)."""
    scale = max(math.hypot(*expected), 1.0)
    return max(abs(a - b) for a, b in zip(actual, expected)) <= rel * scale


def _bodies_close(actual, expected, rel=1e-9):
    """Each body's position and velocity, compared as vectors."""
    return all(_close(actual[i:i + 3], expected[i:i + 3], rel) for i in (0, 3, 6, 9))


def _random_wind(rng, trial):
    """One of the kinds of wind the kernel evaluates, in turn, and their sums."""
    kind = trial % 6
    if kind == 0:
        return wind.CALM
    if kind == 1:
        return wind.ConstantWind(*(rng.uniform(-20, 20) for _ in range(3)))
    if kind in (2, 3):
        # Rows a few metres apart around the bodies (which are within 1000 m of the ground)
        # and far apart, so that stages cross rows and fall below and above the table.
        rows = range(-50, 1100, 5) if kind == 2 else range(-800, 2000, 400)
        altitudes = sorted(rng.sample(rows, 6))
        return wind.ProfileWind([(float(z), rng.uniform(-20, 20), rng.uniform(-20, 20))
                                 for z in altitudes])
    if kind == 4:
        return (wind.BoundaryLayerWind(rng.uniform(-9, 9), rng.uniform(-9, 9), exponent=0.2)
                + wind.DrydenTurbulence('severe', trial))
    return (wind.BoundaryLayerWind(rng.uniform(-9, 9), 2.0, roughness_length_m=0.1)
            + wind.DiscreteGust(1.0, -2.0, 0.5, start_s=rng.uniform(0, 100), rise_s=2.0))


def test_the_kernels_step_equals_the_reference_step_bit_for_bit():
    """The compiled spatial step is the pure-Python reference step, in every kind of air."""
    rng = random.Random(8)
    for number in (1, 26, 44):
        cfg = table1.case(number, momentum_form='conservative')
        c = reference.constants(cfg)
        reefed = math.pi * cfg.reefed_radius**2
        for trial in range(60):
            stages = []
            for _ in range(3):
                area = rng.uniform(reefed, cfg.full_open_area)
                _, m_p, m_rate = canopy.canopy_mass(area, rng.uniform(0.0, 500.0), cfg)
                stages.append(CanopyState(m_p, rng.choice([0.0, m_rate]),
                                          canopy.drag_area(area, cfg.canopy_drag_coefficient)))
            air = _random_wind(rng, trial)
            isa = atmosphere.StandardAtmosphere(300.0) if trial % 2 else None
            drop = Drop(cfg, air, isa)
            t, h = rng.uniform(0.0, 100.0), rng.choice([1e-3, 1e-2, rng.uniform(1e-5, 0.2)])
            at = {t: stages[0], t + 0.5 * h: stages[1], t + h: stages[2]}
            distance = cfg.line_length + rng.uniform(-3.0, 6.0)  # slack and taut
            e = [rng.gauss(0, 1) for _ in range(3)]
            norm = math.hypot(*e)
            p = [rng.uniform(-1e3, 1e3), rng.uniform(-1e3, 1e3), rng.uniform(0, 1e3)]
            y = ([a + distance * b / norm for a, b in zip(p, e)]
                 + [rng.uniform(-80, 80) for _ in range(3)]
                 + p + [rng.uniform(-80, 80) for _ in range(3)])
            density = None if isa is None else isa.density
            expected, _ = rk_gill_step(
                lambda s, y: reference.derivatives(y, s, c, at[s], air, density), t, y, h)
            assert list(drop.step(y, t, h, *stages)) == expected, (number, trial, air)


@pytest.mark.parametrize('number', table1.CASES)
def test_still_air_is_the_planar_run_for_every_case(number):
    """Every Table I case, at some heading: the planar run mapped onto map, to 1e-9."""
    heading = HEADINGS[number % len(HEADINGS)]
    dt = 5e-3
    origin = (120.0, -75.0, 5000.0)
    planar = Simulator(table1.case(number))
    space = SpatialSimulator(table1.case(number), heading=heading, release_altitude=origin[2],
                             aircraft_start=origin[:2], ground=False)
    for t in TIMES:
        while planar.t < t - 1e-9:
            planar.step(dt)
            space.step(dt)
        assert _bodies_close(space.state, from_planar(planar.state, heading, origin)), t
        assert space.phase is planar.phase
    # On to the equilibrium, which must be the same instant and state.
    while planar.equilibrium is None and planar.t < 120.0:
        planar.step(dt)
        space.step(dt)
    assert space.phase is planar.phase
    if planar.equilibrium is None:
        assert space.equilibrium is None
        return
    assert space.equilibrium == pytest.approx(planar.equilibrium, rel=1e-9)
    ours = space.events[-1].sample
    theirs = planar.events[-1].sample
    assert _bodies_close(ours.state, from_planar(theirs.state, heading, origin))
    assert ours.line_angle == pytest.approx(abs(theirs.theta - 0.5 * math.pi), abs=1e-9)
    assert ours.tension == pytest.approx(theirs.tension, rel=1e-9, abs=1e-6)


@pytest.mark.parametrize('heading', HEADINGS)
def test_still_air_is_the_planar_run_at_every_heading_to_the_ground(heading):
    cfg = table1.case(1)
    origin = (-300.0, 40.0, 457.2)
    planar = Simulator(cfg, initial_altitude=origin[2])
    space = SpatialSimulator(cfg, heading=heading, release_altitude=origin[2],
                             aircraft_start=origin[:2], target=(150.0, 80.0))
    for t in TIMES:
        while planar.t < t - 1e-9:
            planar.step(2e-3)
            space.step(2e-3)
        assert _bodies_close(space.state, from_planar(planar.state, heading, origin)), t
    planar.run(2e-3, stop_on=(EventKind.GROUND,), t_end=300.0)
    space.run(2e-3, stop_on=(EventKind.GROUND,), t_end=300.0)
    assert space.equilibrium == pytest.approx(planar.equilibrium, rel=1e-9)
    assert space.landing == pytest.approx(planar.landing, rel=1e-9)
    ground = planar.events[-1].sample
    expected = from_planar(ground.state, heading, origin)
    touchdown = space.touchdown
    assert _close(touchdown.point, expected[0:2])
    assert _close(touchdown.velocity, expected[3:6])
    assert touchdown.speed == pytest.approx(ground.speed_c, rel=1e-9)
    assert touchdown.time_of_fall == space.landing
    assert touchdown.miss_distance == pytest.approx(
        math.hypot(expected[0] - 150.0, expected[1] - 80.0), rel=1e-12)
    assert space.phase is Phase.LANDED


@pytest.mark.parametrize('number', [1, 24, 35])
def test_still_air_carried_then_released_is_the_planar_run(number):
    """The carried phase and a later release and cut (also diving or climbing, Phi_0)."""
    cfg = table1.case(number)
    heading = 1.0
    origin = (10.0, 20.0, 3000.0)
    planar = Simulator(cfg, released=False)
    space = SpatialSimulator(cfg, heading=heading, release_altitude=origin[2],
                             aircraft_start=origin[:2], released=False)
    for sim in (planar, space):
        for _ in range(300):
            sim.step(5e-3)
    assert _bodies_close(space.state, from_planar(planar.state, heading, origin))
    for sim in (planar, space):
        sim.release()
        for _ in range(100):
            sim.step(5e-3)
        sim.reefing_cut()
    for _ in range(3000):
        planar.step(5e-3)
        space.step(5e-3)
    assert _bodies_close(space.state, from_planar(planar.state, heading, origin))
    assert [e.kind for e in space.events] == [e.kind for e in planar.events]
    assert [e.t for e in space.events] == pytest.approx([e.t for e in planar.events], rel=1e-9)


def _drop(cfg, wind, *, heading=0.7, carried=1.5, dt=4e-3, **kwargs):
    """Fly a drop released after ``carried`` s to the ground; return the simulator."""
    sim = SpatialSimulator(cfg, heading=heading, release_altitude=400.0, wind=wind,
                           released=False, **kwargs)
    while sim.t < carried - 1e-9:
        sim.step(dt)
    sim.release()
    sim.reefing_cut()
    sim.run(dt, stop_on=(EventKind.GROUND,), t_end=300.0)
    return sim


@pytest.mark.parametrize('form', ['paper', 'conservative'])
@pytest.mark.parametrize('wind', [(0.0, 0.0), (8.0, -3.0), (-12.0, 5.0), (-4.0, -9.0)])
def test_constant_wind_adds_w_t_to_the_ground_trajectory(wind, form):
    """
    Galilean invariance: in a constant wind W the run is the still-air run plus W t.

    With the conservative form it holds only because -(dm_p/dt) v uses the air-relative v.
    """
    cfg = table1.case(1, momentum_form=form)
    W = (wind[0], wind[1], 0.0)
    still = SpatialSimulator(cfg, heading=0.7, release_altitude=400.0, released=False)
    windy = SpatialSimulator(cfg, heading=0.7, release_altitude=400.0, released=False,
                             wind=ConstantWind(*W))
    dt = 4e-3
    for sim in (still, windy):
        for _ in range(375):  # carried 1.5 s
            sim.step(dt)
        sim.release()
        sim.reefing_cut()
    step = 0
    while still.phase is not Phase.LANDED:
        step += 1
        still.step(dt)
        windy.step(dt)
        if step % 250 == 0 and still.phase is not Phase.LANDED:
            shift = [w * still.t for w in W]
            expected = ([a + s for a, s in zip(still.state[0:3], shift)]
                        + [a + w for a, w in zip(still.state[3:6], W)]
                        + [a + s for a, s in zip(still.state[6:9], shift)]
                        + [a + w for a, w in zip(still.state[9:12], W)])
            assert _bodies_close(windy.state, expected), still.t
            position, velocity = windy.aircraft_state()
            flown, speed = still.aircraft_state()
            assert _close(position, [a + s for a, s in zip(flown, shift)])
            assert _close(velocity, [a + w for a, w in zip(speed, W)])
    assert windy.phase is Phase.LANDED
    assert windy.equilibrium == pytest.approx(still.equilibrium, rel=1e-9)
    assert windy.landing == pytest.approx(still.landing, rel=1e-9)
    ours, theirs = windy.touchdown, still.touchdown
    assert ours.time_of_fall == pytest.approx(theirs.time_of_fall, rel=1e-9)
    moved = [W[0] * still.landing, W[1] * still.landing]
    assert _close(ours.point, [a + m for a, m in zip(theirs.point, moved)])
    # Relative to the cargo at release (which drifted with the aircraft), W times the fall.
    rel_ours = [a - b for a, b in zip(ours.point, windy.events[0].sample.position_c)]
    rel_theirs = [a - b for a, b in zip(theirs.point, still.events[0].sample.position_c)]
    fall = [W[0] * theirs.time_of_fall, W[1] * theirs.time_of_fall]
    assert _close(rel_ours, [a + m for a, m in zip(rel_theirs, fall)])
    assert _close(ours.velocity, [a + w for a, w in zip(theirs.velocity, W)])


def test_a_vertical_wind_component_shifts_the_trajectory_too():
    """Galilean invariance with an up component (no ground: the drop rises with the air)."""
    cfg = table1.case(7, momentum_form='conservative')
    W = (-5.0, 3.0, 1.5)
    runs = [SpatialSimulator(cfg, heading=-2.5, release_altitude=2000.0, ground=False,
                             wind=ConstantWind(*w)).run(5e-3, t_end=30.0, stop_on=())
            for w in ((0.0, 0.0, 0.0), W)]
    still, windy = runs
    for i in range(0, len(still.t), 500):
        t = still.t[i]
        expected = list(still.y[:, i])
        for body in (0, 6):
            for k in range(3):
                expected[body + k] += W[k] * t
                expected[body + 3 + k] += W[k]
        assert _bodies_close(windy.y[:, i], expected), t
    assert windy.simulator.equilibrium == pytest.approx(still.simulator.equilibrium, rel=1e-9)


def test_a_lone_body_reaches_the_wind_plus_its_terminal_velocity():
    """A slack line: each body falls at W + (0, 0, -sqrt(2 W / (rho C_D S)))."""
    cfg = dataclasses.replace(table1.case(1), line_length=1e7)
    _, m_p, _ = canopy.canopy_mass(cfg.full_open_area, 0.0, cfg)
    p = CanopyState(m_p, 0.0, cfg.canopy_drag_coefficient * cfg.nominal_area)
    W = (6.0, -9.0, 0.0)
    drop = Drop(cfg, ConstantWind(*W))
    y = [10.0, 0.0, 5000.0, 60.0, 0.0, 0.0, 0.0, 0.0, 5000.0, 60.0, 0.0, 0.0]
    h = 0.01
    for i in range(30000):  # 300 s: about 50 time constants V_t / g of the cargo
        y = drop.step(y, i * h, h, p, p, p)
    cargo = math.sqrt(2 * cfg.cargo_mass * cfg.gravity / (cfg.air_density * cfg.cargo_drag_area))
    canopy_ = math.sqrt(2 * cfg.canopy_mass * cfg.gravity / (cfg.air_density * p.drag_area))
    assert _close(y[3:6], (W[0], W[1], -cargo), rel=1e-9)
    assert _close(y[9:12], (W[0], W[1], -canopy_), rel=1e-9)


def test_left_and_right_crosswinds_give_mirrored_drifts():
    """A wind mirrored about the track's vertical plane mirrors the whole run."""
    cfg = table1.case(1)
    heading = 0.7
    track = air_direction(heading, 0.0)
    left = (-track[1], track[0], 0.0)

    def sheared(side):
        # Headwind and crosswind, each sheared with altitude.
        return sheared_wind([-3.0 * track[i] + side * 6.0 * left[i] for i in range(3)],
                            [-0.01 * track[i] + side * 0.02 * left[i] for i in range(3)])

    runs = [_drop(cfg, sheared(side), heading=heading, target=(30.0 * track[0], 30.0 * track[1]))
            for side in (1.0, -1.0)]

    def split(sim):
        y = sim.touchdown.point
        return (y[0] * track[0] + y[1] * track[1], y[0] * left[0] + y[1] * left[1])

    (along_l, cross_l), (along_r, cross_r) = split(runs[0]), split(runs[1])
    assert cross_l > 20.0  # it drifted, to the left
    assert along_l == pytest.approx(along_r, rel=1e-9)
    assert cross_l == pytest.approx(-cross_r, rel=1e-9)
    assert runs[0].landing == pytest.approx(runs[1].landing, rel=1e-9)
    assert runs[0].touchdown.miss_distance == pytest.approx(runs[1].touchdown.miss_distance,
                                                            rel=1e-9)


def test_fourth_order_convergence_in_a_wind_shear():
    """Error ratio ~16 per halving of dt, 0-8 s of case 1 in a sheared, varying wind."""
    cfg = table1.case(1, momentum_form='conservative')
    air = sheared_wind((4.0, -2.0, 0.5), (0.02, 0.03, 0.0), gust=(2.0, 1.0))

    def final(dt):
        sim = SpatialSimulator(cfg, heading=0.4, release_altitude=600.0, wind=air,
                               atmosphere=atmosphere.StandardAtmosphere(1500.0))
        return sim.run(dt, t_end=8.0, stop_on=()).y[:, -1]

    reference = final(0.04 / 32)
    errors = [max(abs(a - b) for i, (a, b) in enumerate(zip(final(dt), reference))
                  if i in (0, 1, 2, 6, 7, 8)) for dt in (0.04, 0.02, 0.01)]
    ratios = [a / b for a, b in zip(errors, errors[1:])]
    assert all(13.0 < r < 19.0 for r in ratios), (errors, ratios)


def test_ground_contact_is_on_the_trajectory():
    cfg = table1.case(1)
    air = sheared_wind((5.0, 2.0, 0.0), (0.01, -0.01, 0.0))
    sim = SpatialSimulator(cfg, heading=2.0, release_altitude=300.0, aircraft_start=(-40, 60),
                           target=(-200.0, 150.0), wind=air)
    trajectory = sim.run(5e-3, stop_on=(EventKind.GROUND,), t_end=300.0)
    touchdown = sim.touchdown
    before, after = trajectory.y[:, -2], trajectory.y[:, -1]
    assert before[2] > 0.0 and trajectory.t[-2] < touchdown.t <= trajectory.t[-1]
    ground = trajectory.event(EventKind.GROUND).sample
    assert ground.position_c[2] == pytest.approx(0.0, abs=1e-9)
    assert touchdown.point == ground.position_c[:2] == tuple(after[0:2])
    assert touchdown.velocity == ground.velocity_c and list(after[3:6]) == [0.0, 0.0, 0.0]
    # The step's positions bracket the landing point, moving at the landing velocity.
    gap = touchdown.t - trajectory.t[-2]
    for i in range(2):
        assert touchdown.point[i] == pytest.approx(before[i] + gap * touchdown.velocity[i],
                                                   abs=1e-3)
    assert touchdown.time_of_fall == touchdown.t - sim.release_time
    assert touchdown.miss_distance == math.dist(touchdown.point, (-200.0, 150.0))
    # A finer step lands at the same point (the event is located inside the step).
    fine = SpatialSimulator(cfg, heading=2.0, release_altitude=300.0, aircraft_start=(-40, 60),
                            target=(-200.0, 150.0), wind=air)
    fine.run(1e-3, stop_on=(EventKind.GROUND,), t_end=300.0)
    assert _close(fine.touchdown.point, touchdown.point, rel=1e-8)
    assert fine.touchdown.time_of_fall == pytest.approx(touchdown.time_of_fall, rel=1e-8)
    # Landed: the state holds, and the line is slack by definition.
    sim.step(5e-3)
    assert list(sim.state) == list(after) and sim.tension == 0.0


def test_aircraft_flies_on_in_the_wind_and_its_path_ignores_the_step():
    cfg = table1.case(1, flight_path_angle=math.radians(5.0))
    air = sheared_wind((3.0, -4.0, 0.0), (0.0, 0.01, 0.0), gust=(4.0, 3.0))
    sim = SpatialSimulator(cfg, heading=1.2, release_altitude=800.0, aircraft_start=(5, 6),
                           wind=air)
    sim.run(7e-3, t_end=20.0, stop_on=())
    position, velocity = sim.aircraft_state()
    other = Aircraft((5.0, 6.0, 800.0), 0.0, cfg.aircraft_speed, 1.2, cfg.flight_path_angle,
                     air)
    assert sim.t > 20.0  # 20 s is not a whole number of steps
    assert _close(other.state(sim.t)[0], position, rel=1e-12)
    assert other.state(3.0) == sim.aircraft_state(3.0)  # back in time: the same grid
    e = air_direction(1.2, cfg.flight_path_angle)
    assert position[2] == pytest.approx(800.0 - sim.t * cfg.aircraft_speed * math.sin(
        cfg.flight_path_angle), rel=1e-12)
    expected = [cfg.aircraft_speed * a + w for a, w in zip(e, air.velocity(position[2], sim.t))]
    assert _close(velocity, expected, rel=1e-12)


def test_set_wind_applies_from_the_next_step():
    cfg = table1.case(1)
    W = (7.0, 2.0, 0.0)
    still = SpatialSimulator(cfg, heading=0.3, release_altitude=500.0)
    changed = SpatialSimulator(cfg, heading=0.3, release_altitude=500.0)
    for _ in range(1000):
        still.step(2e-3)
        changed.step(2e-3)
    assert list(changed.state) == list(still.state)
    changed.set_wind(ConstantWind(*W))
    assert changed.wind_changes == [(changed.t, changed.wind)]
    t_change = changed.t
    for _ in range(500):
        still.step(2e-3)
        changed.step(2e-3)
    assert changed.state[1] != still.state[1]
    # The aircraft flew in still air until the change, then drifts with W.
    drift = [w * (changed.t - t_change) for w in W]
    flown, _ = still.aircraft_state()
    assert _close(changed.aircraft_state()[0], [a + d for a, d in zip(flown, drift)])
    assert changed.aircraft_state(1.0) == still.aircraft_state(1.0)
    # Two changes at one instant: the second one holds.
    twice = SpatialSimulator(cfg, heading=0.3, release_altitude=500.0)
    twice.step(2e-3)
    twice.set_wind(ConstantWind(-20.0, 0.0))
    twice.set_wind(ConstantWind(*W))
    twice.step(2e-3)
    once = SpatialSimulator(cfg, heading=0.3, release_altitude=500.0)
    once.step(2e-3)
    once.set_wind(ConstantWind(*W))
    once.step(2e-3)
    assert list(twice.state) == list(once.state)
    assert twice.aircraft_state() == once.aircraft_state()
    assert [s[2] for s in twice.aircraft.segments] == [wind.CALM, twice.wind]
    # The sample reports the wind at each body.
    assert changed.sample().wind_c == W
    assert changed.sample().air_speed_c == pytest.approx(
        math.dist(changed.sample().velocity_c, W))


def test_an_atmosphere_of_constant_density_is_the_default_density():
    cfg = table1.case(26)
    default = SpatialSimulator(cfg, heading=-1.0, release_altitude=900.0)
    constant = SpatialSimulator(cfg, heading=-1.0, release_altitude=900.0,
                                atmosphere=atmosphere.ConstantDensity(cfg.air_density))
    a = default.run(5e-3, t_end=15.0, stop_on=()).y[:, -1]
    b = constant.run(5e-3, t_end=15.0, stop_on=()).y[:, -1]
    assert list(b) == list(a)
    # The model's own constant density (uniform): the configuration's density.
    thin = SpatialSimulator(cfg, heading=-1.0, release_altitude=900.0,
                            atmosphere=atmosphere.ConstantDensity(1.0))
    assert thin.config.air_density == 1.0 and thin.atmosphere is None
    c = thin.run(5e-3, t_end=15.0, stop_on=()).y[:, -1]
    assert not _bodies_close(c, a, rel=1e-3)


def test_the_wind_and_atmosphere_models_plug_in():
    """The models of .wind and .atmosphere: a profile and the standard atmosphere."""
    cfg = table1.case(1)
    rows = [(0.0, 2.0, 1.0), (150.0, 6.0, -2.0), (400.0, 10.0, -6.0)]
    profile = wind.ProfileWind(rows)
    isa = atmosphere.StandardAtmosphere(1200.0)
    sim = SpatialSimulator(cfg, heading=0.5, release_altitude=380.0, wind=profile,
                           atmosphere=isa)
    sim.run(5e-3, stop_on=(EventKind.GROUND,), t_end=300.0)
    ground = sim.events[-1].sample
    assert sim.phase is Phase.LANDED and ground.wind_c == profile.velocity(0.0, 0.0)
    assert ground.density_c == pytest.approx(isa.density(0.0), rel=1e-12)
    assert sim.touchdown.point[0] > 300.0  # carried east by the profile
    calm = SpatialSimulator(cfg, heading=0.5, release_altitude=380.0, wind=wind.CALM)
    still = SpatialSimulator(cfg, heading=0.5, release_altitude=380.0)
    for _ in range(1000):
        calm.step(5e-3)
        still.step(5e-3)
    assert list(calm.state) == list(still.state)


def test_thinner_air_falls_faster_at_the_local_density():
    """With an atmosphere, drag, included air and T_0 use the density at each body."""
    cfg = table1.case(1)
    air = atmosphere.StandardAtmosphere(0.0)
    high = SpatialSimulator(cfg, release_altitude=4000.0, atmosphere=air)
    low = SpatialSimulator(cfg, release_altitude=4000.0)
    rho = air.density(4000.0)
    local = dataclasses.replace(cfg, air_density=rho)
    assert high.initial_tension() == Simulator(local).initial_tension()
    sample = high.sample()
    assert sample.density_c == rho
    _, _, m_ia, _, _ = high.canopy_at(0.0)
    assert sample.included_mass == pytest.approx(
        m_ia * air.density(sample.position_p[2]) / cfg.air_density, rel=1e-12)
    high.run(5e-3, t_end=40.0, stop_on=())
    low.run(5e-3, t_end=40.0, stop_on=())
    # Fully open and near steady: the descent speed scales about as 1/sqrt(rho).
    ratio = high.state[5] / low.state[5]
    expected = math.sqrt(cfg.air_density / air.density(high.state[2]))
    assert ratio == pytest.approx(expected, rel=0.02)


def test_winds_and_atmospheres_the_kernel_cannot_fly_are_refused_in_one_line():
    class Breeze:
        def velocity(self, altitude_m, t):
            return (1.0, 0.0, 0.0)

    class Exponential:
        def density(self, altitude_m):
            return 1.2 * math.exp(-altitude_m / 8500.0)

    for kwargs, says in (({'wind': Breeze()}, 'wind'), ({'atmosphere': Exponential()},
                                                        'atmosphere')):
        with pytest.raises(TypeError, match=f'^{says} .* is not one the kernel flies: accepted'):
            SpatialSimulator(table1.case(1), **kwargs)


@pytest.mark.parametrize('bad, message', [
    ({'heading': math.nan}, 'heading = nan rad'),
    ({'release_altitude': 0.0}, 'release_altitude = 0.0 m'),
    ({'release_altitude': math.inf}, 'release_altitude = inf m'),
    ({'aircraft_start': (1.0, math.inf)}, 'aircraft_start = (1.0, inf) m'),
    ({'target': (1.0,)}, 'target = (1.0,) m'),
])
def test_bad_drop_zone_values_are_one_line_errors(bad, message):
    with pytest.raises(ValueError, match=re.escape(message)) as error:
        SpatialSimulator(table1.case(1), **bad)
    assert '\n' not in str(error.value) and 'accepted' in str(error.value)


def test_the_run_tracker_reads_spatial_events():
    """summary.RunTracker (what the node reports) takes the spatial events as they are."""
    cfg = table1.case(1)
    sim = SpatialSimulator(cfg, release_altitude=300.0, wind=ConstantWind(4.0, 0.0))
    tracker = RunTracker()
    for event in sim.events:
        tracker.add(event)
    while sim.phase is not Phase.LANDED:
        events = sim.step(5e-3)
        tracker.step(sim.t, sim.tension, events)
    summary = tracker.summary()
    assert summary['landing_speed_m_s'] == sim.touchdown.speed
    equilibrium = sim.events[-2].sample
    assert summary['altitude_loss_to_equilibrium_m'] == pytest.approx(
        300.0 - equilibrium.altitude_c, rel=1e-12)
    assert summary['peak_tension_n'] > sim.initial_tension()


def test_the_trajectory_agrees_with_its_samples():
    cfg = table1.case(3)
    sim = SpatialSimulator(cfg, heading=2.2, release_altitude=700.0,
                           wind=sheared_wind((3.0, 1.0, 0.0), (0.01, 0.0, 0.0)))
    trajectory = sim.run(1e-2, t_end=25.0, stop_on=())
    i = trajectory.index(12.0)
    sample = trajectory.sample(i)
    assert trajectory.t[i] == pytest.approx(12.0) and sample.phase is sim.phase_at(12.0)
    assert list(sample.state) == list(trajectory.y[:, i])
    assert trajectory['z_p'][i] == sample.position_p[2]
    assert trajectory.distance[i] == pytest.approx(sample.distance, rel=1e-12)
    assert trajectory.tension[i] == pytest.approx(sample.tension, rel=1e-12)
    assert trajectory.line_angle[i] == pytest.approx(sample.line_angle, rel=1e-12)
    assert sample.wind_c == pytest.approx(sim.wind.velocity(sample.position_c[2], 12.0))
    assert trajectory.event(EventKind.FULL_OPEN).t == pytest.approx(cfg.opening_duration)


def test_a_turbulent_drop_is_reproducible_from_its_seed_whatever_the_step():
    """Dryden turbulence on its own time grid: one seed, one landing point, at any dt."""
    cfg = table1.case(1)

    def land(seed, dt):
        gusty = wind.build_wind(5.0, -2.0, turbulence='moderate', turbulence_seed=seed)
        sim = SpatialSimulator(cfg, heading=0.3, release_altitude=250.0, wind=gusty)
        sim.run(dt, stop_on=(EventKind.GROUND,), t_end=300.0)
        return sim.touchdown

    first, again, other = land(3, 4e-3), land(3, 4e-3), land(4, 4e-3)
    assert first == again
    assert math.dist(first.point, other.point) > 0.5
    finer = land(3, 1e-3)
    assert math.dist(finer.point, first.point) < 1e-6
    assert finer.time_of_fall == pytest.approx(first.time_of_fall, abs=1e-6)


@pytest.mark.parametrize('flight_path_angle, air', [
    (0.0, wind.ConstantWind(3.0, -4.0, 0.5)),
    (0.3, wind.ConstantWind(3.0, -4.0, 0.5)),
    (0.0, wind.ProfileWind([(0.0, 1.0, 2.0), (600.0, 9.0, -3.0)])),
    (0.3, wind.ProfileWind([(0.0, 1.0, 2.0), (600.0, 9.0, -3.0)])),
    (0.0, wind.ProfileWind([(0.0, 1.0, 2.0), (600.0, 9.0, -3.0)])
     + wind.DrydenTurbulence('moderate', seed=3)),
])
def test_the_aircraft_path_in_closed_form_is_the_integrated_one(flight_path_angle, air):
    """A constant wind, or a steady one on a level track: the closed form, as integrated."""
    start = (5.0, 6.0, 457.2)
    aircraft = Aircraft(start, 0.0, 60.0, 1.2, flight_path_angle, air)
    direction = aircraft.direction

    def rate(s, y):
        east, north, up = air.velocity(y[2], s)
        return [60.0 * direction[0] + east, 60.0 * direction[1] + north,
                60.0 * direction[2] + up]

    y = list(start)
    for i in range(300):
        y, _ = rk_gill_step(rate, i * 0.01, y, 0.01)
    position, velocity = aircraft.state(3.0)
    assert position == pytest.approx(y, rel=1e-12, abs=1e-9)
    assert velocity == pytest.approx(rate(3.0, y), rel=1e-12, abs=1e-12)
    closed = isinstance(air, wind.ConstantWind) or (air.steady and flight_path_angle == 0.0)
    assert (aircraft._constant[0] is not None) == closed
