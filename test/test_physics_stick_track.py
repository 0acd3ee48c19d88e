"""
A stick flown on the aircraft's run-in (``aircraft_track``), as one drop is.

'ground': the one aircraft crabs into the mean wind to hold its ground track along the heading,
so every exit lies on that line, every bundle leaves with the crabbed air velocity (the kernel's
``ground_track`` parameter) and the stick's track is the heading; 'air' drifts. The plan
(:func:`~para2body_ros.physics.stick.compute_stick_carp`), the node's stepper
(:class:`~para2body_ros.physics.stick.StickSimulator`) and the batch
(:func:`~para2body_ros.physics.stick.run`) fly the same track. doc/physics.md, "A stick of
bundles".
"""

import dataclasses
import math

import numpy as np
from para2body_ros.physics import spatial_batch, stick, table1
from para2body_ros.physics.carp import compute_carp, ground_velocity
from para2body_ros.physics.reefing import ReefingStage
from para2body_ros.physics.spatial import SpatialSimulator
from para2body_ros.physics.wind import BoundaryLayerWind, build_wind, ConstantWind
import pytest

DT = 1e-2
ALTITUDE = 400.0
HEADING = 0.4
START = (30.0, -20.0)
INTERVALS = (1.0, 1.5, 1.0)
CROSSWIND = ConstantWind(3.0, 9.0)


def _two_stage():
    return table1.case(1, reefing_stages=(
        ReefingStage(cut_delay=0.0, fill_time=2.0, growth=2.0),
        ReefingStage(ratio=0.3, cut_delay=3.0, fill_time=3.0, growth=2.0)))


def cross_track(point, heading=HEADING, origin=START):
    """Return the signed distance of ``point`` to the left of the track through ``origin``, m."""
    dx, dy = point[0] - origin[0], point[1] - origin[1]
    return -dx * math.sin(heading) + dy * math.cos(heading)


def _same_drop(a, i, b, j):
    return (np.array_equal(a.landing_state[:, i], b.landing_state[:, j])
            and a.landing_time[i] == b.landing_time[j] and a.t_eq[i] == b.t_eq[j]
            and a.peak_tension[i] == b.peak_tension[j])


WINDS = {
    'constant crosswind': (table1.case(1), CROSSWIND),
    'power law, two-stage': (_two_stage(), BoundaryLayerWind(3.0, 9.0, 10.0, exponent=0.15)),
    'turbulence': (table1.case(1), build_wind(3.0, 9.0, shear_exponent=0.14,
                                              turbulence='moderate', turbulence_seed=5)),
    'descending 3 deg': (dataclasses.replace(table1.case(1), flight_path_angle=math.radians(3)),
                         BoundaryLayerWind(3.0, 9.0, 10.0, exponent=0.15)),
}


@pytest.mark.parametrize('name', list(WINDS))
def test_a_ground_track_stick_exits_on_the_track_line_along_the_heading(name):
    config, wind = WINDS[name]
    s = stick.run(config, DT, exit_intervals=INTERVALS, heading=HEADING,
                  release_altitude=ALTITUDE, aircraft_start=START, target=(900.0, 400.0),
                  wind=wind, aircraft_track='ground')
    worst = max(abs(cross_track(p)) for p in s.exit_points)
    assert worst < 1e-6, worst
    assert s.track == pytest.approx((math.cos(HEADING), math.sin(HEADING)), abs=1e-12)
    along = [(p[0] - START[0]) * math.cos(HEADING) + (p[1] - START[1]) * math.sin(HEADING)
             for p in s.exit_points]
    assert along == sorted(along) and along[0] == pytest.approx(0.0, abs=1e-12)
    assert bool((s.drops.status == 0).all())
    # Each bundle is the kernel's ground-track drop from its exit, at its exit time.
    for k, (point, t) in enumerate(zip(s.exit_points, s.exit_times)):
        alone = spatial_batch.run([config], DT, headings=HEADING, release_altitudes=point[2],
                                  aircraft_starts=point[:2], targets=(900.0, 400.0),
                                  winds=wind, release_times=t, aircraft_tracks='ground')
        assert _same_drop(s.drops, k, alone, 0), k
    # Flown 'air', the same stick drifts off the line with the crosswind (~9 m/s x 3.5 s).
    drifting = stick.run(config, DT, exit_intervals=INTERVALS, heading=HEADING,
                         release_altitude=ALTITUDE, aircraft_start=START, wind=wind)
    assert abs(cross_track(drifting.exit_points[-1])) > 20.0
    assert drifting.track != pytest.approx(s.track, abs=1e-3)


