"""
``sim_node``'s parts, each on its own and in-process: publishing, files, scene, stepping.

Each part is built as the node builds it, on a real rclpy node (a private context) where it
needs one, without the others: the stepping drives a counting run, the scene a recording
packer, the publishing a collecting Foxglove server.
"""

import logging
import math
import os

from geometry_msgs.msg import PointStamped
from para2body_ros.physics import InvalidConfigError, table1
from para2body_ros.physics.landing_ellipse import LandingEllipse
from para2body_ros.physics.spatial import SpatialSimulator
from para2body_ros.ros import cdr, parameters, publishing, scene, session, stepping, watch
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

NS = 1_000_000_000


@pytest.fixture
def context():
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.shutdown(context=context)


class Served:
    """What a Foxglove server would be handed: ``(topic, bytes, time_ns)``."""

    def __init__(self):
        self.messages = []

    def write(self, key, data, time_ns):
        self.messages.append((key, data, time_ns))

    def write_all(self, keys, datas, time_ns):
        self.messages.extend((key, data, time_ns) for key, data in zip(keys, datas))


def packed_state(time_ns):
    """Return the CDR of every state topic of case 1 after 2 s (released at 1 s)."""
    sim = SpatialSimulator(table1.case(1), release_altitude=457.2, released=False)
    for k in range(2000):
        if k == 1000:
            sim.release()
        sim.step(0.001)
    packer = cdr.StatePacker(sim.config, 0.0, (0.0, 0.0, 0.0))
    packer.set_scene(target=(10.0, 0.0))
    y = sim.state.tolist()
    radius = math.sqrt(sim.canopy_at(sim.t)[0] / math.pi)
    packed, _ = packer.pack(time_ns, y, sim.tension, radius, (1.0, 2.0, 0.0), False,
                            sim.aircraft_state())
    return packed


