"""
``sim_node`` in three dimensions, in moving air, over a drop zone (in-process, lockstep).

The node is driven through its parameter API and service callbacks (as in
``test_sim_node_inproc``); what it publishes is seen through its publish hook. Its landing is
compared with :class:`SpatialSimulator` run here with the same commands at the same steps.
"""

import dataclasses
import math

from helpers.inproc import node_factory, step
from nav_msgs.msg import Path
from para2body_ros.physics import table1
from para2body_ros.physics.spatial import SpatialSimulator
from para2body_ros.physics.wind import ConstantWind, ProfileWind
from para2body_ros.ros import cdr, conversions, session
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_srvs.srv import Trigger

DT = 0.01
ALTITUDE = 150.0
# On top of helpers.inproc.LOCKSTEP: 1 s of sim time per step call, 150 m up.
WIND_LOCKSTEP = {'step_size_s': DT, 'steps_per_trigger': 100, 'publish_rate_hz': 10.0,
                 'release_altitude_m': ALTITUDE}

# WGS-84 radii of curvature at 45 deg latitude (published values): meridian and prime vertical.
M_45 = 6367381.816
N_45 = 6388838.290


@pytest.fixture
def make_node(tmp_path):
    with node_factory(tmp_path / 'runs', WIND_LOCKSTEP) as make:
        yield make


def drop(node, seen):
    """Release and cut at once, then step to the ground; return the ``ground`` event."""
    assert node._runs.received('release', 'service')[0]
    assert node._runs.received('reefing_cut', 'service')[0]
    for _ in range(10_000):
        if seen.events('ground'):
            break
        assert step(node)[0]
    ground, = seen.events('ground')
    return ground


def spatial_drop(wind=None, track='air'):
    """Run the spatial model alone, released and cut at t = 0, stepped by DT to the ground."""
    sim = SpatialSimulator(table1.case(1), release_altitude=ALTITUDE, wind=wind, released=False,
                           aircraft_track=track)
    sim.release()
    sim.reefing_cut()
    while sim.landing is None:
        sim.step(DT)
    return sim


def test_a_crosswind_drop_lands_downwind_by_wind_times_time_of_fall(make_node):
    # aircraft_track air: the drifting aircraft, whose drop is the still-air one carried by the
    # wind (Galilean invariance below); the next test flies the node's default, ground.
    still_node, still_seen = make_node()
    still = drop(still_node, still_seen)
    node, seen = make_node(wind_north=5.0, aircraft_track='air')
    ground = drop(node, seen)
    # The node's landing is the spatial model's, to 1e-9.
    core = spatial_drop(ConstantWind(0.0, 5.0)).touchdown
    for key, expected in (('landing_x_m', core.point[0]), ('landing_y_m', core.point[1]),
                          ('time_of_fall_s', core.time_of_fall),
                          ('miss_distance_m', core.miss_distance),
                          ('landing_velocity_north_mps', core.velocity[1])):
        assert ground[key] == pytest.approx(expected, rel=1e-9, abs=1e-9), key
    # In a constant wind the ground track is the still-air one plus W t.
    assert still['landing_y_m'] == 0.0
    assert ground['landing_y_m'] == pytest.approx(5.0 * still['time_of_fall_s'], rel=1e-6)
    assert ground['landing_x_m'] == pytest.approx(still['landing_x_m'], abs=1e-6)
    assert ground['time_of_fall_s'] == pytest.approx(still['time_of_fall_s'], rel=1e-9)
    assert ground['miss_distance_m'] == pytest.approx(
        math.hypot(ground['landing_x_m'], ground['landing_y_m']), rel=1e-12)
    # The wind topic shows it at the cargo; /diagnostics and the summary carry the landing.
    assert all((w.vector.x, w.vector.y, w.vector.z) == (0.0, 5.0, 0.0) for w in seen.of('wind'))
    summary = node.summary()
    assert summary['landing_y_m'] == ground['landing_y_m']
    diagnostics = seen.of('/diagnostics')[-1]
    values = {kv.key: kv.value for kv in diagnostics.status[0].values}
    assert float(values['miss_distance_m']) == pytest.approx(ground['miss_distance_m'],
                                                             rel=1e-5)  # printed with %g


