"""
Benchmark of ``sim_node`` on the spatial model against the planar node it replaced.

Both nodes fly case 1 (released after 1 s) to the ground as fast as possible
(``real_time_factor: 0``), step 1 ms, state topics at 50 Hz of sim time, ``/clock`` at 50 Hz
(every topic at 50 Hz) and at its default 1000 Hz, with ``record`` false and true. The current
node flies in still air and in a wind profile (``wind_profile_file``, the 30-row CSV of
``bench_sim_node.py``); the planar node has no wind. Baseline in the same run: the planar node
of ``--baseline`` (default ``90ce879``, extracted with ``git archive``). Goals: the current node
>= 0.85 x the baseline, wind off and on; ``record: true`` at the default rates RTF >= 50.

Each node runs in a worker process of its own (``PYTHONPATH`` = its source tree), both started
once and driven alternately, run by run, so that the machine's load falls on both alike. Printed
per configuration: the median RTF of each and the median of the per-pair ratios, of the RTF
(wall time, the figure the goals are about) and of sim time per CPU time of the process (all
its threads: the log's writer too), which another load on the machine disturbs less. Run
``python bench/bench_node_wind.py`` (``--repeat N`` pairs per configuration, default 5;
``--baseline 78c5ff8 --same-air``: against a spatial node, in the same air).
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import statistics
import subprocess
import sys
import tempfile

REPO = Path(__file__).resolve().parents[1]
DEFAULT_BASELINE = '90ce879'

CONFIGURATIONS = [
    # (label, clock_rate_hz, record, wind)
    ('topics 50 Hz, record false, still air', 50.0, False, False),
    ('topics 50 Hz, record false, wind profile', 50.0, False, True),
    ('topics 50 Hz, record true,  still air', 50.0, True, False),
    ('topics 50 Hz, record true,  wind profile', 50.0, True, True),
    ('default rates, record true, still air', 1000.0, True, False),
    ('default rates, record true, wind profile', 1000.0, True, True),
]


def write_profile(directory):
    """Write a 30-row wind profile (a veering, strengthening wind) as CSV; return its path."""
    path = os.path.join(directory, 'profile.csv')
    with open(path, 'w') as stream:
        stream.write('altitude_m,east_mps,north_mps\n')
        for i in range(30):
            stream.write(f'{20.0 * i},{2.0 + 0.2 * i},{-1.0 + 0.1 * i}\n')
    return path


def worker():
    """Fly the drops asked on stdin (one JSON object a line); print each RTF as JSON."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    import time

    from para2body_ros.ros.sim_node import SimNode
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    rclpy.init(args=['worker', '--ros-args', '--log-level', 'warn'])
    print(json.dumps({'ready': True}), flush=True)
    for line in sys.stdin:
        ask = json.loads(line)
        record_dir = tempfile.mkdtemp(prefix='bench_node_wind_')
        params = {'real_time_factor': 0.0, 'pause_at_landing': True, 'step_size_s': 0.001,
                  'publish_rate_hz': 50.0, 'clock_rate_hz': ask['clock_rate_hz'],
                  'record': ask['record'], 'record_dir': record_dir, **ask['extra']}
        node = SimNode(parameter_overrides=[Parameter(name, value=value)
                                            for name, value in params.items()])
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            start, cpu_start = time.perf_counter(), time.process_time()
            while not node.paused:
                executor.spin_once(timeout_sec=0.1)
            wall = time.perf_counter() - start
            cpu = time.process_time() - cpu_start
            sim_s = node.now_ns / 1e9
            clean = node.close_run_log()
        finally:
            executor.shutdown()
            node.destroy_node()
            shutil.rmtree(record_dir, ignore_errors=True)
        print(json.dumps({'rtf': sim_s / wall, 'cpu_rtf': sim_s / cpu, 'clean': clean}),
              flush=True)
    rclpy.try_shutdown()


