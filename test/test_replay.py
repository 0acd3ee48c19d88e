"""
``replay`` as a user runs it (a subprocess), into rclpy subscribers over real DDS.

The logs are recorded by ``sim_node`` (see ``run_log_samples``) or written by ``rosbags`` (a
third-party ROS 2 MCAP). Replay publishes the recorded CDR bytes unchanged, so
the bytes received are compared with the bytes recorded, and decoded field values too.
"""

import signal
import subprocess
import threading
import time

from helpers.env import make_ros_env, PACKAGE_LIB
from helpers.run_log_samples import record_node_run
from mcap.reader import make_reader
from para2body_ros.recording import QosProfile as RecordedQos
from para2body_ros.recording.reader import RunLog
from para2body_ros.ros.replay import (
    build_parser,
    combine_offers,
    leave_out_commands,
    message_class,
    select_topics,
)
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

NS = 1_000_000_000
TIMEOUT_S = 60.0


@pytest.fixture(scope='module')
def short_log(tmp_path_factory):
    """sim_node's log of 3 s of sim time of case 1 (release and cut at 0.5 s), /clock at 100 Hz."""
    rec = record_node_run(tmp_path_factory.mktemp('runs'), t_end=3.0, auto_release_time=0.5,
                          clock_rate_hz=100.0)
    return rec.bag_dir


def same_payloads(got, want):
    """
    Return whether received CDR payloads are the recorded ones, in order.

    The middleware pads a sample to a multiple of 4 bytes on the wire, so a received payload
    may carry up to 3 bytes beyond the recorded ones; everything recorded must be identical.
    """
    return len(got) == len(want) and all(
        g[:len(w)] == w and 0 <= len(g) - len(w) < 4 for g, w in zip(got, want))


def read_log(path):
    """Return ``{topic: [(log_time_ns, data)]}`` and ``{topic: type}`` of an MCAP file."""
    messages, types = {}, {}
    with open(path, 'rb') as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            messages.setdefault(channel.topic, []).append((message.log_time, message.data))
            types[channel.topic] = schema.name
    return messages, types


class Listener:
    """An rclpy node in a private context subscribing raw to topics, spun in a thread."""

    def __init__(self, types):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('replay_listener', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received = {}
        self.arrivals = {}
        self.lock = threading.Lock()
        for topic, type_name in types.items():
            self.subscribe(topic, type_name)
        self._stop = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def subscribe(self, topic, type_name, *, latched=False, key=None):
        key = key or topic
        if topic == '/clock':
            qos = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                             reliability=ReliabilityPolicy.BEST_EFFORT)
        else:
            qos = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                             else DurabilityPolicy.VOLATILE)

        def callback(data, key=key):
            with self.lock:
                self.received.setdefault(key, []).append(bytes(data))
                self.arrivals.setdefault(key, []).append(time.monotonic())

        self.node.create_subscription(message_class(type_name), topic, callback, qos, raw=True)

    def _spin(self):
        while not self._stop:
            self.executor.spin_once(timeout_sec=0.05)

    def get(self, key):
        with self.lock:
            return list(self.received.get(key, ()))

    def wait_for(self, predicate, timeout=TIMEOUT_S):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if predicate(self.received):
                    return True
            time.sleep(0.02)
        return False

    def close(self):
        self._stop = True
        self.thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def listener_factory():
    made = []

    def make(types):
        listener = Listener(types)
        made.append(listener)
        return listener
    yield make
    for listener in made:
        listener.close()


