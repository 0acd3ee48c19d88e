"""
Compare figures with the golden results of 78c5ff8 (``test/data/golden``, :mod:`.make_golden`).

:func:`compare` walks two structures of the golden files' shape (dicts, lists, numbers,
strings) side by side and counts the numbers that are bit-identical, those within the
tolerance and those outside it. Run as a script, it recomputes every golden file with the
installed package and prints those counts per group: which figures the kernel reproduces bit
for bit and how far the others are::

    .venv/bin/python test/oracles/golden.py
"""

from dataclasses import dataclass, field
import json
import math
from pathlib import Path
import sys

GOLDEN = Path(__file__).resolve().parent.parent / 'data' / 'golden'

RTOL = 1e-9
"""The kernel's tolerance against the golden figures: relative to max(|value|, 1 unit)."""


def load(name):
    """Return the golden file ``name`` (``table1``, ``spatial``, ...)."""
    return json.loads((GOLDEN / f'{name}.json').read_text(encoding='utf-8'))


@dataclass
class Tally:
    """Counts of a comparison: identical, within tolerance, outside (with their paths)."""

    identical: int = 0
    close: int = 0
    worst: float = 0.0
    worst_at: str = ''
    far: list = field(default_factory=list)

    @property
    def total(self):
        """Return the numbers compared."""
        return self.identical + self.close + len(self.far)

    def __str__(self):
        """Summarise in one line."""
        return (f'{self.total} numbers: {self.identical} bit-identical, {self.close} within '
                f'{RTOL:g} (worst {self.worst:.3g} at {self.worst_at or "-"}), '
                f'{len(self.far)} outside')


def compare(current, golden, path='', tally=None, rtol=RTOL):
    """Compare ``current`` with ``golden`` recursively; return the :class:`Tally`."""
    tally = Tally() if tally is None else tally
    if isinstance(golden, dict):
        assert isinstance(current, dict) and set(current) == set(golden), (
            path, sorted(set(current) ^ set(golden)) if isinstance(current, dict) else current)
        for key in golden:
            compare(current[key], golden[key], f'{path}.{key}', tally, rtol)
    elif isinstance(golden, list):
        assert isinstance(current, list) and len(current) == len(golden), (path, current)
        for k, (a, b) in enumerate(zip(current, golden)):
            compare(a, b, f'{path}[{k}]', tally, rtol)
    elif isinstance(golden, float) or (isinstance(golden, int) and isinstance(current, float)
                                       and not isinstance(golden, bool)):
        a, b = float(current), float(golden)
        if a == b or (math.isnan(a) and math.isnan(b)):
            tally.identical += 1
            return tally
        error = abs(a - b) / max(abs(b), 1.0)
        if error <= rtol:
            tally.close += 1
            if error > tally.worst:
                tally.worst, tally.worst_at = error, path
        else:
            tally.far.append((path, a, b, error))
    else:
        assert current == golden, (path, current, golden)
        tally.identical += 1
    return tally


OLD_BATCH_ERROR = ('spatial cut delay batch', 1)
"""The one golden figure set the kernel must not reproduce: 78c5ff8's spatial batch flew the
conservative momentum form with a reefing cut delay with an O(dt) error (its landing time
converged at first order to the single-case core's, 4.3e-5 s off at dt = 10 ms); the kernel
flies that drop as the single-case core did (``test_golden.py`` checks it against those)."""


def without_drop(result, index):
    """Return a batch result's fields with drop ``index`` left out (None in its place)."""
    out = {}
    for name, value in result.items():
        value = [list(row) for row in value] if value and isinstance(value[0], list) else (
            list(value))
        for row in (value if value and isinstance(value[0], list) else [value]):
            row[index] = None
        out[name] = value
    return out


def groups():
    """Return ``{name: (compute, golden)}`` of every golden group (compute: a thunk)."""
    from oracles import make_golden as mg
    table, spatial, commands = load('table1'), load('spatial'), load('commands')
    studies, montecarlo = load('studies'), load('montecarlo')
    scenes = mg.scenes()
    out = {}
    for dt in mg.TABLE_STEPS:
        key = repr(dt)
        out[f'table1 single {key}'] = (
            lambda dt=dt: {str(n): mg.planar_single(n, dt) for n in mg.table1.CASES},
            table['single'][key])
        out[f'table1 batch {key}'] = (lambda dt=dt: mg.planar_batch(mg.table1.CASES, dt),
                                      table['batch'][key])
    out['table1 single conservative'] = (
        lambda: {str(n): mg.planar_single(n, 1e-2, 'conservative') for n in mg.table1.CASES},
        table['single_conservative'])
    out['table1 batch conservative'] = (
        lambda: mg.planar_batch(mg.table1.CASES, 1e-2, 'conservative'),
        table['batch_conservative'])
    out['table1 batch t_min'] = (lambda: mg.planar_batch([1, 8, 26, 44], 1e-2, t_min=45.0),
                                 table['batch_t_min']['result'])
    for name, (wind, atmosphere) in scenes.items():
        for dt in mg.SPATIAL_STEPS:
            key = repr(dt)
            out[f'spatial {name} single {key}'] = (
                lambda dt=dt, w=wind, a=atmosphere: [mg.spatial_single(c, dt, w, a)
                                                     for c in mg.SPATIAL_CASES],
                spatial['scenes'][name]['single'][key])
            out[f'spatial {name} batch {key}'] = (
                lambda dt=dt, w=wind, a=atmosphere: mg.spatial_batch_run(dt, w, a),
                spatial['scenes'][name]['batch'][key])
    profile = mg.wind.ProfileWind(mg.PROFILE_ROWS)
    out['spatial cut delay single'] = (
        lambda: [mg.spatial_single(c, 1e-2, profile, None, 2.0) for c in mg.SPATIAL_CASES],
        spatial['cut_delay']['single'])
    name, index = OLD_BATCH_ERROR
    out[name] = (lambda: without_drop(mg.plain(mg.spatial_batch_run(1e-2, profile, None, 2.0)),
                                      index),
                 without_drop(spatial['cut_delay']['batch'], index))
    out['commands spatial'] = (mg.commanded_spatial, commands['spatial'])
    out['commands planar'] = (mg.commanded_planar, commands['planar'])
    out['commands aircraft'] = (mg.aircraft_path, commands['aircraft'])
    out['studies to_ground'] = (mg.to_ground_golden, studies['to_ground'])
    out['studies carp'] = (mg.carp_golden, studies['carp'])
    for key, (n, turbulence) in (('still_turbulence', (300, 'none')),
                                 ('light_turbulence', (100, 'light'))):
        out[f'montecarlo {key}'] = (lambda n=n, t=turbulence: mg.montecarlo_golden(n, t),
                                    montecarlo[key])
    return out


def main():
    """Recompute every golden group and print its tally."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from oracles import make_golden as mg
    for name, (compute, golden) in groups().items():
        tally = compare(mg.plain(compute()), golden)
        print(f'{name}: {tally}')
        for path, a, b, error in tally.far[:5]:
            print(f'    {path}: {a!r} vs {b!r} ({error:.3g})')


if __name__ == '__main__':
    main()
