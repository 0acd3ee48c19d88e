"""Unusable record directories and full disks: clear errors, no exception mid-run, no data lost."""

import contextlib
import json
import os
import subprocess
import sys
import textwrap
import time

from helpers.recording_samples import sample, TOPICS
from mcap.reader import make_reader
from para2body_ros.recording import RecordingError, RunRecorder
from para2body_ros.recording.bag import read_metadata_yaml
from para2body_ros.recording.reader import RunLog
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from std_msgs.msg import UInt8MultiArray

STEP_NS = 10_000_000


def _payload(i):
    # Incompressible, so the file grows as fast as the data.
    return serialize_message(UInt8MultiArray(data=list(os.urandom(600)) + [i % 256]))


@contextlib.contextmanager
def _tmpfs(path, options):
    """Mount a tmpfs at path, or skip the test where mounting is not permitted."""
    path.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', options, 'tmpfs', str(path)],
                          capture_output=True, text=True, check=False)
    if done.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {done.stderr.strip()}')
    try:
        yield path
    finally:
        subprocess.run(['umount', '-l', str(path)], check=False)


def test_record_dir_below_a_file_is_refused_with_path_and_reason(tmp_path):
    blocker = tmp_path / 'not_a_dir'
    blocker.write_text('x')
    with pytest.raises(RecordingError) as info:
        RunRecorder(blocker / 'runs', 'r1')
    assert str(blocker / 'runs') in str(info.value)
    assert 'Not a directory' in str(info.value) or 'File exists' in str(info.value)


def test_record_dir_that_is_a_file_is_refused(tmp_path):
    blocker = tmp_path / 'runs'
    blocker.write_text('x')
    with pytest.raises(RecordingError, match='runs'):
        RunRecorder(blocker, 'r1')


def test_read_only_record_dir_is_refused(tmp_path):
    if os.geteuid() != 0:
        runs = tmp_path / 'runs'
        runs.mkdir()
        runs.chmod(0o500)
        with pytest.raises(RecordingError, match='Permission denied') as info:
            RunRecorder(runs, 'r1')
        runs.chmod(0o700)
    else:
        # root ignores permission bits: use a read-only file system instead.
        with _tmpfs(tmp_path / 'runs', 'ro,size=64k') as runs:
            with pytest.raises(RecordingError, match='Read-only file system') as info:
                RunRecorder(runs, 'r1')
    assert str(tmp_path / 'runs') in str(info.value)


def _fill(rec, limit=100_000):
    """Write until the recorder reports a fault; return how many writes it accepted."""
    accepted = 0
    for i in range(limit):
        if rec.write('/data', _payload(i), i * STEP_NS):
            accepted += 1
        elif rec.fault is not None:
            break
        if i % 50 == 0:
            # Let the writer catch up, as a real-time node would.
            time.sleep(0.01)
    return accepted


