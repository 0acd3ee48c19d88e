"""
``carp``: the computed air release point of one drop, from the command line, no ROS.

doc/release_point.md, "The carp command". The computation is :func:`~.physics.carp.compute_carp`;
this module reads the configuration, the wind, the aircraft and the target, and prints the plan as
text or as one JSON object.
"""

import argparse
import dataclasses
import json
import math
import sys

from . import options
from . import scans as scanning
from .. import cli
from ..physics import InvalidConfigError, Para2BodyError, scenario, SimulationError, stick
from ..physics.carp import compute_carp, DEFAULT_DT
from ..physics.config import MOMENTUM_FORMS

DEFAULT_ALTITUDE = scenario.DEFAULT_RELEASE_ALTITUDE_M
"""The default release altitude, m (1500 ft, the scene's, as ``sim_node``'s)."""

MAP_EXTENT = scenario.MAP_EXTENT_M
"""The largest |x| or |y| of a map point, m (as ``sim_node``'s target and start)."""

MAX_DT = 1.0
"""The longest step, s (as ``step_size_s``)."""


def build_parser():
    """Return the command-line parser."""
    parser = cli.Parser(
        prog='carp', description='Compute the air release point (CARP) that lands the cargo on '
        'a target: forward throw, wind drift, time of fall, release time and cross-track offset '
        'of the current track. One drop of the spatial model in the mean wind, no ROS.')
    config = parser.add_argument_group('configuration')
    options.add_cases(config, one=True, old='--case')
    config.add_argument('--params-file', metavar='PATH',
                        help='a ROS params file of sim_node or carp_release (its case, fields '
                             'and the scene: release_altitude_m, heading, wind, target, drop '
                             'zone, reefing_cut_delay, as defaults of the options) or a YAML of '
                             'SI fields, instead of --cases')
    config.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='set a configuration field: a report symbol (imperial units) or '
                             'an SI field name (SI); repeat for more')
    config.add_argument('--momentum-form', choices=MOMENTUM_FORMS, default=None,
                        help="'paper' or 'conservative' (default paper, or the params file's)")
    aircraft = parser.add_argument_group('aircraft')
    options.add_release_altitude(aircraft, old='--altitude',
                                 text="the aircraft's altitude above the drop-zone ground at "
                                      "release, m (or the params file's release_altitude_m)")
    options.add_heading(aircraft, text='ENU yaw of the track, rad (0 east, pi/2 north; '
                                       'default 0): the ground track, or with --aircraft-track '
                                       'air the air velocity')
    options.add_aircraft_track(aircraft)
    aircraft.add_argument('--airspeed', metavar='M/S', type=cli.positive_float('m/s'),
                          default=None,
                          help="airspeed V_a, m/s (default the configuration's aircraft_speed)")
    aircraft.add_argument('--aircraft-x', metavar='M', default=None,
                          type=options.quantity_type('aircraft_start_x'),
                          help='map x (east) of the aircraft now, m: gives the release time and '
                               'the cross-track offset (with --aircraft-y)')
    aircraft.add_argument('--aircraft-y', metavar='M', default=None,
                          type=options.quantity_type('aircraft_start_y'),
                          help='map y (north) of the aircraft now, m')
    aircraft.add_argument('--reefing-cut-delay', metavar='S', default=None,
                          type=options.quantity_type('reefing_cut_delay'),
                          help='release to reefing cut, s (default 0: with the release)')
    wind = parser.add_argument_group('wind (planned in its mean)')
    options.add_wind(wind, turbulence_help='Dryden turbulence: accepted and named in the '
                     'output, but the CARP is planned in the mean wind, where turbulence adds '
                     'nothing')
    target = parser.add_argument_group('target and drop zone')
    options.add_target(target, geodetic=True, note=' (default 0: the map origin)')
    options.add_drop_zone(target)
    stick = parser.add_argument_group('a stick of bundles (the release point is the green '
                                      "light's, the stick's centre on the target)")
    options.add_stick(stick)
    parser.add_argument('--dt', type=cli.bounded_float(0.0, MAX_DT, 's'), default=DEFAULT_DT,
                        help=f'step of the planning drop, s (default {DEFAULT_DT:g})')
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object instead of the text')
    return parser


SCENE_KEYS = {'release_altitude_m': 'release_altitude', 'heading': 'heading',
              'aircraft_track': 'aircraft_track',
              'reefing_cut_delay': 'reefing_cut_delay', 'wind_east': 'wind_east',
              'wind_north': 'wind_north', 'wind_profile_file': 'wind_profile',
              'wind_reference_height': 'wind_reference_height',
              'wind_shear_exponent': 'wind_shear_exponent', 'turbulence': 'turbulence',
              'target_x': 'target_x', 'target_y': 'target_y',
              'drop_zone_latitude': 'drop_zone_latitude',
              'drop_zone_longitude': 'drop_zone_longitude',
              'drop_zone_elevation': 'drop_zone_elevation'}
