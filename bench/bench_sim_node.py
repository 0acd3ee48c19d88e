"""
Benchmark of ``sim_node``: real-time factor flat out, and step timing jitter in real time.

1. As fast as possible (``real_time_factor: 0``), case 1 released after 1 s, to the ground at
   the default step of 1 ms (and at 5 ms, for comparison), every topic at 50 Hz of sim time
   (``publish_rate_hz`` and ``clock_rate_hz`` 50), and again with the default
   ``clock_rate_hz`` of 1000 Hz. Baseline in the same run: the bare physics core stepping the
   same drop in a loop. Goal: RTF >= 50. At 1 ms with all topics at 50 Hz, also in a wind
   profile (``wind_profile_file``, a 30-row CSV): its ratio to the still-air run, and both
   against the baseline, to compare with a run of this benchmark on an older tree.
2. Real time (``real_time_factor: 1``, 1 ms step) for a few seconds: the lateness of each step
   against its wall-clock schedule (step k is due k ms after the anchor) and the deviation of
   the wall time between steps from 1 ms, p50 and p99. Baseline in the same run: a bare rclpy
   timer on the steady clock at 1 kHz with an empty callback. Goal: p99 <= 2 ms.

The node runs in this process on a SingleThreadedExecutor, with no subscribers (DDS on
loopback) and without recording (``bench_recording_node.py`` measures the recording). Run
``python bench/bench_sim_node.py`` (``--quick``: shorter real-time window).
"""

import argparse
import math
import os
import tempfile
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # never leave this machine
os.environ.pop('ROS_LOCALHOST_ONLY', None)
os.environ.setdefault('ROS_DOMAIN_ID', '97')  # a domain of its own, clear of the default 0

import numpy as np  # noqa: E402
from para2body_ros.physics import Simulator, table1  # noqa: E402
from para2body_ros.ros.sim_node import SimNode  # noqa: E402
import rclpy  # noqa: E402
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

DT = 0.001
ALTITUDE = 457.2


def bare_core(dt=DT):
    """Step case 1 (released at 1 s) to the ground with the core alone; return (sim s, wall s)."""
    sim = Simulator(table1.case(1), released=False, initial_altitude=ALTITUDE)
    start = time.perf_counter()
    while sim.landing is None:
        if sim.release_time is None and sim.t + 0.5 * dt >= 1.0:
            sim.release()
            sim.reefing_cut()
        sim.step(dt)
    return sim.t, time.perf_counter() - start


def write_profile(directory):
    """Write a 30-row wind profile (a veering, strengthening wind) as CSV; return its path."""
    path = os.path.join(directory, 'profile.csv')
    with open(path, 'w') as stream:
        stream.write('altitude_m,east_mps,north_mps\n')
        for i in range(30):
            stream.write(f'{20.0 * i},{2.0 + 0.2 * i},{-1.0 + 0.1 * i}\n')
    return path


def node_flat_out(clock_rate_hz, dt=DT, **extra):
    """Run the node as fast as possible to the ground; return (sim s, wall s)."""
    node = SimNode(parameter_overrides=[
        Parameter('real_time_factor', value=0.0), Parameter('pause_at_landing', value=True),
        Parameter('publish_rate_hz', value=50.0), Parameter('clock_rate_hz', value=clock_rate_hz),
        Parameter('step_size_s', value=dt), Parameter('record', value=False)]
        + [Parameter(name, value=value) for name, value in extra.items()])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        start = time.perf_counter()
        while not node.paused:
            executor.spin_once(timeout_sec=0.1)
        wall = time.perf_counter() - start
        return node.now_ns / 1e9, wall
    finally:
        executor.shutdown()
        node.destroy_node()


def node_real_time(duration):
    """Run the node in real time; return the lateness of its steps (ns), after a warm-up."""
    node = SimNode(parameter_overrides=[
        Parameter('real_time_factor', value=1.0), Parameter('step_size_s', value=DT),
        Parameter('auto_release_time', value=0.5), Parameter('record', value=False)])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        deadline = time.monotonic() + duration + 0.5
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        lateness = np.array(node.step_lateness_ns(), dtype=float)
        return lateness[500:]  # the first 0.5 s: start-up and release
    finally:
        executor.shutdown()
        node.destroy_node()


