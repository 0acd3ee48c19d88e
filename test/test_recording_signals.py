"""close() from a signal handler, as the node's SIGINT/SIGTERM shutdown path will call it."""

import json
import signal
import subprocess
import sys
import textwrap
import time

from mcap.reader import make_reader
import pytest
from rosbags.highlevel import AnyReader

from para2body_ros.recording.bag import read_metadata_yaml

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
