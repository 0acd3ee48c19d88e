"""``carp_release``'s parameters: start-up refusals in one line, and plans that follow a change."""

import json

from geometry_msgs.msg import PoseStamped, TwistStamped
from para2body_ros.physics import table1
from para2body_ros.physics.carp import compute_carp
from para2body_ros.physics.geodesy import LocalTangentPlane
from para2body_ros.physics.wind import build_wind
from para2body_ros.recording import qos
from para2body_ros.ros import conversions, parameters
from para2body_ros.ros.carp_release import CarpRelease, SHARED_NAMES, SPECS
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Empty, String

TIMEOUT_S = 60


def test_shared_parameters_are_sim_nodes():
    for name in SHARED_NAMES:
        assert SPECS[name] is parameters.SPECS[name]
    for spec in parameters.PHYSICS_PARAMS:
        assert SPECS[spec.name] is spec


@pytest.mark.parametrize('args, words', [
    (['-p', 'bogus:=1.0'], 'unknown parameter bogus: carp_release has no such parameter'),
    (['-p', 'heading:=10.0'], 'heading = 10.0 rad is out of range: accepted [-6.28319, '
                              '6.28319]'),
    (['-p', 'target_x:=abc'], "target_x = 'abc' m has the wrong type: expected double"),
    (['-p', 'release_speed:=100.0'], 'release_speed = 100.0 m/s is out of range'),
    (['-p', 'wind_profile_file:=missing.csv'], 'wind profile missing.csv'),
    (['-p', 'reefing_cut_delay:=-1.0'], 'reefing_cut_delay = -1.0 s is out of range'),
])
def test_bad_start_up_values_are_one_line(run_main, args, words):
    # In this process: the refusal comes from main() (test_help_and_stray_arguments and
    # test_carp_release_hil.py start the executable for real).
    result = run_main(['carp_release', '--ros-args', *args])
    assert result.returncode == 2, str(result)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('carp_release: error: '), result.stderr
    assert words in lines[0], lines[0]


def test_help_and_stray_arguments(run_exe):
    result = run_exe(['carp_release', '--help'], timeout=TIMEOUT_S)
    assert result.returncode == 0 and 'carp/events' in result.stdout, str(result)
    result = run_exe(['carp_release', '--bogus'], timeout=TIMEOUT_S)
    assert result.returncode == 2 and 'unrecognized arguments: --bogus' in result.stderr


@pytest.fixture
def node():
    context = Context()
    rclpy.init(context=context)
    made = []

    def make(**overrides):
        node = CarpRelease(context=context, parameter_overrides=[
            Parameter(name, value=value) for name, value in overrides.items()])
        made.append(node)
        return node
    yield make, context
    for node in made:
        node.destroy_node()
    rclpy.try_shutdown(context=context)


