"""
``sweep``: Table I cases, parameter scans and drops to the ground of the two-body model, no ROS.

doc/studies.md, "sweep", "Parameter scans and the batch engine" and "Drops to the ground in
the wind".
"""

import csv
import dataclasses
import json
import math
import sys
import time

from . import cluster, drops, options
from . import scans as scanning
from .output_files import OutputError, refuse_clashes, run_command, Sink
from .. import cli
from ..physics import InvalidConfigError, Para2BodyError, scenario, Simulator, table1
from ..physics.config import MOMENTUM_FORMS
from ..physics.summary import summarize
from ..physics.units import FT, LBF
from ..physics.wind import ProfileWind, TURBULENCE_LEVELS

STATE_TIME = 5.0
"""The time, in s, of the state each JSON object reports (``state_5s``)."""

T_END = 300.0
"""The default ``--t-end`` of runs to equilibrium, in s."""

DEFAULT_RELEASE_ALTITUDE = scenario.DEFAULT_RELEASE_ALTITUDE_M
"""The default ``--release-altitude``, in m (1500 ft, the scene's)."""

DEFAULT_CHUNK = drops.DEFAULT_CHUNK
"""Configurations (drops) per chunk at most by default: wide enough for the batch engines
(:func:`.cluster.chunk_size`: two chunks per worker up to this width)."""

_GROUND_ONLY = ('--release-altitude', '--wind-profile', '--turbulence', '--target-x',
                '--target-y')


parse_cases = options.parse_cases


def build_parser():
    """Return the command-line parser."""
    parser = cli.Parser(prog='sweep', description='Run Table I cases of the two-body model to '
                        'equilibrium, or scans of its fields, without ROS.')
    options.add_cases(parser, one=False)
    parser.add_argument('--dt', type=cli.step_size, default=1e-3,
                        help='integration step in s (default 0.001)')
    parser.add_argument('--momentum-form', choices=MOMENTUM_FORMS, default=None,
                        help="'paper': m_p dV_p/dt = F (eq 4); 'conservative': "
                             "d(m_p V_p)/dt = F (default paper, or the params file's)")
    parser.add_argument('--t-end', type=cli.positive_float('s'), default=None,
                        help='give up on equilibrium (with --to-ground: on the ground) after '
                             'this many s, at least 5 (default 300; with --to-ground twice '
                             'the estimated time of fall + 60 s)')
    parser.add_argument('--json', metavar='PATH',
                        help='write one JSON object per case per line to PATH')
    parser.add_argument('--scan', action='append', default=[], metavar='NAME=SPEC',
                        help='scan a field: start:stop:step (inclusive), a,b,c or one value; '
                             'NAME a report symbol (l, t_f, Phi_0 ...: imperial units) or an '
                             'SI field name (line_length ...: SI); repeat for a grid')
    parser.add_argument('--params-file', metavar='PATH',
                        help='start from a ROS params file of sim_node or a YAML of SI fields '
                             'instead of --cases')
    parser.add_argument('--csv', metavar='PATH', help='also write a CSV table to PATH')
    cluster.add_options(parser, 'processes for the batch engine or the drops of --to-ground')
    parser.add_argument('--chunk-size', type=cli.positive_int, default=None,
                        help='configurations (drops) per task (default: two tasks per worker, '
                             f'at most {DEFAULT_CHUNK} each); the results do not depend on it')
    parser.add_argument('--progress', choices=('auto', 'on', 'off'), default='auto',
                        help='progress bar on stderr (auto: on a terminal, for 100 or more '
                             'configurations)')
    parser.add_argument('--engine', choices=('auto', 'single', 'batch'), default='auto',
                        help='auto: the batch engine for scans, params files, CSV, workers '
                             'and Dask, the single-case core otherwise; with --to-ground the '
                             'spatial batch engine for groups of 32 or more drops of one bound '
                             'and gust history')
    ground = parser.add_argument_group(
        'drops to the ground', 'fly each run in three dimensions, in the wind, from release to '
        'the ground (the spatial batch engine); scan the flight fields with --scan '
        '(wind_east, wind_north, heading, wind_reference_height, wind_shear_exponent, '
        'turbulence_seed: SI)')
    ground.add_argument('--to-ground', action='store_true',
                        help='fly each run from release to the ground plane --release-altitude '
                             'below the release point')
    options.add_release_altitude(ground, text='height of the release point above the ground, m')
    ground.add_argument('--wind-profile', metavar='FILE',
                        help='add the wind of a CSV or YAML altitude profile (columns '
                             'altitude_m,east_mps,north_mps or altitude_m,speed_mps,from_deg)')
    ground.add_argument('--turbulence', choices=TURBULENCE_LEVELS, default='none',
                        help='add Dryden turbulence of this level (seed: turbulence_seed, '
                             'default 0)')
    options.add_target(ground, old_relative=True,
                       note=' (the release point is the map origin; adds miss_distance_m)')
    options.add_aircraft_track(ground, defaults=True)
    return parser


