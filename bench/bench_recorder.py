"""
Cost of RunRecorder.write, against the same loop without recording.

The loop serialises a realistic set of messages per simulated step (clock, tension, two poses,
a marker array every 5th step) with rclpy, then either hands them to the recorder or drops
them. Printed: time per message on the caller side for both (with recording it includes the
waits for a writer that falls behind by more than ``max_lag_ns`` of sim time), the whole
loop's wall time for both and their ratio (the fair figure: the writer's work is done either
way), the background writer's drain time after the loop, and bytes per message and per
simulated second on disk.

Run: ``python bench/bench_recorder.py [--steps N] [--dt-ms MS]``.
"""

import argparse
import shutil
import tempfile
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from para2body_ros.recording import RunRecorder
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from visualization_msgs.msg import Marker, MarkerArray

TOPICS = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/line/tension': 'std_msgs/msg/Float64',
    '/cargo/pose': 'geometry_msgs/msg/PoseStamped',
    '/canopy/pose': 'geometry_msgs/msg/PoseStamped',
    '/markers': 'visualization_msgs/msg/MarkerArray',
}


def _step_messages(i, t_ns):
    stamp = Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
    out = [('/clock', Clock(clock=stamp)), ('/line/tension', Float64(data=1000.0 + i))]
    for topic, z in (('/cargo/pose', 1000.0 - 0.01 * i), ('/canopy/pose', 1010.0 - 0.01 * i)):
        msg = PoseStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = 'map'
        msg.pose.position.z = z
        msg.pose.orientation.w = 1.0
        out.append((topic, msg))
    if i % 5 == 0:
        markers = []
        for k in range(2):
            m = Marker()
            m.header.stamp = stamp
            m.header.frame_id = 'map'
            m.id = k
            m.type = Marker.SPHERE
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = 1.0
            markers.append(m)
        out.append(('/markers', MarkerArray(markers=markers)))
    return out


def _loop(steps, dt_ns, sink):
    """Run the step loop; return (seconds spent in sink calls, messages)."""
    spent = 0.0
    count = 0
    for i in range(steps):
        t = i * dt_ns
        for topic, msg in _step_messages(i, t):
            data = serialize_message(msg)
            start = time.perf_counter()
            sink(topic, data, t)
            spent += time.perf_counter() - start
            count += 1
    return spent, count


def main():
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--steps', type=int, default=20_000)
    parser.add_argument('--dt-ms', type=float, default=10.0)
    args = parser.parse_args()
    dt_ns = int(args.dt_ms * 1e6)

    start = time.perf_counter()
    base_spent, count = _loop(args.steps, dt_ns, lambda topic, data, t: None)
    base_total = time.perf_counter() - start

    tmp = tempfile.mkdtemp(prefix='bench_recorder_')
    try:
        rec = RunRecorder(tmp, 'bench')
        for topic, type_name in TOPICS.items():
            rec.add_topic(topic, type_name)
        start = time.perf_counter()
        rec_spent, _ = _loop(args.steps, dt_ns, rec.write)
        loop_end = time.perf_counter()
        rec.close()
        drain = time.perf_counter() - loop_end
        total = time.perf_counter() - start
        stats = rec.stats()
        size = rec.mcap_path.stat().st_size
    finally:
        shutil.rmtree(tmp)

    sim_s = args.steps * dt_ns / 1e9
    print(f'messages: {count} over {sim_s:.1f} s of sim time ({args.steps} steps)')
    print(f'caller cost per message, no recording: {base_spent / count * 1e6:.3f} us')
    print(f'caller cost per message, recording:    {rec_spent / count * 1e6:.3f} us')
    print(f'ratio recording / no recording:        {rec_spent / max(base_spent, 1e-12):.1f}')
    print(f'whole loop (building + serialising messages): {base_total:.2f} s without recording, '
          f'{total:.2f} s with (of which writer drain after the loop: {drain:.3f} s)')
    print(f'ratio whole loop recording / no recording: {total / base_total:.2f}')
    print(f'written {stats.written}, dropped {stats.dropped}, chunks {stats.chunks}')
    print(f'file: {size} bytes, {size / count:.1f} bytes/message, '
          f'{size / sim_s / 1024:.1f} KiB per simulated second')


if __name__ == '__main__':
    main()
