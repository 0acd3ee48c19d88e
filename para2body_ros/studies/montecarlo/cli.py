"""
``montecarlo``'s command line: the plan from the options, the run, its outputs and summary.

doc/studies.md, "montecarlo: Monte Carlo dispersion".
"""

import sys

import numpy as np

from .flight import nominal_track, run_chunk, share_gusts, WIDEST_CHUNK
from .outputs import output_paths, RunOutputs
from .plan import check, DEFAULT_DT, DEFAULT_RELEASE_ALTITUDE, MAX_DROPS, Plan
from .statistics import Accumulator, format_summary, summary_of
from .. import cluster, drops, options
from .. import dispersions as disp
from ..output_files import OutputError, refuse_clashes, run_command
from ..parquet import ParquetUnavailableError
from ..streaming import SpoolError
from ... import cli
from ...physics import InvalidConfigError
from ...physics.scenario import DEFAULT as DEFAULT_SCENARIO
from ...physics.scenario import DropZone, Scenario, WindSettings
from ...physics.wind import read_profile_rows

DaskError = cluster.DaskError


def build_parser():
    """Return the command-line parser."""
    parser = cli.Parser(prog='montecarlo', description='Fly N drops of one configuration with '
                        'dispersed inputs from release to the ground; report the landing '
                        'dispersion (CEP, ellipses) and the loads. No ROS.')
    options.add_cases(parser, one=True)
    parser.add_argument('--params-file', metavar='FILE',
                        help='start from a ROS params file of sim_node or a YAML of SI fields '
                             'instead of --cases')
    options.add_release_altitude(parser, default=DEFAULT_RELEASE_ALTITUDE)
    parser.add_argument('--n', type=cli.integer_in(1, MAX_DROPS), default=1000, metavar='COUNT',
                        help='number of drops (default 1000)')
    parser.add_argument('--seed', type=cli.integer_in(0, 2**63 - 1), default=0, metavar='S',
                        help='master seed (default 0)')
    parser.add_argument('--disperse', action='append', default=[], metavar='NAME=DIST',
                        help='disperse a field: normal:SIGMA, uniform:LOW:HIGH or '
                             'triangular:LOW:MODE:HIGH (a number with %% is relative to the '
                             'nominal); repeat for more fields')
    parser.add_argument('--dispersions', metavar='FILE',
                        help='a YAML file of NAME: DIST (or mappings); --disperse adds to it')
    options.add_wind(parser, defaults=True, turbulence_help='Dryden turbulence; each drop '
                     'enters the gust history at its own time (default none)')
    options.add_heading(parser, default=DEFAULT_SCENARIO.heading)
    options.add_aircraft_track(parser, defaults=True)
    parser.add_argument('--turbulence-seed', type=options.quantity_type('turbulence_seed'),
                        default=DEFAULT_SCENARIO.wind.turbulence_seed, metavar='SEED',
                        help='seed of the shared gust history (default 0)')
    options.add_target(parser, geodetic=True, old_relative=True,
                       note=' (the nominal release point is the map origin; adds '
                            'miss_distance_m and the CEP about the target)')
    options.add_stick(parser)
    parser.add_argument('--drop-zone-length', metavar='M', default=None,
                        type=cli.bounded_float(0.0, 1.0e5, 'm'),
                        help='length of the drop-zone rectangle along the nominal track, m, '
                             'centred on the target: the summary gives the probability that all '
                             'K bundles land in it (with --drop-zone-width)')
    parser.add_argument('--drop-zone-width', metavar='M', default=None,
                        type=cli.bounded_float(0.0, 1.0e5, 'm'),
                        help='width of the drop-zone rectangle across the track, m')
    parser.add_argument('--dt', type=cli.step_size, default=DEFAULT_DT,
                        help=f'integration step, s (default {DEFAULT_DT:g})')
    parser.add_argument('--t-end', type=cli.positive_float('s'), default=None,
                        help='give up on a drop still in the air after this many s (default '
                             'twice the nominal time of fall + 60 s)')
    parser.add_argument('--json', metavar='PATH', help='write one JSON object per drop per line')
    parser.add_argument('--csv', metavar='PATH', help='write a CSV table of the drops')
    parser.add_argument('--parquet', metavar='PATH',
                        help='write the same table as Parquet, one row group per chunk')
    parser.add_argument('--geojson', metavar='PATH',
                        help='write the impact points and the ellipses as GeoJSON')
    parser.add_argument('--summary', metavar='PATH', help='write the summary as JSON')
    parser.add_argument('--plots', metavar='DIR', help='write the scatter and histograms here')
    options.add_drop_zone(parser, defaults=True, use=', for --geojson and --target-lat/-lon')
    parser.add_argument('--chunk-size', type=cli.positive_int, default=None,
                        help='drops per task (default: two tasks per worker, at most '
                             f'{WIDEST_CHUNK} drops each); the results do not depend on it')
    cluster.add_options(parser, 'local processes')
    parser.add_argument('--progress', choices=('auto', 'on', 'off'), default='auto',
                        help='progress bar on stderr (auto: on a terminal)')
    return parser