def test_the_default_ground_track_is_the_core_crabbing_into_the_wind(make_node):
    # The node's default aircraft_track (ground): its landing is the spatial model's crabbing
    # drop to 1e-9; the aircraft stays on its track (y = 0), its nose turned into the wind.
    node, seen = make_node(wind_north=5.0)
    assert node.settings.aircraft_track == 'ground'
    landed = drop(node, seen)
    core = spatial_drop(ConstantWind(0.0, 5.0), 'ground').touchdown
    for key, expected in (('landing_x_m', core.point[0]), ('landing_y_m', core.point[1]),
                          ('time_of_fall_s', core.time_of_fall)):
        assert landed[key] == pytest.approx(expected, rel=1e-9, abs=1e-9), key
    drifting = spatial_drop(ConstantWind(0.0, 5.0)).touchdown
    assert landed['landing_y_m'] < drifting.point[1] - 5.0  # released along the nose
    poses = seen.of('aircraft/pose')
    assert poses and all(p.pose.position.y == pytest.approx(0.0, abs=1e-9) for p in poses)
    q = poses[-1].pose.orientation
    yaw = 2.0 * math.atan2(q.z, q.w)
    assert yaw == pytest.approx(-math.asin(5.0 / table1.case(1).aircraft_speed), abs=1e-12)
    # A crosswind it cannot crab into is refused in one line; the run keeps its wind.
    result = node.set_parameters([Parameter('wind_north', value=80.0)])[0]
    assert not result.successful
    assert "aircraft_track = 'ground' cannot be flown" in result.reason, result.reason
    assert 'crosswind 80 m/s' in result.reason and '\n' not in result.reason
    assert node.get_parameter('wind_north').value == 5.0
    result = node.set_parameters([Parameter('aircraft_track', value='sideways')])[0]
    assert not result.successful and "one of 'ground', 'air'" in result.reason, result.reason


def test_the_target_is_latched_and_gives_the_miss_distance(make_node):
    node, seen = make_node(target_x=100.0, target_y=-20.0)
    assert node._runs.on_reset(None, Trigger.Response()).success  # a new run, seen by the hook
    target_qos = node._out.publishers['target'].qos_profile
    assert target_qos.durability is DurabilityPolicy.TRANSIENT_LOCAL
    target, = seen.of('target')
    assert (target.point.x, target.point.y, target.point.z) == (100.0, -20.0, 0.0)
    assert target.header.frame_id == 'map'
    ground = drop(node, seen)
    assert ground['miss_distance_m'] == pytest.approx(
        math.hypot(ground['landing_x_m'] - 100.0, ground['landing_y_m'] + 20.0), rel=1e-12)
    assert len(seen.of('target')) == 1  # once per run


def test_fixes_for_a_known_origin(make_node):
    node, seen = make_node(drop_zone_latitude=45.0, drop_zone_longitude=7.0,
                           drop_zone_elevation=300.0, aircraft_start_x=1000.0,
                           aircraft_start_y=2000.0, heading=math.pi / 2)
    assert node._runs.on_reset(None, Trigger.Response()).success  # a new run, seen by the hook
    fix, = seen.of('cargo/fix')
    assert fix.latitude == pytest.approx(45.0 + math.degrees(2000.0 / M_45), abs=1e-9)
    assert fix.longitude == pytest.approx(
        7.0 + math.degrees(1000.0 / (N_45 * math.cos(math.radians(45.0)))), abs=1e-9)
    assert fix.altitude == pytest.approx(300.0 + ALTITUDE, abs=1e-9)
    aircraft, = seen.of('aircraft/fix')
    assert (aircraft.latitude, aircraft.longitude) == (fix.latitude, fix.longitude)
    # Heading north: the aircraft's pose and twist point north.
    assert step(node)[0]
    twist = seen.of('aircraft/twist')[-1].twist.linear
    assert twist.x == pytest.approx(0.0, abs=1e-9)
    assert twist.y == pytest.approx(table1.case(1).aircraft_speed, rel=1e-12)
    assert seen.of('aircraft/pose')[-1].pose.position.y > 2000.0


