"""
Recording in ``sim_node``: real runs in subprocesses, their logs read back.

The node runs in a subprocess over real DDS; its MCAP run logs are read with the independent
``mcap`` reader, rclpy's deserialisation and the ``rosbags`` library.
"""

import contextlib
from dataclasses import fields
import importlib
from importlib import metadata as importlib_metadata
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus
from helpers.env import make_ros_env
from helpers.recording_samples import check_ros2msg_schema
from helpers.sim_node_harness import node_and_peer, NS, Peer, stamp_ns
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from para2body_ros.physics import AirdropConfig, table1
from para2body_ros.recording import QosProfile
from para2body_ros.recording.bag import read_metadata_yaml
from para2body_ros.recording.qos import parse_offered_qos_profiles
from para2body_ros.ros.session import CONFIG_METADATA_NAME
from para2body_ros.ros.sim_node import COMMAND_QOS, OUTPUTS
import pytest
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

STEP_NS = 10_000_000
LOCKSTEP = {'start_paused': True, 'auto_release_time': -1.0, 'reefing_cut_delay': -1.0,
            'step_size_s': 0.01, 'publish_rate_hz': 50.0, 'clock_rate_hz': 100.0,
            'steps_per_trigger': 10, 'release_altitude_m': 150.0}
FLAT_OUT = {'real_time_factor': 0.0, 'clock_rate_hz': 50.0}
CLOSED = re.compile(r'run (\d+): log closed: (\S+) \((\d+) messages')
STAMPED = ('cargo/pose', 'parachute/pose', 'cargo/twist', 'parachute/twist', 'line/wrench',
           'aircraft/pose', 'cargo/path', '/diagnostics')


def get_message(type_name):
    """Return the rclpy message class of ``pkg/msg/Type``."""
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def closed_logs(log):
    """Return ``{run: (bag dir, messages the node handed to it)}`` from the node's log."""
    return {int(run): (Path(path), int(count)) for run, path, count in CLOSED.findall(log)}


def resolved(topic, namespace='/'):
    return topic if topic.startswith('/') else namespace.rstrip('/') + '/' + topic


def expected_topics(namespace='/'):
    """Return ``{resolved name: (type name, rclpy QoS)}`` of everything the node records."""
    topics = {resolved(t, namespace): (f'{m.__module__.split(".")[0]}/msg/{m.__name__}', q)
              for t, (m, q) in OUTPUTS.items()}
    for kind in ('release', 'reefing_cut'):
        topics[resolved(kind, namespace)] = ('std_msgs/msg/Empty', COMMAND_QOS)
    return topics