def run_case(number, *, dt=1e-3, momentum_form='paper', t_end=300.0):
    """
    Run one Table I case to equilibrium (and at least to 5 s) and return its JSON object.

    Imperial units, as in the report; ``S_De_ft``, ``V_e_fps`` and ``L`` are the model's own
    (S_De = 2 (m_c + m'_p + m_iae) / (rho C_Dp S0), V_e = sqrt(g eps S_De)), next to the
    table's printed values.
    """
    config = table1.case(number, momentum_form=momentum_form)
    trajectory = Simulator(config).run(dt, t_end=t_end, t_min=STATE_TIME)
    state = trajectory.sample(trajectory.index(STATE_TIME))
    summary = summarize(trajectory)
    s_de_table, v_e_table = table1.reference(number)
    s_de = config.penetration
    return {
        'case': number,
        'L': _finite(config.line_length / s_de),
        't_f_s': config.filling_time,
        'momentum_form': momentum_form,
        'dt_s': dt,
        'S_De_ft': _finite(s_de / FT),
        'V_e_fps': _finite(config.model_equilibrium_speed / FT),
        'S_De_table_ft': s_de_table,
        'V_e_table_fps': v_e_table,
        'reef_time_s': config.reef_time,
        'reef_time_clamped': config.reef_time_clamped,
        'initial_tension_over_W_c': scanning.per_weight(summary.initial_tension, config),
        'z_eq_ft': _finite(summary.altitude_loss / FT),
        'z_eq_over_SDe': _finite(summary.altitude_loss / s_de),
        't_eq_s': _finite(summary.equilibrium_time),
        'theta_max_deg': math.degrees(summary.theta_max),
        'peak_tension_lbf': summary.peak_tension / LBF,
        'peak_tension_time_s': summary.peak_tension_time,
        'class': summary.approach if math.isfinite(summary.equilibrium_time) else None,
        'state_5s': {
            't_s': state.t, 'x_c_ft': state.x_c / FT, 'z_c_ft': state.z_c / FT,
            'V_c_fps': state.speed_c / FT, 'phi_c_deg': math.degrees(state.phi_c),
            'x_p_ft': state.x_p / FT, 'z_p_ft': state.z_p / FT, 'V_p_fps': state.speed_p / FT,
            'phi_p_deg': math.degrees(state.phi_p), 'theta_deg': math.degrees(state.theta),
            'tension_lbf': state.tension / LBF,
        },
    }


def _finite(value):
    return value if math.isfinite(value) else None


def format_row(result):
    """Return one line of the printed table for a :func:`run_case` result."""
    def num(value, spec):
        return format(value, spec) if value is not None else '-'.rjust(len(format(0.0, spec)))
    return (f"{result['case']:>4} {num(result['L'], '6.2f')} {result['t_f_s']:6.1f} "
            f"{num(result['z_eq_ft'], '9.1f')} {num(result['z_eq_over_SDe'], '7.2f')} "
            f"{num(result['t_eq_s'], '7.2f')} {result['theta_max_deg']:7.1f} "
            f"{result['peak_tension_lbf']:9.0f} {result['peak_tension_time_s']:6.2f}  "
            f"{result['class'] or 'no equilibrium'}")


HEADER = (f"{'case':>4} {'L':>6} {'t_f s':>6} {'z_eq ft':>9} {'z/S_De':>7} {'t_eq s':>7} "
          f"{'th_max':>7} {'T_pk lbf':>9} {'t_pk s':>6}  class")