def test_the_spatial_messages_pack_as_rclpy_serialises_them():
    sim = SpatialSimulator(table1.case(1), release_altitude=ALTITUDE, heading=0.7,
                           wind=ConstantWind(3.0, -2.0), released=True)
    for _ in range(300):
        sim.step(DT)
    messages = conversions.SpatialMessages(sim.config, 0.7, (-33.9, 151.2, 40.0))
    messages.fill(1_234_567_890, sim.sample(), False, sim.aircraft_state())
    target = conversions.point_stamped(5, 1.5, -2.5)
    for msg, data in ((messages.cargo_fix, cdr.nav_sat_fix(messages.cargo_fix)),
                      (messages.wind, cdr.vector3_stamped(messages.wind)),
                      (target, cdr.point_stamped(target)),
                      (messages.aircraft_twist, cdr.twist_stamped(messages.aircraft_twist)),
                      (messages.cargo_pose, cdr.pose_stamped(messages.cargo_pose))):
        assert deserialize_message(data, type(msg)) == msg
        assert len(data) == len(serialize_message(msg))
    # The orientation takes the body z axis onto the line (cargo to parachute).
    q = messages.cargo_pose.pose.orientation
    s = sim.sample()
    line = [(p - c) / s.distance for p, c in zip(s.position_p, s.position_c)]
    z_axis = (2.0 * (q.x * q.z + q.w * q.y), 2.0 * (q.y * q.z - q.w * q.x),
              1.0 - 2.0 * (q.x * q.x + q.y * q.y))
    assert z_axis == pytest.approx(line, abs=1e-12)


def test_a_wind_change_takes_effect_at_the_next_step(make_node):
    node, seen = make_node()
    assert node._runs.received('release', 'service')[0]
    assert node._runs.received('reefing_cut', 'service')[0]
    assert step(node)[0]
    t_change = node.simulator.t
    result, = node.set_parameters([Parameter('wind_east', value=8.0)])
    assert result.successful, result.reason
    event, = seen.events('wind')
    assert event['run_time'] == t_change and event['changes'] == {'wind_east': 8.0}
    assert node.run == 1  # no new run
    assert step(node)[0]
    wind = seen.of('wind')[-1].vector
    assert (wind.x, wind.y) == (8.0, 0.0)
    # The same as the model alone with the same change at the same step.
    sim = SpatialSimulator(table1.case(1), release_altitude=ALTITUDE, released=False)
    sim.release()
    sim.reefing_cut()
    for _ in range(100):
        sim.step(DT)
    sim.set_wind(ConstantWind(8.0, 0.0))
    for _ in range(100):
        sim.step(DT)
    assert list(node.simulator.state) == pytest.approx(list(sim.state), rel=1e-12, abs=1e-12)