def check_log(bag_dir, count, namespace='/', layout=True, sealed=False):
    """
    Check one run log completely; return ``(messages, config record)``.

    ``sealed``: the recorder cut the file back after a fault and sealed it in place (no
    ``rosbag2`` metadata record then; ``metadata.yaml`` is there).

    ``messages`` is a list of ``(topic, log time, decoded rclpy message)`` in file order.
    """
    bag_dir = Path(bag_dir)
    mcap_path = bag_dir / f'{bag_dir.name}_0.mcap'
    if layout:
        assert sorted(p.name for p in bag_dir.iterdir()) == sorted(
            ['metadata.yaml', mcap_path.name])
    topics = expected_topics(namespace)
    with open(mcap_path, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        raw = list(reader.iter_messages(log_time_order=False))
        records = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    assert summary.statistics.message_count == len(raw) == count
    assert summary.chunk_indexes
    for index in summary.chunk_indexes:
        assert index.compression == 'zstd' and index.message_index_offsets
        assert index.message_end_time - index.message_start_time < NS
    assert {m.name for m in summary.metadata_indexes} == (
        {CONFIG_METADATA_NAME} if sealed else {CONFIG_METADATA_NAME, 'rosbag2'})

    # Channels: every output and command on its resolved name, with its QoS (phase latched).
    assert {c.topic for c in summary.channels.values()} == set(topics)
    for channel in summary.channels.values():
        type_name, qos = topics[channel.topic]
        assert channel.message_encoding == 'cdr'
        assert summary.schemas[channel.schema_id].name == type_name
        assert parse_offered_qos_profiles(channel.metadata['offered_qos_profiles']) == [
            QosProfile.from_rclpy(qos)]
    phase = next(c for c in summary.channels.values() if c.topic == resolved('phase', namespace))
    assert parse_offered_qos_profiles(
        phase.metadata['offered_qos_profiles'])[0].durability == 'transient_local'

    # Schemas: rosbag2's ros2msg text, every dependency once, names without /msg/.
    store = get_typestore(Stores.EMPTY)
    for schema in summary.schemas.values():
        text, _ = check_ros2msg_schema(schema)
        store.register(get_types_from_msg(text, schema.name))

    # Messages: rclpy decodes each against its schema name; rosbags consumes all its bytes.
    messages = []
    last = 0
    classes = {}
    for schema, channel, message in raw:
        assert message.log_time == message.publish_time >= last
        last = message.log_time
        cls = classes.setdefault(schema.name, get_message(schema.name))
        msg = deserialize_message(message.data, cls)
        store.deserialize_cdr(message.data, schema.name)  # raises on a size mismatch
        key = channel.topic
        for topic in STAMPED:
            if key == resolved(topic, namespace):
                assert stamp_ns(msg) == message.log_time, key
        if key == '/clock':
            assert msg.clock.sec * NS + msg.clock.nanosec == message.log_time
        messages.append((key, message.log_time, msg))

    # rosbag2 metadata and rosbags (no ROS) agree, on the directory and the bare file.
    assert read_metadata_yaml(bag_dir)['message_count'] == count
    for path in (bag_dir, mcap_path):
        with AnyReader([path]) as bag:
            assert {c.topic for c in bag.connections} == set(topics)
            n = 0
            for connection, _, data in bag.messages():
                bag.deserialize(data, connection.msgtype)
                n += 1
        assert n == count, path
    return messages, records.get(CONFIG_METADATA_NAME)


def check_config(record, bag_dir, case=1, **values):
    """Check the run-configuration metadata record."""
    config = table1.case(case)
    assert set(record) >= {f.name for f in fields(AirdropConfig)} | {
        'case', 'release_altitude_m', 'step_size_s', 'package_version', 'run_name',
        'cargo_weight_n'}
    for f in fields(AirdropConfig):
        value = getattr(config, f.name)
        assert record[f.name] == (repr(value) if isinstance(value, float) else str(value))
    assert float(record['cargo_weight_n']) == config.cargo_mass * config.gravity
    assert record['case'] == str(case)
    assert record['run_name'] == Path(bag_dir).name
    assert record['package_version'] == importlib_metadata.version('para2body_ros')
    for key, value in values.items():
        assert record[key] == value, key


def by_topic(messages, topic):
    return [(t, m) for name, t, m in messages if name == topic]


def events(messages, namespace='/'):
    return [(t, json.loads(m.data)) for t, m in by_topic(messages, resolved('events', namespace))]


def test_lockstep_runs_are_recorded_completely(tmp_path):
    """Three runs (start, a drop to the ground with commands, a short one) -> three logs."""
    with node_and_peer(tmp_path, LOCKSTEP) as (node, peer):
        peer.wait_for_node(node)
        # Run 1 holds only what the node published at start-up; run 2 is seen whole by the peer.
        for topic in peer.received:
            peer.received[topic].clear()
        assert peer.call('reset').success
        peer.spin_until(lambda: peer.events('run'), 10.0, 'run 2')
        steps = 0

        def step():
            nonlocal steps
            answer = peer.call('step')
            assert answer.success, answer.message
            done = int(answer.message.split()[1])
            steps += done
            target = steps * STEP_NS
            peer.spin_until(lambda: peer.received['cargo/pose'] and stamp_ns(
                peer.received['cargo/pose'][-1]) >= target - STEP_NS, 10.0, 'poses')
            return done

        for _ in range(10):
            step()
        # Commands at t = 1.0 s: a refused cut (topic), the release (topic); at 1.1 s the cut
        # (service).
        peer.commands['reefing_cut'].publish(peer.commands['reefing_cut'].msg_type())
        peer.wait_event('refused')
        peer.commands['release'].publish(peer.commands['release'].msg_type())
        peer.wait_event('release')
        step()
        assert peer.call('reefing_cut').success
        while not peer.events('ground'):
            assert step() > 0
            peer.spin_for(0.0)
            assert steps < 2000, 'no landing'
        landed_ns = steps * STEP_NS
        assert peer.call('reset').success
        for _ in range(3):
            step()
        # Until nothing more arrives for half a second (a loaded machine delivers late: a
        # fixed 0.3 s once missed the last twist).

        def counts():  # (/clock and /diagnostics go on, on their own)
            return {topic: len(msgs) for topic, msgs in peer.received.items()
                    if 'clock' not in topic and 'diagnostics' not in topic}
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            before = counts()
            peer.spin_for(0.5)
            if before == counts():
                break
        received = {topic: len(msgs) for topic, msgs in peer.received.items()}
        received_events = list(peer.received['events'])
        code = node.close()  # the exit code (the context manager's close is then a no-op)
    log = node.log()
    assert code == 0, log
    logs = closed_logs(log)
    assert sorted(logs) == [1, 2, 3], log
    assert len({path.name for path, _ in logs.values()}) == 3
    in_run_order = [logs[run][0].name for run in sorted(logs)]
    assert in_run_order == sorted(in_run_order)  # run names sort by run

    decoded = {}
    for run, (path, count) in logs.items():
        bag = tmp_path / path
        messages, record = check_log(bag, count)
        check_config(record, bag, release_altitude_m='150.0', step_size_s='0.01',
                     run=str(run), start_time_ns=str(0 if run < 3 else landed_ns))
        decoded[run] = messages

    # Run 1: the start-up state only.
    assert [e['event'] for _, e in events(decoded[1])] == ['run']
    # Run 2: /clock recorded with every state publish (the 20 ms grid) up to the landing, as
    # the state itself; commands as Empty at the sim time they were handled, before what they
    # caused; the events say what came of them.
    run2 = decoded[2]
    clock = [t for t, _ in by_topic(run2, '/clock')]
    assert clock == list(range(2 * STEP_NS, landed_ns + 1, 2 * STEP_NS))
    assert [0] + clock == [t for t, _ in by_topic(run2, '/cargo/pose')]
    assert [t for t, _ in by_topic(run2, '/release')] == [NS]
    assert [t for t, _ in by_topic(run2, '/reefing_cut')] == [NS, NS + 10 * STEP_NS]
    kinds = [(e['event'], e.get('command'), e.get('source'), round(t / 1e6))
             for t, e in events(run2)]
    assert kinds[:4] == [('run', None, None, 0), ('refused', 'reefing_cut', 'topic', 1000),
                         ('release', None, 'topic', 1000),
                         ('reefing_cut', None, 'service', 1100)]
    assert kinds[-1][0] == 'ground'
    names = [name for name, _, _ in run2]
    assert names.index('/release') < next(
        i for i, (name, _, m) in enumerate(run2)
        if name == '/events' and json.loads(m.data)['event'] == 'release')
    assert by_topic(run2, '/phase')[-1][1].data == 'landed'
    # Every message the peer received from the first reset on is in logs 2 and 3, and vice
    # versa (reliable topics; /clock is best effort and /diagnostics on the wall clock). What
    # run 1 published at start-up may reach the peer only after it cleared its lists: events
    # say their run, so those of run 1 are left out; of the other topics the peer may have at
    # most run 1's messages more.
    received['events'] = sum(json.loads(m.data)['run'] >= 2 for m in received_events)
    for topic in OUTPUTS:
        if topic in ('/clock', '/diagnostics'):
            continue
        name = resolved(topic)
        in_logs = len(by_topic(decoded[2], name)) + len(by_topic(decoded[3], name))
        late = 0 if topic == 'events' else len(by_topic(decoded[1], name))
        assert in_logs <= received[topic] <= in_logs + late, topic
    # Run 3 starts at the landing time, carried again.
    assert events(decoded[3])[0][1]['reason'] == 'reset'
    assert by_topic(decoded[3], '/phase')[0][1].data == 'carried'


def start_node(tmp_path, params, namespace=None, name='node'):
    """Start ``sim_node`` in a subprocess (cwd ``tmp_path``); return (process, log path)."""
    params_path = tmp_path / f'{name}.yaml'
    params_path.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
    cmd = [sys.executable, '-m', 'para2body_ros.ros.sim_node', '--ros-args',
           '--params-file', str(params_path)]
    if namespace:
        cmd += ['-r', f'__ns:={namespace}']
    log_path = tmp_path / f'{name}.log'
    log = open(log_path, 'w')
    process = subprocess.Popen(
        cmd, stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path,
        env=make_ros_env(PYTHONUNBUFFERED='1', RCUTILS_LOGGING_BUFFERED_STREAM='0'))
    log.close()
    return process, log_path


def wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f'{what} not within {timeout} s')
        time.sleep(0.05)