"""The parameters of a sim_node or carp_release params file that give an option's default
(``{parameter: option dest}``): one file describes the drop to the nodes and to ``carp``."""

DEFAULTS = {dest: scenario.DEFAULT.parameters()[key] for key, dest in SCENE_KEYS.items()}
DEFAULTS.update(wind_profile=None, target_x=None, target_y=None)
"""The options' values when neither the command line nor a params file gives them: the
default scene's (:data:`~.physics.scenario.DEFAULT`; no target: the map origin)."""


def _scene_defaults(parser, args):
    """Fill the options not given from the ROS params file's scene, then from DEFAULTS."""
    scene = {}
    if args.params_file:
        # The params file was read by base_from_params already: here only its other keys.
        data = scanning._read_yaml(args.params_file)
        if scanning._is_ros(data):
            scene = scanning._ros_parameters(args.params_file, data)
    actions = {action.dest: action for action in parser._actions}
    for key, dest in SCENE_KEYS.items():
        if getattr(args, dest) is not None or key not in scene:
            continue
        if key.startswith('target_') and (args.target_lat is not None
                                          or args.target_lon is not None):
            continue  # the command line's target, in WGS-84
        value = scene[key]
        if key == 'reefing_cut_delay' and isinstance(value, (int, float)) and value < 0.0:
            continue  # sim_node's "wait for the command": no delay known to plan for
        action = actions[dest]
        try:
            if action.choices is not None and value not in action.choices:
                raise argparse.ArgumentTypeError(
                    f'{value!r} is not one of {", ".join(action.choices)}')
            parsed = action.type(str(value)) if action.type else str(value)
        except argparse.ArgumentTypeError as error:
            parser.error(f'--params-file: {key}: {error}')
        setattr(args, dest, parsed if parsed != '' else None)
    for dest, value in DEFAULTS.items():
        if getattr(args, dest) is None:
            setattr(args, dest, value)


def _configuration(parser, args):
    """Return ``(case, config)`` of the configuration options."""
    case, config = options.base_configuration(parser, args)
    fields = {}
    for text in args.set:
        try:
            scan = scanning.parse_scan(text)
        except scanning.ScanError as error:
            parser.error(f'--set: {error}')
        if scanning.is_flight(scan):
            option = '--' + scan.field.name.replace('_', '-')
            parser.error(f'--set: {scan.label} is not a configuration field: give it as {option}')
        if len(scan.values) != 1:
            parser.error(f'--set: {cli.shown(text)} gives {len(scan.values)} values: accepted '
                         'one (NAME=VALUE)')
        fields[scan.field.name] = scan.si(scan.values[0])
    if args.momentum_form:
        fields['momentum_form'] = args.momentum_form
    if args.airspeed is not None:
        fields['aircraft_speed'] = args.airspeed
    try:
        return case, dataclasses.replace(config, **fields)
    except InvalidConfigError as error:
        parser.error(str(error))


def plan_record(case, config, args, plan, plane):
    """Return the JSON object of a plan (SI, ``map`` and WGS-84)."""
    drop = plan.drop

    def geo(point, prefix):
        lat, lon, _ = plane.geodetic(point[0], point[1], 0.0)
        return {f'{prefix}_latitude_deg': lat, f'{prefix}_longitude_deg': lon}

    def num(value):
        return None if value is None or not math.isfinite(value) else value
    throw, drift = plan.forward_throw, plan.drift
    throw_along, throw_cross = drop.along_cross(throw)
    record = {
        'case': case,
        'release_altitude_m': drop.altitude, 'heading_rad': drop.heading,
        'aircraft_track': args.aircraft_track,
        'airspeed_mps': config.aircraft_speed, 'reefing_cut_delay_s': drop.cut_delay,
        'turbulence': args.turbulence, 'wind': 'mean', 'dt_s': drop.dt,
        'target_x_m': plan.target[0], 'target_y_m': plan.target[1],
        **geo(plan.target, 'target'),
        'carp_x_m': plan.point[0], 'carp_y_m': plan.point[1], **geo(plan.point, 'carp'),
        'offset_east_m': drop.offset[0], 'offset_north_m': drop.offset[1],
        'forward_throw_east_m': throw[0], 'forward_throw_north_m': throw[1],
        'forward_throw_along_m': throw_along, 'forward_throw_cross_m': throw_cross,
        'forward_throw_m': math.hypot(*throw),
        'drift_east_m': drift[0], 'drift_north_m': drift[1], 'drift_m': math.hypot(*drift),
        'ballistic_wind_east_mps': plan.ballistic_wind[0],
        'ballistic_wind_north_mps': plan.ballistic_wind[1],
        'time_of_fall_s': drop.time_of_fall, 'landing_speed_mps': drop.landing_speed,
        'aircraft_x_m': None, 'aircraft_y_m': None,
        'ground_velocity_east_mps': None, 'ground_velocity_north_mps': None,
        'release_time_s': num(plan.release_time), 'cross_track_m': num(plan.cross_track),
        'release_x_m': None, 'release_y_m': None, 'landing_x_m': None, 'landing_y_m': None,
        'miss_distance_m': num(plan.miss_distance),
    }
    if plan.aircraft is not None:
        record['aircraft_x_m'], record['aircraft_y_m'] = plan.aircraft
        record['ground_velocity_east_mps'], record['ground_velocity_north_mps'] = (
            plan.ground_velocity)
    if plan.release_point is not None:
        record['release_x_m'], record['release_y_m'] = plan.release_point
        record['landing_x_m'], record['landing_y_m'] = plan.landing
    return record