def main(argv=None):
    """
    Run the command line; return the exit status.

    0: done; 1: a run failed or an output could not be written; 2: bad arguments, refused
    before any work; 130, 143: stopped by SIGINT, SIGTERM. ``--json`` and ``--csv`` are whole
    or absent (:mod:`.output_files`): all the runs' rows, or no file.
    """
    return run_command('sweep', _main, argv)


def _main(argv, files):
    parser = build_parser()
    args = parser.parse_args(argv)
    refuse_clashes(parser, [('--params-file', args.params_file),
                            ('--wind-profile', args.wind_profile)],
                   [('--json', args.json), ('--csv', args.csv)])
    if args.t_end is not None and args.t_end < STATE_TIME:
        parser.error(f'--t-end: {args.t_end:g} s is out of range: accepted [{STATE_TIME:g}, '
                     f'inf) s (every run reports its state at {STATE_TIME:g} s)')
    if args.params_file and args.cases is not None:
        parser.error('--cases and --params-file exclude each other: give one')
    try:
        cases = parse_cases(args.cases or '1')
    except ValueError as error:
        parser.error(f'--cases: {error}')
    if args.to_ground:
        return _main_ground(parser, args, cases, files)
    for option in _GROUND_ONLY:
        value = getattr(args, option[2:].replace('-', '_'))
        if value is not None and value != 'none':
            parser.error(f'{option} needs --to-ground: the planar model of the report flies in '
                         'still air, to equilibrium')
    if args.t_end is None:
        args.t_end = T_END
    elsewhere = args.workers not in (None, 1) or args.dask_scheduler or args.dask
    wants_batch = bool(args.scan or args.params_file or args.csv or elsewhere)
    if args.engine == 'single' and wants_batch:
        parser.error('--engine single runs plain --cases only: --scan, --params-file, --csv, '
                     '--workers and Dask need the batch engine')
    if wants_batch or args.engine == 'batch':
        return _main_batch(parser, args, cases, files)
    _check_steps(parser, args, len(cases))
    args.momentum_form = args.momentum_form or 'paper'
    out = _open(parser, files, '--json', args.json)
    print(HEADER)
    try:
        for number in cases:
            result = run_case(number, dt=args.dt, momentum_form=args.momentum_form,
                              t_end=args.t_end)
            print(format_row(result), flush=True)
            if out:
                out.write(json.dumps(result) + '\n')
        files.commit()
    except InvalidConfigError as error:
        print(f'sweep: error: {error}', file=sys.stderr)
        return 2
    except OutputError as error:
        print(f'sweep: error: {error}: no output written', file=sys.stderr)
        return 1
    except Para2BodyError as error:
        print(f'sweep: case {number} failed: {error}{_nothing_written(files)}', file=sys.stderr)
        return 1
    return 0


def _nothing_written(files):
    """Return what a failed run says of its outputs: none written, if it had any."""
    return ' (no output written)' if files.opened and not files.committed else ''


class ProgressBar:
    """A one-line progress bar on a stream: ``[#####-----]  512/10000   5%  3.1 s``."""

    WIDTH = 30

    def __init__(self, stream, enabled):
        """Draw on ``stream`` when ``enabled``."""
        self.stream = stream
        self.enabled = enabled
        self.start = time.monotonic()
        self.drawn = False

    def __call__(self, done, total):
        """Redraw with ``done`` of ``total`` finished."""
        if not self.enabled:
            return
        filled = round(self.WIDTH * done / total) if total else self.WIDTH
        bar = '#' * filled + '-' * (self.WIDTH - filled)
        self.stream.write(f'\r[{bar}] {done:>{len(str(total))}}/{total} '
                          f'{100 * done / total:3.0f}% {time.monotonic() - self.start:6.1f} s')
        self.stream.flush()
        self.drawn = True

    def close(self):
        """End the bar's line."""
        if self.drawn:
            self.stream.write('\n')
            self.stream.flush()


def _scan_header(scan_list):
    names = ''.join(f' {s.label[:9]:>9}' for s in scan_list)
    return HEADER[:4] + names + HEADER[4:]


