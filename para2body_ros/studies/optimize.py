"""
``optimize``: the opening time (and optionally the line length) of least altitude loss.

The objective is discontinuous in t_f and l (each extra oscillation before equilibrium adds a
step), so the optimiser scans, refines inside the best bracket and reports the neighbouring
steps. doc/studies.md, "optimize".
With ``--dispersions`` it is robust: each candidate is scored by a statistic (e.g. the 95th
percentile of the altitude loss, or CEP95) over the same dispersed drops (:func:`robust`).
"""

import dataclasses
import json
import math
import sys
import types

import numpy as np

from . import cluster, montecarlo, options
from . import dispersions as disp
from . import drops as drop_plans
from . import scans as scanning
from .output_files import OutputError, refuse_clashes, run_command, Sink
from .. import cli
from ..physics.scenario import DEFAULT as DEFAULT_SCENE
from ..physics.scenario import DEFAULT_RELEASE_ALTITUDE_M, Scenario
from ..physics.units import FT

REFINEMENTS = 3
"""How many times the bracket around the best point is rescanned."""

FINE_POINTS = 21
"""Points of each refinement scan across the bracket."""

MAX_COARSE = 100_000
"""The most configurations of the coarse scan."""

T_END = 300.0
"""Give up on equilibrium after this many s."""


def _losses(configs, dt, t_end, workers):
    result = scanning.run_scan(cluster.Runner(workers), scanning.ScanPlan(configs, dt, t_end),
                               name='optimize')
    loss = result.altitude_loss
    return np.where(np.isnan(loss), np.inf, loss), result


