"""
Generated hostile messages on every subscribed topic of the nodes, over real DDS (issue 17).

``carp_release`` runs as its own process. A peer node plays the aircraft and sim_node: it arms
the controller with a real approach, then publishes seeded hostile messages on
``aircraft/pose``, ``aircraft/twist``, ``events`` and ``/clock`` (NaN, infinities, 1e12 m away,
1e300, a release altitude it could never plan, stamps below zero or with nanosec out of range,
stamps going back, JSON that is not an object, nested deep, too long or wrongly typed), and
``/clock`` going back. The node must drop each one (``/diagnostics`` counts them, topic by
topic), stay alive, answer its parameter services, and still release the cargo when the
aircraft then reaches the CARP. SIGTERM ends it at once, also in the middle of a long plan.
"""

import json
import random
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from helpers import topic_fuzz as fuzz
from helpers.env import executable, make_ros_env
from para2body_ros.physics import table1
from para2body_ros.physics.carp import compute_carp, ground_velocity
from para2body_ros.physics.wind import build_wind
from para2body_ros.recording import qos
import pytest
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Empty, String
import yaml

pytestmark = pytest.mark.system

SEED = 17_2026
PER_TOPIC = 60
"""Hostile messages per topic."""

START_TIMEOUT_S = 90.0
ALTITUDE = 150.0
TARGET = (40.0, -25.0)
WIND = (-5.0, 3.0)
NODE = '/carp_release'

# The peer publishes reliably and keeps every message, and paces itself (see _publish).
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)


class CarpReleaseProcess:
    """``carp_release`` in a subprocess with ``params``; its log in ``tmp_path``."""

    def __init__(self, tmp_path, params):
        self.params_path = tmp_path / 'carp_release.yaml'
        self.params_path.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
        self.log_path = tmp_path / 'carp_release.log'
        self._log = open(self.log_path, 'w')
        self.process = subprocess.Popen(
            [str(executable('carp_release')), '--ros-args', '--params-file',
             str(self.params_path)], stdout=self._log, stderr=subprocess.STDOUT,
            cwd=str(tmp_path),
            env=make_ros_env(PYTHONUNBUFFERED='1', RCUTILS_LOGGING_BUFFERED_STREAM='0'))

    def log(self):
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def stop(self, sig=signal.SIGTERM, timeout=15.0):
        """Send ``sig``; return (exit code, seconds to exit); kill it if it does not exit."""
        start = time.monotonic()
        if self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=10)
                self._log.close()
                return None, timeout
        self._log.close()
        return self.process.returncode, time.monotonic() - start


