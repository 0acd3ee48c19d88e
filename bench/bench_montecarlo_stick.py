"""
Benchmark of ``montecarlo --bundles K``: the cost per bundle of a stick against single drops.

N drops (default 2,500) of Table I case 1 from 457.2 m in a 5 m/s crosswind with light Dryden
turbulence, at dt = 10 ms, with the wind and the release delay dispersed: once as a stick of K
bundles (default 4, 1.5 s apart, each interval dispersed, a 500 x 400 yd drop zone centred on the
nominal stick's centre), once as
K x N single drops (the same dispersions, one bundle each), in one local worker, interleaved
``--repeats`` times in the same process. Prints the bundles per second of each (the best of the
repeats), the ratio of the stick's cost per bundle to a single drop's (the issue's target:
within 1.2x) and the stick's in-zone probability. Run ``python bench/bench_montecarlo_stick.py``
(``--quick``: 300 drops).
"""

import argparse
import time

from para2body_ros.physics import stick, table1
from para2body_ros.physics.scenario import Scenario, WindSettings
from para2body_ros.physics.wind import ConstantWind
from para2body_ros.studies import dispersions as disp
from para2body_ros.studies import montecarlo as mc

RELEASE_ALTITUDE = 457.2
DT = 0.01
DISPERSIONS = ('wind_east=normal:1.5', 'wind_north=normal:1.5', 'release_delay_s=normal:0.5')
YARD = 0.9144


def nominal_centre(bundles, interval):
    """
    Return the nominal stick's centre from the map origin in the mean wind: the target.

    On the scene's run-in (``aircraft_track``, default 'ground': crabbing into the crosswind),
    as montecarlo flies every drop's stick.
    """
    flown = stick.run(table1.case(1), DT, exit_intervals=(interval,) * (bundles - 1),
                      release_altitude=RELEASE_ALTITUDE, wind=ConstantWind(0.0, 5.0),
                      aircraft_track=Scenario().aircraft_track)
    return flown.footprint[2:]


def plan(n, bundles, interval, target):
    """Return the plan of ``n`` drops of ``bundles`` bundles each (1: single drops)."""
    config = table1.case(1)
    scene = Scenario(release_altitude=RELEASE_ALTITUDE, target=target,
                     wind=WindSettings(north=5.0, turbulence='light'))
    dispersions = DISPERSIONS + (('exit_interval_s=normal:0.2',) if bundles > 1 else ())
    p = mc.Plan(config=config, dispersions=tuple(disp.parse(t) for t in dispersions), n=n,
                seed=1, dt=DT, t_end=mc.drops.fall_bound(config, RELEASE_ALTITUDE),
                scenario=scene, exit_intervals=(interval,) * (bundles - 1),
                drop_zone_size=(500 * YARD, 400 * YARD) if bundles > 1 else None)
    mc.check(p)
    return p


def timed(p):
    """Return ``(seconds, chunks)`` of one run of ``p`` on one local worker."""
    mc.flight.share_gusts(p)
    bounds = mc.chunk_bounds(p.n, mc.default_chunk_size(p.n, 1))
    start = time.perf_counter()
    chunks = list(mc.run_local(p, bounds, workers=1))
    return time.perf_counter() - start, chunks


def main():
    """Time the stick and the single drops; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--drops', type=int, default=2500)
    parser.add_argument('--bundles', type=int, default=4)
    parser.add_argument('--interval', type=float, default=1.5)
    parser.add_argument('--repeats', type=int, default=2)
    parser.add_argument('--quick', action='store_true', help='300 drops, one repeat')
    args = parser.parse_args()
    n = 300 if args.quick else args.drops
    repeats = 1 if args.quick else args.repeats
    k = args.bundles
    target = nominal_centre(k, args.interval)
    sticks, singles = plan(n, k, args.interval, target), plan(n * k, 1, args.interval, target)
    timed(plan(8, k, args.interval, target))  # warm the kernel and numpy up
    best_stick = best_single = float('inf')
    for _ in range(repeats):
        seconds, chunks = timed(sticks)
        best_stick = min(best_stick, seconds)
        seconds, _ = timed(singles)
        best_single = min(best_single, seconds)
    acc = mc.Accumulator(0, k, sticks.drop_zone_size)
    try:
        for chunk in chunks:
            acc.add(chunk)
        summary = mc.summary_of(acc, sticks.target, acc.counts)
    finally:
        acc.close()
    per_stick_bundle = best_stick / (n * k)
    per_single = best_single / (n * k)
    print(f'stick: {n} drops of {k} bundles ({n * k} bundles) in {best_stick:.2f} s: '
          f'{n * k / best_stick:.0f} bundles/s')
    print(f'single drops: {n * k} drops in {best_single:.2f} s: {n * k / best_single:.0f} '
          'drops/s')
    print(f'cost per bundle / cost per single drop: {per_stick_bundle / per_single:.3f} '
          '(target <= 1.2)')
    s = summary['stick']
    print(f"in the 500 x 400 yd zone: {s['in_zone']} of {n} sticks, probability "
          f"{s['in_zone_probability']:.4f}; stick length p50 {s['stick_length_m']['p50']:.1f} m")


if __name__ == '__main__':
    main()