def _check_readable(rec):
    """Check the sealed file and bag are readable; return the number of messages they hold."""
    with open(rec.mcap_path, 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [m for _, _, m in reader.iter_messages()]
    assert summary.statistics.message_count == len(messages)
    for i, message in enumerate(messages):
        assert message.log_time == i * STEP_NS
        assert deserialize_message(message.data, UInt8MultiArray).data[-1] == i % 256
    with AnyReader([rec.mcap_path]) as reader:
        assert sum(1 for _ in reader.messages()) == len(messages)
    return len(messages)


def test_full_disk_mid_run_is_recorded_not_raised(tmp_path):
    faults = []
    with _tmpfs(tmp_path / 'small', 'size=256k') as small:
        rec = RunRecorder(small, 'full', chunk_duration_ns=200_000_000, on_fault=faults.append)
        rec.add_topic('/data', 'std_msgs/msg/UInt8MultiArray')
        rec.add_metadata('config', {'k': 'v'})
        accepted = _fill(rec)
        assert rec.fault is not None, 'the disk never filled'
        assert 'No space left on device' in str(rec.fault)
        assert str(rec.mcap_path) in str(rec.fault)
        assert faults == [rec.fault]
        assert rec.write('/data', _payload(0), 10 ** 12) is False  # still no exception
        assert rec.close() is False
        stats = rec.stats()
        assert stats.durable > 0 and stats.dropped > 0
        kept = _check_readable(rec)
        assert kept == stats.durable <= accepted
        meta = read_metadata_yaml(rec.bag_dir)
        assert meta['message_count'] == kept
        with AnyReader([rec.bag_dir]) as reader:
            assert sum(1 for _ in reader.messages()) == kept


FSIZE_CHILD = textwrap.dedent("""
    import json, os, resource, signal, sys, time
    from rclpy.serialization import serialize_message
    from std_msgs.msg import UInt8MultiArray
    from para2body_ros.recording import RunRecorder
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # get EFBIG instead of being killed
    resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, resource.RLIM_INFINITY))
    rec = RunRecorder(sys.argv[1], 'capped', chunk_duration_ns=200_000_000)
    rec.add_topic('/data', 'std_msgs/msg/UInt8MultiArray')
    accepted = 0
    for i in range(20_000):
        msg = UInt8MultiArray(data=list(os.urandom(600)) + [i % 256])
        if rec.write('/data', serialize_message(msg), i * 10_000_000):
            accepted += 1
        elif rec.fault is not None:
            break
        if i % 50 == 0:
            time.sleep(0.01)
    clean = rec.close()
    s = rec.stats()
    print(json.dumps({'fault': str(rec.fault), 'clean': clean, 'accepted': accepted,
                      'durable': s.durable, 'dropped': s.dropped}))
""")


def test_file_size_limit_mid_run_is_recorded_not_raised(tmp_path, ros_env):
    done = subprocess.run([sys.executable, '-c', FSIZE_CHILD, str(tmp_path / 'runs')],
                          env=ros_env, cwd=tmp_path, capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert 'File too large' in result['fault']
    assert result['clean'] is False and result['durable'] > 0

    class Rec:
        mcap_path = tmp_path / 'runs' / 'capped' / 'capped_0.mcap'
        bag_dir = tmp_path / 'runs' / 'capped'

    assert Rec.mcap_path.stat().st_size <= 300_000
    assert _check_readable(Rec) == result['durable']
    assert read_metadata_yaml(Rec.bag_dir)['message_count'] == result['durable']


def test_a_long_run_on_a_small_disk_ends_sealed_with_summary_and_metadata(tmp_path):
    """About 250 chunks on 10 MB: the reserve grows with the summary, which still fits."""
    faults = []
    with _tmpfs(tmp_path / 'small', 'size=10m') as small:
        rec = RunRecorder(small, 'long', chunk_duration_ns=100_000_000, on_fault=faults.append)
        for topic, (type_name, _, qos) in TOPICS.items():
            rec.add_topic(topic, type_name, qos)
        rec.add_topic('/data', 'std_msgs/msg/UInt8MultiArray')
        rec.add_metadata('para2body_ros/config', {'case': '1', 'mass_kg': '100.0'})
        variants = {topic: [serialize_message(sample(topic, i, i * STEP_NS)) for i in range(7)]
                    for topic in TOPICS}
        written = 0
        for i in range(200_000):
            t = i * STEP_NS
            for topic, data in variants.items():
                rec.write(topic, data[i % 7], t)
            payload = UInt8MultiArray(data=list(os.urandom(3000)))
            if not rec.write('/data', serialize_message(payload), t) and rec.fault:
                break
            written += len(variants) + 1
            if i % 20 == 0:
                time.sleep(0.002)  # the writer's share, as a real-time node leaves it
        assert rec.fault is not None and 'No space left on device' in str(rec.fault)
        assert faults == [rec.fault]
        assert rec.close() is False
        stats = rec.stats()
        assert stats.chunks >= 200, stats
        with open(rec.mcap_path, 'rb') as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            assert summary is not None and summary.statistics is not None
            count = sum(1 for _ in reader.iter_messages())
        assert count == summary.statistics.message_count == stats.durable > 0
        assert len(summary.chunk_indexes) == stats.chunks
        assert read_metadata_yaml(rec.bag_dir)['message_count'] == count
        with RunLog(rec.bag_dir) as log:  # what analyze opens: not 'truncated'
            assert log.check() == count
        with AnyReader([rec.bag_dir]) as reader:
            assert sum(1 for _ in reader.messages()) == count
        assert not rec.reserve_path.exists()


def test_the_reserve_stays_ahead_of_what_finishing_the_file_needs(tmp_path):
    rec = RunRecorder(tmp_path / 'runs', 'many', chunk_duration_ns=20_000_000)
    for topic, (type_name, _, qos) in TOPICS.items():
        rec.add_topic(topic, type_name, qos)
    rec.add_metadata('para2body_ros/config', {'case': '1'})
    sizes = []
    for i in range(3000):
        t = i * STEP_NS
        for topic in TOPICS:
            rec.write(topic, serialize_message(sample(topic, i, t)), t)
        if i % 300 == 0:
            time.sleep(0.05)
            sizes.append(rec.reserve_path.stat().st_size)
    time.sleep(0.2)
    chunks = rec.stats().chunks
    reserve = rec.reserve_path.stat().st_size
    assert rec.close()
    assert chunks >= 1000 and rec.stats().chunks in (chunks, chunks + 1)
    assert sizes == sorted(sizes) and sizes[-1] > sizes[0] >= 64 * 1024  # it grew
    with open(rec.mcap_path, 'rb') as f:
        summary = make_reader(f).get_summary()
    rosbag2, = (m for m in summary.metadata_indexes if m.name == 'rosbag2')
    # What finishing wrote: the rosbag2 record, data end, summary, footer; and metadata.yaml.
    needed = (rec.mcap_path.stat().st_size - rosbag2.offset
              + (rec.bag_dir / 'metadata.yaml').stat().st_size)
    assert needed <= reserve < 4 * needed, (needed, reserve)
