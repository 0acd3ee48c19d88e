"""``replay --foxglove-port``: a recorded log served to a real Foxglove WebSocket client."""

from pathlib import Path
import signal
import socket
import subprocess

from helpers.env import make_ros_env, PACKAGE_LIB
from helpers.foxglove_client import FoxgloveClient, free_port
from mcap.reader import make_reader

NS = 1_000_000_000
TIMEOUT_S = 60.0


def _record(tmp_path):
    """Record a short flat-out drop with sim_node; return the bag directory."""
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
    return bag


def _recorded(bag):
    (path,) = Path(bag).glob('*_0.mcap')
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        messages = {}
        for _, channel, message in reader.iter_messages():
            messages.setdefault(channel.topic, []).append((message.log_time, message.data))
    return topics, messages


def test_replay_serves_the_log_to_foxglove_with_seeking(tmp_path):
    """Channels like the log's, its bytes at its times, time messages, and a seek that works."""
    bag = _record(tmp_path)
    topics, recorded = _recorded(bag)
    port = free_port()
    replay = subprocess.Popen(
        [str(PACKAGE_LIB / 'replay'), str(bag), '--foxglove-port', str(port), '--rate', '2'],
        env=make_ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        client = FoxgloveClient(f'ws://127.0.0.1:{port}', timeout=TIMEOUT_S)
        try:
            served = topics - {'/release', '/reefing_cut'}  # commands are left out by default
            client.wait_for_channels(served, TIMEOUT_S)
            assert set(client.channels) == served
            assert {'time', 'playbackControl'} <= set(client.server_info['capabilities'])
            channel = client.channels['/cargo/pose']
            assert (channel['encoding'], channel['schemaEncoding']) == ('cdr', 'ros2msg')
            client.subscribe('/cargo/pose', '/phase')
            client.wait_for(lambda: len(client.messages['/cargo/pose']) >= 30, TIMEOUT_S,
                            '30 cargo/pose messages')
            first = list(client.messages['/cargo/pose'])
            start = recorded['/cargo/pose'][0][0]
            end = recorded['/cargo/pose'][-1][0]
            seek = start + (end - start) * 3 // 4
            client.playback_control(play=True, speed=4.0, seek_ns=seek, request_id='seek-1')
            client.wait_for(lambda: any(s['request_id'] == 'seek-1'
                                        for s in client.playback_states), TIMEOUT_S,
                            'the playback state of the seek')
            state = [s for s in client.playback_states if s['request_id'] == 'seek-1'][0]
            assert state['did_seek'] and state['current_time'] == seek
            assert state['speed'] == 4.0 and state['status'] == 'playing'
            client.wait_for(lambda: any(t >= seek for t, _ in client.messages['/cargo/pose']
                                        [len(first):]), TIMEOUT_S, 'messages after the seek')
            client.wait_for(lambda: any(s['status'] == 'ended' for s in client.playback_states),
                            TIMEOUT_S, 'the end of the log')
            # (the state comes on the control queue, the data on its own: it may overtake)
            client.wait_for(lambda: client.messages['/cargo/pose'][-1][0] == end, TIMEOUT_S,
                            'the last pose')
        finally:
            client.close()
    finally:
        replay.send_signal(signal.SIGINT)
        out, err = replay.communicate(timeout=30)
    assert replay.returncode == 0, out + err
    assert 'served' in err and 'Traceback' not in err
    # Byte-identical to the log, at the log's times, in order; after the seek, from its time.
    log = dict(recorded['/cargo/pose'])
    received = client.messages['/cargo/pose']
    assert all(log[t] == data for t, data in received)
    assert [t for t, _ in first] == [t for t, _ in recorded['/cargo/pose'][:len(first)]]
    after = received[len(first):]
    jump = next(i for i, (t, _) in enumerate(after) if t >= seek)
    assert after[jump][0] == min(t for t, _ in recorded['/cargo/pose'] if t >= seek)
    assert [t for t, _ in after[jump:]] == sorted(t for t, _ in recorded['/cargo/pose']
                                                  if t >= seek)
    # The latched phase came at once, and again at the seek (its last value before it).
    assert len(client.messages['/phase']) >= 2
    times = client.times
    assert times and all(start <= t <= recorded['/clock'][-1][0] for t in times)


def test_replay_port_in_use_is_one_line(tmp_path, run_main):
    """A taken port is a one-line error naming it, exit 1, no traceback."""
    bag = _record(tmp_path)
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = run_main(['replay', bag, '--foxglove-port', port])
    assert result.returncode == 1, str(result)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f'127.0.0.1:{port}' in lines[0], str(result)
    bad = run_main(['replay', bag, '--foxglove-port', '70000'])
    assert bad.returncode == 2 and '70000 is not a TCP port' in bad.stderr, str(bad)


def test_sigint_stops_a_replay_started_with_sigint_ignored(tmp_path):
    """A script's `replay ... &` starts it with SIGINT ignored: SIGINT still stops it."""
    bag = _record(tmp_path)
    replay = subprocess.Popen(
        [str(PACKAGE_LIB / 'replay'), str(bag), '--foxglove-port', str(free_port())],
        env=make_ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        line = replay.stdout.readline()
        while line and not line.startswith('replay: serving '):  # (the commands' note first)
            line = replay.stdout.readline()
        assert line.startswith('replay: serving '), line
        replay.send_signal(signal.SIGINT)
        out, err = replay.communicate(timeout=30)
    finally:
        if replay.poll() is None:
            replay.kill()
            replay.communicate()
    assert replay.returncode == 0, out + err
    assert 'served' in err and 'Traceback' not in err