def start_replay(*args):
    cmd = [str(PACKAGE_LIB / 'replay'), *[str(a) for a in args]]
    return subprocess.Popen(cmd, env=make_ros_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def finish(process, timeout=TIMEOUT_S):
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
        pytest.fail(f'replay did not finish in {timeout} s\n{out}\n{err}')
    return process.returncode, out, err


def test_replay_reproduces_messages_clock_and_latches(short_log, listener_factory):
    recorded, types = read_log(next(short_log.glob('*.mcap')))
    listener = listener_factory(types)
    start = time.monotonic()
    process = start_replay(short_log, '--rate', '2', '--wait-for-subscribers', '30')
    # Once playback is past the release (0.5 s of sim time), a late subscriber to the
    # transient-local phase topic gets the latest phase at once.
    past_release = sum(1 for t, _ in recorded['/cargo/pose'] if t <= 1.2 * NS)
    assert listener.wait_for(lambda r: len(r.get('/cargo/pose', ())) >= past_release)
    listener.subscribe('/phase', types['/phase'], latched=True, key='late /phase')
    code, out, err = finish(process)
    elapsed = time.monotonic() - start
    assert code == 0, f'{out}\n{err}'
    assert listener.wait_for(lambda r: all(
        len(r.get(topic, ())) == len(recorded[topic]) for topic in recorded
        if topic != '/clock'), timeout=10.0), {t: len(listener.get(t)) for t in recorded}
    for topic, messages in recorded.items():
        if topic == '/clock':
            continue
        # Raw publication: the bytes received are the bytes recorded, in the recorded order.
        assert same_payloads(listener.get(topic), [data for _, data in messages]), topic
    # Decoded field values (independent of the byte comparison above).
    cls = message_class(types['/cargo/pose'])
    got = [deserialize_message(d, cls) for d in listener.get('/cargo/pose')]
    want = [deserialize_message(d, cls) for _, d in recorded['/cargo/pose']]
    assert [(m.header.stamp.sec, m.header.stamp.nanosec, m.pose.position.x, m.pose.position.z)
            for m in got] == [(m.header.stamp.sec, m.header.stamp.nanosec, m.pose.position.x,
                               m.pose.position.z) for m in want]
    # /clock is the log's, best effort: what arrives is the recorded sequence, in order, and
    # on loopback nearly all of it.
    clocks = [deserialize_message(d, Clock).clock for d in listener.get('/clock')]
    clock_ns = [c.sec * NS + c.nanosec for c in clocks]
    recorded_ns = [deserialize_message(d, Clock).clock for _, d in recorded['/clock']]
    recorded_ns = [c.sec * NS + c.nanosec for c in recorded_ns]
    assert clock_ns == sorted(set(clock_ns)) and set(clock_ns) <= set(recorded_ns)
    assert len(clock_ns) >= 0.9 * len(recorded_ns), (len(clock_ns), len(recorded_ns))
    assert clock_ns[-1] == recorded_ns[-1]
    # The late subscriber got exactly the latched (latest) phase.
    assert listener.wait_for(lambda r: 'late /phase' in r, timeout=10.0)
    late = [deserialize_message(d, message_class(types['/phase'])).data
            for d in listener.get('late /phase')]
    assert late == [deserialize_message(recorded['/phase'][-1][1],
                                        message_class(types['/phase'])).data]
    # Rate 2: the 3 s of sim time play in about 1.5 s. Bounds relative and generous (a loaded
    # 2-core machine delays deliveries), but rate 1 (2x) or an unpaced burst (~0) fails.
    arrivals = listener.arrivals['/cargo/pose']
    span = (recorded['/cargo/pose'][-1][0] - recorded['/cargo/pose'][0][0]) / NS / 2.0
    played = arrivals[-1] - arrivals[0]
    assert 0.7 * span <= played <= 1.6 * span, (played, span)
    assert elapsed > span


def test_topic_filter_and_start_offset(short_log, listener_factory):
    recorded, types = read_log(next(short_log.glob('*.mcap')))
    listener = listener_factory(types)
    process = start_replay(short_log, '--rate', '4', '--start-offset', '1.0',
                           '--topics', 'cargo/pose', '/phase', '--exclude', '/cargo/path',
                           '--wait-for-subscribers', '30')
    code, out, err = finish(process)
    assert code == 0, f'{out}\n{err}'
    offset_ns = recorded['/cargo/pose'][0][0] + NS
    want = [d for t, d in recorded['/cargo/pose'] if t >= offset_ns]
    assert listener.wait_for(lambda r: len(r.get('/cargo/pose', ())) >= len(want),
                             timeout=10.0)
    time.sleep(0.3)  # anything else that was (wrongly) published has arrived by now
    assert same_payloads(listener.get('/cargo/pose'), want)
    # The phase before the offset is latched: it is published first, then nothing else of
    # phase (no phase change after 1 s in this log).
    assert same_payloads(listener.get('/phase'), [recorded['/phase'][-1][1]])
    assert set(listener.received) == {'/cargo/pose', '/phase', '/clock'}, \
        set(listener.received)
    clocks = [deserialize_message(d, Clock).clock for d in listener.get('/clock')]
    assert clocks and min(c.sec * NS + c.nanosec for c in clocks) >= offset_ns


def _write_foreign_bag(path):
    """Write a ROS 2 MCAP bag with rosbags (no /clock): 10 String messages at 10 Hz."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    string = store.types['std_msgs/msg/String']
    times = [5 * NS + k * NS // 10 for k in range(10)]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/chatter', string.__msgtype__, typestore=store)
        for k, t in enumerate(times):
            data = store.serialize_cdr(string(data=f'hello {k}'), string.__msgtype__)
            writer.write(conn, t, data)
    return times


def test_foreign_mcap_synthesised_clock_and_loop(tmp_path, listener_factory):
    bag = tmp_path / 'foreign'
    times = _write_foreign_bag(bag)
    listener = listener_factory({'/chatter': 'std_msgs/msg/String',
                                 '/clock': 'rosgraph_msgs/msg/Clock'})
    process = start_replay(bag, '--loop', '--rate', '5', '--wait-for-subscribers', '30')
    try:
        assert listener.wait_for(lambda r: len(r.get('/chatter', ())) >= 25), \
            len(listener.get('/chatter'))
    finally:
        process.send_signal(signal.SIGINT)
    code, out, err = finish(process)
    assert code == 0, f'{out}\n{err}'
    String = message_class('std_msgs/msg/String')
    texts = [deserialize_message(d, String).data for d in listener.get('/chatter')]
    assert texts[:20] == [f'hello {k % 10}' for k in range(20)]
    clock_ns = [c.clock.sec * NS + c.clock.nanosec
                for c in (deserialize_message(d, Clock) for d in listener.get('/clock'))]
    # Synthesised from the log times: one /clock per message time, starting over per loop.
    assert set(clock_ns) == set(times)
    assert clock_ns[:10] == times[:len(clock_ns[:10])]


@pytest.mark.parametrize('module', ['para2body_ros.ros.replay', 'para2body_ros.analysis.analyze'])
def test_help_exits_zero_without_ros(module, run_exe):
    code = (f'import sys; import {module} as m\n'
            'try:\n    m.main(["--help"])\nexcept SystemExit as e:\n    rc = e.code\n'
            'assert "rclpy" not in sys.modules, "rclpy imported"\nsys.exit(rc)\n')
    result = run_exe(['python', '-c', code]).check()
    assert 'usage:' in result.stdout


def test_select_topics_and_qos_rules(short_log):
    topics = ['/clock', '/cargo/pose', '/cargo/twist', '/phase']
    assert select_topics(topics) == sorted(topics)
    assert select_topics(topics, ['cargo/*'], ['/cargo/twist']) == ['/cargo/pose']
    with pytest.raises(Exception, match='no such topic'):
        select_topics(topics, ['/nope'])
    latched = RecordedQos(depth=1, durability='transient_local')
    assert combine_offers([latched]) == latched
    assert combine_offers([]) == RecordedQos()
    mixed = combine_offers([latched, RecordedQos(depth=5, reliability='best_effort')])
    assert (mixed.reliability, mixed.durability, mixed.depth) == ('best_effort', 'volatile', 5)
    # What the node recorded for phase makes replay offer a latching topic.
    with RunLog(short_log) as log:
        offered = list(log.topics['/phase'].offered_qos_profiles)
    assert combine_offers(offered).durability == 'transient_local'


def test_replay_of_a_sim_node_log(tmp_path, listener_factory):
    """A log recorded by sim_node itself plays back byte for byte, in order, with its /clock."""
    params = tmp_path / 'drop.yaml'
    params.write_text(
        '/**:\n  ros__parameters:\n    real_time_factor: 0.0\n    clock_rate_hz: 50.0\n'
        '    release_altitude_m: 60.0\n    exit_on_landing: true\n'
        f'    record_dir: {tmp_path / "runs"}\n')
    node = subprocess.run(
        [str(PACKAGE_LIB / 'sim_node'), '--ros-args', '--params-file', str(params)],
        env=make_ros_env(), capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert node.returncode == 0, node.stdout + node.stderr
    (bag,) = (tmp_path / 'runs').iterdir()
    (path,) = bag.glob('*.mcap')
    recorded, types = read_log(path)
    assert {'/cargo/pose', '/line/tension', '/markers', '/phase', '/clock'} <= set(types)
    listener = listener_factory(types)
    process = start_replay(bag, '--rate', '4', '--wait-for-subscribers', '30')
    code, out, err = finish(process)
    assert code == 0, f'{out}\n{err}'
    assert listener.wait_for(lambda r: all(
        len(r.get(topic, ())) == len(recorded[topic]) for topic in recorded
        if topic != '/clock'), timeout=10.0), {t: len(listener.get(t)) for t in recorded}
    for topic, messages in recorded.items():
        if topic != '/clock':
            assert same_payloads(listener.get(topic), [data for _, data in messages]), topic
    clock_ns = [c.sec * NS + c.nanosec for c in
                (deserialize_message(d, Clock).clock for d in listener.get('/clock'))]
    recorded_ns = [c.sec * NS + c.nanosec for c in
                   (deserialize_message(d, Clock).clock for _, d in recorded['/clock'])]
    assert clock_ns == sorted(set(clock_ns)) and set(clock_ns) <= set(recorded_ns)
    assert clock_ns[-1] == recorded_ns[-1]


def test_recorded_commands_are_left_out_by_default(tmp_path, listener_factory):
    """A replay next to a live system never releases or cuts unless asked to."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    string, empty = store.types['std_msgs/msg/String'], store.types['std_msgs/msg/Empty']
    bag = tmp_path / 'with_commands'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        chatter = writer.add_connection('/chatter', string.__msgtype__, typestore=store)
        commands = [writer.add_connection(name, empty.__msgtype__, typestore=store)
                    for name in ('/drop1/release', '/reefing_cut')]
        for k in range(10):
            t = NS + k * NS // 20
            writer.write(chatter, t, store.serialize_cdr(string(data=f'hi {k}'),
                                                         string.__msgtype__))
            if k == 5:
                for conn in commands:
                    writer.write(conn, t, store.serialize_cdr(empty(), empty.__msgtype__))
    listener = listener_factory({'/chatter': 'std_msgs/msg/String',
                                 '/drop1/release': 'std_msgs/msg/Empty',
                                 '/reefing_cut': 'std_msgs/msg/Empty'})
    code, out, err = finish(start_replay(bag, '--rate', '4', '--wait-for-subscribers', '30'))
    assert code == 0, f'{out}\n{err}'
    assert 'not playing the commands /drop1/release, /reefing_cut' in out + err, out + err
    assert listener.wait_for(lambda r: len(r.get('/chatter', ())) == 10, timeout=10.0)
    time.sleep(0.3)
    assert set(listener.received) == {'/chatter'}, set(listener.received)


def test_command_selection_rules():
    types = {'/release': 'std_msgs/msg/Empty', '/a/b/reefing_cut': 'std_msgs/msg/Empty',
             '/cargo/release': 'std_msgs/msg/String', '/release_x': 'std_msgs/msg/Empty'}
    kept, left = leave_out_commands(sorted(types), types)
    assert left == ['/a/b/reefing_cut', '/release']
    assert kept == ['/cargo/release', '/release_x']
    assert build_parser().parse_args(['x.mcap', '--include-commands']).include_commands
    assert not build_parser().parse_args(['x.mcap']).include_commands