def test_plans_the_library_carp_and_replans_on_a_change(node):
    make, context = node
    carp = make(case=26, release_altitude_m=350.0, heading=0.5, wind_east=3.0, target_x=120.0,
                target_y=-40.0, reefing_cut_delay=1.0)
    assert carp.get_parameter('use_sim_time').value is True
    # carp_release plans for its aircraft_track, ground by default (as sim_node flies it).
    expected = compute_carp(table1.case(26), build_wind(3.0, 0.0), altitude=350.0, heading=0.5,
                            target=(120.0, -40.0), cut_delay=1.0, aircraft_track='ground')
    assert carp.plan.point == pytest.approx(expected.point, abs=1e-9)
    assert carp.state == 'planned'
    seen = []
    listener = rclpy.create_node('listener', context=context)
    listener.create_subscription(String, 'carp/events',
                                 lambda msg: seen.append(json.loads(msg.data)), 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(carp)
    executor.add_node(listener)
    for _ in range(500):
        if carp.count_subscribers('carp/events') >= 1:
            break
        executor.spin_once(timeout_sec=0.01)
    result = carp.set_parameters([Parameter('wind_north', value=-2.0)])[0]
    assert result.successful, result.reason
    expected = compute_carp(table1.case(26), build_wind(3.0, -2.0), altitude=350.0,
                            heading=0.5, target=(120.0, -40.0), cut_delay=1.0,
                            aircraft_track='ground')
    assert carp.plan.point == pytest.approx(expected.point, abs=1e-9)
    drifting = compute_carp(table1.case(26), build_wind(3.0, -2.0), altitude=350.0,
                            heading=0.5, target=(120.0, -40.0), cut_delay=1.0)
    assert carp.set_parameters([Parameter('aircraft_track', value='air')])[0].successful
    assert carp.plan.point == pytest.approx(drifting.point, abs=1e-9)
    assert carp.set_parameters([Parameter('aircraft_track', value='ground')])[0].successful
    assert carp.plan.point == pytest.approx(expected.point, abs=1e-9)
    # A crosswind the ground track cannot be held in, or an unknown track: one line, no change.
    for name, value, words in (('wind_north', -90.0, "aircraft_track = 'ground' cannot be "
                                                     'flown in the mean wind (3, -90) m/s'),
                               ('aircraft_track', 'crab', "one of 'ground', 'air'")):
        result = carp.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and words in result.reason, result.reason
        assert '\n' not in result.reason
    assert carp.plan.point == pytest.approx(expected.point, abs=1e-9)
    # A refused value leaves the plan as it was.
    result = carp.set_parameters([Parameter('heading', value=9.0)])[0]
    assert not result.successful, result
    assert 'heading' in result.reason and 'out of range' in result.reason, result.reason
    result = carp.set_parameters([Parameter('wind_profile_file', value='nope.csv')])[0]
    assert not result.successful and 'nope.csv' in result.reason
    assert carp.plan.point == pytest.approx(expected.point, abs=1e-9)
    assert carp.get_parameter('heading').value == 0.5
    for _ in range(50):
        executor.spin_once(timeout_sec=0.02)
    planned = [e for e in seen if e['event'] == 'planned']
    assert planned and planned[-1]['why'] == 'parameters'
    assert planned[-1]['carp_x_m'] == pytest.approx(expected.point[0], abs=1e-9)
    executor.shutdown()
    listener.destroy_node()


def test_a_new_run_of_sim_node_rearms(node):
    make, context = node
    carp = make(wind_east=2.0)
    peer = rclpy.create_node('sim_events', context=context)
    events = peer.create_publisher(String, 'events', 100)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(carp)
    executor.add_node(peer)

    def spin_until(predicate):
        for _ in range(500):
            if predicate():
                return True
            executor.spin_once(timeout_sec=0.01)
        return predicate()
    assert spin_until(lambda: events.get_subscription_count() >= 1)
    first = carp.plan
    events.publish(String(data=json.dumps({'event': 'run', 'run': 1, 't': 0.0})))
    assert spin_until(lambda: carp._run == 1)
    assert carp.plan is first and carp.state == 'planned'  # nothing to do yet
    carp.state = 'released'  # as after a release in run 1
    events.publish(String(data=json.dumps({'event': 'run', 'run': 2, 't': 30.0})))
    assert spin_until(lambda: carp._run == 2)
    assert carp.state == 'planned' and carp.plan is not first
    assert carp.plan.point == pytest.approx(first.point, abs=1e-9)
    events.publish(String(data='not json'))  # ignored
    executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    peer.destroy_node()


def test_a_release_by_someone_else_stands_it_down(node):
    make, context = node
    carp = make()
    peer = rclpy.create_node('sim_events', context=context)
    events = peer.create_publisher(String, 'events', 100)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(carp)
    executor.add_node(peer)
    for _ in range(500):
        if events.get_subscription_count() >= 1:
            break
        executor.spin_once(timeout_sec=0.01)
    events.publish(String(data=json.dumps({'event': 'release', 'run': 1, 't': 1.0,
                                           'source': 'auto'})))
    for _ in range(200):
        if carp.state != 'planned':
            break
        executor.spin_once(timeout_sec=0.01)
    assert carp.state == 'released' and carp.sent_ns is None
    executor.shutdown()
    peer.destroy_node()


def test_replans_for_a_descending_track_and_releases_on_sim_time(node):
    # The test is sim_node here: it publishes /clock, aircraft/twist and aircraft/pose for an
    # aircraft descending at 2 m/s toward the CARP planned at 300 m, from 330 m; carp_release
    # plans again at the altitude the aircraft will have when abeam the CARP (about 314 m),
    # then releases when the sim clock gets there.
    make, context = node
    carp = make(release_altitude_m=300.0, wind_east=4.0, target_x=500.0, target_y=0.0)
    peer = rclpy.create_node('fake_sim', context=context)
    clock = peer.create_publisher(Clock, '/clock', qos.CLOCK.to_rclpy())
    pose_pub = peer.create_publisher(PoseStamped, 'aircraft/pose', 10)
    twist_pub = peer.create_publisher(TwistStamped, 'aircraft/twist', 10)
    releases, seen = [], []
    peer.create_subscription(Empty, 'release', releases.append, 10)
    peer.create_subscription(String, 'carp/events', lambda m: seen.append(json.loads(m.data)),
                             100)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(carp)
    executor.add_node(peer)
    for _ in range(500):
        if (pose_pub.get_subscription_count() and twist_pub.get_subscription_count()
                and carp.count_subscribers('carp/events')):
            break
        executor.spin_once(timeout_sec=0.01)
    first = carp.plan.point
    speed, sink, lead = 71.0, 2.0, 8.0  # ground speed east, m/s; sink rate; s to the CARP
    start = (first[0] - speed * lead, first[1])
    t = 0.0
    while t < lead + 1.0 and not releases:
        ns = round(t * 1e9)
        clock.publish(conversions.clock(ns))
        executor.spin_once(timeout_sec=0.0)
        if round(t * 1000) % 20 == 0:  # poses at 50 Hz of sim time, as sim_node
            twist = TwistStamped()
            conversions.set_stamp(twist.header, ns)
            twist.twist.linear.x, twist.twist.linear.z = speed, -sink
            twist_pub.publish(twist)
            pose = PoseStamped()
            conversions.set_stamp(pose.header, ns)
            p = pose.pose.position
            p.x, p.y, p.z = start[0] + speed * t, start[1], 330.0 - sink * t
            pose_pub.publish(pose)
        for _ in range(3):
            executor.spin_once(timeout_sec=0.0)
        t = round(t + 0.001, 3)
    assert releases, seen
    replans = [e for e in seen if e['event'] == 'planned' and e['why'] == 'altitude']
    assert replans, seen
    sent = next(e for e in seen if e['event'] == 'release_sent')
    assert sent['t'] == pytest.approx(sent['crossing_t'], abs=0.01)
    # Planned for the altitude at which the aircraft reached its CARP (1 m: replan_altitude_m).
    altitude_at_release = 330.0 - sink * sent['t']
    assert replans[-1]['release_altitude_m'] == pytest.approx(altitude_at_release, abs=1.0)
    assert abs(altitude_at_release - 300.0) > 10.0
    expected = compute_carp(table1.case(1), build_wind(4.0, 0.0),
                            altitude=replans[-1]['release_altitude_m'], target=(500.0, 0.0))
    assert carp.plan.point == pytest.approx(expected.point, abs=1e-9)
    assert start[0] + speed * sent['t'] == pytest.approx(expected.point[0], abs=speed * 0.01)
    assert carp.state == 'released'
    executor.shutdown()
    peer.destroy_node()


def test_the_node_tangent_plane_is_the_physics_one():
    # sim_node's fixes (ros.conversions, ros.cdr) and carp_release's CARP fix use one tangent
    # plane, so a map point gets the same latitude and longitude from both nodes.
    assert conversions.LocalTangentPlane is LocalTangentPlane
    for origin in ((47.3, 8.5, 400.0), (-33.9, 151.2, 0.0), (0.0, 179.99, 10.0)):
        for point in ((0.0, 0.0, 0.0), (1234.5, -987.6, 300.0), (-5000.0, 4000.0, -2.0)):
            assert conversions.geodetic(origin, point) == LocalTangentPlane(origin).geodetic(
                *point)