def _scan_row(obj, scan_list):
    def num(value, spec):
        return format(value, spec) if value is not None else '-'.rjust(len(format(0.0, spec)))
    case = '-' if obj['case'] is None else obj['case']
    values = ''.join(f' {obj["scan"][s.label]:9.4g}' for s in scan_list)
    return (f"{case:>4}{values} {num(obj['L'], '6.2f')} {obj['t_f_s']:6.1f} "
            f"{num(obj['z_eq_ft'], '9.1f')} {num(obj['z_eq_over_SDe'], '7.2f')} "
            f"{num(obj['t_eq_s'], '7.2f')} {num(obj['theta_max_deg'], '7.1f')} "
            f"{num(obj['peak_tension_lbf'], '9.0f')} {num(obj['peak_tension_time_s'], '6.2f')}  "
            f"{obj['class'] or obj['status']}")


def _check_steps(parser, args, configurations):
    try:
        cli.check_steps(args.dt, args.t_end, configurations, t_end_name='--t-end')
    except ValueError as error:
        parser.error(str(error))


def _open(parser, files, option, path):
    """Return the :class:`.output_files.Sink` of an output (``None`` without a path)."""
    if not path:
        return None
    try:
        return Sink(files, option, path, newline='' if option == '--csv' else None)
    except OutputError as error:
        parser.error(str(error))


def _parse_scans(parser, args):
    try:
        return [scanning.parse_scan(text) for text in args.scan]
    except scanning.ScanError as error:
        parser.error(f'--scan: {error}')


def _bases(parser, args, cases, scan_list):
    """Return the ``(case, config)`` bases of the grid; refuse a grid that is too large."""
    form = args.momentum_form
    if args.params_file:
        try:
            case, config = scanning.base_from_params(args.params_file)
        except scanning.ScanError as error:
            parser.error(f'--params-file: {error}')
        bases = [(case, dataclasses.replace(config, momentum_form=form) if form else config)]
    else:
        bases = [(n, table1.case(n, momentum_form=form or 'paper')) for n in cases]
    size = len(bases) * math.prod(len(s.values) for s in scan_list)
    if size > scanning.MAX_GRID:
        parser.error(f'--scan: the grid has {cli.format_count(size)} configurations: accepted at '
                     f'most {cli.format_count(scanning.MAX_GRID)}')
    return bases, size


def _grid(parser, bases, scan_list):
    try:
        return scanning.grid(bases, scan_list)
    except scanning.ScanError as error:
        parser.error(f'--scan: {error}')


def _main_batch(parser, args, cases, files):
    """Run the grid of ``--scan`` over the cases or the params file on the batch engine."""
    scan_list = _parse_scans(parser, args)
    for scan in scan_list:
        if scanning.is_flight(scan):
            parser.error(f'--scan: {scan.label} is a flight field, which needs --to-ground: the '
                         'planar model of the report flies in still air, to equilibrium')
    bases, size = _bases(parser, args, cases, scan_list)
    _check_steps(parser, args, size)
    points = _grid(parser, bases, scan_list)
    json_out = _open(parser, files, '--json', args.json)
    csv_out = _open(parser, files, '--csv', args.csv)
    never = sum(1 for p in points if not p.config.equilibrium_test_speed > 0.0)
    if never:
        # Gravity off with the model's V_e: V_e = sqrt(g eps S_De) = 0, and the test V_c < 0 fails.
        print(f'sweep: note: {never} of {len(points)} configurations have V_e = 0 (gravity off, '
              f'no equilibrium_speed given) and cannot reach equilibrium: they run to --t-end '
              f'{args.t_end:g} s', file=sys.stderr)
    bar = _progress_bar(args, len(points))
    scan_plan = ScanPlan([p.config for p in points], args.dt, args.t_end, STATE_TIME,
                         STATE_TIME)
    try:
        with cluster.Runner.from_args(args) as runner:
            result = scanning.run_scan(runner, scan_plan, args.chunk_size, bar, 'sweep')
    except cluster.DaskError as error:
        return _refuse_scheduler(files, error)
    finally:
        bar.close()
    writer = csv.writer(csv_out) if csv_out else None
    scanned = {s.field.name for s in scan_list}
    failed = []
    print(_scan_header(scan_list))
    try:
        if writer:
            writer.writerow(scanning.csv_header(scan_list))
        for i, point in enumerate(points):
            reference = None
            if point.case is not None and not scanned and not args.params_file:
                reference = table1.reference(point.case)
            obj = scanning.record(point, scan_list, result, i, args.dt, reference)
            print(_scan_row(obj, scan_list))
            if json_out:
                json_out.write(json.dumps(obj) + '\n')
            if writer:
                writer.writerow(scanning.csv_row(obj, scan_list))
            if obj['status'] == 'failed':
                failed.append((point, obj))
        files.commit()
    except OutputError as error:
        print(f'sweep: error: {error}: no output written', file=sys.stderr)
        return 1
    if failed:
        point, obj = failed[0]
        where = ', '.join(f'{k} = {v:g}' for k, v in obj['scan'].items())
        label = f'case {point.case}' if point.case is not None else 'params file'
        print(f'sweep: {len(failed)} of {len(points)} configurations failed; first: {label}'
              f'{", " + where if where else ""}: {obj["error"]}', file=sys.stderr)
        return 1
    return 0