def _plan(parser, args):
    """Build the :class:`Plan` of the command line, refusing bad input in one line."""
    case, config = options.base_configuration(parser, args)
    rows = None
    if args.wind_profile:
        try:
            rows = read_profile_rows(args.wind_profile)
        except InvalidConfigError as error:
            parser.error(f'--wind-profile: {error}')
    count = len(rows) if rows else 0
    stages = len(config.stages)
    dispersions = []
    try:
        if args.dispersions:
            dispersions.extend(disp.load(args.dispersions, count, stages))
        for text in args.disperse:
            try:
                dispersions.append(disp.parse(text, count, stages))
            except disp.DispersionError as error:
                raise disp.DispersionError(f'--disperse: {error}') from None
    except disp.DispersionError as error:
        parser.error(str(error))
    seen = set()
    for d in dispersions:
        if d.name in seen:
            parser.error(f'{d.name} is dispersed twice: accepted one distribution per field')
        seen.add(d.name)
    try:
        zone = DropZone(args.drop_zone_latitude, args.drop_zone_longitude,
                        args.drop_zone_elevation)
        scene = Scenario(
            heading=args.heading, release_altitude=args.release_altitude,
            target=options.target_of(parser, args, zone.plane()),
            wind=WindSettings(args.wind_east, args.wind_north, args.wind_reference_height,
                              args.wind_shear_exponent, profile_file=args.wind_profile or '',
                              turbulence=args.turbulence, turbulence_seed=args.turbulence_seed),
            drop_zone=zone, aircraft_track=args.aircraft_track)
    except InvalidConfigError as error:
        parser.error(str(error))
    t_end = args.t_end
    if t_end is None:
        t_end = drops.fall_bound(config, scene.release_altitude)
    intervals = options.stick_intervals(parser, args)
    zone = (args.drop_zone_length, args.drop_zone_width)
    if (zone[0] is None) != (zone[1] is None):
        parser.error('--drop-zone-length and --drop-zone-width go together: give both')
    if zone[0] is None:
        zone = None
    elif scene.target is None:
        parser.error('--drop-zone-length: the drop zone is centred on the target: give '
                     '--target-x and --target-y (or --target-lat and --target-lon)')
    elif not intervals:
        parser.error('--drop-zone-length: the in-zone probability is of a stick: give '
                     '--bundles K > 1')
    plan = Plan(config=config, dispersions=tuple(dispersions), n=args.n, seed=args.seed,
                dt=args.dt, t_end=t_end, scenario=scene, profile_rows=rows, case=case,
                exit_intervals=intervals, drop_zone_size=zone)
    try:
        check(plan)
    except disp.DispersionError as error:
        parser.error(str(error))
    try:
        cli.check_steps(args.dt, t_end, args.n * plan.bundles, t_end_name='--t-end')
    except ValueError as error:
        parser.error(str(error))
    return plan


