"""
Benchmark of the single-case physics core: the cost of ``Simulator.step``, and Table I at 1 ms.

Baselines in the same run, for the same steps of case 1 at dt = 1 ms:

- *before*: :class:`reference_simulator.ReferenceSimulator`, the core's step as it was before
  the unrolled stepper (generic ``rk_gill_step`` on ``dynamics.derivatives``, the canopy chain
  per stage); the benchmark also checks that it gives the same states bit for bit;
- *bare loop*: ``rk_gill_step`` over ``dynamics.derivatives`` with the canopy frozen, no phases,
  events, breakpoints or checks (the figure the simulator used to be compared with);
- *bare unrolled*: ``stepper.planar_rk_gill`` alone, the same way: the floor of the step.

Per step, while the canopy inflates (the first 6.2 s) and fully open (from 7 s), best of
several interleaved repeats; then the core's share of a node's work per second of sim time
(a drop from release to the ground with ``step`` and ``tension`` at every step, as sim_node
calls them); then the Table I sweep. Times are CPU times of this process
(``time.process_time``): on a machine shared with other jobs they measure the work, not the
waits for a core. Run: ``make bench`` or ``python bench/bench_physics.py [--quick]``.
"""

import argparse
import time

from para2body_ros.physics import canopy, Simulator, table1
from para2body_ros.physics.dynamics import CanopyState, constants, derivatives
from para2body_ros.physics.integrator import rk_gill_step
from para2body_ros.physics.stepper import planar_rk_gill
from para2body_ros.studies.sweep import run_case
from reference_simulator import ReferenceSimulator

DT = 1e-3
ALTITUDE = 457.2
"""The node's default release altitude, in m."""


def _open_canopy(config):
    _, m_p, _ = canopy.canopy_mass(config.full_open_area, 0.0, config)
    return CanopyState(m_p, 0.0, config.canopy_drag_coefficient * config.nominal_area)


def bare_loop(config, steps, dt):
    """Step the equations of motion ``steps`` times with nothing else; return the CPU time."""
    c = constants(config)
    p = _open_canopy(config)
    y = Simulator(config).state.tolist()

    def fun(t, y):
        return derivatives(y, c, p)
    start = time.process_time()
    for i in range(steps):
        y, _ = rk_gill_step(fun, i * dt, y, dt)
    return time.process_time() - start


def bare_unrolled(config, steps, dt):
    """As :func:`bare_loop`, with the unrolled stepper; return the CPU time."""
    step = planar_rk_gill(constants(config))
    p = _open_canopy(config)
    y = Simulator(config).state.tolist()
    start = time.process_time()
    for _ in range(steps):
        y = step(y, dt, p, p, p)
    return time.process_time() - start


def _simulator_window(cls, config, skip, steps):
    """Time ``steps`` steps of ``cls`` after ``skip`` untimed ones; return (CPU s, state)."""
    sim = cls(config)
    for _ in range(skip):
        sim.step(DT)
    start = time.process_time()
    for _ in range(steps):
        sim.step(DT)
    return time.process_time() - start, sim.state.tolist()


def per_step(steps, repeats):
    """Time Simulator.step against its baselines, per step, inflating and open."""
    config = table1.case(1)
    inflating = min(steps, int(config.opening_duration / DT) - 5)
    windows = (('inflating', 0, inflating), ('open', 7000, steps))
    rows = {}
    identical = True
    for name, skip, count in windows:
        best = {}
        for _ in range(repeats):
            new, state_new = _simulator_window(Simulator, config, skip, count)
            old, state_old = _simulator_window(ReferenceSimulator, config, skip, count)
            identical = identical and state_new == state_old
            for label, cpu in (('Simulator.step', new), ('before (reference)', old),
                               ('bare loop', bare_loop(config, count, DT)),
                               ('bare unrolled', bare_unrolled(config, count, DT))):
                best[label] = min(best.get(label, cpu / count), cpu / count)
        rows[name] = best
    print(f'Simulator.step, case 1 at dt = 1 ms, best of {repeats} (us/step; ratio to '
          'Simulator.step):')
    print(f'  {"":22s} {"inflating (0-6.2 s)":>22s} {"open (from 7 s)":>22s}')
    for label in rows['open']:
        cells = []
        for name, _, _ in windows:
            value = rows[name][label]
            cells.append(f'{value * 1e6:8.2f}  ({value / rows[name]["Simulator.step"]:4.2f} x)')
        print(f'  {label:22s} {cells[0]:>22s} {cells[1]:>22s}')
    print(f'  same states as before, bit for bit: {"yes" if identical else "NO"}')


def _drop(cls):
    """Case 1 from release to the ground as sim_node steps it; return (sim s, CPU s, events)."""
    sim = cls(table1.case(1), initial_altitude=ALTITUDE)
    peak = 0.0
    start = time.process_time()
    while sim.landing is None:
        sim.step(DT)
        peak = max(peak, sim.tension)
    return sim.t, time.process_time() - start, [(e.kind, e.t, e.sample) for e in sim.events]


def node_share(repeats):
    """Time the core's share of a node's drop per second of sim time, before and after."""
    best = {}
    events = {}
    for _ in range(repeats):
        for label, cls in (('Simulator', Simulator), ('before (reference)', ReferenceSimulator)):
            sim_s, cpu, events[label] = _drop(cls)
            best[label] = min(best.get(label, cpu / sim_s), cpu / sim_s)
    print(f'A drop as sim_node steps it (case 1, {ALTITUDE} m to the ground, step + tension '
          f'each 1 ms step), best of {repeats}:')
    for label, per_second in best.items():
        print(f'  {label:22s} {per_second * 1e3:6.2f} ms of core per sim s  '
              f'(core-only RTF {1.0 / per_second:5.0f})')
    print(f'  ratio                  {best["before (reference)"] / best["Simulator"]:6.2f}  '
          '(before / now)')
    same = events['Simulator'] == events['before (reference)']
    print(f'  same events (full open, equilibrium, ground; times and samples): '
          f'{"yes" if same else "NO"}')


def table(dt, cases):
    """Time the sweep of ``cases`` at ``dt`` against the bare loop for the same steps."""
    start = time.process_time()
    steps = {}
    for number in cases:
        result = run_case(number, dt=dt)
        steps[number] = round(max(result['t_eq_s'] or 0.0, 5.0) / dt)
    sweep = time.process_time() - start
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
    parser.add_argument('--quick', action='store_true', help='fewer steps, repeats and cases')
    args = parser.parse_args()
    per_step(5000 if args.quick else 20000, 3 if args.quick else 5)
    node_share(1 if args.quick else 5)
    table(1e-3, [1, 26, 52] if args.quick else list(table1.CASES))


if __name__ == '__main__':
    main()