@contextlib.contextmanager
def stopped(process):
    """Kill the process at the end if the test left it running."""
    try:
        yield process
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_finish_the_log(tmp_path, signum):
    """Flat out, in a namespace: a signal mid-batch finishes the file, with resolved names."""
    process, log_path = start_node(tmp_path, FLAT_OUT, namespace='/drop1')
    with stopped(process):
        wait_for(lambda: 'full_open' in log_path.read_text() or process.poll() is not None,
                 60.0, 'full open')
        process.send_signal(signum)
        code = process.wait(timeout=30)
    log = log_path.read_text()
    assert code == 0, log
    assert f'{signal.Signals(signum).name}: shutting down' in log
    (run, (path, count)), = closed_logs(log).items()
    assert path.parts[0] == 'runs' and path.name.startswith('drop1_sim_node_')
    messages, record = check_log(tmp_path / path, count, namespace='/drop1')
    check_config(record, tmp_path / path, node='/drop1/sim_node', real_time_factor='0.0')
    assert count > 1000
    assert [e['event'] for _, e in events(messages, '/drop1')][:4] == [
        'run', 'release', 'reefing_cut', 'full_open']


def complete_chunk_messages(path):
    """Count the messages in the complete chunks of a truncated file, reading it in order."""
    count = 0
    with open(path, 'rb') as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Message):
                    count += 1
        except Exception:  # noqa: BLE001 - the truncated end
            pass
    return count