def stick_record(record, intervals, result):
    """
    Add a stick's figures to a plan's record (K > 1): its bundles' landings from the CARP.

    ``carp_x_m``, ``carp_y_m`` are the green-light point; ``bundles`` the count,
    ``exit_intervals_s``, ``stick_length_m``, ``stick_width_m`` and ``stick_bundles``: each
    bundle's exit time and its exit and landing points for a green light at the CARP.
    """
    gx, gy = record['carp_x_m'], record['carp_y_m']
    length, width, _, _ = result.footprint
    record.update({'bundles': result.bundles, 'exit_intervals_s': list(intervals),
                   'stick_length_m': length, 'stick_width_m': width, 'stick_bundles': [
                       {'bundle': k + 1, 'exit_time_s': result.exit_times[k],
                        'exit_x_m': gx + result.exit_points[k][0],
                        'exit_y_m': gy + result.exit_points[k][1],
                        'landing_x_m': gx + float(result.landing_points[0, k]),
                        'landing_y_m': gy + float(result.landing_points[1, k]),
                        'time_of_fall_s': float(result.drops.time_of_fall[k])}
                       for k in range(result.bundles)]})
    return record


def format_text(record):
    """Return the plan as lines of text."""
    r = record
    heading_deg = math.degrees(r['heading_rad'])
    case = 'params file' if r['case'] is None else f"case {r['case']}"
    lines = [
        f"CARP: {case}, release at {r['release_altitude_m']:.1f} m, heading "
        f"{r['heading_rad']:.4f} rad ({heading_deg:.1f} deg), airspeed "
        f"{r['airspeed_mps']:.2f} m/s ({r['aircraft_track']} track), reefing cut "
        f"{r['reefing_cut_delay_s']:g} s after release",
        f"  target         x {r['target_x_m']:10.2f} m  y {r['target_y_m']:10.2f} m   "
        f"lat {r['target_latitude_deg']:.7f}  lon {r['target_longitude_deg']:.7f} deg",
        f"  release point  x {r['carp_x_m']:10.2f} m  y {r['carp_y_m']:10.2f} m   "
        f"lat {r['carp_latitude_deg']:.7f}  lon {r['carp_longitude_deg']:.7f} deg",
        f"  forward throw  {r['forward_throw_m']:.2f} m (east {r['forward_throw_east_m']:.2f}, "
        f"north {r['forward_throw_north_m']:.2f}; along track {r['forward_throw_along_m']:.2f}, "
        f"left {r['forward_throw_cross_m']:.2f})",
        f"  wind drift     {r['drift_m']:.2f} m (east {r['drift_east_m']:.2f}, north "
        f"{r['drift_north_m']:.2f}; ballistic wind {r['ballistic_wind_east_mps']:.2f}, "
        f"{r['ballistic_wind_north_mps']:.2f} m/s), in the mean wind"
        + ('' if r['turbulence'] == 'none' else f" ({r['turbulence']} turbulence averages out)"),
        f"  time of fall   {r['time_of_fall_s']:.2f} s, landing at "
        f"{r['landing_speed_mps']:.2f} m/s",
    ]
    if 'bundles' in r:
        intervals = ', '.join(f'{v:g}' for v in sorted(set(r['exit_intervals_s'])))
        lines[2] = lines[2].replace('release point ', 'green light   ')
        lines.insert(3, f"  stick          {r['bundles']} bundles, exits {intervals} s apart: "
                        f"length {r['stick_length_m']:.2f} m along the track, width "
                        f"{r['stick_width_m']:.2f} m, its centre on the target (throw and drift "
                        "below: the centre's; time of fall: bundle 1's)")
        for b in r['stick_bundles']:
            lines.insert(3 + b['bundle'],
                         f"  bundle {b['bundle']:<3d}     exit t {b['exit_time_s']:.2f} s, lands "
                         f"x {b['landing_x_m']:.2f} m, y {b['landing_y_m']:.2f} m")
    if r['aircraft_x_m'] is None:
        lines.append('  release time   not computed: give --aircraft-x and --aircraft-y')
    elif r['release_time_s'] is None:
        lines.append('  release time   none: the aircraft has no ground speed (no track)')
    else:
        when = (f"in {r['release_time_s']:.2f} s" if r['release_time_s'] >= 0.0
                else f"{-r['release_time_s']:.2f} s ago (passed)")
        lines.append(
            f"  release time   {when}, abeam the CARP at x {r['release_x_m']:.2f} m, y "
            f"{r['release_y_m']:.2f} m (ground velocity {r['ground_velocity_east_mps']:.2f}, "
            f"{r['ground_velocity_north_mps']:.2f} m/s)")
        side = 'left of' if r['cross_track_m'] > 0.0 else 'right of'
        if abs(r['cross_track_m']) < 0.005:
            lines.append('  cross-track    0.00 m: the track passes over the CARP')
        else:
            lines.append(
                f"  cross-track    {abs(r['cross_track_m']):.2f} m ({side} the track): a "
                f"release abeam lands {r['miss_distance_m']:.2f} m from the target")
    return '\n'.join(lines)


