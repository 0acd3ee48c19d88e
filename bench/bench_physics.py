"""
Benchmark of the single-case physics core: one RK-Gill step, and Table I at dt = 1 ms.

Each figure is printed beside a baseline measured in the same run: a bare loop of
``rk_gill_step`` over ``dynamics.derivatives`` with the canopy frozen (no phases, events,
breakpoints or checks) for the same number of steps, so the ratio is the cost of everything
the simulator adds. Run: ``make bench`` or ``python bench/bench_physics.py [--quick]``.
"""

import argparse
import time

from para2body_ros.physics import canopy, Simulator, table1
from para2body_ros.physics.dynamics import CanopyState, constants, derivatives
from para2body_ros.physics.integrator import rk_gill_step
from para2body_ros.studies.sweep import run_case


def bare_loop(config, steps, dt):
    """Step the equations of motion ``steps`` times with nothing else; return the wall time."""
    c = constants(config)
    _, m_p, _ = canopy.canopy_mass(config.full_open_area, 0.0, config)
    p = CanopyState(m_p, 0.0, config.canopy_drag_coefficient * config.nominal_area)
    y = Simulator(config).state.tolist()

    def fun(t, y):
        return derivatives(y, c, p)
    start = time.perf_counter()
    for i in range(steps):
        y, _ = rk_gill_step(fun, i * dt, y, dt)
    return time.perf_counter() - start


def per_step(steps):
    """Time Simulator.step against the bare loop, per step."""
    config = table1.case(1)
    sim = Simulator(config)
    start = time.perf_counter()
    for _ in range(steps):
        sim.step(1e-3)
    simulator = (time.perf_counter() - start) / steps
    baseline = bare_loop(config, steps, 1e-3) / steps
    print(f'RK-Gill step, case 1 from release ({steps} steps of 1 ms):')
    print(f'  Simulator.step     {simulator * 1e6:8.2f} us/step')
    print(f'  bare baseline      {baseline * 1e6:8.2f} us/step')
    print(f'  ratio              {simulator / baseline:8.2f}  (simulator / baseline)')


def table(dt, cases):
    """Time the sweep of ``cases`` at ``dt`` against the bare loop for the same steps."""
    start = time.perf_counter()
    steps = {}
    for number in cases:
        result = run_case(number, dt=dt)
        steps[number] = round(max(result['t_eq_s'] or 0.0, 5.0) / dt)
    sweep = time.perf_counter() - start
    baseline = sum(bare_loop(table1.case(n), steps[n], dt) for n in cases)
    total = sum(steps.values())
    print(f'Table I sweep, {len(cases)} cases to equilibrium at dt = {dt * 1e3:g} ms '
          f'({total} steps):')
    print(f'  sweep (run_case)   {sweep:8.2f} s  ({sweep / total * 1e6:.2f} us/step, incl. '
          'recording and summaries)')
    print(f'  bare baseline      {baseline:8.2f} s')
    print(f'  ratio              {sweep / baseline:8.2f}  (sweep / baseline)')


def main():
    """Run the benchmark."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='fewer steps and cases')
    args = parser.parse_args()
    per_step(5000 if args.quick else 50000)
    table(1e-3, [1, 26, 52] if args.quick else list(table1.CASES))


if __name__ == '__main__':
    main()
