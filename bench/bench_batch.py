"""
Benchmark of the batch engine: Table I to equilibrium at 0.1 ft, and a 10,000-case scan.

1. The step: altitude loss of all 58 cases on a grid of steps against a fine reference
   (dt = 2.5 ms, where the RK-Gill error is ~1e-6 ft). Two answers, because altitude loss to
   equilibrium is discontinuous (a near-threshold case can jump by one oscillation at one step
   and be right again at a coarser one): the largest grid step at which all 58 are within
   0.1 ft, and the largest below which every grid step is.
2. Table I at both steps with the batch engine (1 and 2 workers, best of 3), beside the
   per-case loop of the single-case core (``Simulator.run`` + ``summarize``) in the same run.
3. A 10,000-configuration scan (case 1, l = 20..220 ft x t_f = 1..30 s, 100 x 100) on 2
   workers at the larger step, beside the single-case loop timed on 200 of its configurations
   and scaled by 50, and beside one worker (whose numbers must be bit-identical).

Targets: Table I <= 0.5 s wall on 2 cores; the scan <= 10 s. Run
``python bench/bench_batch.py`` (``--quick``: a 2,000-case scan, fewer repeats).
"""

import argparse
import dataclasses
import time

import numpy as np
from para2body_ros.physics import batch, Simulator, table1
from para2body_ros.physics.summary import summarize
from para2body_ros.physics.units import FT

ACCURACY_FT = 0.1
T_END = 300.0
DT_GRID = (0.1, 0.08, 0.0625, 0.05, 0.048, 0.046, 0.045, 0.044, 0.042, 0.04, 0.035, 0.03,
           0.025, 0.02)
DT_REFERENCE = 0.0025


def table_configs():
    """Return the 58 Table I configurations."""
    return [table1.case(n) for n in table1.CASES]


def choose_dt():
    """Return the largest grid step meeting the accuracy, and the largest with all finer too."""
    reference = batch.run(table_configs(), DT_REFERENCE, t_end=T_END).altitude_loss / FT
    errors = {}
    for dt in DT_GRID:
        loss = batch.run(table_configs(), dt, t_end=T_END).altitude_loss / FT
        errors[dt] = np.abs(loss - reference)
    print(f'Step for {ACCURACY_FT} ft in altitude loss '
          f'(reference dt = {DT_REFERENCE * 1e3:g} ms):')
    robust = largest = None
    all_finer_ok = True
    for dt in sorted(DT_GRID):
        worst = int(np.nanargmax(errors[dt]))
        ok = np.nanmax(errors[dt]) <= ACCURACY_FT and not np.isnan(errors[dt]).any()
        if ok:
            largest = dt
        all_finer_ok = all_finer_ok and ok
        if all_finer_ok:
            robust = dt
        print(f'  dt = {dt * 1e3:6.2f} ms  max error {errors[dt][worst]:9.4f} ft (case '
              f'{worst + 1}){"" if ok else "  > 0.1 ft"}')
    if robust is None:
        raise SystemExit(f'no grid step reaches {ACCURACY_FT} ft; refine DT_GRID')
    print(f'  largest step within {ACCURACY_FT} ft: {largest * 1e3:g} ms (a lucky one when a '
          f'finer step misses); largest with every finer grid step within it too: '
          f'{robust * 1e3:g} ms (the one to trust)')
    return largest, robust


def best_of(repeats, fun):
    """Return the smallest wall time of ``repeats`` calls of ``fun`` and its last result."""
    best = float('inf')
    for _ in range(repeats):
        start = time.perf_counter()
        result = fun()
        best = min(best, time.perf_counter() - start)
    return best, result


def single_loop(configs, dt):
    """Run ``configs`` one by one with the single-case core; return wall time and losses."""
    start = time.perf_counter()
    losses = [summarize(Simulator(c).run(dt, t_end=T_END)).altitude_loss for c in configs]
    return time.perf_counter() - start, np.array(losses)


def table(dt, repeats):
    """Time Table I with the batch engine against the per-case loop."""
    one, result = best_of(repeats, lambda: batch.run(table_configs(), dt, t_end=T_END))
    two, _ = best_of(repeats, lambda: batch.run(table_configs(), dt, t_end=T_END, workers=2))
    loop, losses = single_loop(table_configs(), dt)
    agree = np.nanmax(np.abs(losses - result.altitude_loss))
    print(f'Table I, 58 cases to equilibrium at dt = {dt * 1e3:g} ms '
          f'({int(result.steps.max())} steps for the longest case):')
    print(f'  batch, 1 worker    {one:8.3f} s')
    print(f'  batch, 2 workers   {two:8.3f} s')
    print(f'  single-case loop   {loop:8.3f} s  (same dt, same cases; results agree to '
          f'{agree:.1e} m)')
    print(f'  ratio              {loop / min(one, two):8.1f}  (loop / best batch)')
    return min(one, two)


def scan(dt, side, sample):
    """Time a side x side scan of l and t_f around case 1 on 2 workers against the loop."""
    base = table1.case(1)
    start = time.perf_counter()
    configs = [dataclasses.replace(base, line_length=l_ft * FT, filling_time=t_f)
               for l_ft in np.linspace(20.0, 220.0, side) for t_f in np.linspace(1.0, 30.0, side)]
    build = time.perf_counter() - start
    start = time.perf_counter()
    result = batch.run(configs, dt, t_end=T_END, workers=2)
    run = time.perf_counter() - start
    start = time.perf_counter()
    alone = batch.run(configs, dt, t_end=T_END, workers=1)
    run_one = time.perf_counter() - start
    identical = all(np.array_equal(getattr(alone, name), getattr(result, name), equal_nan=True)
                    for name in ('t_eq', 'state_eq', 'peak_tension', 'theta_max', 't_final'))
    picks = np.random.default_rng(0).choice(len(configs), size=sample, replace=False)
    loop, losses = single_loop([configs[k] for k in picks], dt)
    scale = len(configs) / sample
    agree = np.nanmax(np.abs(losses - result.altitude_loss[picks]))
    reached = int((result.status == 0).sum())
    print(f'Scan of {len(configs)} configurations (case 1, l x t_f) at dt = {dt * 1e3:g} ms, '
          f'{reached} reach equilibrium:')
    print(f'  build configs      {build:8.3f} s')
    print(f'  batch, 1 worker    {run_one:8.3f} s  (numbers bit-identical to 2 workers: '
          f'{"yes" if identical else "NO"})')
    print(f'  batch, 2 workers   {run:8.3f} s  (total with configs {build + run:.3f} s)')
    print(f'  single-case loop   {loop * scale:8.1f} s  (timed on {sample}, x {scale:g}; '
          f'agree to {agree:.1e} m)')
    print(f'  ratio              {loop * scale / (build + run):8.1f}  (loop / batch)')
    return build + run


def main():
    """Run the benchmark."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='a 2,000-case scan, fewer repeats')
    args = parser.parse_args()
    largest, robust = choose_dt()
    repeats = 1 if args.quick else 3
    t_table = table(largest, repeats)
    t_robust = table(robust, repeats)
    t_scan = scan(largest, 45 if args.quick else 100, 50 if args.quick else 200)
    print(f'Targets: Table I {t_table:.3f} s at {largest * 1e3:g} ms, {t_robust:.3f} s at '
          f'{robust * 1e3:g} ms (<= 0.5 s); scan {t_scan:.2f} s (<= 10 s)')


if __name__ == '__main__':
    main()