class AircraftPeer:
    """The test's node: the aircraft's poses and twist, sim_node's events, and /clock."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('aircraft_peer', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.pub = {'aircraft/pose': self.node.create_publisher(PoseStamped, 'aircraft/pose',
                                                                RELIABLE),
                    'aircraft/twist': self.node.create_publisher(TwistStamped,
                                                                 'aircraft/twist', RELIABLE),
                    'events': self.node.create_publisher(String, 'events', RELIABLE),
                    '/clock': self.node.create_publisher(Clock, '/clock', RELIABLE)}
        self.events, self.releases, self.diagnostics = [], [], []
        self.node.create_subscription(String, 'carp/events',
                                      lambda m: self.events.append(json.loads(m.data)), 1000)
        self.node.create_subscription(Empty, 'release', self.releases.append,
                                      qos.COMMAND.to_rclpy())
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append,
                                      100)
        self.get = self.node.create_client(GetParameters, f'{NODE}/get_parameters')
        self.set = self.node.create_client(SetParameters, f'{NODE}/set_parameters')

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.002)

    def spin_until(self, predicate, timeout, what, process=None):
        deadline = time.monotonic() + timeout
        while not predicate():
            if process is not None and process.process.poll() is not None:
                pytest.fail(f'carp_release exited while waiting for {what}:\n{process.log()}')
            if time.monotonic() > deadline:
                log = process.log() if process is not None else ''
                pytest.fail(f'{what} not within {timeout} s\n{log}')
            self.executor.spin_once(timeout_sec=0.005)

    def publish(self, topic, msg, pause=0.01):
        self.pub[topic].publish(msg)
        self.spin_for(pause)

    def clock(self, t_ns):
        self.publish('/clock', Clock(clock=fuzz.stamp(t_ns)))

    def pose(self, t_ns, x, y, z):
        msg = PoseStamped()
        msg.header.frame_id = 'map'
        msg.header.stamp = fuzz.stamp(t_ns)
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
        msg.pose.orientation.w = 1.0
        self.publish('aircraft/pose', msg)

    def twist(self, t_ns, velocity):
        msg = TwistStamped()
        msg.header.frame_id = 'map'
        msg.header.stamp = fuzz.stamp(t_ns)
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = velocity
        self.publish('aircraft/twist', msg)

    def inputs(self):
        """Return the last ``inputs`` status of carp_release (``{key: value}``), or None."""
        for array in reversed(self.diagnostics):
            values = fuzz.inputs_status(array, NODE)
            if values is not None:
                return values
        return None

    def get_parameter(self, name, timeout=20.0):
        assert self.get.wait_for_service(timeout_sec=timeout)
        future = self.get.call_async(GetParameters.Request(names=[name]))
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), f'get_parameters did not answer within {timeout} s'
        return future.result().values[0]

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _plan():
    config = table1.case(1)
    wind = build_wind(*WIND)
    # carp_release's default aircraft_track: the CARP and the aircraft's track it flies.
    plan = compute_carp(config, wind, altitude=ALTITUDE, target=TARGET, aircraft_track='ground')
    return plan, ground_velocity(config, wind, ALTITUDE, 0.0, 'ground')


@pytest.fixture
def carp_and_peer(tmp_path):
    params = {'release_altitude_m': ALTITUDE, 'target_x': TARGET[0], 'target_y': TARGET[1],
              'wind_east': WIND[0], 'wind_north': WIND[1]}
    process = CarpReleaseProcess(tmp_path, params)
    peer = AircraftPeer()
    try:
        peer.spin_until(lambda: all(pub.get_subscription_count() >= 1
                                    for pub in peer.pub.values()) and peer.inputs(),
                        START_TIMEOUT_S, 'carp_release subscribed and on /diagnostics', process)
        yield process, peer
    finally:
        peer.close()
        process.stop(signal.SIGKILL)


def test_hostile_messages_on_every_topic_are_dropped_counted_and_survived(carp_and_peer):
    process, peer = carp_and_peer
    plan, (vx, vy) = _plan()
    t = 10 * fuzz.NS
    peer.clock(t)
    # A real approach: 1000 s of flight from the CARP, armed (the clock stays put).
    start = (plan.point[0] - 1000.0 * vx, plan.point[1] - 1000.0 * vy, ALTITUDE)
    peer.twist(t, (vx, vy, 0.0))
    peer.pose(t, *start)
    peer.spin_until(lambda: any(e['event'] == 'armed' for e in peer.events), 30, 'armed',
                    process)
    rng = random.Random(SEED)
    sent = {'aircraft/pose': 0, 'aircraft/twist': 0, 'events': 0, '/clock': 0}
    makers = {'aircraft/pose': lambda: fuzz.bad_pose(rng, t, start),
              'aircraft/twist': lambda: fuzz.bad_twist(rng, t, (vx, vy, 0.0)),
              'events': lambda: fuzz.bad_event(rng),
              '/clock': lambda: fuzz.bad_clock(rng)}
    topics = [topic for topic in sent for _ in range(PER_TOPIC)]
    rng.shuffle(topics)
    for topic in topics:
        peer.publish(topic, makers[topic]())
        sent[topic] += 1
    # A pose whose stamp goes back, and the 1e300 release altitude of the issue.
    peer.pose(t - fuzz.NS, *start)
    peer.pose(t, start[0], start[1], 1e300)
    sent['aircraft/pose'] += 2

    def counted():
        values = peer.inputs()
        return values is not None and all(
            fuzz.count(values, topic, 'dropped') >= n for topic, n in sent.items())
    peer.spin_until(counted, 60, 'every hostile message counted as dropped', process)
    values = peer.inputs()
    for topic, n in sent.items():
        assert fuzz.count(values, topic, 'dropped') == n, (topic, values)
        assert fuzz.count(values, topic, 'failed') == 0, (topic, values)
    assert values['_message'].startswith(f'{sum(sent.values())} dropped'), values
    assert process.process.poll() is None, process.log()
    log = process.log()
    assert 'Traceback' not in log, log
    # Rate-limited: one warning per topic and reason a few seconds, not one per message.
    warnings = [line for line in log.splitlines() if 'dropped:' in line]
    assert 4 <= len(warnings) < sum(sent.values()) // 2, len(warnings)
    assert not [e for e in peer.events if e['event'] in ('failed', 'released', 'passed')]

    # /clock going back: taken (the source restarted), counted, the timing starts again.
    peer.clock(t - 5 * fuzz.NS)
    peer.clock(t)
    peer.spin_until(lambda: int(peer.inputs().get('clock_jumps_back', 0)) >= 1, 30,
                    'the jump back counted', process)

    # Still answering, and still releasing: the aircraft at the CARP now.
    assert peer.get_parameter('target_x').double_value == TARGET[0]
    t += fuzz.NS
    peer.clock(t)
    peer.twist(t, (vx, vy, 0.0))
    peer.pose(t, plan.point[0], plan.point[1], ALTITUDE)  # abeam the CARP: release now
    peer.spin_until(lambda: peer.releases and any(e['event'] == 'release_sent'
                                                  for e in peer.events),
                    30, 'the release command and its event', process)
    code, seconds = process.stop(signal.SIGTERM)
    assert code == 0 and seconds < 10.0, (code, seconds, process.log())


def test_sigterm_ends_carp_release_in_the_middle_of_a_long_plan(tmp_path):
    # From 600 m, a planning step of 0.1 ms is some 800,000 steps per drop (within the budget):
    # tens of seconds. The set request runs the plan; SIGTERM arrives during it.
    process = CarpReleaseProcess(tmp_path, {'release_altitude_m': 600.0})
    peer = AircraftPeer()
    try:
        peer.spin_until(lambda: 'CARP (start)' in process.log(), START_TIMEOUT_S, 'the plan',
                        process)
        assert peer.set.wait_for_service(timeout_sec=20)
        peer.set.call_async(SetParameters.Request(parameters=[
            Parameter('planning_step_s', value=1e-4).to_parameter_msg()]))
        peer.spin_for(2.0)
    finally:
        peer.close()
    assert process.process.poll() is None, process.log()
    code, seconds = process.stop(signal.SIGTERM)
    log = process.log()
    assert code == 0 and seconds < 10.0, (code, seconds, log)
    assert 'CARP (parameters)' not in log and 'Traceback' not in log, log


def test_a_plan_over_the_step_budget_is_refused_at_once(tmp_path):
    process = CarpReleaseProcess(tmp_path, {'release_altitude_m': 50_000.0,
                                            'planning_step_s': 1e-4})
    peer = AircraftPeer()
    try:
        peer.spin_until(lambda: 'no CARP: ' in process.log(), START_TIMEOUT_S,
                        'the refused plan', process)
        line, = [line for line in process.log().splitlines() if 'no CARP: ' in line]
        assert 'dt = 0.0001 s makes' in line and 'accepted at most 3e+06 steps per drop' in line
        assert peer.get_parameter('planning_step_s').double_value == 1e-4
        assert process.process.poll() is None
    finally:
        peer.close()
    code, seconds = process.stop(signal.SIGTERM)
    assert code == 0 and seconds < 10.0, (code, seconds, process.log())


# sim_node: its subscriptions (carp, /clock when it follows, the commands) and services.

SIM = '/sim_node'


class SimPeer(AircraftPeer):
    """The test's node against sim_node: a CARP publisher, /clock, commands and services."""

    def __init__(self):
        super().__init__()
        from geometry_msgs.msg import PointStamped
        from std_srvs.srv import SetBool, Trigger
        self.pub['carp'] = self.node.create_publisher(PointStamped, 'carp',
                                                      qos.LATCHED_STATE.to_rclpy())
        self.pub['release'] = self.node.create_publisher(Empty, 'release', RELIABLE)
        self.poses = []
        self.node.create_subscription(PoseStamped, 'cargo/pose', self.poses.append, 100)
        self.pause = self.node.create_client(SetBool, 'pause')
        self.reset = self.node.create_client(Trigger, 'reset')
        self.get = self.node.create_client(GetParameters, f'{SIM}/get_parameters')

    def inputs(self):
        for array in reversed(self.diagnostics):
            values = fuzz.inputs_status(array, SIM)
            if values is not None:
                return values
        return None

    def call(self, client, request, timeout=20.0):
        assert client.wait_for_service(timeout_sec=timeout)
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), 'no answer'
        return future.result()