def test_a_bad_wind_file_is_refused_and_the_sim_keeps_its_wind(make_node, tmp_path):
    good = tmp_path / 'profile.csv'
    good.write_text('altitude_m,east_mps,north_mps\n0,1,0\n500,4,2\n')
    node, seen = make_node(wind_profile_file=str(good))
    assert node.wind.velocity(250.0, 0.0) == pytest.approx((2.5, 1.0, 0.0))
    wind = node.wind
    bad = tmp_path / 'unsorted.csv'
    bad.write_text('altitude_m,east_mps,north_mps\n0,1,0\n500,4,2\n300,1,1\n')
    result, = node.set_parameters([Parameter('wind_profile_file', value=str(bad))])
    assert not result.successful
    assert str(bad) in result.reason and 'line 4' in result.reason, result.reason
    assert '\n' not in result.reason
    assert node.wind is wind and node.simulator.wind is wind
    assert node.get_parameter('wind_profile_file').value == str(good)
    # The file in use changed on disk and no longer parses: the next wind set is refused.
    good.write_text('altitude_m,east_mps,north_mps\n0,1,0\n100,x,2\n')
    result, = node.set_parameters([Parameter('wind_east', value=3.0)])
    assert not result.successful
    assert str(good) in result.reason and 'line 3' in result.reason, result.reason
    assert node.wind is wind and node.simulator.wind is wind
    assert seen.events('wind') == []


@pytest.mark.parametrize('name, value, words', [
    ('drop_zone_latitude', 91.0, ('drop_zone_latitude = 91.0 deg', 'accepted [-90, 90] deg')),
    ('drop_zone_longitude', -180.5, ('accepted [-180, 180] deg',)),
    ('turbulence', 'gusty', ("one of 'none', 'light', 'moderate', 'severe'",)),
])
def test_bad_drop_zone_and_turbulence_values_are_refused_with_the_range(
        make_node, name, value, words):
    node, seen = make_node()
    result, = node.set_parameters([Parameter(name, value=value)])
    assert not result.successful
    for word in words:
        assert word in result.reason, result.reason
    assert node.run == 1 and seen.events('wind') == []


def test_turbulence_changes_at_run_time_and_is_seeded(make_node):
    node, seen = make_node()
    assert node._runs.received('release', 'service')[0]
    result = node.set_parameters_atomically([Parameter('turbulence', value='moderate'),
                                             Parameter('turbulence_seed', value=7)])
    assert result.successful, result.reason
    event, = seen.events('wind')
    assert event['changes'] == {'turbulence': 'moderate', 'turbulence_seed': 7}
    assert step(node)[0]
    gust = seen.of('wind')[-1].vector
    assert math.hypot(gust.x, gust.y, gust.z) > 0.0


def test_the_config_record_has_the_drop_zone_and_wind_keys(make_node):
    node, _ = make_node(heading=0.5, wind_north=4.0, turbulence='light', atmosphere='isa',
                        drop_zone_latitude=-12.5)
    record = session.config_metadata(node.config, dataclasses.asdict(node.settings), 'r')
    expected = {'heading': '0.5', 'target_x': '0.0', 'target_y': '0.0',
                'aircraft_start_x': '0.0', 'aircraft_start_y': '0.0',
                'drop_zone_latitude': '-12.5', 'drop_zone_longitude': '0.0',
                'drop_zone_elevation': '0.0', 'wind_east': '0.0', 'wind_north': '4.0',
                'wind_profile_file': '', 'wind_reference_height': '10.0',
                'wind_shear_exponent': '0.0', 'turbulence': 'light', 'turbulence_seed': '0',
                'atmosphere': 'isa', 'aircraft_track': 'ground'}
    assert {key: record[key] for key in expected} == expected
    # The isa atmosphere: the density at the cargo falls with altitude.
    assert node.simulator.density_at(1000.0) == pytest.approx(1.1117, abs=1e-4)


