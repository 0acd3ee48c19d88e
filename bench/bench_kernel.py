"""
Benchmark of the flight kernel against the engines it replaced (78c5ff8), in one run.

Every figure is a ratio against its baseline measured in the same run: this tree and the tree
of ``--baseline`` (default 78c5ff8, extracted with ``git archive``) each run the same code in a
subprocess of their own (``PYTHONPATH`` = the tree; this tree's kernel is compiled, or loaded
from numba's cache, before anything is timed). Parts (``--parts``, default all):

- ``kernel``: CPU time per drop-step of the kernel's M-drop loop (:func:`.engine.fly`) on
  case 1 from 457.2 m in still air, a 17-row profile, and the profile with light Dryden
  turbulence, against a bare RK4 loop of the same equations compiled in the same process (the
  machine's figure for that work, however loaded the machine is).
- ``flops``: the floating-point operations of one RK-Gill step of the equations, counted by
  running the pure-Python reference step (``test/oracles``, which the compiled step equals
  bit for bit, so it does the same operations) on a float type that counts them.
- ``montecarlo``: N dispersed drops (default 10,000) of ``bench_montecarlo``'s scene (17-row
  veering profile, light turbulence, five dispersions) to the ground on two local workers at
  dt 10 ms and 50 ms, wall time, both trees (``montecarlo``'s chunks for two workers).
- ``sweep``: ``sweep --cases all`` (Table I on the batch engine, dt 25 ms, 2 workers) as a
  whole process (start-up included), both trees; and, with scipy installed, a per-case loop of
  scipy's DOP853 (rtol 1e-9) on the same cases to the same equilibrium times.
- ``scan``: a 10,000-configuration scan (case 1, l = 20..220 ft x t_f = 1..30 s, 100 x 100)
  to equilibrium, dt 45 ms, on 2 workers (:func:`.batch.run`), both trees.
- ``table``: Table I at 1 ms on the single-case core (``Simulator.run`` + ``summarize`` per
  case), both trees.
- ``startup``: ``import`` of the node's modules and the first step of a drop, warm cache.

Prints ``uptime``'s load first and last: the machine is shared. ``--quick``: small sizes.
Run ``python bench/bench_kernel.py [--parts kernel,montecarlo] [--drops N] [--repeats R]``.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tarfile
import tempfile
import textwrap

REPO = Path(__file__).resolve().parents[1]
DEFAULT_BASELINE = '78c5ff8'
PARTS = ('kernel', 'flops', 'montecarlo', 'sweep', 'scan', 'table', 'startup')


def extract(commit, directory):
    """Extract ``commit``'s tree into ``directory`` (``git archive``); return its path."""
    archive = subprocess.run(['git', '-C', str(REPO), 'archive', commit], check=True,
                             capture_output=True).stdout
    target = Path(directory) / commit
    target.mkdir()
    tar = Path(directory) / f'{commit}.tar'
    tar.write_bytes(archive)
    with tarfile.open(tar) as stream:
        stream.extractall(target, filter='data')
    return target


def run(tree, code, timeout=3600):
    """
    Run ``code`` in a fresh interpreter with ``tree`` and its ``bench/`` on the path.

    Each tree brings its own helpers (``bench_montecarlo``'s scene, written to its own API).
    :returns: the JSON of the last line it prints.
    """
    env = dict(os.environ, PYTHONPATH=f'{tree}{os.pathsep}{Path(tree) / "bench"}')
    result = subprocess.run([sys.executable, '-c', textwrap.dedent(code)], env=env,
                            capture_output=True, text=True, timeout=timeout,
                            cwd=tempfile.gettempdir())
    if result.returncode != 0:
        raise RuntimeError(f'{tree}: {result.stderr[-3000:]}')
    return json.loads(result.stdout.strip().splitlines()[-1])


def load():
    """Return the machine's load averages (1, 5, 15 min)."""
    return os.getloadavg()