def test_sigkill_then_recover_keeps_every_closed_chunk(tmp_path, run_exe):
    process, log_path = start_node(tmp_path, FLAT_OUT)
    with stopped(process):
        wait_for(lambda: 'full_open' in log_path.read_text() or process.poll() is not None,
                 60.0, 'full open')
        time.sleep(0.5)
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
    bag, = (tmp_path / 'runs').iterdir()
    mcap_path = bag / f'{bag.name}_0.mcap'
    assert not (bag / 'metadata.yaml').exists()
    kept = complete_chunk_messages(mcap_path)
    assert kept > 1000
    done = run_exe(['recover', str(bag)]).check()
    assert f'kept {kept} messages' in done.stdout, str(done)
    (bag / f'{mcap_path.name}.orig').unlink()
    messages, record = check_log(bag, kept)
    check_config(record, bag)
    # A prefix of the run: every /clock tick from the start, none missing.
    clock = [t for t, _ in by_topic(messages, '/clock')]
    assert clock == [k * 20_000_000 for k in range(len(clock))]
    assert clock[-1] > 5 * NS


def test_unwritable_record_dir_refuses_to_start(tmp_path, run_exe):
    blocker = tmp_path / 'not_a_dir'
    blocker.write_text('x')
    done = run_exe([sys.executable, '-m', 'para2body_ros.ros.sim_node', '--ros-args',
                    '-p', f'record_dir:={blocker}/runs'], timeout=60)
    assert done.returncode == 2, str(done)
    lines = [line for line in (done.stdout + done.stderr).splitlines() if line.strip()]
    assert len(lines) == 1, str(done)
    assert 'cannot start' in lines[0] and f'{blocker}/runs' in lines[0], lines[0]
    assert 'Not a directory' in lines[0] or 'File exists' in lines[0], lines[0]