def test_one_encoding_goes_to_dds_the_log_foxglove_and_the_hooks(context, tmp_path):
    """The bytes on the wire, in the run log and to Foxglove are one; the hooks decode them."""
    from mcap.reader import make_reader
    node = Node('parts', context=context)
    peer = Node('peer', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(peer)
    out = publishing.Publishing(node)
    wire = {}
    for topic, (msg_type, profile) in publishing.OUTPUTS.items():
        peer.create_subscription(msg_type, topic, lambda data, topic=topic: wire.setdefault(
            topic, data), profile, raw=True)
    log = session.RecordingSession(tmp_path, 'parts', out.topics(), node.get_logger())
    out.run_log = log
    out.foxglove = served = Served()
    hooked = []
    out.add_hook(lambda topic, msg, time_ns: hooked.append((topic, msg, time_ns)))
    raw = []
    out.add_hook(lambda topic, data, time_ns: raw.append((topic, data, time_ns)), raw=True)
    log.start(1, lambda name: {'run_name': name}, strict=True)
    try:
        state = packed_state(2 * NS)
        for k in range(200):  # until the peer has every topic (discovery takes a while)
            out.publish_state(2 * NS, state)
            out.publish_clock(2 * NS + k)
            out.publish('events', 2 * NS, msg=String(data='{"event": "x"}'))
            executor.spin_once(timeout_sec=0.05)
            if set(publishing.STATE_TOPICS) | {'/clock', 'events'} <= set(wire):
                break
        bag = log.bag_dir
        names = {topic: name for topic, (name, _, _) in out.topics().items()}
        assert log.close()
    finally:
        executor.shutdown()
        peer.destroy_node()
        node.destroy_node()
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        logged = [(channel.topic, message.data) for _, channel, message in
                  make_reader(f).iter_messages()]
    names = {name: topic for topic, name in names.items()}
    assert sorted((names[name], data) for name, data in logged) == sorted(
        (topic, data) for topic, data, _ in served.messages)
    for topic, data in zip(publishing.STATE_TOPICS, state):
        assert wire[topic] == data, topic
    assert wire['events'] in [data for topic, data, _ in served.messages if topic == 'events']
    # The hooks see what those bytes decode to, message by message.
    assert [(topic, time_ns) for topic, _, time_ns in hooked] == [
        (topic, time_ns) for topic, _, time_ns in served.messages]
    for (topic, msg, _), (_, data, _) in zip(hooked, served.messages):
        assert deserialize_message(data, type(msg)) == msg, topic
    assert {topic for topic, _, _ in hooked} == set(publishing.STATE_TOPICS) | {
        '/clock', 'events'}
    # A raw hook sees the bytes themselves (the events' too, published as a message object).
    assert raw == served.messages
    # A hook goes by equality (a bound method is a new object each time it is looked up).

    class Counter:
        calls = 0

        def hook(self, topic, msg, time_ns):
            self.calls += 1
    counter = Counter()
    out.add_hook(counter.hook)
    out._call_hooks('events', String(data='{}'), None, 0)
    out.remove_hook(counter.hook)
    out._call_hooks('events', String(data='{}'), None, 0)
    assert counter.calls == 1
    with pytest.raises(ValueError, match='is not a publish hook'):
        out.remove_hook(counter.hook)


def test_clock_once_per_time_and_none_for_a_follower(context):
    node = Node('parts', context=context)
    try:
        out = publishing.Publishing(node)
        seen = []
        out.add_hook(lambda topic, msg, time_ns: seen.append((topic, time_ns, msg.clock.sec)))
        assert out.latest_clock() is None
        for time_ns in (5 * NS, 5 * NS, 4 * NS, 6 * NS):
            out.publish_clock(time_ns)
        assert seen == [('/clock', 5 * NS, 5), ('/clock', 6 * NS, 6)]
        data, time_ns = out.latest_clock()
        assert time_ns == 6 * NS and data == cdr.clock(6, 0)
        follower = publishing.Publishing(node, own_clock=False)
        assert '/clock' not in follower.topics()
        follower.publish_clock(7 * NS)
        assert follower.latest_clock() is None
    finally:
        node.destroy_node()


def test_a_watched_file_is_taken_again_when_it_changes(tmp_path, caplog):
    path = tmp_path / 'value.txt'
    path.write_text('1')
    changes = []

    def read(name):
        if not name:
            return 0
        try:
            text = open(name, encoding='utf-8').read()
        except OSError:
            text = 'missing'
        if not text.isdigit():
            raise InvalidConfigError('value', text, '', 'digits')
        return int(text)

    logger = logging.getLogger('parts')
    watched = watch.WatchedFile('value file', 'value', 'the last good value stays', read,
                                logger, str(path), changes.append)
    assert watched.value == 1
    watched.check()
    assert changes == []  # unchanged on disk: not read again
    path.write_text('22')
    watched.check()
    assert watched.value == 22 and changes == [str(path)]
    with caplog.at_level(logging.ERROR, logger='parts'):
        path.write_text('x')
        watched.check()
        watched.check()  # the same refused file: said once
    assert watched.value == 22 and changes == [str(path)]
    assert [r.getMessage() for r in caplog.records] == [
        f"value file '{path}' changed and is refused, the last good value stays: "
        f"{InvalidConfigError('value', 'x', '', 'digits')}"]
    os.remove(path)
    watched.check()  # gone: refused, said once more
    assert watched.value == 22 and len(caplog.records) == 2
    assert watched.take('')  # the parameter set to '': none
    assert watched.value == 0
    assert not watched.take(str(path)) and watched.value == 0
    assert caplog.records[-1].getMessage().startswith('value refused, the last good value')


class Drawn:
    """A packer's ``set_scene``, recorded."""

    def __init__(self):
        self.scenes = []

    def set_scene(self, **scene):
        self.scenes.append(scene)


def test_the_ellipses_follow_the_carp_then_the_release():
    ellipse = LandingEllipse(sigma=1, east=5.0, north=-2.0, semi_major=30.0, semi_minor=10.0,
                             yaw=0.5, probability=0.39)
    drawn = scene.Scene([ellipse])
    first = Drawn()
    drawn.new_run(first, (100.0, 0.0))
    assert first.scenes[-1] == {'target': (100.0, 0.0), 'ellipses': ()}
    carp = PointStamped()
    carp.point.x, carp.point.y, carp.point.z = -80.0, 12.0, 150.0
    drawn.on_carp(carp)
    assert first.scenes[-1]['carp'] == (-80.0, 12.0, 150.0)
    assert first.scenes[-1]['ellipses'] == ((-75.0, 10.0, 30.0, 10.0, 0.5),)
    drawn.released((1.0, 1.0))
    drawn.landed((50.0, 3.0))
    assert first.scenes[-1]['ellipses'] == ((6.0, -1.0, 30.0, 10.0, 0.5),)
    assert first.scenes[-1]['landing'] == (50.0, 3.0)
    second = Drawn()
    drawn.new_run(second, (100.0, 0.0))  # the CARP stays, the landing and release do not
    assert second.scenes[-1] == {'target': (100.0, 0.0), 'carp': (-80.0, 12.0, 150.0),
                                 'ellipses': ((-75.0, 10.0, 30.0, 10.0, 0.5),)}
    drawn.set_ellipses(())
    assert second.scenes[-1]['ellipses'] == ()


class CountingRuns:
    """A run that counts its steps of 10 ms (what :class:`~.stepping.Stepping` asks of one)."""

    def __init__(self):
        self.number, self.failure, self.finished, self.stop_batch = 1, None, False, False
        self.dt, self.dt_ns = 0.01, 10_000_000
        self.steps = 0
        self.clocks = []
        self.sim = type('Sim', (), {'phase': type('Phase', (), {'value': 'carried'})})()

    @property
    def now_ns(self):
        return self.steps * self.dt_ns

    def advance(self, count, deadline_ns=None):
        self.stop_batch = False
        done = min(count, 7)  # at most 7 per call: a batch that ran out of wall time
        self.steps += done
        return done

    def publish_clock(self):
        self.clocks.append(self.now_ns)

    def start(self, reason, start_ns=None):
        raise AssertionError('not here')


class Stepped(Node):
    def __init__(self, context, **values):
        super().__init__('stepped', context=context)
        defaults = {spec.name: spec.default for spec in parameters.SETTINGS_PARAMS}
        self.settings = parameters.Settings(**{**defaults, **values})


class Reported:
    def __init__(self):
        self.count = 0

    def publish_once(self):
        self.count += 1


def test_a_step_call_runs_in_slices_and_answers_once_done(context):
    node = Stepped(context, start_paused=True, steps_per_trigger=30)
    runs = CountingRuns()
    steps = stepping.Stepping(node, runs)
    steps.diagnostics = Reported()
    try:
        steps.reschedule()
        assert steps.paused
        call = steps.on_step(None, Trigger.Response())
        slices = 0
        while True:
            try:
                call.send(None)
            except StopIteration as done:
                answer = done.value
                break
            steps.on_timer()
            slices += 1
        assert answer.success and answer.message.startswith('advanced 30 of 30 step(s)')
        assert runs.steps == 30 and slices == 4  # 7 + 7 + 7 + 7 + 2
        assert runs.clocks == [30 * runs.dt_ns]
        resumed = steps.on_pause(SetBool.Request(data=False), SetBool.Response())
        assert resumed.success and resumed.message.startswith('resumed')
        refused = steps.on_step(None, Trigger.Response())
        with pytest.raises(StopIteration) as done:
            refused.send(None)
        assert not done.value.value.success and 'running' in done.value.value.message
        paused = steps.on_pause(SetBool.Request(data=True), SetBool.Response())
        assert paused.success and runs.stop_batch and steps.diagnostics.count == 1
    finally:
        node.destroy_node()


def test_a_follower_steps_up_to_clock_and_holds_when_it_goes_back(context):
    node = Stepped(context, clock_mode='follow')
    runs = CountingRuns()
    steps = stepping.Stepping(node, runs)
    try:
        steps.reschedule()
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = 0, 95_000_000  # 9.5 steps: 9 of them
        steps.on_clock(msg)
        while runs.now_ns + runs.dt_ns <= 95_000_000 and runs.steps < 100:
            steps.on_timer()
        assert runs.now_ns == 90_000_000
        msg.clock.nanosec = 20_000_000  # back: nothing
        steps.on_clock(msg)
        steps.on_timer()
        assert runs.now_ns == 90_000_000
        msg.clock.sec = 1
        steps.on_clock(msg)
        while runs.now_ns + runs.dt_ns <= NS + 20_000_000 and runs.steps < 1000:
            steps.on_timer()
        assert runs.now_ns == NS + 20_000_000
    finally:
        node.destroy_node()