KERNEL = """
import json, math, time
import numba
import numpy as np
from para2body_ros.physics import engine, table1, wind
cfg = table1.case(1)
rows = [(50.0 * k, (3.0 + 9.0 * math.sqrt(k / 16.0)) * math.cos(math.radians(30 + 4 * k)),
         (3.0 + 9.0 * math.sqrt(k / 16.0)) * math.sin(math.radians(30 + 4 * k)))
        for k in range(17)]
scenes = {'still air': None, 'profile': wind.ProfileWind(rows),
          'profile + light turbulence': wind.ProfileWind(rows) + wind.DrydenTurbulence('light', 1)}
row = engine.parameters(cfg, start=(0.0, 0.0, 457.2), ground_z=0.0)
out = {}
engine.fly(row[None, :], [0], scenes['profile + light turbulence'], 0.01, 10)


@numba.njit
def deriv(y, out, k, l, m_c, cd, g, m_p, dp, w_p):
    dx, dy, dz = y[0] - y[6], y[1] - y[7], y[2] - y[8]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    f = k * (d - l) / d if d > l else 0.0
    vc = cd * math.sqrt(y[3] * y[3] + y[4] * y[4] + y[5] * y[5])
    vp = dp * math.sqrt(y[9] * y[9] + y[10] * y[10] + y[11] * y[11])
    for a in range(3):
        out[a], out[6 + a] = y[3 + a], y[9 + a]
        out[3 + a] = (-vc * y[3 + a] - f * (dx, dy, dz)[a]) / m_c
        out[9 + a] = (-vp * y[9 + a] + f * (dx, dy, dz)[a]) / m_p
    out[5] -= g
    out[11] -= w_p / m_p


@numba.njit
def bare(drops, steps, h):
    k1, k2, k3, k4, s = np.zeros(12), np.zeros(12), np.zeros(12), np.zeros(12), np.zeros(12)
    total = 0.0
    for m in range(drops):
        y = np.zeros(12)
        y[2], y[8], y[3], y[9] = 457.2, 467.2, 50.0, 50.0
        for n in range(steps):
            deriv(y, k1, 1e5, 10.0, 1000.0, 0.5, 9.81, 20.0, 30.0, 196.0)
            for j in range(12):
                s[j] = y[j] + 0.5 * h * k1[j]
            deriv(s, k2, 1e5, 10.0, 1000.0, 0.5, 9.81, 20.0, 30.0, 196.0)
            for j in range(12):
                s[j] = y[j] + 0.5 * h * k2[j]
            deriv(s, k3, 1e5, 10.0, 1000.0, 0.5, 9.81, 20.0, 30.0, 196.0)
            for j in range(12):
                s[j] = y[j] + h * k3[j]
            deriv(s, k4, 1e5, 10.0, 1000.0, 0.5, 9.81, 20.0, 30.0, 196.0)
            for j in range(12):
                y[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        total += y[2]
    return total


bare(1, 10, 0.01)
best = math.inf
for _ in range(%(repeats)d):
    start = time.process_time()
    bare(%(drops)d, 30000, 0.001)
    best = min(best, (time.process_time() - start) / (%(drops)d * 30000))
out['bare RK4 loop (reference)'] = best * 1e6
for name, air in scenes.items():
    best = math.inf
    for _ in range(%(repeats)d):
        rows_ = np.tile(row, (%(drops)d, 1))
        start = time.process_time()
        flights = engine.fly(rows_, np.zeros(%(drops)d, dtype=np.int64), air, 0.01, 30000)
        best = min(best, (time.process_time() - start) / flights.steps.sum())
    out[name] = best * 1e6
print(json.dumps(out))
"""

MONTECARLO = """
import json, sys, time
import numpy as np
import bench_montecarlo as bm
from para2body_ros.studies import montecarlo as mc
dt = %(dt)r
warm = bm.plan(8, dt)
list(mc.run_local(warm, mc.chunk_bounds(8, 8), 1))  # the compiler or numba's cache
p = bm.plan(%(drops)d, dt)
mc._turbulence(p)
bounds = mc.chunk_bounds(p.n, mc.default_chunk_size(p.n, 2))
start = time.perf_counter()
chunks = list(mc.run_local(p, bounds, 2))  # (montecarlo's own run: its gusts drawn as it does)
seconds = time.perf_counter() - start
fall = np.concatenate([c.time_of_fall for c in chunks])
print(json.dumps({'seconds': seconds, 'landed': int(np.isfinite(fall).sum()),
                  'drop_steps': float(np.nansum(fall) / dt)}))
"""