ScanPlan = scanning.ScanPlan
scan_chunk = scanning.scan_chunk


def _progress_bar(args, count):
    """Return the progress bar of ``count`` configurations as ``--progress`` asks (auto: 100+)."""
    show = args.progress == 'on' or (args.progress == 'auto' and count >= 100
                                     and sys.stderr.isatty())
    return ProgressBar(sys.stderr, show)


def _refuse_scheduler(files, error):
    """Print the one line of an unreachable (exit 2) or lost (exit 1) scheduler."""
    files.discard()
    print(f'sweep: error: --dask-scheduler: {error}{_nothing_written(files)}', file=sys.stderr)
    return 1 if error.lost else 2


GROUND_COLUMNS = drops.GROUND_COLUMNS + ('release_altitude_m',)
"""The CSV columns a drop adds after :data:`.scans.CSV_COLUMNS` (``miss_distance_m`` too, with a
target)."""


def _ground_header(scan_list, target):
    names = ''.join(f' {s.label[:9]:>9}' for s in scan_list)
    miss = f" {'miss m':>8}" if target else ''
    return (f"{'case':>4}{names} {'z_eq ft':>9} {'t_eq s':>7} {'T_pk lbf':>9} {'east m':>9} "
            f"{'north m':>9} {'t_fall s':>8} {'V_gnd m/s':>9}{miss}  status")


def _ground_row(obj, scan_list, result):
    def num(value, spec):
        return format(value, spec) if value is not None else '-'.rjust(len(format(0.0, spec)))
    case = '-' if obj['case'] is None else obj['case']
    values = ''.join(f' {obj["scan"][s.label]:9.4g}' for s in scan_list)
    miss = f" {num(obj['miss_distance_m'], '8.1f')}" if 'miss_distance_m' in obj else ''
    status = {'landed': 'landed', 'failed': 'failed',
              't_end': f'not landed by {result.t_end:g} s'}[obj['status']]
    return (f"{case:>4}{values} {num(obj['z_eq_ft'], '9.1f')} {num(obj['t_eq_s'], '7.2f')} "
            f"{num(obj['peak_tension_lbf'], '9.0f')} {num(obj['landing_east_m'], '9.1f')} "
            f"{num(obj['landing_north_m'], '9.1f')} {num(obj['time_of_fall_s'], '8.2f')} "
            f"{num(obj['landing_speed_mps'], '9.2f')}{miss}  {status}")