def optimize(base, t_range, t_step, *, l_range=None, l_step=None, dt=0.01, t_end=T_END,
             workers=1, refinements=REFINEMENTS, fine_points=FINE_POINTS):
    """
    Find the t_f (and, with ``l_range``, the l) of least altitude loss to equilibrium.

    :param base: the :class:`~.physics.AirdropConfig` to vary.
    :param t_range: ``(low, high)`` bounds of t_f, in s.
    :param t_step: the coarse scan step of t_f, in s.
    :param l_range: ``(low, high)`` bounds of l in m, or ``None`` to keep the base's.
    :param l_step: the coarse scan step of l, in m.
    :returns: a dict: the optimum, whether it is interior, the coarse and fine neighbours.
    """
    t_lo, t_hi = t_range
    t_values = cli.inclusive_range(t_lo, t_hi, t_step, MAX_COARSE)
    l_values = ([base.line_length] if l_range is None
                else cli.inclusive_range(l_range[0], l_range[1], l_step, MAX_COARSE))
    if len(t_values) * len(l_values) > MAX_COARSE:
        raise ValueError(f'the coarse scan has {len(t_values) * len(l_values)} configurations: '
                         f'accepted at most {MAX_COARSE}')

    def evaluate(pairs):
        configs = [dataclasses.replace(base, line_length=length, filling_time=t)
                   for length, t in pairs]
        loss, result = _losses(configs, dt, t_end, workers)
        return loss, result

    coarse_pairs = [(length, t) for length in l_values for t in t_values]
    coarse, _ = evaluate(coarse_pairs)
    if not np.isfinite(coarse).any():
        raise ValueError('no configuration of the scan reaches equilibrium before t_end')
    k = int(np.argmin(coarse))
    best_l, best_t = coarse_pairs[k]
    table = coarse.reshape(len(l_values), len(t_values))
    i, j = divmod(k, len(t_values))
    coarse_neighbours = _neighbours(t_values, table[i], j)
    # Refine: rescan the bracket around the best point, several times.
    t_width, l_width = t_step, (l_step or 0.0)
    best = float(coarse[k])
    fine_step_t = t_width
    for _ in range(refinements):
        t_fine = np.linspace(max(best_t - t_width, t_lo), min(best_t + t_width, t_hi),
                             fine_points)
        if l_range is None:
            l_fine = [best_l]
        else:
            l_fine = np.linspace(max(best_l - l_width, l_range[0]),
                                 min(best_l + l_width, l_range[1]), 5)
        pairs = [(float(lv), float(tv)) for lv in l_fine for tv in t_fine]
        loss, _ = evaluate(pairs)
        m = int(np.argmin(loss))
        if loss[m] <= best:
            best = float(loss[m])
            best_l, best_t = pairs[m]
            fine_row = loss.reshape(len(l_fine), len(t_fine))[m // len(t_fine)]
            fine_neighbours = _neighbours(list(t_fine), fine_row, m % len(t_fine))
        fine_step_t = float(t_fine[1] - t_fine[0])
        t_width = 2.0 * fine_step_t
        l_width = l_width / 4.0
    if 'fine_neighbours' not in locals():
        fine_neighbours = coarse_neighbours
    optimum = dataclasses.replace(base, line_length=best_l, filling_time=best_t)
    _, result = _losses([optimum], dt, t_end, 1)
    margins = []
    for delta in (-0.5, -0.25, -0.1, 0.1, 0.25, 0.5):
        t = best_t + delta
        if t_lo <= t <= t_hi:
            margins.append(t)
    margin_loss, _ = evaluate([(best_l, t) for t in margins]) if margins else ([], None)
    s_de = optimum.penetration
    edge = 1e-9 + fine_step_t
    return {
        't_f_s': best_t, 'l_ft': best_l / FT, 'L': optimum.dimensionless_line_length,
        'z_eq_ft': best / FT, 'z_eq_over_SDe': best / s_de, 't_eq_s': float(result.t_eq[0]),
        'class': result.approach[0], 'S_De_ft': scanning.finite(s_de, FT),
        't_f_interior': t_lo + edge < best_t < t_hi - edge,
        'l_interior': None if l_range is None else
        l_range[0] + 1e-9 < best_l < l_range[1] - 1e-9,
        't_f_range_s': [t_lo, t_hi], 'coarse_step_s': t_step, 'fine_step_s': fine_step_t,
        'l_range_ft': None if l_range is None else [v / FT for v in l_range],
        'coarse_best': {'t_f_s': coarse_pairs[k][1], 'l_ft': coarse_pairs[k][0] / FT,
                        'z_eq_ft': float(coarse[k]) / FT},
        'coarse_neighbours': coarse_neighbours, 'fine_neighbours': fine_neighbours,
        'margins': [[t, _ft(z)] for t, z in zip(margins, margin_loss)],
        'dt_s': dt, 'configurations': len(coarse_pairs) + refinements * fine_points
        * (1 if l_range is None else 5),
    }


STATISTICS = {
    'p95_z_eq': '95th percentile of the altitude loss to equilibrium (m)',
    'p50_z_eq': 'median altitude loss to equilibrium (m)',
    'mean_z_eq': 'mean altitude loss to equilibrium (m)',
    'cep95': 'CEP95 about the mean point of impact (m)',
    'cep50': 'CEP50 about the mean point of impact (m)',
    'p95_peak_tension': '95th percentile of the peak line tension (N)',
}
"""The statistics a robust optimisation may minimise. A drop that misses what a statistic needs
(no equilibrium above the ground; not landed; failed) counts as infinitely bad."""

ROBUST_FINE_POINTS = 9
"""Points of each refinement scan of a robust optimisation."""

ROBUST_REFINEMENTS = 2
"""Refinements of a robust optimisation."""


def score(chunk, statistic):
    """Return ``statistic`` of the drops of a :class:`.montecarlo.Chunk` (lower is better)."""
    failed = chunk.status == 2
    if statistic.endswith('z_eq'):
        values = np.where(np.isfinite(chunk.altitude_loss) & ~failed, chunk.altitude_loss,
                          np.inf)
    elif statistic == 'p95_peak_tension':
        values = np.where(~failed, chunk.peak_tension, np.inf)
    else:
        landed = chunk.status == 0
        if not landed.all():
            return math.inf
        east, north = chunk.east, chunk.north
        values = np.hypot(east - east.mean(), north - north.mean())
    if statistic.startswith('mean'):
        return float(values.mean())
    q = 95.0 if statistic.startswith(('p95', 'cep95')) else 50.0
    # An order statistic (no interpolation), so that an infinite drop makes no NaN.
    return float(np.percentile(values, q, method='inverted_cdf'))


def check_dispersions(dispersions):
    """
    Refuse a dispersion that would replace the candidates' t_f or l instead of scattering it.

    :raises DispersionError: naming the dispersion and what is accepted.
    """
    for d in dispersions:
        if d.name in ('filling_time', 'line_length') and d.kind != 'normal' \
                and not all(d.relative):
            raise disp.DispersionError(
                f"{d.name}={d.text()} would replace the candidate's {d.name}: accepted a "
                'normal or a relative (%) dispersion of it')


def fly_items(items, lo, hi):
    """Draw and fly the drops ``items[lo:hi]`` (``(plan, drop)`` pairs); a chunk task."""
    return montecarlo.fly(items[lo:hi])


def robust(base, t_range, t_step, *, dispersions, samples, seed=0, statistic='p95_z_eq',
           release_altitude=DEFAULT_RELEASE_ALTITUDE_M, l_range=None, l_step=None, dt=0.01,
           workers=1, refinements=ROBUST_REFINEMENTS, fine_points=ROBUST_FINE_POINTS,
           aircraft_track=DEFAULT_SCENE.aircraft_track):
    """
    Find the t_f (and l) that minimise ``statistic`` over ``samples`` dispersed drops.

    Every candidate flies the same drops (drop i draws each field from its own generator of
    ``seed``, :func:`.dispersions.generator`): common random numbers, so two candidates differ
    by their t_f and l, not by their luck. A coarse scan, then ``refinements`` scans of
    ``fine_points`` around the best. Drops are flown to the ground from ``release_altitude``,
    the aircraft on its ``aircraft_track`` run-in ('ground': crabbed into each drop's drawn mean
    wind, as ``montecarlo --aircraft-track``; 'air': drifting with it).

    :param dispersions: :class:`.dispersions.Dispersion` list; a dispersion of ``filling_time``
        or ``line_length`` must be about the candidate (normal, or relative numbers).
    :returns: a dict: the optimum and its statistic, the nominal statistic there, the scans.
    """
    check_dispersions(dispersions)
    if statistic not in STATISTICS:
        raise ValueError(f'statistic {statistic!r} is unknown: accepted '
                         f'{", ".join(STATISTICS)}')
    t_lo, t_hi = t_range
    t_values = cli.inclusive_range(t_lo, t_hi, t_step, MAX_COARSE)
    l_values = ([base.line_length] if l_range is None
                else cli.inclusive_range(l_range[0], l_range[1], l_step, MAX_COARSE))
    t_end = drop_plans.fall_bound(base, release_altitude)
    scene = Scenario(release_altitude=release_altitude, aircraft_track=aircraft_track)
    plans = {}

    def plan(length, t):
        key = (length, t)
        if key not in plans:
            config = dataclasses.replace(base, line_length=length, filling_time=t)
            p = montecarlo.Plan(config=config, dispersions=tuple(dispersions), n=samples,
                                seed=seed, dt=dt, t_end=t_end, scenario=scene)
            montecarlo.check(p)
            plans[key] = p
        return plans[key]

    runner = cluster.Runner(workers)

    def evaluate(pairs):
        # Every candidate's drops, in chunks of the runner's rule; a candidate's drops may fall
        # in two chunks, whose arrays are joined before it is scored.
        items = [(plan(length, t), i) for length, t in pairs for i in range(samples)]
        bounds = runner.bounds(len(items), montecarlo.WIDEST_CHUNK)
        whole = _joined(list(runner.chunks(fly_items, items, bounds, 'optimize')))
        return [score(_slice(whole, c * samples, (c + 1) * samples), statistic)
                for c in range(len(pairs))]

    coarse_pairs = [(length, t) for length in l_values for t in t_values]
    coarse = evaluate(coarse_pairs)
    if not any(math.isfinite(v) for v in coarse):
        raise ValueError(f'no candidate has a finite {statistic} (every one has drops that do '
                         'not reach what it needs: equilibrium above the ground, or the ground)')
    k = int(np.argmin(coarse))
    best_l, best_t = coarse_pairs[k]
    best = coarse[k]
    scans = [{'stage': 'coarse', 'candidates': [[t, length / FT, v] for (length, t), v
                                                in zip(coarse_pairs, coarse)]}]
    t_width, l_width = t_step, (l_step or 0.0)
    for stage in range(refinements):
        t_fine = np.linspace(max(best_t - t_width, t_lo), min(best_t + t_width, t_hi),
                             fine_points)
        l_fine = ([best_l] if l_range is None else
                  np.linspace(max(best_l - l_width, l_range[0]),
                              min(best_l + l_width, l_range[1]), 3))
        pairs = [(float(lv), float(tv)) for lv in l_fine for tv in t_fine]
        values = evaluate(pairs)
        m = int(np.argmin(values))
        if values[m] <= best:
            best, (best_l, best_t) = values[m], pairs[m]
        scans.append({'stage': f'refinement {stage + 1}',
                      'candidates': [[t, length / FT, v] for (length, t), v
                                     in zip(pairs, values)]})
        t_width = 2.0 * float(t_fine[1] - t_fine[0])
        l_width = l_width / 3.0
    nominal = _losses([dataclasses.replace(base, line_length=best_l, filling_time=best_t)],
                      dt, T_END, 1)[0][0]
    return {
        'statistic': statistic, 'statistic_meaning': STATISTICS[statistic],
        't_f_s': best_t, 'l_ft': best_l / FT, 'value': best,
        'nominal_z_eq_ft': _ft(nominal), 'samples': samples, 'seed': seed,
        'release_altitude_m': release_altitude, 'aircraft_track': aircraft_track, 'dt_s': dt,
        'dispersions': {d.name: d.text() for d in dispersions},
        't_f_range_s': [t_lo, t_hi], 'scans': scans,
        'runs': samples * sum(len(s['candidates']) for s in scans),
    }


def _joined(chunks):
    """Return the arrays :func:`score` reads of consecutive chunks, joined."""
    return types.SimpleNamespace(**{name: np.concatenate([getattr(c, name) for c in chunks])
                                    for name in _SCORED})


_SCORED = ('status', 'altitude_loss', 'peak_tension', 'east', 'north')


def _slice(chunk, lo, hi):
    """Return the drops ``lo`` to ``hi - 1`` of a chunk (only the arrays :func:`score` reads)."""
    return types.SimpleNamespace(**{name: getattr(chunk, name)[lo:hi] for name in _SCORED})


def format_robust(label, report):
    """Return the printed report of :func:`robust`."""
    unit = 'N' if report['statistic'] == 'p95_peak_tension' else 'm'
    lines = [f"optimize: {label}, robust: {report['statistic']} ({report['statistic_meaning']}) "
             f"over {report['samples']} dispersed drops per candidate (seed {report['seed']}, "
             f"the same drops for every candidate), {report['runs']} drops in all, released at "
             f"{report['release_altitude_m']:g} m on the {report['aircraft_track']} track"]
    lines.append(f"optimum: t_f = {report['t_f_s']:.4f} s, l = {report['l_ft']:.1f} ft: "
                 f"{report['statistic']} = {report['value']:.4g} {unit}"
                 + ('' if report['nominal_z_eq_ft'] is None else
                    f" (nominal drop there: z_eq = {report['nominal_z_eq_ft']:.1f} ft)"))
    for scan in report['scans']:
        lines.append(f"  {scan['stage']}:")
        for t, l_ft, value in scan['candidates']:
            shown = 'inf' if not math.isfinite(value) else f'{value:.4g} {unit}'
            mark = '  <- best' if (t, l_ft) == (report['t_f_s'], report['l_ft']) else ''
            lines.append(f'    t_f = {t:8.4f} s  l = {l_ft:6.1f} ft  {shown}{mark}')
    return '\n'.join(lines)


def _ft(value):
    return float(value) / FT if math.isfinite(value) else None


def _neighbours(x, loss, k, span=3):
    lo, hi = max(k - span, 0), min(k + span + 1, len(x))
    return [[float(x[i]), _ft(loss[i]), i == k] for i in range(lo, hi)]


def format_report(label, report):
    """Return the printed report of :func:`optimize`."""
    lines = [f"optimize: {label}, t_f in [{report['t_f_range_s'][0]:g}, "
             f"{report['t_f_range_s'][1]:g}] s, dt = {report['dt_s']:g} s, "
             f"{report['configurations']} runs"]
    if report['l_range_ft']:
        lines[0] += f", l in [{report['l_range_ft'][0]:g}, {report['l_range_ft'][1]:g}] ft"
    c = report['coarse_best']
    lines.append(f"coarse scan (step {report['coarse_step_s']:g} s): best t_f = "
                 f"{c['t_f_s']:g} s, l = {c['l_ft']:.1f} ft, z_eq = {c['z_eq_ft']:.1f} ft")
    lines.append(f"optimum: t_f = {report['t_f_s']:.4f} s, l = {report['l_ft']:.1f} ft "
                 f"(L = {report['L']:.3f}): z_eq = {report['z_eq_ft']:.1f} ft "
                 f"(z/S_De = {report['z_eq_over_SDe']:.2f}), t_eq = {report['t_eq_s']:.2f} s, "
                 f"{report['class']}")
    interior = 'interior' if report['t_f_interior'] else 'AT A BOUND of the range'
    lines.append(f't_f optimum is {interior}'
                 + ('' if report['l_interior'] is None else
                    f"; l optimum is {'interior' if report['l_interior'] else 'at a bound'}"))
    for title, rows, fmt in (
            (f"finest grid (step {report['fine_step_s']:.4g} s)", report['fine_neighbours'],
             '.4f'),
            (f"coarse grid (step {report['coarse_step_s']:g} s)", report['coarse_neighbours'],
             'g'),
            ('design margins', [[t, z, False] for t, z in report['margins']], '.4f')):
        lines.append(f'  {title}:')
        for t, z, mark in rows:
            shown = '-' if z is None else f'{z:8.1f} ft ({z - report["z_eq_ft"]:+7.1f})'
            lines.append(f'    t_f = {format(t, fmt):>8} s  {shown}'
                         + ('  <- best' if mark else ''))
    best_t, best_z = report['t_f_s'], report['z_eq_ft']
    for side, rows in (('shorter', [r for r in report['fine_neighbours'] if r[0] < best_t]),
                       ('longer', [r for r in report['fine_neighbours'] if r[0] > best_t])):
        jumps = [(t, z) for t, z, _ in rows if z is not None and z - best_z > 10.0]
        if jumps:
            t, z = min(jumps, key=lambda tz: abs(tz[0] - best_t))
            lines.append(f'  note: a t_f {abs(t - best_t):.4g} s {side} costs {z - best_z:+.1f} '
                         'ft (one oscillation more before equilibrium): the optimum is the '
                         'edge of a step; leave a margin on the other side.')
    return '\n'.join(lines)


def build_parser():
    """Return the command-line parser."""
    parser = cli.Parser(
        prog='optimize',
        description='The opening time of least altitude loss to equilibrium (scan, then refine).')
    options.add_cases(parser, one=True, default=11, old='--case')
    parser.add_argument('--params-file', metavar='PATH',
                        help='start from a ROS params file of sim_node or a YAML of SI fields')
    parser.add_argument('--t-f', type=cli.bounds, default=[1.0, 30.0],
                        metavar='LOW:HIGH', help='bounds of t_f in s (default 1:30)')
    parser.add_argument('--step', type=cli.positive_float('s'), default=0.25,
                        help='coarse scan step of t_f in s (default 0.25)')
    parser.add_argument('--line-length', type=lambda text: cli.bounds(text, with_step=True),
                        default=None, metavar='LOW:HIGH[:STEP]',
                        help='also vary l within these bounds, in ft (default step 10 ft)')
    parser.add_argument('--dt', type=cli.step_size, default=0.01,
                        help='integration step in s (default 0.01)')
    parser.add_argument('--workers', type=cli.worker_count, default=1,
                        help='processes (0: one per CPU; default 1)')
    parser.add_argument('--json', metavar='PATH', help='write the report as JSON to PATH')
    robust_group = parser.add_argument_group(
        'robust optimisation', 'score each candidate by a statistic over dispersed drops flown '
        'to the ground (the same drops for every candidate) instead of the nominal drop')
    robust_group.add_argument('--dispersions', metavar='FILE',
                              help='a montecarlo dispersion file (YAML); turns the robust '
                                   'optimisation on')
    robust_group.add_argument('--statistic', choices=tuple(STATISTICS), default='p95_z_eq',
                              help='what to minimise (default p95_z_eq)')
    robust_group.add_argument('--samples', type=cli.integer_in(2, 100_000), default=100,
                              help='dispersed drops per candidate (default 100)')
    robust_group.add_argument('--seed', type=cli.integer_in(0, 2**63 - 1), default=0,
                              help='master seed of the drops (default 0)')
    options.add_release_altitude(robust_group, default=DEFAULT_RELEASE_ALTITUDE_M,
                                 text='release height of the drops, m')
    options.add_aircraft_track(robust_group, defaults=True)
    return parser


def main(argv=None):
    """
    Run the command line; return the exit status.

    0: done; 1: no optimum, or ``--json`` could not be written; 2: bad arguments; 130, 143:
    stopped by SIGINT, SIGTERM. ``--json`` is whole or absent (:mod:`.output_files`).
    """
    return run_command('optimize', _main, argv)


def _main(argv, files):
    parser = build_parser()
    args = parser.parse_args(argv)
    refuse_clashes(parser, [('--params-file', args.params_file),
                            ('--dispersions', args.dispersions)], [('--json', args.json)])
    case, base = options.base_configuration(parser, args, default=11)
    label = (f'case {case}' if not args.params_file
             else f'{args.params_file}' + (f' (case {case})' if case else ''))
    l_range = l_step = None
    if args.line_length:
        l_range = (args.line_length[0] * FT, args.line_length[1] * FT)
        l_step = (args.line_length[2] if len(args.line_length) == 3 else 10.0) * FT
    try:
        coarse = len(cli.inclusive_range(*args.t_f, args.step, MAX_COARSE))
    except ValueError as error:
        parser.error(f'--t-f {args.t_f[0]:g}:{args.t_f[1]:g} with --step {args.step:g}: {error}')
    if l_range:
        try:
            coarse *= len(cli.inclusive_range(*args.line_length[:2], l_step / FT, MAX_COARSE))
        except ValueError as error:
            parser.error(f'--line-length: {error}')
    if coarse > MAX_COARSE:
        parser.error(f'the coarse scan has {cli.format_count(coarse)} configurations (--t-f, '
                     f'--step, --line-length): accepted at most {cli.format_count(MAX_COARSE)}')
    try:
        cli.check_steps(args.dt, T_END, coarse + REFINEMENTS * FINE_POINTS * 5)
    except ValueError as error:
        parser.error(str(error))
    dispersions = None
    if args.dispersions:
        try:
            dispersions = disp.load(args.dispersions, 0, len(base.stages))
            check_dispersions(dispersions)
            for d in dispersions:
                staged = disp.stage_field(d.name)
                d.check(montecarlo.stage_nominal(base, *staged) if staged else
                        getattr(base, d.name) if hasattr(base, d.name) else
                        disp.NOMINAL.get(d.name, scanning.FLIGHT_DEFAULTS.get(d.name, 0.0)))
        except disp.DispersionError as error:
            parser.error(f'--dispersions: {error}')
        runs = (coarse + ROBUST_REFINEMENTS * ROBUST_FINE_POINTS * (3 if l_range else 1)) \
            * args.samples
        try:
            cli.check_steps(args.dt, drop_plans.fall_bound(base, args.release_altitude), runs,
                            t_end_name='the ground bound')
        except ValueError as error:
            parser.error(str(error))
    stream = None
    if args.json:
        try:
            stream = Sink(files, '--json', args.json)
        except OutputError as error:
            parser.error(str(error))
    try:
        if dispersions is not None:
            report = robust(base, tuple(args.t_f), args.step, dispersions=dispersions,
                            samples=args.samples, seed=args.seed, statistic=args.statistic,
                            release_altitude=args.release_altitude, l_range=l_range,
                            l_step=l_step, dt=args.dt, workers=args.workers,
                            aircraft_track=args.aircraft_track)
            print(format_robust(label, report))
        else:
            report = optimize(base, tuple(args.t_f), args.step, l_range=l_range,
                              l_step=l_step, dt=args.dt, t_end=T_END, workers=args.workers)
            print(format_report(label, report))
        if stream:
            json.dump(report, stream, indent=1)
            files.commit()
    except (ValueError, scanning.ScanError) as error:
        print(f'optimize: error: {error}' + (' (no output written)' if stream else ''),
              file=sys.stderr)
        return 1
    except OutputError as error:
        print(f'optimize: error: {error}: no output written', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