FLOPS = """
import collections, json, math, sys
sys.path.insert(0, %(test)r)
from oracles import integrator
from oracles import spatial as reference
from para2body_ros.physics import canopy, table1
count = collections.Counter()


class Counted(float):
    def _op(name):
        def op(a, b):
            count[name.strip('r')] += 1
            return Counted(getattr(float, '__%%s__' %% name)(a, b))
        return op
    __add__, __radd__ = _op('add'), _op('radd')
    __sub__, __rsub__ = _op('sub'), _op('rsub')
    __mul__, __rmul__ = _op('mul'), _op('rmul')
    __truediv__, __rtruediv__ = _op('truediv'), _op('rtruediv')

    def __neg__(a):
        count['neg'] += 1
        return Counted(-float(a))


class CountedMath:
    def __getattr__(self, name):
        return getattr(math, name)

    def sqrt(self, x):
        count['sqrt'] += 1
        return Counted(math.sqrt(x))


class StillAir:
    def velocity(self, z, t):
        return (0.0, 0.0, 0.0)


reference.math = CountedMath()
cfg = table1.case(1)
c = reference.constants(cfg)
area = cfg.full_open_area
_, m_p, _ = canopy.canopy_mass(area, 0.0, cfg)
p = (Counted(m_p), Counted(0.0), Counted(canopy.drag_area(area, cfg.canopy_drag_coefficient)))
y = [Counted(v) for v in (0.0, 0.0, 400.0, 5.0, 0.0, -20.0, 0.5, 0.2,
                          400.0 + cfg.line_length + 0.3, 5.0, 0.0, -20.0)]
reference.derivatives(y, Counted(3.0), c, p, StillAir())
one = dict(count)
count.clear()
integrator.rk_gill_step(lambda s, y: reference.derivatives(y, s, c, p, StillAir()),
                        Counted(3.0), y, Counted(0.01))
print(json.dumps({'evaluation': one, 'step': dict(count)}))
"""

SWEEP = """
import json, os, subprocess, sys, tempfile, time
best = float('inf')
out = os.path.join(tempfile.mkdtemp(), 'table1.jsonl')
for _ in range(%(repeats)d):
    start = time.perf_counter()
    subprocess.run([sys.executable, '-m', 'para2body_ros.studies.sweep', '--cases', 'all',
                    '--dt', '0.025', '--workers', '2', '--json', out], check=True,
                   capture_output=True)
    best = min(best, time.perf_counter() - start)
print(json.dumps({'seconds': best}))
"""

DOP853 = """
import json, math, sys, time
import numpy as np
sys.path.extend(%(scipy_path)r)  # after this venv's numpy, already imported
from scipy.integrate import solve_ivp
from para2body_ros.physics import batch, canopy, Simulator, table1
configs = [table1.case(n) for n in table1.CASES]
t_eq = batch.run(configs, 0.025).t_eq

def rhs_of(cfg):
    k, l, m_c, g = cfg.line_stiffness, cfg.line_length, cfg.cargo_mass, cfg.gravity
    cargo_drag = 0.5 * cfg.air_density * cfg.cargo_drag_area
    weight_p = cfg.canopy_mass * g
    def rhs(t, y):
        area, _ = canopy.projected_area(t, cfg.nominal_area, cfg.filling_time, cfg.reef_time)
        _, m_p, _ = canopy.canopy_mass(area, 0.0, cfg)
        drag_p = 0.5 * cfg.air_density * canopy.drag_area(area, cfg.canopy_drag_coefficient)
        dx, dz = y[0] - y[4], y[1] - y[5]
        d = math.sqrt(dx * dx + dz * dz)
        f = k * max(d - l, 0.0) / d
        vc = math.sqrt(y[2] * y[2] + y[3] * y[3]) * cargo_drag
        vp = math.sqrt(y[6] * y[6] + y[7] * y[7]) * drag_p
        return [y[2], y[3], (-vc * y[2] - f * dx) / m_c, (-vc * y[3] - f * dz) / m_c + g,
                y[6], y[7], (-vp * y[6] + f * dx) / m_p, (-vp * y[7] + f * dz + weight_p) / m_p]
    return rhs

best = float('inf')
for _ in range(%(repeats)d):
    start = time.perf_counter()
    for cfg, end in zip(configs, t_eq):
        solve_ivp(rhs_of(cfg), (0.0, float(end)), Simulator(cfg).state, method='DOP853',
                  rtol=1e-9, atol=1e-9)
    best = min(best, time.perf_counter() - start)
print(json.dumps({'seconds': best}))
"""

