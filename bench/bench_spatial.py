"""
Benchmark of the spatial core: the cost of ``SpatialSimulator.step`` against ``Simulator.step``.

Same run, same case (1), same dt (1 ms), the same steps (inflating, 0-6.2 s, and fully open,
from 7 s), best of several interleaved repeats, CPU time of this process: the planar step (the
baseline), the spatial step in still air, in a wind profile (``wind.ProfileWind``, 17 rows to
4000 m; the drop starts at 3000 m and flies inside the table, interpolated), and in the profile
with the US Standard Atmosphere. The target: the step in a wind profile costs at most 1.5 times
the planar step. Run: ``make bench`` or ``python bench/bench_spatial.py [--quick]``.
"""

import argparse
import time

from para2body_ros.physics import Simulator, table1
from para2body_ros.physics.atmosphere import StandardAtmosphere
from para2body_ros.physics.spatial import SpatialSimulator
from para2body_ros.physics.wind import ProfileWind

DT = 1e-3
RELEASE_ALTITUDE = 3000.0
PROFILE = ProfileWind([(250.0 * i, 2.0 + 0.8 * i, -1.0 + 0.3 * i) for i in range(17)])
"""A veering, strengthening wind from the ground to 4000 m: the drop flies inside the table."""


def _window(make, skip, steps):
    """Time ``steps`` steps of a new simulator after ``skip`` untimed ones; return CPU s."""
    sim = make()
    for _ in range(skip):
        sim.step(DT)
    start = time.process_time()
    for _ in range(steps):
        sim.step(DT)
    return time.process_time() - start


def main():
    """Print the per-step costs and their ratios to the planar step."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--quick', action='store_true', help='fewer steps and repeats')
    args = parser.parse_args()
    steps, repeats = (1000, 2) if args.quick else (5000, 5)
    config = table1.case(1)
    makers = {
        'Simulator.step (planar)': lambda: Simulator(config),
        'spatial, still air': lambda: SpatialSimulator(
            config, release_altitude=RELEASE_ALTITUDE),
        'spatial, wind profile': lambda: SpatialSimulator(
            config, release_altitude=RELEASE_ALTITUDE, wind=PROFILE),
        'spatial, profile + ISA': lambda: SpatialSimulator(
            config, release_altitude=RELEASE_ALTITUDE, wind=PROFILE,
            atmosphere=StandardAtmosphere()),
    }
    inflating = min(steps, int(config.opening_duration / DT) - 5)
    windows = (('inflating', 0, inflating), ('open', 7000, steps))
    best = {name: {} for name, _, _ in windows}
    for _ in range(repeats):
        for name, skip, count in windows:
            for label, make in makers.items():
                cpu = _window(make, skip, count) / count
                best[name][label] = min(best[name].get(label, cpu), cpu)
    print(f'SpatialSimulator.step vs Simulator.step, case 1 at dt = 1 ms, best of {repeats} '
          '(us/step; ratio to the planar step):')
    print(f'  {"":26s} {"inflating (0-6.2 s)":>22s} {"open (from 7 s)":>22s}')
    for label in makers:
        cells = []
        for name, _, _ in windows:
            value = best[name][label]
            ratio = value / best[name]['Simulator.step (planar)']
            cells.append(f'{value * 1e6:8.2f}  ({ratio:4.2f} x)')
        print(f'  {label:26s} {cells[0]:>22s} {cells[1]:>22s}')


if __name__ == '__main__':
    main()
