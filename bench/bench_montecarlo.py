"""
Benchmark of ``montecarlo``'s engine: dispersed drops to the ground on 1, 2 workers and Dask.

N drops (default 10,000) of Table I case 1 from 457.2 m in a 17-row veering wind profile with
light turbulence, at dt = 10 ms, with five dispersions (filling time, constant wind east and
north, whole-profile speed scale, release delay), in ``montecarlo``'s default chunks for two
workers (two per worker, at most 5000 drops each): the same run on one local worker (the
baseline), on two forked local workers, and on a Dask LocalCluster of two single-threaded
workers (its start not included, shown apart), interleaved ``--repeats`` times; plus the
per-drop loop of the single-case core on a sample of the drops, scaled to N. Prints the drops
per second of each, its ratio to the 1-worker baseline of the same run, Dask's ratio to the two
local workers and its throughput per worker, the time of 10,000 drops on two local workers, and
checks that every engine gave the same numbers bit for bit and that the Dask workers run without
the nanny's MALLOC_TRIM_THRESHOLD_. Run ``python bench/bench_montecarlo.py`` (``--quick``: 600
drops).
"""

import argparse
import math
import os
import time

import numpy as np
from para2body_ros.physics import SpatialSimulator, table1
from para2body_ros.physics.scenario import Scenario, WindSettings
from para2body_ros.studies import dispersions as disp
from para2body_ros.studies import montecarlo as mc

RELEASE_ALTITUDE = 457.2
DT = 0.01
DISPERSIONS = ('filling_time=normal:10%', 'wind_east=normal:1.5', 'wind_north=normal:1.5',
               'wind_speed_scale=normal:10%', 'release_delay_s=normal:0.5')


def profile_rows():
    """Return a 17-row veering wind profile, 0 to 800 m."""
    rows = []
    for k in range(17):
        altitude = 50.0 * k
        speed = 3.0 + 9.0 * math.sqrt(altitude / 800.0)
        toward = math.radians(30.0 + 4.0 * k)
        rows.append((altitude, speed * math.cos(toward), speed * math.sin(toward)))
    return rows


def plan(n, dt=DT):
    """Return the Monte Carlo plan of ``n`` drops at step ``dt``."""
    rows = profile_rows()
    config = table1.case(1)
    scene = Scenario(release_altitude=RELEASE_ALTITUDE, wind=WindSettings(turbulence='light'))
    p = mc.Plan(config=config, dispersions=tuple(disp.parse(t, len(rows)) for t in DISPERSIONS),
                n=n, seed=1, dt=dt, t_end=mc.drops.fall_bound(config, RELEASE_ALTITUDE),
                scenario=scene, profile_rows=rows)
    mc.check(p)
    return p


def east_of(chunks):
    """Return the landing points (east) of every drop, in order."""
    return np.concatenate([c.east for c in chunks])


def single_case_per_drop(p, sample):
    """Return the single-case core's seconds per drop over the first ``sample`` drops."""
    gusts = mc._turbulence(p)
    start = time.perf_counter()
    for k in range(sample):
        inputs = mc.draw(p, k)
        config = mc._config_of(p, inputs)
        member = mc._ensemble(p, [inputs], gusts).member(0)
        sim = SpatialSimulator(config, release_altitude=p.release_altitude, wind=member)
        while sim.touchdown is None:
            sim.step(p.dt)
    return (time.perf_counter() - start) / sample


def main():
    """Time the engines and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--drops', type=int, default=10_000)
    parser.add_argument('--sample', type=int, default=10, help='drops timed one by one')
    parser.add_argument('--repeats', type=int, default=2)
    parser.add_argument('--dt', type=float, default=DT, help='the step, s (default 0.01)')
    parser.add_argument('--quick', action='store_true')
    args = parser.parse_args()
    if args.quick:
        args.drops, args.sample, args.repeats = 600, 3, 1
    p = plan(args.drops, args.dt)
    n = p.n
    # montecarlo's default for two workers: wide tasks, two per worker to share them out.
    bounds = mc.chunk_bounds(n, mc.default_chunk_size(n, 2))
    mc._turbulence(p)  # the gust history, drawn once in this process (inherited by the forks)
    start = time.perf_counter()
    client, cluster = mc.dask_client(workers=2)
    dask_start = time.perf_counter() - start
    trim = client.run(lambda: os.environ.get('MALLOC_TRIM_THRESHOLD_'))
    assert all(v is None for v in trim.values()), trim
    timings = {'1 worker': [], '2 workers': [], 'Dask local, 2 workers': []}
    reference = None
    try:
        for _ in range(args.repeats):
            for name in timings:
                start = time.perf_counter()
                if name.startswith('Dask'):
                    chunks = list(mc.run_dask(p, bounds, client))
                else:
                    chunks = list(mc.run_local(p, bounds, 1 if name == '1 worker' else 2))
                timings[name].append(time.perf_counter() - start)
                east = east_of(chunks)
                if reference is None:
                    reference = east
                assert np.array_equal(east, reference, equal_nan=True), name
    finally:
        client.close()
        cluster.close()
    landed = int(np.isfinite(reference).sum())
    single = single_case_per_drop(p, args.sample)
    base = min(timings['1 worker'])
    print(f'{n} drops of case 1 from {RELEASE_ALTITUDE:g} m, 17-row profile, light turbulence, '
          f'dt {p.dt:g} s, {len(DISPERSIONS)} dispersions, {len(bounds)} chunks of '
          f'{bounds[0][1] - bounds[0][0]}; {landed} landed')
    print(f"{'engine':<24} {'best s':>8} {'drops/s':>9} {'vs 1 worker':>12}")
    for name, values in timings.items():
        best = min(values)
        print(f'{name:<24} {best:8.2f} {n / best:9.0f} {base / best:11.2f}x')
    print(f'{"single-case core loop":<24} {single * n:8.2f} {1 / single:9.0f} '
          f'{base / (single * n):11.2f}x   (from {args.sample} drops, scaled to {n})')
    local2 = min(timings['2 workers'])
    on_dask = min(timings['Dask local, 2 workers'])
    print(f'Dask / local, 2 workers each: {on_dask / local2:.2f}x the time; throughput per '
          f'Dask worker {n / on_dask / 2:.0f} drops/s; LocalCluster start {dask_start:.2f} s '
          '(not in the times above; its workers run without MALLOC_TRIM_THRESHOLD_)')
    scaled = '' if n == 10_000 else f' (scaled from {n})'
    print(f'10,000 drops on 2 local workers: {local2 * 10_000 / n:.1f} s{scaled}')
    print('every engine gave the same landing points bit for bit')


if __name__ == '__main__':
    main()