def test_a_ground_track_stick_is_ground_speed_times_intervals_along_the_heading():
    config = table1.case(1)
    s = stick.run(config, DT, exit_intervals=INTERVALS, heading=HEADING,
                  release_altitude=ALTITUDE, wind=CROSSWIND, aircraft_track='ground')
    vx, vy = ground_velocity(config, CROSSWIND, ALTITUDE, HEADING, 'ground')
    _, velocity = stick.exit_points(config, [0.0], heading=HEADING, release_altitude=ALTITUDE,
                                    wind=CROSSWIND, aircraft_track='ground')
    assert velocity[:2] == pytest.approx((vx, vy), abs=1e-12)
    length, width, _, _ = s.footprint
    estimate = math.hypot(vx, vy) * sum(INTERVALS)
    print(f'ground-track stick in a crosswind: length {length:.6f} m, V_g x sum(intervals) '
          f'{estimate:.6f} m')
    assert length == pytest.approx(estimate, rel=1e-9)
    assert abs(width) < 1e-9 * estimate
    for j in range(1, s.bundles):  # the first bundle's drop, moved along the track
        moved = s.landing_points[:, 0] + np.array((vx, vy)) * s.exit_times[j]
        assert np.allclose(s.landing_points[:, j], moved, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize('config', [table1.case(1), _two_stage()], ids=['case1', 'two-stage'])
def test_one_bundle_on_a_ground_track_is_the_single_ground_track_drop(config):
    wind = BoundaryLayerWind(-4.0, 8.0, 10.0, exponent=0.15)
    kwargs = {'heading': HEADING, 'release_altitude': ALTITUDE, 'aircraft_start': START,
              'target': (-80.0, 200.0), 'wind': wind}
    s = stick.run(config, DT, aircraft_track='ground', **kwargs)
    batch = spatial_batch.run([config], DT, headings=HEADING, release_altitudes=ALTITUDE,
                              aircraft_starts=START, targets=(-80.0, 200.0), winds=wind,
                              aircraft_tracks='ground')
    assert _same_drop(s.drops, 0, batch, 0)
    sim = SpatialSimulator(config, aircraft_track='ground', **kwargs)
    sim.run(DT, stop_on=(), t_end=spatial_batch.DEFAULT_T_END)
    record = s.records()[0]
    assert (record['landing_x_m'], record['landing_y_m']) == sim.touchdown.point
    assert record['time_of_fall_s'] == sim.touchdown.time_of_fall
    assert s.footprint == (0.0, 0.0) + sim.touchdown.point
    air = stick.run(config, DT, **kwargs)
    assert math.dist(air.landing_points[:, 0], s.landing_points[:, 0]) > 1.0  # not 'air'
    # The stick's plan of one bundle is the single drop's ground-track plan.
    plan, _ = stick.compute_stick_carp(config, wind, altitude=ALTITUDE, exit_intervals=(),
                                       heading=HEADING, target=(500.0, 300.0),
                                       aircraft=START, aircraft_track='ground')
    single = compute_carp(config, wind, altitude=ALTITUDE, heading=HEADING,
                          target=(500.0, 300.0), aircraft=START, aircraft_track='ground')
    for name in ('point', 'ground_velocity', 'release_time', 'cross_track', 'landing'):
        assert getattr(plan, name) == pytest.approx(getattr(single, name), abs=1e-9), name
    assert plan.drop.time_of_fall == pytest.approx(single.drop.time_of_fall, abs=1e-9)


def test_the_ground_track_green_light_puts_the_stick_centre_on_the_target():
    """
    The stick's plan on a ground track, flown by the node's stepper.

    Its run-in is laid along the heading through the green-light point: no start computed for
    the drift.
    """
    config, dt, target = _two_stage(), 0.02, (1500.0, 800.0)
    plan, planned = stick.compute_stick_carp(config, CROSSWIND, altitude=ALTITUDE,
                                             exit_intervals=INTERVALS, heading=HEADING,
                                             target=target, aircraft_track='ground', dt=dt)
    assert planned.track == pytest.approx((math.cos(HEADING), math.sin(HEADING)), abs=1e-12)
    # From the green-light point itself: the centre on the target (translation invariance).
    flown = stick.run(config, dt, exit_intervals=INTERVALS, heading=HEADING,
                      release_altitude=ALTITUDE, aircraft_start=plan.point, wind=CROSSWIND,
                      aircraft_track='ground')
    assert math.dist(flown.footprint[2:], target) < 1e-6
    # A run-in 1200.5 m before it along the heading: on the track, released a step late at most.
    start = (plan.point[0] - 1200.5 * math.cos(HEADING),
             plan.point[1] - 1200.5 * math.sin(HEADING))
    timed = stick.compute_stick_carp(config, CROSSWIND, altitude=ALTITUDE,
                                     exit_intervals=INTERVALS, heading=HEADING, target=target,
                                     aircraft=start, aircraft_track='ground', dt=dt)[0]
    assert timed.cross_track == pytest.approx(0.0, abs=1e-9)
    sim = stick.StickSimulator(config, exit_intervals=INTERVALS, heading=HEADING,
                               release_altitude=ALTITUDE, aircraft_start=start, target=target,
                               wind=CROSSWIND, aircraft_track='ground')
    while sim.t + 0.5 * dt < timed.release_time:
        sim.step(dt)
    sim.release()
    while not sim.landed:
        sim.step(dt)
    length, width, cx, cy = sim.footprint()
    speed = math.hypot(*timed.ground_velocity)
    print(f'ground-track stick from a run-in along the heading: centre miss '
          f'{math.dist((cx, cy), target):.3f} m (V_g dt = {speed * dt:.3f} m)')
    assert math.dist((cx, cy), target) <= speed * dt
    assert (length, width) == pytest.approx(planned.footprint[:2], abs=1e-6)


def test_the_stick_simulator_flies_its_scene_track_as_the_batch_stick():
    config, dt = _two_stage(), 0.01
    scene = {'heading': 0.2, 'release_altitude': ALTITUDE, 'aircraft_start': (10.0, -30.0),
             'target': (800.0, 300.0), 'wind': CROSSWIND, 'aircraft_track': 'ground'}
    sim = stick.StickSimulator(config, exit_intervals=(1.0, 0.5, 2.0), **scene)
    assert [s.aircraft_track for s in sim.sims] == ['ground'] * 4
    for _ in range(150):
        sim.step(dt)
    sim.release()
    while not sim.landed:
        sim.step(dt)
    start = sim.sims[0].aircraft_state(1.5)[0]
    assert cross_track(start, 0.2, (10.0, -30.0)) == pytest.approx(0.0, abs=1e-9)
    batch = stick.run(config, dt, exit_intervals=(1.0, 0.5, 2.0), heading=0.2,
                      release_altitude=start[2], aircraft_start=start[:2], wind=CROSSWIND,
                      target=scene['target'], aircraft_track='ground')
    points = np.array([t.point for t in sim.touchdowns()]).T
    assert np.allclose(points, batch.landing_points, rtol=0.0, atol=1e-6)
    assert sim.footprint() == pytest.approx(batch.footprint, abs=1e-6)
    drifting = stick.run(config, dt, exit_intervals=(1.0, 0.5, 2.0), heading=0.2,
                         release_altitude=start[2], aircraft_start=start[:2], wind=CROSSWIND,
                         target=scene['target'])
    assert not np.allclose(points, drifting.landing_points, rtol=0.0, atol=1.0)


def test_the_footprint_keeps_the_track_of_the_green_light_when_the_wind_changes():
    # A drifting aircraft's track turns with the wind. A wind set after the green light moves
    # the bundles in the air; their footprint stays in the frame they were laid along.
    config, dt = table1.case(1), 0.02
    scene = {'heading': HEADING, 'release_altitude': 150.0, 'wind': CROSSWIND}
    sim = stick.StickSimulator(config, exit_intervals=(1.0, 1.0), **scene)
    laid = stick.track_direction(stick.exit_points(config, [0.0], **scene)[1], HEADING)
    sim.release()
    for _ in range(50):
        sim.step(dt)
    sim.set_wind(ConstantWind(-6.0, 2.0))
    while not sim.landed:
        sim.step(dt)
    points = np.array([t.point for t in sim.touchdowns()]).T
    assert sim.footprint() == pytest.approx(stick.footprint(points, laid), abs=1e-9)
    turned = stick.track_direction(stick.exit_points(
        config, [0.0], **{**scene, 'wind': ConstantWind(-6.0, 2.0)})[1], HEADING)
    assert sim.footprint() != pytest.approx(stick.footprint(points, turned), abs=1e-3)


def test_a_crosswind_the_aircraft_cannot_crab_into_is_refused_as_for_one_drop():
    gale = ConstantWind(0.0, 80.0)  # more than case 1's 67 m/s airspeed
    config = table1.case(1)
    with pytest.raises(ValueError) as single:
        SpatialSimulator(config, heading=HEADING, release_altitude=ALTITUDE, wind=gale,
                         aircraft_track='ground')
    message = str(single.value)
    assert '\n' not in message and 'crosswind' in message
    for fly in (
            lambda: stick.run(config, DT, exit_intervals=INTERVALS, heading=HEADING,
                              release_altitude=ALTITUDE, wind=gale, aircraft_track='ground'),
            lambda: stick.StickSimulator(config, exit_intervals=INTERVALS, heading=HEADING,
                                         release_altitude=ALTITUDE, wind=gale,
                                         aircraft_track='ground'),
            lambda: stick.compute_stick_carp(config, gale, altitude=ALTITUDE,
                                             exit_intervals=INTERVALS, heading=HEADING,
                                             aircraft_track='ground')):
        with pytest.raises(ValueError) as error:
            fly()
        assert str(error.value) == message
    with pytest.raises(ValueError, match="aircraft_track = 'sideways'"):
        stick.run(config, DT, exit_intervals=INTERVALS, aircraft_track='sideways')
    # 'air' flies it (drifting).
    assert stick.run(config, 0.05, exit_intervals=(1.0,), release_altitude=100.0,
                     wind=gale).bundles == 2
