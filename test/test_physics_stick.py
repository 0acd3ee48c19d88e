"""A stick of bundles: K kernel drops with exit-time offsets from the one aircraft path."""

import math

import numpy as np
from para2body_ros.physics import EventKind, InvalidConfigError, spatial_batch, stick, table1, wind
from para2body_ros.physics.reefing import ReefingStage
from para2body_ros.physics.spatial import SpatialSimulator
import pytest

DT = 1e-2
TURBULENT = wind.build_wind(5.0, 3.0, turbulence='moderate', turbulence_seed=3)
STEADY_WINDS = (None, wind.ConstantWind(6.0, 0.0), wind.ConstantWind(-6.0, 0.0),
                wind.ConstantWind(0.0, 7.0), wind.ConstantWind(4.0, -3.0),
                wind.BoundaryLayerWind(5.0, 3.0, 10.0, exponent=0.2))


def _two_stage(number=1):
    return table1.case(number, reefing_stages=(
        ReefingStage(cut_delay=0.0, fill_time=2.0, growth=2.0),
        ReefingStage(ratio=0.3, cut_delay=6.0, fill_time=3.0, growth=2.0)))


def _same_drop(a, i, b, j):
    """Return whether drop i of result a and drop j of b are the same drop, bit for bit."""
    return (np.array_equal(a.landing_state[:, i], b.landing_state[:, j])
            and a.landing_time[i] == b.landing_time[j] and a.t_eq[i] == b.t_eq[j]
            and a.peak_tension[i] == b.peak_tension[j]
            and np.array_equal(a.stage_peak_tension[:, i], b.stage_peak_tension[:, j],
                               equal_nan=True)
            and np.array_equal(a.disreef_time[:, i], b.disreef_time[:, j], equal_nan=True))


@pytest.mark.parametrize('config', [table1.case(1), _two_stage(), table1.case(24)],
                         ids=['case1', 'two-stage', 'case24-diving'])
@pytest.mark.parametrize('wind_model', [None, wind.ConstantWind(0.0, 7.0), TURBULENT],
                         ids=['still', 'crosswind', 'turbulence'])
def test_k_bundles_with_a_zero_interval_each_land_where_one_does(config, wind_model):
    kwargs = {'heading': 0.4, 'release_altitude': 400.0, 'aircraft_start': (30.0, -20.0),
              'target': (100.0, 50.0), 'wind': wind_model}
    one = stick.run(config, DT, **kwargs)
    four = stick.run(config, DT, exit_intervals=(0.0, 0.0, 0.0), **kwargs)
    assert four.bundles == 4 and one.bundles == 1
    for k in range(4):
        assert _same_drop(four.drops, k, one.drops, 0)
    length, width, cx, cy = four.footprint
    assert (length, width) == (0.0, 0.0)
    assert (cx, cy) == tuple(float(v) for v in one.landing_points[:, 0])


@pytest.mark.parametrize('config', [table1.case(1), _two_stage(), table1.case(35)],
                         ids=['case1', 'two-stage', 'case35'])
def test_one_bundle_is_todays_drop_bit_for_bit(config):
    """K = 1 is spatial_batch's drop and the single-drop API's touchdown, as before sticks."""
    wind_model = wind.BoundaryLayerWind(-4.0, 6.0, 10.0, exponent=0.15)
    s = stick.run(config, DT, heading=2.0, release_altitude=350.0, aircraft_start=(5.0, 9.0),
                  target=(-80.0, 200.0), wind=wind_model)
    batch = spatial_batch.run([config], DT, headings=2.0, release_altitudes=350.0,
                              aircraft_starts=(5.0, 9.0), targets=(-80.0, 200.0),
                              winds=wind_model)
    assert _same_drop(s.drops, 0, batch, 0)
    assert s.drops.time_of_fall[0] == batch.time_of_fall[0] == batch.landing_time[0]
    sim = SpatialSimulator(config, heading=2.0, release_altitude=350.0,
                           aircraft_start=(5.0, 9.0), target=(-80.0, 200.0), wind=wind_model)
    sim.run(DT, stop_on=(EventKind.GROUND,), t_end=spatial_batch.DEFAULT_T_END)
    record = s.records()[0]
    assert (record['landing_x_m'], record['landing_y_m']) == sim.touchdown.point
    assert record['time_of_fall_s'] == sim.touchdown.time_of_fall
    assert record['miss_distance_m'] == sim.touchdown.miss_distance
    assert s.footprint == (0.0, 0.0) + sim.touchdown.point


@pytest.mark.parametrize('wind_model', STEADY_WINDS,
                         ids=['still', 'tail', 'head', 'cross', 'oblique', 'shear'])