def main(argv=None):
    """
    Run the command line; return the exit status.

    0: done; 1: the run failed (a drop failed, an output could not be written, the Dask
    scheduler was lost, the temporary folder is full); 2: bad arguments, refused before any
    work; 130, 143: stopped by SIGINT, SIGTERM. Outputs are whole or absent (:mod:`.outputs`).
    """
    return run_command('montecarlo', _main, argv)


def _main(argv, files):
    parser = build_parser()
    args = parser.parse_args(argv)
    refuse_clashes(parser, [('--params-file', args.params_file),
                            ('--wind-profile', args.wind_profile),
                            ('--dispersions', args.dispersions)], output_paths(args))
    plan = _plan(parser, args)
    try:
        outputs = RunOutputs(files, args, plan)
    except OutputError as error:
        parser.error(str(error))
    except ParquetUnavailableError as error:
        parser.error(f'--parquet: {error} (pip install -r requirements.txt)')
    try:
        with cluster.Runner.from_args(args) as runner:
            if runner.client is None:
                share_gusts(plan)  # drawn once, inherited by the forked workers
            chunks = runner.chunks(run_chunk, plan, _bounds(plan, args, runner), 'montecarlo')
            try:
                return _run(args, plan, chunks, outputs)
            finally:
                chunks.close()  # the local workers stop now, whatever ended the run
    except DaskError as error:
        # Before the run: the scheduler cannot be reached (exit 2); during it: it was lost.
        files.discard()
        print(f'montecarlo: error: --dask-scheduler: {error}'
              + (': no output written' if files.opened else ''), file=sys.stderr)
        return 1 if getattr(error, 'lost', False) else 2
    except (OutputError, SpoolError) as error:
        files.discard()
        print(f'montecarlo: error: {error}: no output written', file=sys.stderr)
        return 1


def _bounds(plan, args, runner):
    """Return the chunks of the run: ``--chunk-size`` drops each, or the default width."""
    return runner.bounds(plan.n, WIDEST_CHUNK, args.chunk_size)


def _run(args, plan, chunks, outputs):
    """Take the chunks as they come; write the outputs, then the summary; commit them."""
    from ..sweep import ProgressBar
    show = args.progress == 'on' or (args.progress == 'auto' and sys.stderr.isatty())
    bar = ProgressBar(sys.stderr, show)
    acc = Accumulator(plan.stage_count, plan.bundles, plan.drop_zone_size)
    first_failure = None
    try:
        for chunk in chunks:
            acc.add(chunk)
            failed = np.flatnonzero(chunk.status == 2)
            if first_failure is None and failed.size:
                first_failure = (chunk.lo + int(failed[0]), chunk.errors[int(failed[0])])
            outputs.write(chunk, plan)
            bar(acc.total, plan.n)
        bar.close()
        summary = summary_of(acc, plan.target, acc.counts)
        summary['n'] = plan.n
        summary['seed'] = plan.seed
        summary['dispersions'] = {d.name: d.text() for d in plan.dispersions}
        if plan.drop_zone_size is not None:  # the zone's length axis, for the GeoJSON
            summary['stick']['drop_zone_track'] = list(nominal_track(plan))
        outputs.finish(summary, acc, plan)
        outputs.files.commit()
    finally:
        bar.close()
        acc.close()
    for line in format_summary(summary):
        print(line)
    if first_failure is not None:
        print(f"montecarlo: {acc.counts['failed']} of {plan.n} drops failed; first: drop "
              f'{first_failure[0]}: {first_failure[1]}', file=sys.stderr)
        return 1
    if acc.counts['t_end']:
        print(f"montecarlo: note: {acc.counts['t_end']} of {plan.n} drops did not reach the "
              f'ground by --t-end {plan.t_end:g} s: their landing keys are null',
              file=sys.stderr)
    return 0