def test_the_state_packer_packs_what_the_messages_serialise_to():
    """The node's direct CDR of every state topic equals rclpy's of the filled messages."""
    profile = ProfileWind([(0.0, 2.0, -1.0), (100.0, 6.0, 1.5), (200.0, 9.0, 4.0)])
    sim = SpatialSimulator(table1.case(1), release_altitude=ALTITUDE, heading=2.1,
                           aircraft_start=(40.0, -30.0), wind=profile, released=False)
    origin = (-33.9, 151.2, 40.0)
    messages = conversions.SpatialMessages(sim.config, 2.1, origin)
    packer = cdr.StatePacker(sim.config, 2.1, origin)
    checked = set()
    k = 0
    while sim.landing is None or k % 7:
        k += 1
        sim.step(DT)
        if k == 30:
            sim.release()
        if k == 60:
            sim.reefing_cut()
        if k % 7 and k not in (29, 30, 31, 32):
            continue
        time_ns = 3 * 10**9 + k * 10_000_000 + 17
        sample, aircraft = sim.sample(), sim.aircraft_state()
        carried = sim.release_time is None
        messages.fill(time_ns, sample, carried, aircraft)
        packed, rotation = packer.pack(
            time_ns, sim.state.tolist(), sim.tension, sample.canopy_radius,
            sim.wind.velocity(sample.position_c[2], sim.t), carried, aircraft)
        expected = (messages.cargo_pose, messages.parachute_pose, messages.cargo_twist,
                    messages.parachute_twist, messages.tension, messages.wrench,
                    messages.aircraft_pose, messages.aircraft_twist, messages.wind,
                    messages.cargo_fix, messages.parachute_fix, messages.aircraft_fix,
                    messages.markers)
        assert len(packed) == len(expected) == len(cdr.StatePacker.TOPICS)
        for topic, data, msg in zip(cdr.StatePacker.TOPICS, packed, expected):
            # (against rclpy's own round trip: the marker colours are float32 on the wire)
            assert deserialize_message(data, type(msg)) == deserialize_message(
                serialize_message(msg), type(msg)), (topic, k)
            if topic == 'markers' or topic.endswith('/fix'):
                # (the padding bytes are not defined: rclpy leaves what was in memory)
                assert len(data) == len(serialize_message(msg))
            else:
                assert data == serialize_message(msg), (topic, k)
        q = messages.cargo_pose.pose.orientation
        assert rotation == (q.x, q.y, q.z, q.w)
        checked.add((sample.phase, len(messages.markers.markers)))
    # Carried (aircraft shown), the first array after release (aircraft deleted), released,
    # and landed: every marker layout and every phase.
    assert {phase.value for phase, _ in checked} >= {
        'carried', 'reefed', 'inflating', 'open', 'landed'}, checked
    assert {count for _, count in checked} == {3, 4}
    assert len(packer._markers._layouts) == 3


def test_the_path_packer_packs_what_the_path_serialises_to():
    """``cargo/path`` packed pose by pose equals rclpy's CDR of the Path, also once full."""
    packer = cdr.PathPacker(maxlen=5)
    poses = []
    for k in range(9):
        time_ns = 10**9 * k + 123
        path = conversions.path(time_ns, poses[-5:])
        data = packer.pack(time_ns)
        # (the padding bytes are not defined: rclpy leaves what was in memory)
        assert deserialize_message(data, Path) == path
        assert len(data) == len(serialize_message(path))
        position = (1.5 * k, -2.0 * k, 300.0 - k)
        quaternion = conversions.line_quaternion(0.1 * k, 0.2, 1.0, (0.0, 0.0, 1.0))
        poses.append(conversions.spatial_pose(time_ns, position, quaternion))
        packer.append(time_ns, position, quaternion)
        assert len(packer) == min(k + 1, 5)


def test_a_crosswind_the_ground_track_cannot_hold_is_refused_at_start_up(make_node):
    from para2body_ros.ros.parameters import ParameterConfigError
    with pytest.raises(ParameterConfigError) as error:
        make_node(wind_north=-70.0, heading=0.0)
    message = str(error.value)
    assert "aircraft_track = 'ground' cannot be flown in the mean wind (0, -70) m/s" in message
    assert 'accepted |crosswind| < the horizontal airspeed 67.056 m/s' in message
    assert '\n' not in message
    node, _ = make_node(wind_north=-70.0, aircraft_track='air')  # it drifts
    assert node.settings.aircraft_track == 'air'
