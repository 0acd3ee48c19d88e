"""
sim_node's Foxglove server, seen by a real Foxglove WebSocket client.

The node runs in a subprocess with ``foxglove_port`` set; the test connects with the client of
:mod:`helpers.foxglove_client` (the Foxglove protocol over the ``websockets`` library), and,
where it compares, subscribes over DDS as a ROS peer and reads the recorded MCAP back with the
``mcap`` reader.
"""

import contextlib
import copy
import math
import os
from pathlib import Path
import signal
import socket
import time

from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3
from geometry_msgs.msg import PoseStamped
from helpers.foxglove_client import FoxgloveClient, free_port
from helpers.sim_node_harness import node_and_peer, SimNodeProcess
from mcap.reader import make_reader
from para2body_ros.physics import Phase, table1
from para2body_ros.physics.spatial import SpatialSimulator
from para2body_ros.recording import message_definition
from para2body_ros.recording.reader import RunLog
from para2body_ros.ros import cdr, conversions
from para2body_ros.ros.sim_node import OUTPUTS, STATE_QOS
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

NS = 1_000_000_000
TIMEOUT_S = 60.0


def _params(tmp_path, port, **extra):
    params = {'foxglove_port': port, 'record_dir': str(tmp_path / 'runs'),
              'real_time_factor': 5.0, 'auto_release_time': 0.5}
    params.update(extra)
    return params


def _recorded(tmp_path, topic):
    """Return ``[(log time, data)]`` of ``topic`` in the run's recorded MCAP."""
    (path,) = sorted(Path(tmp_path / 'runs').glob('*/*_0.mcap'))
    with open(path, 'rb') as stream:
        return [(message.log_time, message.data) for _, _, message in
                make_reader(stream).iter_messages(topics=[topic])]


def _stamp(data):
    """Return the header stamp of a PoseStamped's CDR, in ns."""
    stamp = deserialize_message(data, PoseStamped).header.stamp
    return stamp.sec * NS + stamp.nanosec