def test_stick_length_is_ground_speed_times_intervals(wind_model):
    """Level flight in a steady wind: each bundle is the first one moved by V_g t_k."""
    config, k, interval = table1.case(1), 4, 1.5
    s = stick.run(config, DT, exit_intervals=(interval,) * (k - 1), heading=0.3,
                  release_altitude=457.2, wind=wind_model)
    _, velocity = stick.exit_points(config, [0.0], heading=0.3, wind=wind_model)
    ground_speed = math.hypot(velocity[0], velocity[1])
    estimate = ground_speed * interval * (k - 1)
    length, width, _, _ = s.footprint
    assert length == pytest.approx(estimate, rel=1e-9)
    assert abs(width) < 1e-9 * estimate
    points = s.landing_points
    for j in range(1, k):  # the same drop, moved along the ground track
        moved = points[:, 0] + np.array(velocity[:2]) * s.exit_times[j]
        assert np.allclose(points[:, j], moved, rtol=0.0, atol=1e-9)
        assert s.drops.time_of_fall[j] == pytest.approx(s.drops.time_of_fall[0], abs=1e-9)
    assert s.track == pytest.approx((velocity[0] / ground_speed, velocity[1] / ground_speed))


def test_in_turbulence_each_bundle_flies_the_gusts_of_its_own_time():
    """Bundle k is a drop released at t_k through the same gust history (not a shifted copy)."""
    config = table1.case(1)
    s = stick.run(config, DT, exit_intervals=(2.0, 2.0), wind=TURBULENT)
    points, times = s.exit_points, s.exit_times
    batch = spatial_batch.run([config], DT, release_altitudes=points[2][2],
                              aircraft_starts=points[2][:2], winds=TURBULENT,
                              release_times=times[2])
    assert _same_drop(s.drops, 2, batch, 0)
    first = spatial_batch.run([config], DT, release_altitudes=points[2][2],
                              aircraft_starts=points[2][:2], winds=TURBULENT)
    assert not np.array_equal(first.landing_point[:, 0], s.landing_points[:, 2])
    length, width, _, _ = s.footprint
    assert width > 0.1 and length > 0.0


def test_each_bundle_has_its_own_case_and_reefing_schedule_from_its_own_exit():
    staged = _two_stage()
    s = stick.run([table1.case(1), staged, table1.case(2)], DT, exit_intervals=(1.0, 2.5))
    assert np.isnan(s.drops.disreef_time[1, 0])  # one stage: no second cut
    assert s.drops.disreef_time[0, 1] == 1.0 and s.drops.disreef_time[1, 1] == 7.0
    alone = stick.run(staged, DT)
    assert s.drops.time_of_fall[1] == pytest.approx(alone.drops.time_of_fall[0], abs=1e-9)
    assert s.drops.peak_tension[1] == pytest.approx(alone.drops.peak_tension[0], rel=1e-9)
    assert s.drops.time_of_fall[2] != s.drops.time_of_fall[0]  # case 2 is another drop


def test_footprint_and_zone_in_the_track_frame():
    points = np.array([[0.0, 10.0, 30.0], [0.0, 4.0, -2.0]])
    track = (math.cos(math.pi / 2), math.sin(math.pi / 2))  # north: x is across (right +)
    length, width, cx, cy = stick.footprint(points, track)
    assert (length, width) == pytest.approx((6.0, 30.0))
    assert (cx, cy) == pytest.approx((15.0, 1.0))
    assert stick.in_zone(points, track, (15.0, 1.0), 6.0, 30.0)
    assert not stick.in_zone(points, track, (15.0, 1.0), 5.9, 30.0)
    assert not stick.in_zone(points, track, (15.0, 1.0), 6.0, 29.9)
    assert np.isnan(stick.footprint(np.array([[0.0, math.nan], [0.0, 1.0]]), (1.0, 0.0))[0])
    many = np.stack([points, points + 100.0], axis=2)  # (2, K, M)
    assert stick.in_zone(many, (np.zeros(2), np.ones(2)), (15.0, 1.0), 6.0, 30.0).tolist() \
        == [True, False]


@pytest.mark.parametrize('intervals, bundles, message', [
    ((-1.0,), None, 'exit_interval_s[0] = -1.0 s is out of range: accepted [0, 600] s'),
    ((1.0, math.nan), None, 'exit_interval_s[1] = nan s is out of range: accepted [0, 600] s'),
    (-0.5, 3, 'exit_interval_s = -0.5 s is out of range: accepted [0, 600] s'),
    ((1.0, 2.0), 4, 'exit_interval_s = [1.0, 2.0] s is out of range: accepted one interval or '
                    '3 (one per pair of the 4 bundles)'),
    (1.0, 0, 'bundles = 0 is out of range: accepted an integer in [1, 64]'),
    (1.0, 2.5, 'bundles = 2.5 is out of range: accepted an integer in [1, 64]'),
])
def test_bad_stick_is_one_line_naming_the_value(intervals, bundles, message):
    with pytest.raises(InvalidConfigError) as error:
        stick.check_intervals(intervals, bundles)
    assert str(error.value) == message


def test_one_interval_for_all_and_the_exit_times():
    assert stick.check_intervals(1.5, 4) == (1.5, 1.5, 1.5)
    assert stick.check_intervals([1.5], 4) == (1.5, 1.5, 1.5)
    assert stick.check_intervals((), None) == ()
    assert stick.exit_times((1.0, 0.5, 2.0)) == [0.0, 1.0, 1.5, 3.5]