@contextlib.contextmanager
def tmpfs(path, size):
    """Mount a small tmpfs at ``path``, or skip where mounting is not permitted."""
    path.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(path)],
                          capture_output=True, text=True, check=False)
    if done.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here (needs root or CAP_SYS_ADMIN): '
                    f'{done.stderr.strip()}')
    try:
        yield path
    finally:
        subprocess.run(['umount', '-l', str(path)], check=False)


def test_full_disk_mid_run_keeps_simulating_and_reports_on_diagnostics(tmp_path):
    with tmpfs(tmp_path / 'full', '256k') as full:
        process, log_path = start_node(tmp_path, {'real_time_factor': 0.0,
                                                  'record_dir': str(full)})
        with stopped(process):
            peer = Peer(use_sim_time=False)
            try:
                def fault():
                    for array in peer.received['/diagnostics']:
                        for status in array.status:
                            if (status.name.endswith('recording')
                                    and status.level == DiagnosticStatus.ERROR):
                                return status
                    return None
                peer.spin_until(fault, 60.0, 'recording fault on /diagnostics')
                status = fault()
                values = {kv.key: kv.value for kv in status.values}
                assert 'No space left on device' in status.message, status.message
                assert int(values['dropped']) > 0 and 'dropped' in status.message
                # The simulation goes on: later diagnostics show sim time advancing.
                seen = len(peer.received['/diagnostics'])

                def sim_times():
                    return [float(kv.value) for array in peer.received['/diagnostics']
                            for s in array.status if s.name.endswith('simulation')
                            for kv in s.values if kv.key == 'sim_time_s']
                before = sim_times()[-1]
                peer.spin_until(lambda: len(peer.received['/diagnostics']) > seen + 1
                                and sim_times()[-1] > before, 10.0, 'sim time advancing')
                process.send_signal(signal.SIGINT)
                code = process.wait(timeout=30)
            finally:
                peer.close()
        log = log_path.read_text()
        assert code == 1, log
        assert log.count('recording failed') == 1, log
        held = re.search(r'log closed: (\S+) holds (\d+) of (\d+) messages', log)
        assert held, log
        kept, handed = int(held.group(2)), int(held.group(3))
        assert 0 < kept < handed
        bag = Path(held.group(1))
        bag = bag if bag.is_absolute() else tmp_path / bag
        messages, record = check_log(bag, kept, sealed=True)
        check_config(record, bag)
        assert by_topic(messages, '/clock')[-1][0] > 0


def test_exit_on_landing_ends_the_node_with_a_complete_log(tmp_path, run_main):
    process, log_path = start_node(tmp_path, {**FLAT_OUT, 'exit_on_landing': True,
                                              'release_altitude_m': 150.0})
    with stopped(process):
        code = process.wait(timeout=90)
    log = log_path.read_text()
    assert code == 0, log
    assert 'exit_on_landing, shutting down' in log
    (run, (path, count)), = closed_logs(log).items()
    messages, _ = check_log(tmp_path / path, count)
    ground = [t for t, e in events(messages) if e['event'] == 'ground']
    assert len(ground) == 1
    # The log ends at the landing step with the landed state.
    assert max(t for _, t, _ in messages) <= ground[0] + STEP_NS
    assert by_topic(messages, '/phase')[-1][1].data == 'landed'
    assert os.path.exists(tmp_path / path / 'metadata.yaml')
    # analyze reads the node's own log, configuration record included.
    result = run_main(['analyze', '--json', tmp_path / path])
    assert result.returncode == 0, str(result)
    summary = json.loads(result.stdout)
    config = table1.case(1)
    assert summary['cargo_weight_n'] == pytest.approx(config.cargo_mass * config.gravity,
                                                      rel=1e-12)
    assert summary['cargo_weight_source'] == f'{CONFIG_METADATA_NAME} cargo_weight_n'
    landed = re.search(r'landed \(run 1\):.* peak tension (\d+) N, landing speed ([\d.]+) m/s',
                       log)
    assert round(summary['peak_tension_n']) == int(landed.group(1))
    assert summary['opening_shock_factor'] == pytest.approx(
        summary['peak_tension_n'] / summary['cargo_weight_n'], rel=1e-12)
    assert f"{summary['landing_speed_m_s']:.3f}" == landed.group(2)
    assert summary['landing_time_s'] * 1e9 == pytest.approx(ground[0], abs=STEP_NS)