def _bridge_pid(node, timeout=TIMEOUT_S):
    """Return the pid of the node's Foxglove server process (a descendant of the node)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        parents = {}
        for entry in Path('/proc').iterdir():
            if entry.name.isdigit():
                try:
                    stat = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
                    command = (entry / 'cmdline').read_bytes()
                except OSError:
                    continue
                parents[int(entry.name)] = (int(stat[1]), command)
        for pid, (parent, command) in parents.items():
            ancestor = parent
            while ancestor in parents and ancestor != node.process.pid:
                ancestor = parents[ancestor][0]
            if ancestor == node.process.pid and b'foxglove_bridge' in command:
                return pid
        time.sleep(0.1)
    raise AssertionError(f'no Foxglove server process under sim_node; log:\n{node.log()}')


def _ended(pid):
    """Whether process ``pid`` has ended (gone, or a zombie nobody reaped yet)."""
    try:
        return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] == 'Z'
    except OSError:
        return True


def _wait_until(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f'{what} not within {timeout} s'
        time.sleep(0.05)


def _frames_file(tmp_path):
    """Return the ``(log time, data)`` of the run's transforms file (read to its summary)."""
    (frames_file,) = sorted(Path(tmp_path / 'runs').glob('*_0001/*_foxglove_frames.mcap'))
    with open(frames_file, 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_summary() is not None, 'the file has no summary: not finished'
        return [(m.log_time, m.data) for _, _, m in reader.iter_messages()]


def _response(answer, srv_type):
    assert answer[0] == 'response', answer
    _, encoding, payload = answer
    assert encoding == 'cdr'
    return deserialize_message(payload, srv_type.Response)


def test_channels_time_and_bytes_identical_to_published_and_recorded(tmp_path):
    """Every output is a cdr channel; cargo/pose carries the published and recorded bytes."""
    port = free_port()
    # Real time: the DDS reader's history (1000 messages, 20 s) outlasts any wait here.
    with node_and_peer(tmp_path, _params(tmp_path, port, real_time_factor=1.0)) as (node, peer):
        raw = []
        deep = copy.copy(STATE_QOS)
        deep.depth = 1000
        peer.node.create_subscription(PoseStamped, 'cargo/pose', raw.append, deep, raw=True)
        peer.wait_for_node(node)
        peer.spin_until(lambda: raw, TIMEOUT_S, 'cargo/pose over DDS')
        client = FoxgloveClient(f'ws://127.0.0.1:{port}', timeout=TIMEOUT_S)
        try:
            topics = {('/' + t).replace('//', '/') for t in OUTPUTS} | {'/frames'}
            client.wait_for_channels(topics, TIMEOUT_S)
            assert set(client.channels) == topics
            assert 'time' in client.server_info['capabilities']
            for topic, (msg_type, _) in OUTPUTS.items():
                channel = client.channels[('/' + topic).replace('//', '/')]
                definition = message_definition(
                    f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}')
                assert channel['encoding'] == 'cdr'
                assert channel['schemaEncoding'] == 'ros2msg'
                assert channel['schemaName'] == definition.name
                assert channel['schema'] == definition.text
            client.subscribe('/cargo/pose', '/target', '/phase', '/frames', '/parachute/pose',
                             '/aircraft/pose')
            client.wait_for(lambda: peer.executor.spin_once(timeout_sec=0.0) or len(
                client.messages['/cargo/pose']) >= 100, TIMEOUT_S, '100 cargo/pose messages')
            client.wait_for(lambda: client.messages['/target'] and client.messages['/phase'],
                            TIMEOUT_S, 'the latched target and phase')
            last = client.messages['/cargo/pose'][-1][0]
            peer.spin_until(lambda: any(_stamp(raw_data) >= last for raw_data in raw[-20:]),
                            TIMEOUT_S, 'the DDS copies of the served poses')
        finally:
            client.close()
        assert node.close() == 0
    served = client.messages['/cargo/pose']
    for log_time, data in served:
        msg = deserialize_message(data, PoseStamped)
        assert msg.header.stamp.sec * NS + msg.header.stamp.nanosec == log_time
    recorded = dict(_recorded(tmp_path, '/cargo/pose'))
    assert all(recorded[log_time] == data for log_time, data in served)
    published = {_stamp(data): data for data in raw}
    assert all(published[t] == d for t, d in served), 'a served pose the DDS peer did not get'
    # The time messages follow sim time: never back, advancing, near the data's times.
    times = client.times
    assert len(times) >= 10
    assert times == sorted(times) and times[-1] > times[0]
    assert abs(times[-1] - served[-1][0]) < 2 * NS
    # Live, the transforms are the latest poses of each send period (here: every one).
    expected = _expected_transforms(client)
    frames = client.messages['/frames']
    assert len(frames) >= 50
    assert all(expected[log_time] == data for log_time, data in frames if log_time in expected)
    assert sum(log_time in expected for log_time, _ in frames) >= len(frames) - 3
    phase = deserialize_message(client.messages['/phase'][0][1], String).data
    assert phase in {p.value for p in Phase}


def test_commands_applied_recorded_and_refused_as_the_ros_ones(tmp_path):
    """release, pause, step, reset from Foxglove act, record and refuse as the ROS calls do."""
    port = free_port()
    params = _params(tmp_path, port, foxglove_allow_commands=True, auto_release_time=-1.0)
    with node_and_peer(tmp_path, params) as (node, peer):
        peer.wait_for_node(node)
        client = FoxgloveClient(f'ws://127.0.0.1:{port}', timeout=TIMEOUT_S)
        try:
            paused = _response(client.call_service(
                '/pause', serialize_message(SetBool.Request(data=True))), SetBool)
            assert paused.success and paused.message.startswith('paused at t = ')
            released = _response(client.call_service('/release'), Trigger)
            assert released.success, released.message
            assert released.message.startswith('release applied at t = ')
            event = peer.wait_event('release')
            assert event['source'] == 'foxglove'
            again_foxglove = _response(client.call_service('/release'), Trigger)
            again_ros = peer.call('release')
            assert not again_foxglove.success and not again_ros.success
            assert again_foxglove.message == again_ros.message  # paused: the same sim time
            peer.wait_event('refused', count=2)
            refusals = peer.events('refused')
            assert [e['source'] for e in refusals] == ['foxglove', 'service']
            stepped = _response(client.call_service('/step'), Trigger)
            assert stepped.success and stepped.message.startswith('advanced 1 of 1 step(s)')
            reset = _response(client.call_service('/reset'), Trigger)
            assert reset.success and reset.message.startswith('run 2 started')
            peer.spin_until(lambda: any(e['run'] == 2 for e in peer.events('run')), TIMEOUT_S,
                            'the run event of run 2')
        finally:
            client.close()
        assert node.close() == 0
    # Recorded as the ROS command: a std_msgs/Empty on /release at the step boundary.
    (path,) = sorted(Path(tmp_path / 'runs').glob('*_0001/*_0.mcap'))
    with open(path, 'rb') as stream:
        releases = [m for _, _, m in make_reader(stream).iter_messages(topics=['/release'])]
    assert len(releases) == 3  # two from Foxglove, one from ROS: each received one recorded


def test_commands_off_by_default(tmp_path):
    """Without foxglove_allow_commands a call and a parameter change are refused, in one line."""
    port = free_port()
    params = _params(tmp_path, port, auto_release_time=-1.0)
    with node_and_peer(tmp_path, params) as (node, peer):
        peer.wait_for_node(node)
        client = FoxgloveClient(f'ws://127.0.0.1:{port}', timeout=TIMEOUT_S)
        try:
            answer = client.call_service('/release')
            assert answer[0] == 'failure'
            assert 'foxglove_allow_commands' in answer[1]
            values = client.get_parameters()
            assert values['/sim_node.case'] == 1
            assert values['/sim_node.foxglove_port'] == port
            assert values['/sim_node.release_altitude_m'] == pytest.approx(457.2)
            kept = client.set_parameters({'/sim_node.release_altitude_m': 600.0})
            assert kept['/sim_node.release_altitude_m'] == pytest.approx(457.2)
            client.wait_for(lambda: client.statuses, TIMEOUT_S, 'a status message')
            assert 'foxglove_allow_commands' in client.statuses[-1]['message']
            peer.spin_for(0.5)
            assert peer.events('release') == [] and peer.events('refused') == []
            assert peer.get_parameters('release_altitude_m') == {
                'release_altitude_m': pytest.approx(457.2)}
        finally:
            client.close()
        log = node.log()
        assert node.close() == 0
    assert 'release from Foxglove refused: Foxglove commands are off' in log
    assert _recorded(tmp_path, '/release') == []  # never handled, so never recorded


def test_parameters_set_through_the_gate(tmp_path):
    """With commands allowed, a parameter set from Foxglove goes through the node's checks."""
    port = free_port()
    params = _params(tmp_path, port, foxglove_allow_commands=True, auto_release_time=-1.0)
    with node_and_peer(tmp_path, params) as (node, peer):
        peer.wait_for_node(node)
        client = FoxgloveClient(f'ws://127.0.0.1:{port}', timeout=TIMEOUT_S)
        try:
            values = client.set_parameters({'/sim_node.release_altitude_m': 600.0})
            assert values['/sim_node.release_altitude_m'] == pytest.approx(600.0)
            assert peer.get_parameters('release_altitude_m')['release_altitude_m'] == 600.0
            refused = client.set_parameters({'/sim_node.release_altitude_m': -5.0})
            assert refused['/sim_node.release_altitude_m'] == pytest.approx(600.0)
            client.wait_for(lambda: client.statuses, TIMEOUT_S, 'a status message')
            assert 'out of range' in client.statuses[-1]['message']
            # A change made over ROS reaches a client subscribed to the parameter.
            client.subscribe_parameters(['/sim_node.wind_east'])
            client.drain(0.3)
            assert all(r.successful for r in peer.set_parameters(wind_east=3.5))
            client.wait_for(lambda: any(p['name'] == '/sim_node.wind_east' and p['value'] == 3.5
                                        for p in client.parameter_values.get(None, ())),
                            TIMEOUT_S, 'the update of wind_east')
        finally:
            client.close()
        assert node.close() == 0


def test_port_in_use_is_a_one_line_start_error(tmp_path):
    """A port already taken stops sim_node at start-up with one line naming the port."""
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        node = SimNodeProcess(tmp_path, _params(tmp_path, port))
        try:
            code = node.process.wait(timeout=TIMEOUT_S)
        finally:
            node.close()
    log = node.log()
    lines = [line for line in log.splitlines() if 'Foxglove' in line]
    assert code == 2, log
    assert len(lines) == 1, log
    assert f'127.0.0.1:{port}' in lines[0] and 'in use' in lines[0], log
    assert 'Traceback' not in log
    # An address that is not this machine's: the same, naming it.
    node = SimNodeProcess(tmp_path, _params(tmp_path, port, foxglove_address='bogus.invalid'))
    try:
        code = node.process.wait(timeout=TIMEOUT_S)
    finally:
        node.close()
    log = node.log()
    lines = [line for line in log.splitlines() if 'Foxglove' in line]
    assert code == 2 and len(lines) == 1 and f'bogus.invalid:{port}' in lines[0], log


def test_transforms_follow_the_poses_and_are_recorded_beside_the_log(tmp_path):
    """/frames carries map -> cargo, parachute, aircraft at the poses' times; and to a file."""
    port = free_port()
    params = _params(tmp_path, port, record_foxglove_frames=True)
    with node_and_peer(tmp_path, params) as (node, peer):
        client = FoxgloveClient(f'ws://127.0.0.1:{port}', timeout=TIMEOUT_S)
        try:
            client.wait_for_channels({'/frames', '/cargo/pose', '/parachute/pose'}, TIMEOUT_S)
            frames = client.channels['/frames']
            assert (frames['encoding'], frames['schemaName']) == (
                'protobuf', 'foxglove.FrameTransforms')
            client.subscribe('/frames', '/cargo/pose', '/parachute/pose', '/aircraft/pose')
            client.wait_for(lambda: len(client.messages['/aircraft/pose']) >= 20, TIMEOUT_S,
                            '20 aircraft/pose messages')
            client.drain(0.3)
        finally:
            client.close()
        assert node.close() == 0
    # The three poses of each state publish are one message of three transforms, encoded as
    # the SDK encodes them; every one is served when they are recorded too.
    served = client.messages['/frames']
    # Up to the last transforms served: the poses of the closing moments may have reached the
    # client before their transforms did (seen once in a loaded CI run).
    last = max(log_time for log_time, _ in served)
    expected = {t: data for t, data in _expected_transforms(client).items() if t <= last}
    assert len(expected) >= 20
    assert set(expected.items()) <= set(served)
    # The second MCAP of the bag directory: the transforms only, readable by the mcap reader;
    # the run log beside it is still the rosbag2 log analyze reads.
    (bag,) = sorted(Path(tmp_path / 'runs').glob('*_0001'))
    (frames_file,) = sorted(bag.glob('*_foxglove_frames.mcap'))
    assert frames_file.name == f'{bag.name}_foxglove_frames.mcap'
    with open(frames_file, 'rb') as stream:
        reader = make_reader(stream)
        topics = {channel.topic for channel in reader.get_summary().channels.values()}
        recorded = [(m.log_time, m.data) for _, _, m in reader.iter_messages()]
    assert topics == {'/frames'}
    assert len(recorded) >= len(served) - 3
    assert set(served) - set(recorded) == set()
    with RunLog(bag) as log:
        assert '/cargo/pose' in log.topics and '/frames' not in log.topics


def _expected_transforms(client):
    """Return ``{log time: FrameTransforms bytes}`` from the poses the client received."""
    poses = {}
    for topic, child in (('/cargo/pose', 'cargo'), ('/parachute/pose', 'parachute'),
                         ('/aircraft/pose', 'aircraft')):
        for log_time, data in client.messages[topic]:
            pose = deserialize_message(data, PoseStamped).pose
            p, q = pose.position, pose.orientation
            poses.setdefault(log_time, []).append(FrameTransform(
                timestamp=Timestamp(*divmod(log_time, NS)), parent_frame_id='map',
                child_frame_id=child, translation=Vector3(x=p.x, y=p.y, z=p.z),
                rotation=Quaternion(x=q.x, y=q.y, z=q.z, w=q.w)))
    return {log_time: FrameTransforms(transforms=transforms).encode()
            for log_time, transforms in poses.items() if len(transforms) == 3}


def test_scene_markers_pack_as_serialised():
    """Target, landing point, CARP and ellipses follow the bodies in markers; packed == rclpy."""
    sim = SpatialSimulator(table1.case(1), release_altitude=457.2, target=(300.0, 40.0),
                           released=False)
    origin = (45.0, 7.0, 100.0)
    messages = conversions.SpatialMessages(sim.config, 0.0, origin)
    packer = cdr.StatePacker(sim.config, 0.0, origin)
    scenes = [{}, {'landing': (290.0, 35.0)}, {'carp': (-120.0, 5.0, 457.2)},
              {'landing': (290.0, 35.0), 'carp': (-120.0, 5.0, 457.2),
               'ellipses': [(290, 35, 60, 25, 0.4), (290, 35, 120, 50, 0.4)]}]
    for k, scene in enumerate(scenes):
        messages.set_scene(target=(300.0, 40.0), **scene)
        packer.set_scene(target=(300.0, 40.0), **scene)
        sim.step(0.01)
        sample, aircraft = sim.sample(), sim.aircraft_state()
        messages.fill(10**9 + k, sample, True, aircraft)
        packed, _ = packer.pack(10**9 + k, sim.state.tolist(), sim.tension,
                                sample.canopy_radius, (0.0, 0.0, 0.0), True, aircraft)
        markers = messages.markers.markers
        ids = [m.id for m in markers]
        assert ids[:4] == [conversions.CANOPY_ID, conversions.LINE_ID, conversions.CARGO_ID,
                           conversions.AIRCRAFT_ID]
        shown = sum(len(value) if key == 'ellipses' else 1 for key, value in scene.items())
        assert ids[4] == conversions.TARGET_ID and len(ids) == 5 + shown
        target = markers[4]
        assert (target.pose.position.x, target.pose.position.y) == (300.0, 40.0)
        assert all(m.header.stamp.nanosec == k for m in markers)
        expected = deserialize_message(serialize_message(messages.markers), MarkerArray)
        assert deserialize_message(packed[-1], MarkerArray) == expected, scene
        assert deserialize_message(cdr.MarkerArrayPacker().pack(messages.markers),
                                   MarkerArray) == expected
    assert conversions.CARP_ID in ids and conversions.LANDING_ID in ids
    for k, (major, minor) in enumerate(((60.0, 25.0), (120.0, 50.0))):
        ellipse = markers[ids.index(conversions.ELLIPSE_ID + k)]
        far = max(math.hypot(p.x - 290.0, p.y - 35.0) for p in ellipse.points)
        near = min(math.hypot(p.x - 290.0, p.y - 35.0) for p in ellipse.points)
        assert far == pytest.approx(major, rel=1e-3) and near == pytest.approx(minor, rel=1e-2)
    assert ids[-2:] == [conversions.ELLIPSE_ID, conversions.ELLIPSE_ID + 1]


@contextlib.contextmanager
def _flat_out_and_served(tmp_path, every_channel=False):
    """
    Yield ``(node, client)``: a node flat out from 5000 m, its time followed by the client.

    The client is subscribed to cargo/pose, or to every channel but ``/clock``.
    """
    port = free_port()
    params = _params(tmp_path, port, real_time_factor=0.0, release_altitude_m=5000.0,
                     record=False)
    node = SimNodeProcess(tmp_path, params)
    try:
        client = FoxgloveClient(f'ws://127.0.0.1:{port}', timeout=TIMEOUT_S)
        try:
            client.wait_for_channels({'/cargo/pose', '/diagnostics'}, TIMEOUT_S)
            client.subscribe(*(sorted(t for t in client.channels if t != '/clock')
                               if every_channel else ['/cargo/pose']))
            client.wait_for(lambda: len(client.times) >= 3, TIMEOUT_S, 'time messages')
            yield node, client
        finally:
            client.close()
    finally:
        node.close()


def test_a_slow_client_loses_its_oldest_messages_not_the_pace(tmp_path):
    """A client that stops reading: its oldest messages go, the sim runs on, a warning says so."""
    with _flat_out_and_served(tmp_path, every_channel=True) as (node, client):
        before = client.times[-1]
        stalled = time.monotonic()
        log = node.wait_for_log('is too slow: its oldest messages are dropped', 60.0)
        stall_s = time.monotonic() - stalled
        client.drain(3.0)
        assert node.process.poll() is None, node.log()
    assert 'the simulation keeps its pace' in log
    # The sim went on while the client read nothing: more sim time than wall time passed.
    assert (client.times[-1] - before) / NS > stall_s
    poses = [t for t, _ in client.messages['/cargo/pose']]
    assert poses == sorted(poses)
    gaps = [b - a for a, b in zip(poses, poses[1:])]
    assert max(gaps) > 10 * min(gaps), 'no message was dropped'


def test_a_carp_published_on_carp_is_drawn_in_markers(tmp_path):
    """A CARP on the latched carp topic (as carp_release publishes it) joins the markers."""
    params = {'record': False, 'auto_release_time': -1.0, 'target_x': 250.0}
    with node_and_peer(tmp_path, params) as (node, peer):
        peer.publish_carp(-80.0, 12.0, 457.2)
        peer.wait_for_node(node)

        def carp_marker():
            for array in peer.received['markers'][-5:]:
                for marker in array.markers:
                    if marker.id == conversions.CARP_ID:
                        return marker
            return None

        peer.spin_until(lambda: carp_marker() is not None, TIMEOUT_S, 'the CARP marker')
        marker = carp_marker()
        p = marker.pose.position
        assert (p.x, p.y, p.z) == (-80.0, 12.0, 457.2)
        target = [m for m in peer.received['markers'][-1].markers
                  if m.id == conversions.TARGET_ID][0]
        assert (target.pose.position.x, target.pose.position.y) == (250.0, 0.0)
        assert node.close() == 0


def test_a_namespaced_node_serves_its_resolved_names(tmp_path):
    """In a namespace the channels, services, transforms and parameters carry it."""
    port = free_port()
    node = SimNodeProcess(tmp_path, _params(tmp_path, port, record=False),
                          ros_args=['-r', '__ns:=/drop1'])
    try:
        client = FoxgloveClient(f'ws://127.0.0.1:{port}', timeout=TIMEOUT_S)
        try:
            client.wait_for_channels({'/drop1/cargo/pose', '/drop1/frames', '/clock'},
                                     TIMEOUT_S)
            assert '/cargo/pose' not in client.channels
            client.wait_for(lambda: len(client.services) == 5, TIMEOUT_S, 'the services')
            assert set(client.services) == {'/drop1/release', '/drop1/reefing_cut',
                                            '/drop1/pause', '/drop1/step', '/drop1/reset'}
            values = client.get_parameters(['/drop1/sim_node.case'])
            assert values == {'/drop1/sim_node.case': 1}
        finally:
            client.close()
    finally:
        assert node.close() == 0


def test_a_killed_node_ends_its_server_and_leaves_the_transforms_file_finished(tmp_path):
    """SIGKILL to sim_node: the server process ends too, and its transforms file is whole."""
    port = free_port()
    node = SimNodeProcess(tmp_path, _params(tmp_path, port, record_foxglove_frames=True))
    try:
        client = FoxgloveClient(f'ws://127.0.0.1:{port}', timeout=TIMEOUT_S)
        try:
            client.wait_for_channels({'/frames'}, TIMEOUT_S)
            client.subscribe('/frames')
            client.wait_for(lambda: len(client.messages['/frames']) >= 20, TIMEOUT_S,
                            '20 transforms')
            bridge = _bridge_pid(node)
            node.process.kill()
            node.process.wait(timeout=TIMEOUT_S)
            _wait_until(lambda: _ended(bridge), 20.0, 'the end of the server process')
        finally:
            client.close()
    finally:
        node.close()
    served = client.messages['/frames']
    recorded = _frames_file(tmp_path)
    assert len(recorded) >= len(served)
    assert set(served) <= set(recorded)


def test_a_lost_server_process_is_logged_and_the_simulation_goes_on(tmp_path):
    """The server process killed: one error line, and the node runs and stops as before."""
    port = free_port()
    params = _params(tmp_path, port, record_foxglove_frames=True, real_time_factor=0.0,
                     release_altitude_m=5000.0, publish_rate_hz=1000.0)
    with node_and_peer(tmp_path, params) as (node, peer):
        peer.wait_for_node(node)
        os.kill(_bridge_pid(node), signal.SIGKILL)
        log = node.wait_for_log('no live view from now on', TIMEOUT_S)
        count = len(peer.received['cargo/pose'])
        peer.spin_until(lambda: len(peer.received['cargo/pose']) > count + 10, TIMEOUT_S,
                        'cargo poses after the loss')
        # A new run (with a transforms file asked for) without a server: nothing is queued
        # for it (flat out at 1 kHz, 10,000 publishes would be dropped with a warning
        # within 5 s).
        assert peer.call('reset').success
        peer.spin_until(lambda: any(e['run'] == 2 for e in peer.events('run')), TIMEOUT_S,
                        'the run event of run 2')
        peer.spin_for(5.0)
        assert node.process.poll() is None
        assert node.close() == 0
    lines = [line for line in log.splitlines() if 'no live view' in line]
    assert len(lines) == 1 and 'the server process ended' in lines[0], log
    assert 'Traceback' not in node.log() and 'dropped' not in node.log(), node.log()


def test_ctrl_c_to_the_process_group_finishes_the_transforms_file(tmp_path):
    """
    SIGINT to the node and its server process (a terminal's Ctrl-C): a clean stop, file whole.

    Without a port the server process only records the transforms.
    """
    node = SimNodeProcess(tmp_path, _params(tmp_path, 0, record_foxglove_frames=True,
                                            auto_release_time=0.2))
    try:
        bridge = _bridge_pid(node)
        node.wait_for_log('release at t =', TIMEOUT_S)
        time.sleep(1.0)
        os.kill(bridge, signal.SIGINT)
        node.process.send_signal(signal.SIGINT)
        assert node.process.wait(timeout=TIMEOUT_S) == 0, node.log()
        _wait_until(lambda: _ended(bridge), 20.0, 'the end of the server process')
    finally:
        node.close()
    recorded = _frames_file(tmp_path)
    assert len(recorded) >= 10
    assert [t for t, _ in recorded] == sorted(t for t, _ in recorded)
    assert 'Traceback' not in node.log()


def test_a_stalled_server_process_never_stalls_the_simulation(tmp_path):
    """The server process stopped (SIGSTOP): the node drops its oldest publishes, runs on."""
    with _flat_out_and_served(tmp_path) as (node, client):
        bridge = _bridge_pid(node)
        os.kill(bridge, signal.SIGSTOP)
        try:
            stalled = time.monotonic()
            before = client.times[-1]
            log = node.wait_for_log('messages dropped so far, the oldest first', 60.0)
            stall_s = time.monotonic() - stalled
        finally:
            os.kill(bridge, signal.SIGCONT)
        count = len(client.messages['/cargo/pose'])
        client.wait_for(lambda: len(client.messages['/cargo/pose']) > count + 20,
                        TIMEOUT_S, 'cargo poses after the stall')
        # The sim ran on, flat out, while nothing was served: more sim time than wall time
        # passed (the time messages come after the backlog's messages).
        client.wait_for(lambda: client.times[-1] > before + stall_s * NS, TIMEOUT_S,
                        'a sim time later than the stall')
        assert node.process.poll() is None, node.log()
    assert node.close() == 0
    assert 'the simulation keeps its pace' in log


def test_a_node_stops_even_with_its_server_process_stuck(tmp_path):
    """Ctrl-C while the server process is stopped: the node kills it and ends cleanly."""
    with _flat_out_and_served(tmp_path) as (node, _client):
        bridge = _bridge_pid(node)
        os.kill(bridge, signal.SIGSTOP)
        node.wait_for_log('messages dropped so far', 60.0)  # the pipe is full
        started = time.monotonic()
        node.process.send_signal(signal.SIGINT)
        assert node.process.wait(timeout=TIMEOUT_S) == 0, node.log()
        assert time.monotonic() - started < 30.0
        _wait_until(lambda: _ended(bridge), 20.0, 'the end of the server process')
    log = node.log()
    assert 'Foxglove: the server process does not read: killed' in log, log
    assert 'Traceback' not in log


def test_each_run_has_its_own_transforms_file(tmp_path):
    """After a reset, run 1's transforms are all in run 1's file and run 2's in run 2's."""
    params = _params(tmp_path, 0, record_foxglove_frames=True)
    with node_and_peer(tmp_path, params) as (node, peer):
        peer.wait_for_node(node)
        peer.spin_until(lambda: len(peer.received['cargo/pose']) >= 20, TIMEOUT_S,
                        '20 cargo poses of run 1')
        assert peer.call('reset').success
        peer.spin_until(lambda: any(e['run'] == 2 for e in peer.events('run')), TIMEOUT_S,
                        'the run event of run 2')
        count = len(peer.received['cargo/pose'])
        peer.spin_until(lambda: len(peer.received['cargo/pose']) >= count + 20, TIMEOUT_S,
                        '20 cargo poses of run 2')
        assert node.close() == 0
    files = {}
    for bag in sorted(Path(tmp_path / 'runs').iterdir()):
        (frames_file,) = bag.glob('*_foxglove_frames.mcap')
        with open(frames_file, 'rb') as stream:
            reader = make_reader(stream)
            assert reader.get_summary() is not None
            files[bag.name] = [m.log_time for _, _, m in reader.iter_messages()]
    assert len(files) == 2, files.keys()
    first, second = files.values()
    assert len(first) >= 20 and len(second) >= 10
    assert max(first) <= min(second)  # (run 2 starts at run 1's last time)
    # The recorded cargo poses of each run: every one has its transforms in that run's file.
    for (bag, times), run_dir in zip(files.items(), sorted(Path(tmp_path / 'runs').iterdir())):
        (log_path,) = run_dir.glob('*_0.mcap')
        with open(log_path, 'rb') as stream:
            poses = [m.log_time for _, _, m in
                     make_reader(stream).iter_messages(topics=['/cargo/pose'])]
        assert set(poses) <= set(times), bag


def test_no_server_process_for_a_transforms_file_without_a_run_log(tmp_path):
    """record_foxglove_frames without record and without a port: a warning, no process."""
    node = SimNodeProcess(tmp_path, _params(tmp_path, 0, record=False,
                                            record_foxglove_frames=True))
    try:
        node.wait_for_log('release at t =', TIMEOUT_S)
        with pytest.raises(AssertionError, match='no Foxglove server process'):
            _bridge_pid(node, timeout=1.0)
    finally:
        assert node.close() == 0
    assert 'record_foxglove_frames: no transforms file without a run log' in node.log()
