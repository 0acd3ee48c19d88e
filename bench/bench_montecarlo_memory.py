"""
Benchmark of ``montecarlo``'s client memory: its peak RSS does not grow with the number of drops.

Runs the ``montecarlo`` command twice on a Dask LocalCluster (``--dask local``), at N and at
10 N drops (default 100,000 and 1,000,000), each in a fresh client process that writes every
drop to a Parquet file and the summary to JSON, and reports the client's wall time and its peak
resident set size (``getrusage(RUSAGE_SELF)`` of the client process, which holds the
LocalCluster's scheduler too; the worker processes are not counted), and the ratio of the two
peaks. A cheap drop keeps the long run short: case 1 from 40 m, still air but a dispersed
constant wind, no turbulence, dt = 50 ms, three dispersions. Run
``python bench/bench_montecarlo_memory.py`` (``--quick``: 20,000 and 200,000 drops).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

ARGS = ('--cases', '1', '--release-altitude', '40', '--dt', '0.05', '--seed', '3',
        '--target-x', '60', '--disperse', 'filling_time=normal:10%',
        '--disperse', 'wind_east=normal:2', '--disperse', 'release_delay_s=normal:0.5',
        '--chunk-size', '10000', '--progress', 'off', '--dask', 'local')
"""The run, but for --n and the outputs."""

CLIENT = """
import json, resource, sys, time
from para2body_ros.studies import montecarlo
if __name__ == '__main__':
    start = time.perf_counter()
    code = montecarlo.main(sys.argv[1:])
    wall = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({'code': code, 'wall_s': wall, 'peak_rss_bytes': peak}), file=sys.stderr)
"""
"""The client process: the command's main(), then its own wall time and peak RSS on stderr."""


def run(n, folder):
    """Run the command on ``n`` drops; return its figures and the Parquet file's size."""
    parquet = os.path.join(folder, f'mc{n}.parquet')
    summary = os.path.join(folder, f'mc{n}.json')
    command = [sys.executable, '-c', CLIENT, *ARGS, '--n', str(n), '--parquet', parquet,
               '--summary', summary]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    figures = json.loads(done.stderr.strip().splitlines()[-1])
    if figures['code'] != 0:
        raise SystemExit(f'montecarlo --n {n} failed: {done.stderr}')
    figures['parquet_bytes'] = os.path.getsize(parquet)
    with open(summary) as stream:
        figures['landed'] = json.load(stream)['landed']
    os.remove(parquet)
    return figures


def main():
    """Run both sizes and print their figures and the ratio of the peaks."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--n', type=int, default=100_000, help='the smaller run (default 1e5)')
    parser.add_argument('--quick', action='store_true', help='20,000 and 200,000 drops')
    args = parser.parse_args()
    small = 20_000 if args.quick else args.n
    sizes = (small, 10 * small)
    print('montecarlo ' + ' '.join(ARGS) + ' --n N --parquet ... --summary ...')
    print(f"{'N':>10} {'wall s':>8} {'drops/s':>9} {'client peak RSS MB':>19} "
          f"{'Parquet MB':>11}")
    figures = {}
    with tempfile.TemporaryDirectory(prefix='bench-mc-memory-') as folder:
        for n in sizes:
            start = time.perf_counter()
            f = figures[n] = run(n, folder)
            assert f['landed'] == n, f
            print(f"{n:>10} {f['wall_s']:8.1f} {n / f['wall_s']:9.0f} "
                  f"{f['peak_rss_bytes'] / 1e6:19.1f} {f['parquet_bytes'] / 1e6:11.1f}"
                  f'   (process {time.perf_counter() - start:.1f} s)', flush=True)
    ratio = figures[sizes[1]]['peak_rss_bytes'] / figures[sizes[0]]['peak_rss_bytes']
    print(f'client peak RSS at {sizes[1]} drops / at {sizes[0]}: {ratio:.3f}')


if __name__ == '__main__':
    main()