class Worker:
    """A worker process importing ``para2body_ros`` from ``tree``."""

    def __init__(self, tree, domain_id):
        env = dict(os.environ, PYTHONPATH=str(tree), ROS_DOMAIN_ID=str(domain_id))
        self.process = subprocess.Popen(
            [sys.executable, __file__, '--worker'], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, text=True, env=env, cwd=tree)
        self._read()

    def _read(self):
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError(f'the worker exited ({self.process.wait()})')
        return json.loads(line)

    def fly(self, clock_rate_hz, record, extra):
        """Fly one drop; return its (RTF, sim time per CPU time)."""
        ask = {'clock_rate_hz': clock_rate_hz, 'record': record, 'extra': extra}
        self.process.stdin.write(json.dumps(ask) + '\n')
        self.process.stdin.flush()
        answer = self._read()
        if not answer['clean']:
            raise RuntimeError('a run log was not finished cleanly')
        return answer['rtf'], answer['cpu_rtf']

    def close(self):
        """End the worker."""
        self.process.stdin.close()
        self.process.wait(timeout=60)


def extract(commit, directory):
    """Extract ``para2body_ros/`` of ``commit`` into ``directory``; return the directory."""
    archive = subprocess.run(['git', '-C', str(REPO), 'archive', commit, 'para2body_ros'],
                             check=True, capture_output=True).stdout
    os.makedirs(directory, exist_ok=True)
    subprocess.run(['tar', '-x', '-C', str(directory)], input=archive, check=True)
    return directory


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=5, help='pairs of runs per configuration')
    parser.add_argument('--baseline', default=DEFAULT_BASELINE,
                        help=f'commit of the baseline node (default {DEFAULT_BASELINE})')
    parser.add_argument('--only', default='', help='run only the configurations whose label '
                        'contains this text')
    parser.add_argument('--same-air', action='store_true',
                        help='fly the baseline in the same air (its wind profile too): for a '
                             'baseline node that has wind')
    parser.add_argument('--worker', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker()
        return
    domain = int(os.environ.get('ROS_DOMAIN_ID', '97'))
    with tempfile.TemporaryDirectory(prefix='bench_node_wind_') as directory:
        try:
            old_tree = extract(args.baseline, Path(directory, 'baseline'))
        except (OSError, subprocess.CalledProcessError) as exc:
            detail = getattr(exc, 'stderr', b'') or b''
            sys.exit(f'bench_node_wind: cannot extract the baseline {args.baseline!r} from '
                     f'{REPO} with git archive: {detail.decode().strip() or exc}')
        profile = write_profile(directory)
        old, new = Worker(old_tree, domain), Worker(REPO, domain)
        try:
            air = 'in the same air' if args.same_air else 'in still air'
            print(f'As fast as possible, case 1 to the ground, step 1 ms: the node of this tree '
                  f'against the node of {args.baseline} ({air}; median of {args.repeat} '
                  'interleaved pairs)')
            for label, clock, record, wind in CONFIGURATIONS:
                if args.only not in label:
                    continue
                extra = {'wind_profile_file': profile} if wind else {}
                pairs = []
                for _ in range(args.repeat):
                    base = old.fly(clock, record, extra if args.same_air else {})
                    pairs.append((base, new.fly(clock, record, extra)))
                base = statistics.median(b[0] for b, _ in pairs)
                rtf = statistics.median(n[0] for _, n in pairs)
                ratio = statistics.median(n[0] / b[0] for b, n in pairs)
                cpu_ratio = statistics.median(n[1] / b[1] for b, n in pairs)
                goals = f'goal >= 0.85: {"met" if min(ratio, cpu_ratio) >= 0.85 else "NOT met"}'
                if record and clock == 1000.0:
                    goals += f'; RTF >= 50: {"met" if rtf >= 50.0 else "NOT met"}'
                print(f'  {label:42s} baseline RTF {base:6.1f}  now RTF {rtf:6.1f}  '
                      f'= {ratio:.3f} x, by CPU time {cpu_ratio:.3f} x  ({goals})', flush=True)
        finally:
            old.close()
            new.close()


if __name__ == '__main__':
    main()