def _check_ground_steps(parser, args, points, bounds):
    """Refuse drops that cannot finish: the step count to each run's bound, and in all."""
    if args.t_end is not None:
        _check_steps(parser, args, len(points))
        return
    dt = args.dt
    longest = max(range(len(bounds)), key=bounds.__getitem__)
    t_end = bounds[longest]
    v_t = points[longest].config.terminal_speed
    if v_t > 0.0 and math.isfinite(v_t):
        bound = (f'the ground bound {t_end:.4g} s ({drops.FALL_FACTOR:g} x --release-altitude '
                 f'{args.release_altitude:g} m / V_t {v_t:.3g} m/s + {drops.FALL_MARGIN_S:g} s)')
    else:
        bound = f'the ground bound {t_end:g} s (V_t = {v_t:g} m/s: no time of fall estimate)'
    steps = t_end / dt
    if not steps <= cli.MAX_STEPS:
        shown = cli.format_count(math.ceil(steps)) if math.isfinite(steps) else 'inf'
        parser.error(f'--dt {dt:g} s makes {shown} steps to {bound}: accepted at most '
                     f'{cli.format_count(cli.MAX_STEPS)} steps per run (--dt >= '
                     f'{t_end / cli.MAX_STEPS:.3g} s, a lower --release-altitude or a --t-end)')
    total = math.fsum(bounds) / dt
    if total > cli.MAX_WORK:
        parser.error(f'{cli.format_count(len(points))} drops to the ground, up to {bound}, at '
                     f'--dt {dt:g} s = up to {cli.format_count(math.ceil(total))} steps: '
                     f'accepted at most {cli.format_count(cli.MAX_WORK)} (a coarser --dt, a '
                     'lower --release-altitude, a --t-end or fewer configurations)')


def _main_ground(parser, args, cases, files):
    """Fly the grid of ``--scan`` over the cases or the params file from release to ground."""
    if args.release_altitude is None:
        args.release_altitude = DEFAULT_RELEASE_ALTITUDE
    if args.wind_profile:
        try:
            ProfileWind.from_file(args.wind_profile)
        except InvalidConfigError as error:
            parser.error(f'--wind-profile: {error}')
    target = options.target_of(parser, args)
    scan_list = _parse_scans(parser, args)
    bases, size = _bases(parser, args, cases, scan_list)
    points = _grid(parser, bases, scan_list)
    scene = scenario.Scenario(release_altitude=args.release_altitude, target=target,
                              wind=scenario.WindSettings(profile_file=args.wind_profile or '',
                                                         turbulence=args.turbulence),
                              aircraft_track=args.aircraft_track)
    plan = drops.DropPlan(dt=args.dt, scenario=scene, t_end=args.t_end, state_time=STATE_TIME)
    bounds = [plan.t_end if plan.t_end is not None
              else drops.fall_bound(p.config, plan.release_altitude) for p in points]
    _check_ground_steps(parser, args, points, bounds)
    json_out = _open(parser, files, '--json', args.json)
    csv_out = _open(parser, files, '--csv', args.csv)
    bar = _progress_bar(args, len(points))
    try:
        with cluster.Runner.from_args(args) as runner:
            results = drops.fly_all(points, plan, progress=bar, engine=args.engine,
                                    chunk_size=args.chunk_size, runner=runner)
    except cluster.DaskError as error:
        return _refuse_scheduler(files, error)
    finally:
        bar.close()
    columns = (scanning.CSV_COLUMNS + GROUND_COLUMNS + (('miss_distance_m',) if target else ())
               + drops.stage_columns(p.config for p in points))
    writer = csv.writer(csv_out) if csv_out else None
    scanned = bool(scan_list)
    failed, aloft = [], 0
    print(_ground_header(scan_list, target))
    try:
        if writer:
            writer.writerow(scanning.csv_header(scan_list, columns))
        for point, result in zip(points, results):
            reference = None
            if point.case is not None and not scanned and not args.params_file:
                reference = table1.reference(point.case)
            obj = drops.record(point, scan_list, result, plan, reference)
            print(_ground_row(obj, scan_list, result))
            if json_out:
                json_out.write(json.dumps(obj) + '\n')
            if writer:
                writer.writerow(scanning.csv_row(obj, scan_list, columns))
            if obj['status'] == 'failed':
                failed.append((point, obj))
            elif obj['status'] == 't_end':
                aloft += 1
        files.commit()
    except OutputError as error:
        print(f'sweep: error: {error}: no output written', file=sys.stderr)
        return 1
    if aloft:
        print(f'sweep: note: {aloft} of {len(points)} drops did not reach the ground by their '
              'bound (--t-end, or twice the estimated time of fall + 60 s): their landing keys '
              'are null', file=sys.stderr)
    if failed:
        point, obj = failed[0]
        where = ', '.join(f'{k} = {v:g}' for k, v in obj['scan'].items())
        label = f'case {point.case}' if point.case is not None else 'params file'
        print(f'sweep: {len(failed)} of {len(points)} drops failed; first: {label}'
              f'{", " + where if where else ""}: {obj["error"]}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