@pytest.fixture
def sim_and_peer(tmp_path):
    from helpers.sim_node_harness import SimNodeProcess
    made = []

    def start(**params):
        process = SimNodeProcess(tmp_path, {'record': False, 'auto_release_time': -1.0,
                                            **params})
        peer = SimPeer()
        made.append((process, peer))
        peer.spin_until(lambda: peer.inputs() is not None and peer.pub['carp']
                        .get_subscription_count() >= 1, START_TIMEOUT_S,
                        'sim_node up, with its inputs on /diagnostics')
        return process, peer
    yield start
    for process, peer in made:
        peer.close()
        process.close()


def test_sim_node_drops_hostile_carp_points_and_keeps_running(sim_and_peer):
    from std_srvs.srv import SetBool
    process, peer = sim_and_peer()
    rng = random.Random(f'{SEED}-sim-carp')
    good = (12.0, -7.0, 150.0)
    for _ in range(PER_TOPIC):
        peer.publish('carp', fuzz.bad_point(rng, 0, good), pause=0.02)
    peer.spin_until(lambda: fuzz.count(peer.inputs(), 'carp', 'dropped') >= PER_TOPIC, 60,
                    'every hostile CARP counted')
    values = peer.inputs()
    assert fuzz.count(values, 'carp', 'dropped') == PER_TOPIC, values
    assert fuzz.count(values, 'carp', 'failed') == 0, values
    assert process.process.poll() is None, process.log()
    # Still answering and publishing.
    assert peer.call(peer.pause, SetBool.Request(data=True)).success
    count = len(peer.poses)
    assert peer.call(peer.pause, SetBool.Request(data=False)).success
    peer.spin_until(lambda: len(peer.poses) > count + 5, 30, 'cargo poses again')
    log = process.log()
    assert 'Traceback' not in log, log
    assert 4 <= len([line for line in log.splitlines() if 'dropped:' in line]) < PER_TOPIC