def bare_timer(duration):
    """Run an empty 1 kHz steady timer; return the wall times of its callbacks (ns)."""
    node = rclpy.create_node('bench_bare_timer')
    stamps = []
    timer = node.create_timer(DT, lambda: stamps.append(time.monotonic_ns()),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
    finally:
        node.destroy_timer(timer)
        executor.shutdown()
        node.destroy_node()
    # The first 0.5 s (start-up) by time: on a loaded machine the timer fires far below 1 kHz.
    start = stamps[0] + 500 * DT * 1e9 if stamps else 0
    return np.array([stamp for stamp in stamps if stamp >= start], dtype=float)


def percentiles(values_ns):
    """Return (p50, p99) of values in ns, in ms (NaN when there are none)."""
    if len(values_ns) == 0:
        return math.nan, math.nan
    return np.percentile(values_ns, 50) / 1e6, np.percentile(values_ns, 99) / 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='2 s of real time, not 5 s')
    args = parser.parse_args()
    rclpy.init()
    try:
        for dt in (DT, 0.005):
            sim_s, wall = bare_core(dt)
            core_rtf = sim_s / wall
            print(f'As fast as possible, case 1 to the ground ({sim_s:.1f} s of sim time, '
                  f'step {dt * 1e3:g} ms{", the default" if dt == DT else ""}):')
            print(f'  bare physics core loop                  RTF {core_rtf:7.1f}  (baseline)')
            for clock in (50.0, 1000.0):
                sim_s, wall = node_flat_out(clock, dt)
                rtf = sim_s / wall
                print(f'  sim_node, topics 50 Hz, /clock {clock:4.0f} Hz  RTF {rtf:7.1f}  '
                      f'= {rtf / core_rtf:.2f} x baseline  (goal >= 50: '
                      f'{"met" if rtf >= 50 else "NOT met"})')
        sim_s, wall = bare_core(DT)
        core_rtf = sim_s / wall
        print('As fast as possible, 1 ms step, every topic at 50 Hz (/clock too):')
        print(f'  bare physics core loop                  RTF {core_rtf:7.1f}  (baseline)')
        still = None
        with tempfile.TemporaryDirectory() as directory:
            for label, extra in (('still air', {}),
                                 ('wind profile', {'wind_profile_file':
                                                   write_profile(directory)})):
                try:
                    sim_s, wall = node_flat_out(50.0, DT, **extra)
                except Exception as exc:  # noqa: BLE001 - an older node without the parameter
                    print(f'  sim_node, {label:12s}  not run: {exc}')
                    continue
                rtf = sim_s / wall
                still = rtf if still is None else still
                print(f'  sim_node, {label:12s}                RTF {rtf:7.1f}  = '
                      f'{rtf / core_rtf:.3f} x baseline, {rtf / still:.3f} x still air')
        duration = 2.0 if args.quick else 5.0
        print(f'Real time (real_time_factor 1, step 1 ms, {duration:g} s), p50 / p99 in ms:')
        bare = np.abs(np.diff(bare_timer(duration)) - DT * 1e9)
        lateness = node_real_time(duration)
        node = np.abs(np.diff(lateness))  # |interval - 1 ms|: the schedule is 1 ms apart
        print('  bare 1 kHz steady timer   |interval - 1 ms| %6.3f / %6.3f  (baseline)'
              % percentiles(bare))
        print('  sim_node                  |interval - 1 ms| %6.3f / %6.3f  = %.2f x baseline'
              % (percentiles(node) + (percentiles(node)[1] / percentiles(bare)[1],)))
        p50, p99 = percentiles(lateness)
        print(f'  sim_node                  lateness vs schedule {p50:6.3f} / {p99:6.3f}  '
              f'(goal p99 <= 2 ms: {"met" if p99 <= 2.0 else "NOT met"})')
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
