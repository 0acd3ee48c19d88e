"""
Benchmark of the spatial batch engine: many drops of case 1 flown to the ground in a profile.

N drops (default 1000) of Table I case 1 from 457.2 m, headings spread over the circle, in one
17-row wind profile (one model object: one ``velocity_array`` call per stage), at dt = 10 ms:
the batch engine (:func:`.spatial_batch.run`, best of ``--repeats``, on 1 and 2 workers)
beside the per-drop loop of :class:`~.spatial.SpatialSimulator` timed on a sample of the drops
in the same run and scaled to N. Prints the time per drop of each, their ratio, and the largest
difference between the two in landing point and time of fall on the sampled drops. Run
``python bench/bench_spatial_batch.py`` (``--quick``: 200 drops, fewer repeats).
"""

import argparse
import math
import time

import numpy as np
from para2body_ros.physics import EventKind, spatial_batch, table1, wind
from para2body_ros.physics.spatial import SpatialSimulator

RELEASE_ALTITUDE = 457.2
DT = 0.01


def profile():
    """Return a 17-row veering wind profile, 0 to 800 m."""
    rows = []
    for k in range(17):
        altitude = 50.0 * k
        speed = 3.0 + 9.0 * math.sqrt(altitude / 800.0)
        toward = math.radians(30.0 + 4.0 * k)
        rows.append((altitude, speed * math.cos(toward), speed * math.sin(toward)))
    return wind.ProfileWind(rows)


def drops(count):
    """Return the headings and aircraft starts of ``count`` drops of case 1."""
    headings = np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
    starts = [(-500.0 * math.cos(h), -500.0 * math.sin(h)) for h in headings]
    return headings, starts


def main():
    """Time both engines and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--drops', type=int, default=1000)
    parser.add_argument('--sample', type=int, default=40, help='drops timed one by one')
    parser.add_argument('--repeats', type=int, default=2)
    parser.add_argument('--quick', action='store_true')
    args = parser.parse_args()
    if args.quick:
        args.drops, args.sample, args.repeats = 200, 10, 1
    model = profile()
    cfg = table1.case(1)
    headings, starts = drops(args.drops)
    timings = {}
    for workers in (1, 2):
        best = math.inf
        for _ in range(args.repeats):
            start = time.perf_counter()
            result = spatial_batch.run([cfg] * args.drops, DT, headings=headings,
                                       release_altitudes=RELEASE_ALTITUDE,
                                       aircraft_starts=starts, winds=model, workers=workers)
            best = min(best, time.perf_counter() - start)
        timings[workers] = best
    best = timings[1]
    sample = np.linspace(0, args.drops - 1, args.sample).astype(int)
    start = time.perf_counter()
    single = []
    for i in sample:
        sim = SpatialSimulator(cfg, heading=float(headings[i]),
                               release_altitude=RELEASE_ALTITUDE, aircraft_start=starts[i],
                               wind=model)
        sim.run(DT, stop_on=(EventKind.GROUND,), t_end=spatial_batch.DEFAULT_T_END)
        single.append(sim.touchdown)
    loop = (time.perf_counter() - start) / sample.size
    point = max(math.dist(t.point, result.landing_point[:, i]) for t, i in zip(single, sample))
    fall = max(abs(t.time_of_fall - result.time_of_fall[i]) for t, i in zip(single, sample))
    steps = int(result.steps.max())
    print(f'{args.drops} drops of case 1 from {RELEASE_ALTITUDE} m in a 17-row profile, '
          f'dt = {DT * 1e3:g} ms ({steps} steps, {int((result.status == 0).sum())} landed):')
    print(f'  batch engine:        {best:8.2f} s  {best / args.drops * 1e3:8.2f} ms per drop  '
          f'({best / steps / args.drops * 1e6:.2f} us per drop-step)')
    print(f'  batch on 2 workers:  {timings[2]:8.2f} s  '
          f'{timings[2] / args.drops * 1e3:8.2f} ms per drop')
    print(f'  single-case loop:    {loop * args.drops:8.2f} s  {loop * 1e3:8.2f} ms per drop  '
          f'(timed on {sample.size} drops, scaled)')
    print(f'  ratio single/batch:  {loop * args.drops / best:8.1f}x')
    print(f'  largest difference on the sample: landing point {point:.3g} m, time of fall '
          f'{fall:.3g} s')


if __name__ == '__main__':
    main()
