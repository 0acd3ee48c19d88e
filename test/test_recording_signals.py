"""close() from a signal handler (the node's SIGINT/SIGTERM path), and what a SIGKILL loses."""

import json
import signal
import struct
import subprocess
import sys
import textwrap
import time

from mcap.reader import make_reader
from para2body_ros.recording.bag import read_metadata_yaml
from para2body_ros.recording.recover import recover
import pytest
from rosbags.highlevel import AnyReader

NS = 1_000_000_000

CHILD = textwrap.dedent("""
    import json, signal, sys
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64
    from para2body_ros.recording import RunRecorder
    rec = RunRecorder(sys.argv[1], 'signalled')
    rec.add_topic('/x', 'std_msgs/msg/Float64')

    def stop(signum, frame):
        clean = rec.close()
        s = rec.stats()
        print(json.dumps({'clean': clean, 'queued': s.queued, 'written': s.written,
                          'left': len(rec._queue)}), flush=True)
        sys.exit(0)

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    data = serialize_message(Float64(data=1.0))
    i = 0
    while True:  # no sleep: the signal lands inside write() most of the time
        rec.write('/x', data, i)
        i += 1
        if i == 20_000:
            print('ready', flush=True)
""")


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_close_in_a_signal_handler_finishes_the_file(tmp_path, ros_env, signum):
    child = subprocess.Popen([sys.executable, '-c', CHILD, str(tmp_path / 'runs')],
                             env=ros_env, cwd=tmp_path, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == 'ready'
        time.sleep(0.2)
        child.send_signal(signum)
        out, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    assert child.returncode == 0, err
    result = json.loads(out.strip().splitlines()[-1])
    assert result['clean'] is True and result['left'] == 0
    # The handler may interrupt write() between queueing a message and counting it.
    assert result['written'] - result['queued'] in (0, 1)
    bag = tmp_path / 'runs' / 'signalled'
    with open(bag / 'signalled_0.mcap', 'rb') as f:
        reader = make_reader(f)
        assert reader.get_summary().statistics.message_count == result['written']
        assert sum(1 for _ in reader.iter_messages()) == result['written']
    assert read_metadata_yaml(bag)['message_count'] == result['written']
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == result['written']


KILLED = textwrap.dedent("""
    import mmap, os, struct, sys, time
    from rclpy.serialization import serialize_message
    from geometry_msgs.msg import PoseStamped
    from rosgraph_msgs.msg import Clock
    from para2body_ros.recording import RunRecorder
    rec = RunRecorder(sys.argv[1], 'killed')
    step_s = float(sys.argv[3])  # wall time a 1 ms step costs besides recording
    shared = mmap.mmap(os.open(sys.argv[2], os.O_RDWR), 16)
    rec.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    state = [f'/body{k}/pose' for k in range(12)]
    for topic in state:
        rec.add_topic(topic, 'geometry_msgs/msg/PoseStamped')
    pose = PoseStamped()
    pose.header.frame_id = 'map'
    t = 0
    print('ready', flush=True)
    while True:  # sim_node's mix: /clock every 1 ms step, 12 state topics at 50 Hz
        t += 1_000_000
        rec.write('/clock', serialize_message(Clock()), t)
        if t % 20_000_000 == 0:
            pose.pose.position.z = 1000.0 - t * 1e-9
            data = serialize_message(pose)
            for topic in state:
                rec.write(topic, data, t)
        # What was written, and how many messages the recorder says are on disk, for the parent.
        struct.pack_into('<QQ', shared, 0, t, rec.stats().durable)
        end = time.perf_counter() + step_s
        while time.perf_counter() < end:
            pass
""")


@pytest.mark.parametrize('step_s', [0.0, 30e-6], ids=['flat out', 'physics-sized steps'])
def test_sigkill_loses_at_most_one_second_of_sim_time(tmp_path, ros_env, step_s):
    shared = tmp_path / 'written'
    shared.write_bytes(bytes(16))
    child = subprocess.Popen(
        [sys.executable, '-c', KILLED, str(tmp_path / 'runs'), str(shared), str(step_s)],
        env=ros_env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == 'ready', child.stderr.read()
        # Killed once it has written 5 s of sim time at least 3 s into the run (a loaded
        # machine may give it the cores late: wait for the writes, not for a time).
        start, deadline = time.monotonic(), time.monotonic() + 120.0
        while time.monotonic() < deadline and (
                time.monotonic() - start < 3.0
                or struct.unpack('<QQ', shared.read_bytes())[0] <= 5 * NS):
            time.sleep(0.05)
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
        child.communicate()
    assert child.returncode == -signal.SIGKILL
    written, durable = struct.unpack('<QQ', shared.read_bytes())
    assert written > 5 * NS  # it ran faster than real time
    bag = tmp_path / 'runs' / 'killed'
    assert not (bag / 'metadata.yaml').exists()
    result = recover(bag)
    with open(result.output, 'rb') as f:
        times = sorted(m.log_time for _, _, m in make_reader(f).iter_messages())
    clock = sorted(set(times))
    assert clock == [k * 1_000_000 for k in range(1, len(clock) + 1)]  # a prefix, no gap
    lost = written - times[-1]
    assert lost <= NS, f'{lost / NS:.3f} s of sim time lost of {written / NS:.1f} s written'
    # Every message the recorder reported durable survived the kill, and the recovered bag
    # reads in rosbags (no ROS) as in the mcap reader.
    assert durable > 0 and result.messages == len(times) >= durable
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == result.messages