SCAN = """
import dataclasses, json, time
import numpy as np
from para2body_ros.physics import batch, table1
from para2body_ros.physics.units import FT
base = table1.case(1)
configs = [dataclasses.replace(base, line_length=l * FT, filling_time=t)
           for l in np.linspace(20.0, 220.0, %(side)d) for t in np.linspace(1.0, 30.0, %(side)d)]
batch.run(configs[:4], 0.045, t_end=300.0)
best = float('inf')
for _ in range(%(repeats)d):
    start = time.perf_counter()
    result = batch.run(configs, 0.045, t_end=300.0, workers=2)
    best = min(best, time.perf_counter() - start)
print(json.dumps({'seconds': best, 'equilibria': int((result.status == 0).sum())}))
"""

TABLE = """
import json, time
from para2body_ros.physics import Simulator, table1
from para2body_ros.physics.summary import summarize
summarize(Simulator(table1.case(1)).run(0.01, t_end=300.0))
best = float('inf')
for _ in range(%(repeats)d):
    start = time.perf_counter()
    losses = [summarize(Simulator(table1.case(n)).run(1e-3, t_end=300.0)).altitude_loss
              for n in table1.CASES]
    best = min(best, time.perf_counter() - start)
print(json.dumps({'seconds': best, 'case_1_loss_m': losses[0]}))
"""

STARTUP = """
import json, subprocess, sys, time
code = ('import para2body_ros.ros.sim_node; '
        'from para2body_ros.physics import SpatialSimulator, table1; '
        's = SpatialSimulator(table1.case(1)); s.step(0.001)')
subprocess.run([sys.executable, '-c', code], check=True)  # warm: every cache in place
best = float('inf')
for _ in range(%(repeats)d):
    start = time.perf_counter()
    subprocess.run([sys.executable, '-c', code], check=True)
    best = min(best, time.perf_counter() - start)
print(json.dumps({'seconds': best}))
"""


def ratio(new, old):
    """Return old / new as text ('3.2x faster')."""
    return f'{old / new:.2f}x'


