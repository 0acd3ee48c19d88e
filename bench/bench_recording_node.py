"""
Benchmark of recording in ``sim_node``: RTF with and without it, bytes per simulated second.

1. As fast as possible (``real_time_factor: 0``), case 1 released after 1 s, to the ground,
   step 1 ms, every topic at 50 Hz of sim time (``publish_rate_hz`` and ``clock_rate_hz`` 50),
   and again with the default ``/clock`` rate of 1000 Hz: the node with ``record: false`` and
   ``record: true``, alternating in the same run (best of ``--repeat``). Printed: RTF, the
   ratio, the wall time each recorded message adds (serialisation and queueing in the executor
   thread, plus the background writer's share of the GIL), messages and bytes per simulated
   second on disk, and the time ``close`` takes at the end (last chunk, summary,
   ``metadata.yaml``). Baseline in the same run: the bare physics core stepping the same drop
   in a loop (goal: ``record: true`` at the default rates RTF >= 50).
2. Real time (``real_time_factor: 1``, step 1 ms, a few seconds, default rates): the lateness
   of the steps against their wall-clock schedule, p50 / p99 / max, without and with recording
   (whether writing stalls stepping; chunks close every second of sim time).
3. ``reset`` while recording: wall time of the call (closes one log, opens the next).

The node runs in this process on a SingleThreadedExecutor, no subscribers, DDS on loopback,
logs in a temporary directory. Run ``python bench/bench_recording_node.py`` (``--quick``:
one repetition, 2 s of real time).
"""

import argparse
import os
from pathlib import Path
import shutil
import tempfile
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # never leave this machine
os.environ.pop('ROS_LOCALHOST_ONLY', None)
os.environ.setdefault('ROS_DOMAIN_ID', '97')  # a domain of its own, clear of the default 0

import numpy as np  # noqa: E402
from para2body_ros.physics import Simulator, table1  # noqa: E402
from para2body_ros.ros.sim_node import SimNode  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

DT = 0.001


def bare_core():
    """Step case 1 (released at 1 s) to the ground with the core alone; return the RTF."""
    sim = Simulator(table1.case(1), released=False, initial_altitude=457.2)
    start = time.perf_counter()
    while sim.landing is None:
        if sim.release_time is None and sim.t + 0.5 * DT >= 1.0:
            sim.release()
            sim.reefing_cut()
        sim.step(DT)
    return sim.t / (time.perf_counter() - start)


def _node(record, record_dir, **params):
    overrides = [Parameter('record', value=record), Parameter('record_dir', value=record_dir),
                 Parameter('step_size_s', value=DT)]
    overrides += [Parameter(name, value=value) for name, value in params.items()]
    return SimNode(parameter_overrides=overrides)


def flat_out(record, record_dir, clock_rate_hz):
    """Run to the ground as fast as possible; return a dict of figures."""
    node = _node(record, record_dir, real_time_factor=0.0, pause_at_landing=True,
                 publish_rate_hz=50.0, clock_rate_hz=clock_rate_hz)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        start = time.perf_counter()
        while not node.paused:
            executor.spin_once(timeout_sec=0.1)
        wall = time.perf_counter() - start
        sim_s = node.now_ns / 1e9
        out = {'sim_s': sim_s, 'wall_s': wall, 'rtf': sim_s / wall}
        if record:
            log = node.run_log
            messages = log.handed
            mcap = log.recorder.mcap_path
            start = time.perf_counter()
            assert node.close_run_log(), 'the log was not finished cleanly'
            out.update(messages=messages, close_s=time.perf_counter() - start,
                       bytes=mcap.stat().st_size)
        return out
    finally:
        executor.shutdown()
        node.destroy_node()


def real_time(record, record_dir, duration):
    """Run in real time; return the lateness of the steps after a 0.5 s warm-up (ns)."""
    node = _node(record, record_dir, real_time_factor=1.0, auto_release_time=0.5)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        deadline = time.monotonic() + duration + 0.5
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        return np.array(node.step_lateness_ns(), dtype=float)[500:]
    finally:
        executor.shutdown()
        node.destroy_node()


def reset_cost(record_dir, seconds=5.0):
    """Record ``seconds`` of sim time flat out, then time a reset; return wall s."""
    node = _node(True, record_dir, real_time_factor=0.0)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while node.now_ns < seconds * 1e9:
            executor.spin_once(timeout_sec=0.1)
        start = time.perf_counter()
        node._runs.on_reset(Trigger.Request(), Trigger.Response())
        return time.perf_counter() - start
    finally:
        executor.shutdown()
        node.destroy_node()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='one repetition, 2 s real time')
    parser.add_argument('--repeat', type=int, default=2, help='repetitions of each flat-out run')
    args = parser.parse_args()
    repeat = 1 if args.quick else args.repeat
    record_dir = Path(tempfile.mkdtemp(prefix='bench_recording_node_'))
    rclpy.init()
    try:
        print('As fast as possible, case 1 to the ground, step 1 ms, state topics 50 Hz '
              f'(best of {repeat}):')
        for clock in (50.0, 1000.0):
            runs = {False: [], True: []}
            core = 0.0
            for _ in range(repeat):
                core = max(core, bare_core())
                for record in (False, True):
                    runs[record].append(flat_out(record, str(record_dir), clock))
            off = max(runs[False], key=lambda r: r['rtf'])
            on = max(runs[True], key=lambda r: r['rtf'])
            print(f'  bare physics core loop RTF {core:6.1f} (baseline); sim_node record false '
                  f'{off["rtf"] / core:.2f} x, record true {on["rtf"] / core:.2f} x '
                  f'(goal RTF >= 50: {"met" if on["rtf"] >= 50 else "NOT met"})')
            per_msg_us = (on['wall_s'] / on['sim_s'] - off['wall_s'] / off['sim_s']) \
                * on['sim_s'] / on['messages'] * 1e6
            print(f'  /clock {clock:4.0f} Hz: record false RTF {off["rtf"]:6.1f} | record true '
                  f'RTF {on["rtf"]:6.1f} = {on["rtf"] / off["rtf"]:.2f} x  | '
                  f'{per_msg_us:5.1f} us wall time per recorded message')
            print(f'                {on["messages"] / on["sim_s"]:7.0f} messages and '
                  f'{on["bytes"] / on["sim_s"] / 1e3:6.1f} kB per simulated s on disk '
                  f'({on["bytes"] / on["messages"]:.1f} B per message, zstd); '
                  f'close {on["close_s"] * 1e3:.0f} ms')
        duration = 2.0 if args.quick else 5.0
        print(f'Real time (real_time_factor 1, step 1 ms, /clock 1000 Hz, {duration:g} s): '
              'step lateness vs schedule, ms')
        for record in (False, True):
            lateness = real_time(record, str(record_dir), duration)
            p50, p99 = np.percentile(lateness, [50, 99]) / 1e6
            print(f'  record {str(record).lower():5}  p50 {p50:6.3f}  p99 {p99:6.3f}  '
                  f'max {lateness.max() / 1e6:6.3f}  (goal p99 <= 2 ms: '
                  f'{"met" if p99 <= 2.0 else "NOT met"})')
        cost = reset_cost(str(record_dir))
        print(f'reset after 5 s of sim time flat out (close one log, open the next): '
              f'{cost * 1e3:.1f} ms')
    finally:
        rclpy.try_shutdown()
        shutil.rmtree(record_dir, ignore_errors=True)


if __name__ == '__main__':
    main()