class _Logger:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(('info', text))

    def error(self, text):
        self.lines.append(('error', text))


def test_run_names_sort_by_run_and_never_collide(tmp_path):
    from para2body_ros.ros.session import RecordingSession
    from std_msgs.msg import Float64
    log = RecordingSession(tmp_path / 'runs', 'drop1_sim_node',
                           {'line/tension': ('/drop1/line/tension', Float64, COMMAND_QOS)},
                           _Logger())
    names = [log.run_name(run) for run in (1, 9, 10, 123)]
    assert names == sorted(names)
    assert re.fullmatch(r'drop1_sim_node_\d{8}_\d{6}_0001', names[0])
    (tmp_path / 'runs' / log.run_name(2)).mkdir(parents=True)  # e.g. a node of the same name
    bag = log.start(2, lambda name: {'run_name': name})
    assert bag.name == log.run_name(2) + '-2'
    log.write('line/tension', b'\0\1\0\0' + bytes(8), 5)
    assert log.close()
    with open(bag / f'{bag.name}_0.mcap', 'rb') as f:
        reader = make_reader(f)
        assert [m.log_time for _, _, m in reader.iter_messages()] == [5]
        assert {m.name: m.metadata for m in reader.iter_metadata()}[CONFIG_METADATA_NAME] == {
            'run_name': bag.name}


def test_record_false_and_read_only_record_parameters(tmp_path):
    from para2body_ros.ros.sim_node import SimNode
    import rclpy
    from rclpy.parameter import Parameter
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = SimNode(context=context, parameter_overrides=[
            Parameter('record', value=False), Parameter('start_paused', value=True)])
        assert node.run_log is None and node.close_run_log()
        node.destroy_node()
        node = SimNode(context=context, parameter_overrides=[
            Parameter('record_dir', value=str(tmp_path / 'logs')),
            Parameter('start_paused', value=True)])
        for name, value in (('record', False), ('record_dir', 'elsewhere')):
            result, = node.set_parameters([Parameter(name, value=value)])
            assert not result.successful and 'read-only' in result.reason, result.reason
        bag = node.run_log.bag_dir
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert not (tmp_path / 'runs').exists()
    assert bag.parent == tmp_path / 'logs'
    check_log(bag, read_metadata_yaml(bag)['message_count'])


def test_a_fault_found_only_at_close_is_logged_once(tmp_path):
    from para2body_ros.recording import RecordingError
    from para2body_ros.ros.session import RecordingSession
    from std_msgs.msg import Float64
    logger = _Logger()
    log = RecordingSession(tmp_path / 'runs', 'sim_node',
                           {'line/tension': ('/line/tension', Float64, COMMAND_QOS)}, logger)
    log.start(1, lambda name: {'run_name': name})
    log.write('line/tension', b'\0\1\0\0' + bytes(8), 5)
    log.recorder._fault = RecordingError('disk gone')  # as the writer thread sets it
    assert not log.close()
    errors = [text for level, text in logger.lines if level == 'error']
    assert len(errors) == 2 and 'recording failed' in errors[0] and 'disk gone' in errors[1]
    assert log.faults == 1