def main():
    """Run the parts asked for and print their figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--baseline', default=DEFAULT_BASELINE)
    parser.add_argument('--parts', default=','.join(PARTS))
    parser.add_argument('--drops', type=int, default=10_000)
    parser.add_argument('--repeats', type=int, default=2)
    parser.add_argument('--quick', action='store_true')
    parser.add_argument('--scipy-path', action='append', metavar='DIR',
                        help='a site-packages folder with scipy, for the DOP853 loop when this '
                             "venv has none (the lock has no scipy; the venv's numpy is used)")
    args = parser.parse_args()
    parts = args.parts.split(',')
    if args.quick:
        args.drops, args.repeats = 600, 1
    print(f'load average at the start: {load()}')
    with tempfile.TemporaryDirectory() as directory:
        old = extract(args.baseline, directory)
        new = REPO
        run(new, 'import json; from para2body_ros.physics import engine; '
                 'print(json.dumps(engine.warm_up()))')
        if 'kernel' in parts:
            figures = run(new, KERNEL % {'drops': 200, 'repeats': args.repeats})
            print('kernel, CPU time per drop-step of the M-drop loop (case 1 from 457.2 m, '
                  'dt 10 ms, 200 drops):')
            bare = figures.pop('bare RK4 loop (reference)')
            for name, us in figures.items():
                print(f'  {name:28s} {us:6.3f} us ({us / bare:.1f} x the bare loop)')
            print(f'  {"a bare RK4 loop, same run":28s} {bare:6.3f} us (the same two-body '
                  'equations with constants for arguments, still air, a fixed canopy: the '
                  "machine's figure for this work)")
        if 'flops' in parts:
            counts = run(new, FLOPS % {'test': str(REPO / 'test')})
            for name, what in (('evaluation', 'one evaluation of the equations'),
                               ('step', 'one RK-Gill step (4 evaluations and the stages)')):
                k = counts[name]
                arithmetic = k.get('add', 0) + k.get('sub', 0) + k.get('mul', 0)
                print(f'floating-point work of {what}, still air, canopy open: '
                      f"{arithmetic} additions and multiplications, {k.get('truediv', 0)} "
                      f"divisions, {k.get('sqrt', 0)} square roots ({k.get('neg', 0)} sign "
                      'changes)')
            print('  the kernel adds per step, read from its source (kernel.substep, fly): '
                  'the finite and divergence checks (22), the equilibrium band test (8), the '
                  'tension (12 and a square root), theta and the approach test (8 and an '
                  'arctangent), the times and the canopy look-ups (about 12): about 62 more; '
                  'a wind adds its look-ups per body and stage; an event step adds the end '
                  'derivatives and 48 bisections of the interpolant')
        if 'montecarlo' in parts:
            for dt in (0.01, 0.05):
                code = MONTECARLO % {'drops': args.drops, 'dt': dt}
                # Alternately, best of the repeats each: a load that comes and goes falls on both.
                runs = [(run(new, code), run(old, code)) for _ in range(args.repeats)]
                a = min((r[0] for r in runs), key=lambda x: x['seconds'])
                b = min((r[1] for r in runs), key=lambda x: x['seconds'])
                print(f'montecarlo, {args.drops} drops, dt {dt * 1e3:g} ms, 2 local workers: '
                      f"{a['seconds']:.2f} s (baseline {b['seconds']:.2f} s, "
                      f"{ratio(a['seconds'], b['seconds'])}); "
                      f"{a['seconds'] * 2 / a['drop_steps'] * 1e6:.3f} us per drop-step per "
                      'worker, all included')
        if 'sweep' in parts:
            code = SWEEP % {'repeats': args.repeats}
            a, b = run(new, code), run(old, code)
            print(f"sweep --cases all (25 ms, 2 workers, whole process): {a['seconds']:.2f} s "
                  f"(baseline {b['seconds']:.2f} s, {ratio(a['seconds'], b['seconds'])})")
            try:
                c = run(new, DOP853 % {'repeats': args.repeats,
                                       'scipy_path': args.scipy_path or []})
                print(f"  scipy DOP853 per-case loop of the same cases: {c['seconds']:.2f} s: "
                      f"sweep is {ratio(a['seconds'], c['seconds'])} that (baseline "
                      f"{ratio(b['seconds'], c['seconds'])})")
            except RuntimeError as error:
                print(f'  (no DOP853 loop: {str(error).splitlines()[-1]})')
        if 'scan' in parts:
            side = 25 if args.quick else 100
            code = SCAN % {'side': side, 'repeats': args.repeats}
            a, b = run(new, code), run(old, code)
            print(f'scan of {side * side} configurations (45 ms, 2 workers): '
                  f"{a['seconds']:.2f} s (baseline {b['seconds']:.2f} s, "
                  f"{ratio(a['seconds'], b['seconds'])})")
        if 'table' in parts:
            code = TABLE % {'repeats': args.repeats}
            a, b = run(new, code), run(old, code)
            print(f"Table I at 1 ms, single-case core per case: {a['seconds']:.2f} s (baseline "
                  f"{b['seconds']:.2f} s, {ratio(a['seconds'], b['seconds'])})")
        if 'startup' in parts:
            code = STARTUP % {'repeats': 3}
            a, b = run(new, code), run(old, code)
            print(f"start-up (node's modules, one drop's first step), warm cache: "
                  f"{a['seconds']:.2f} s (baseline {b['seconds']:.2f} s, "
                  f"{a['seconds'] - b['seconds']:+.2f} s)")
    print(f'load average at the end: {load()}')


if __name__ == '__main__':
    main()