def scene_of(parser, args):
    """
    Return the :class:`~.physics.scenario.Scenario` of the options and the aircraft's position.

    The options are complete (:func:`_scene_defaults`); the aircraft's position now, when
    given, is the scene's aircraft start (``None`` when not given: no release time).
    """
    zone = scenario.DropZone(args.drop_zone_latitude, args.drop_zone_longitude,
                             args.drop_zone_elevation)
    target = options.target_of(parser, args, zone.plane())
    aircraft = (args.aircraft_x, args.aircraft_y)
    if (aircraft[0] is None) != (aircraft[1] is None):
        parser.error('--aircraft-x and --aircraft-y go together: give both')
    try:
        wind = scenario.WindSettings(args.wind_east, args.wind_north, args.wind_reference_height,
                                     args.wind_shear_exponent, args.wind_profile or '',
                                     args.turbulence)
        scene = scenario.Scenario(
            heading=args.heading, release_altitude=args.release_altitude, target=target,
            wind=wind,
            drop_zone=zone, cut_delays=(args.reefing_cut_delay,),
            aircraft_track=args.aircraft_track,
            aircraft_start=scenario.DEFAULT.aircraft_start if aircraft[0] is None else aircraft)
    except InvalidConfigError as error:
        parser.error(str(error))
    return scene, None if aircraft[0] is None else scene.aircraft_start


def main(argv=None):
    """
    Run the command line; return the exit status.

    0: done; 1: the planning drop failed; 2: bad arguments; 130, 143: stopped by SIGINT,
    SIGTERM (one line). ``carp`` writes no file: the plan goes to stdout.
    """
    with cli.interruptible():
        try:
            return _main(argv)
        except cli.Interrupted as stop:
            return cli.stopped('carp', stop)


def _main(argv):
    parser = build_parser()
    args = parser.parse_args(argv)
    case, config = _configuration(parser, args)
    _scene_defaults(parser, args)
    scene, aircraft = scene_of(parser, args)
    plane = scene.drop_zone.plane()
    try:
        wind = scene.wind.model()
    except InvalidConfigError as error:
        parser.error(f'--wind-profile: {error}' if args.wind_profile else str(error))
    intervals = options.stick_intervals(parser, args)
    result = None
    try:
        kwargs = {'altitude': scene.release_altitude, 'heading': scene.heading,
                  'target': scene.aimed_at, 'aircraft': aircraft, 'cut_delay': scene.cut_delay,
                  'atmosphere': scene.atmosphere_model(), 'dt': args.dt,
                  'aircraft_track': scene.aircraft_track}
        if intervals:  # a stick, on the same run-in as one drop
            plan, result = stick.compute_stick_carp(config, wind, exit_intervals=intervals,
                                                    **kwargs)
        else:
            plan = compute_carp(config, wind, **kwargs)
    except SimulationError as error:
        print(f'carp: error: the planning drop failed: {error.reason} at t = {error.t:.3f} s',
              file=sys.stderr)
        return 1
    except (Para2BodyError, ValueError) as error:
        parser.error(str(error))
    record = plan_record(case, config, args, plan, plane)
    if result is not None:
        stick_record(record, intervals, result)
    print(json.dumps(record) if args.json else format_text(record))
    return 0


if __name__ == '__main__':
    sys.exit(main())