def test_a_following_sim_node_drops_clocks_below_zero_and_holds_when_it_goes_back(
        sim_and_peer):
    process, peer = sim_and_peer(clock_mode='follow', step_size_s=0.01)
    t = 5 * fuzz.NS
    peer.clock(t)
    process.wait_for_log('following /clock from t = 5.000 s', 30)
    rng = random.Random(f'{SEED}-sim-clock')
    for i in range(PER_TOPIC):
        peer.publish('/clock', fuzz.bad_clock(rng), pause=0.02)
        if i % 10 == 0:
            t += fuzz.NS // 10
            peer.clock(t)  # good ones between
    peer.spin_until(lambda: fuzz.count(peer.inputs(), '/clock', 'dropped') >= PER_TOPIC, 60,
                    'every hostile /clock counted')
    # Back, then on: the node holds, then follows again.
    peer.clock(t - 2 * fuzz.NS)
    t += fuzz.NS
    peer.clock(t)
    peer.spin_until(lambda: peer.poses and fuzz.stamp_ns_of(peer.poses[-1]) >= t - 0.1 * fuzz.NS,
                    30, 'the node caught up with /clock')
    assert process.process.poll() is None, process.log()
    assert fuzz.count(peer.inputs(), '/clock', 'failed') == 0
    assert 'Traceback' not in process.log()