def test_bundles_of_one_aircraft_share_its_speed():
    with pytest.raises(InvalidConfigError, match=r'^bundle 2 aircraft_speed = 33.528 m/s is '
                                                 r"out of range: accepted bundle 1's 67.056 m/s "
                                                 r'\(one aircraft flies the stick\)$'):
        stick.bundle_configs([table1.case(1), table1.case(30)], 2)
    with pytest.raises(InvalidConfigError, match='^bundle_cases = 3 configurations is out'):
        stick.bundle_configs([table1.case(1)] * 3, 2)


def test_the_green_light_of_a_stick_in_a_crosswind_lands_its_centre_on_the_target():
    """
    K = 4 two-stage bundles in a crosswind, flown by the single-drop API as sim_node flies.

    Each bundle is its own SpatialSimulator, carried from the aircraft's start and released at
    the step boundary of the green light (compute_stick_carp's release time) plus its exit
    time; the stick's centre lands within 5 m of the target (the release on the step grid
    moves it by up to V_g dt).
    """
    from para2body_ros.physics.spatial import SpatialSimulator

    config, dt, intervals = _two_stage(), 0.02, (1.0, 1.0, 1.0)
    crosswind = wind.ConstantWind(0.0, 6.0)
    target = (1500.0, 800.0)
    plan, _ = stick.compute_stick_carp(config, crosswind, altitude=457.2,
                                       exit_intervals=intervals, target=target,
                                       aircraft=(0.0, 0.0))
    # Start the aircraft on its ground track through the green-light point, 30.013 s before
    # it (off the step grid: each release comes up to a step late).
    vx, vy = plan.ground_velocity
    start = (plan.point[0] - 30.013 * vx, plan.point[1] - 30.013 * vy)
    sims = [SpatialSimulator(config, release_altitude=457.2, aircraft_start=start,
                             target=target, wind=crosswind, released=False) for _ in range(4)]
    exits = [30.013 + t for t in stick.exit_times(intervals)]
    while any(s.touchdown is None for s in sims):
        for s, t_exit in zip(sims, exits):
            if s.release_time is None and s.t + 0.5 * dt >= t_exit:
                s.release()  # its cutters disreef it from its own exit
            if s.touchdown is None:
                s.step(dt)
    points = np.array([s.touchdown.point for s in sims]).T
    track = stick.track_direction((vx, vy), 0.0)
    length, width, cx, cy = stick.footprint(points, track)
    assert math.dist((cx, cy), target) < 5.0
    assert length == pytest.approx(math.hypot(vx, vy) * 3.0, abs=2.0)
    assert [s.release_time for s in sims] == pytest.approx(exits, abs=dt)


def test_the_stick_simulator_is_the_batch_stick_and_one_bundle_the_single_drop():
    """The node's stepper of K bundles: exits on the step grid land as stick.run's bundles."""
    config, dt = _two_stage(), 0.01
    crosswind = wind.ConstantWind(1.5, 6.0)
    scene = {'heading': 0.2, 'release_altitude': 400.0, 'aircraft_start': (10.0, -30.0),
             'target': (800.0, 300.0), 'wind': crosswind}
    sim = stick.StickSimulator(config, exit_intervals=(1.0, 0.5, 2.0), **scene)
    for _ in range(150):  # carried 1.5 s, then the green light
        sim.step(dt)
    exits = sim.release()
    assert [(k, e.kind.value) for k, e in exits] == [(0, 'release'), (0, 'reefing_cut')]
    events = []
    while not sim.landed:
        events += sim.step(dt)
    released = [(k, round(e.t, 9)) for k, e in events if e.kind.value == 'release']
    assert released == [(1, 2.5), (2, 3.0), (3, 5.0)]
    # The batch stick from the aircraft's position at the green light, at the same step.
    start = sim.sims[0].aircraft_state(1.5)[0]
    batch = stick.run(config, dt, exit_intervals=(1.0, 0.5, 2.0), heading=0.2,
                      release_altitude=start[2], aircraft_start=start[:2], wind=crosswind,
                      target=scene['target'])
    points = np.array([t.point for t in sim.touchdowns()]).T
    assert np.allclose(points, batch.landing_points, rtol=0.0, atol=1e-6)
    length, width, cx, cy = sim.footprint()
    assert (length, width, cx, cy) == pytest.approx(batch.footprint, abs=1e-6)
    with pytest.raises(InvalidConfigError):
        stick.StickSimulator(config, exit_intervals=(-1.0,), **scene)
    one = stick.StickSimulator(config, **scene)
    alone = SpatialSimulator(config, released=False, **scene)
    for _ in range(150):
        one.step(dt)
        alone.step(dt)
    one.release()
    alone.release()
    while one.sims[0].touchdown is None:
        one.step(dt)
        alone.step(dt)
    assert one.sims[0].touchdown == alone.touchdown
