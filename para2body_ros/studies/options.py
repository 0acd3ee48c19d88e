"""
The command-line options the studies share, each spelt, typed and ranged once.

``carp``, ``sweep``, ``montecarlo`` and ``optimize`` describe the drop with the same options:

* ``--cases``: Table I cases as ``all``, ``N``, ``N-M`` or a comma list of them; a tool that
  flies one configuration (``carp``, ``montecarlo``, ``optimize``) takes exactly one.
* ``--release-altitude M``: the aircraft's altitude above the drop-zone ground at release.
* ``--target-x M`` / ``--target-y M``: the target in ``map`` (x east, y north; in ``sweep``
  and ``montecarlo`` the nominal release point is the map origin), or ``--target-lat`` /
  ``--target-lon`` on WGS-84 where the tool knows the drop zone.

Their defaults and accepted ranges are those of the scene (:data:`~.physics.scenario.QUANTITIES`),
so a value one tool takes, another takes too. The spellings of before (``carp --case`` and
``--altitude``, ``--target-east`` / ``--target-north`` relative to the release point) still
work for one release, each use noted on stderr (:class:`~..cli.DeprecatedAlias`).
"""

import argparse

from .. import cli
from ..physics import table1
from ..physics.scenario import (
    AIRCRAFT_TRACKS,
    DEFAULT,
    DEFAULT_RELEASE_ALTITUDE_M,
    MAP_EXTENT_M,
    QUANTITIES,
)
from ..physics.wind import TURBULENCE_LEVELS


def quantity_type(name):
    """
    Return the argparse type of the scene quantity ``name``: its range, its unit in the message.

    :param name: a key of :data:`~.physics.scenario.QUANTITIES`.
    """
    q = QUANTITIES[name]
    if q.integer:
        return cli.integer_in(int(q.low), int(q.high))
    return cli.bounded_float(q.low, q.high, q.unit, low_closed=q.low_closed,
                             high_closed=q.high_closed)


FIRST_CASE, LAST_CASE = min(table1.CASES), max(table1.CASES)


def parse_cases(text):
    """
    Parse ``all``, ``N``, ``N-M`` and comma lists of them into sorted unique case numbers.

    :raises ValueError: naming the bad item and the accepted range.
    """
    accepted = f'accepted {FIRST_CASE} to {LAST_CASE}'
    if text.strip() == 'all':
        return list(table1.CASES)
    cases = set()
    for item in text.split(','):
        item = item.strip()
        try:
            if '-' in item[1:]:
                first, last = (int(part) for part in item.split('-', 1))
                numbers = range(first, last + 1) if first <= last else []
            else:
                numbers = [int(item)]
        except ValueError:
            raise ValueError(f'case {cli.shown(item)} is not a number: {accepted}, N-M, '
                             'or all')
        if not numbers:
            raise ValueError(f'case range {cli.shown(item)} is empty: accepted N-M with N <= M')
        for number in numbers:
            if number not in table1.CASES:
                raise ValueError(f'case {cli.brief(number)} is out of range: {accepted}')
            cases.add(number)
    return sorted(cases)


def one_case(text):
    """Argparse type: :func:`parse_cases` of exactly one case; return its number."""
    try:
        cases = parse_cases(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    if len(cases) != 1:
        raise argparse.ArgumentTypeError(
            f'{cli.shown(text)} is {len(cases)} cases: accepted one ({FIRST_CASE} to '
            f'{LAST_CASE}); sweep runs several')
    return cases[0]


one_case.__name__ = 'case'


def add_cases(container, *, one, default=1, old=None):
    """
    Add ``--cases`` (dest ``cases``, default ``None``: ``default``).

    :param one: whether the tool takes exactly one case (an int), else the text for
        :func:`parse_cases`.
    :param old: a deprecated spelling to keep (``'--case'``), or ``None``.
    """
    if one:
        container.add_argument('--cases', type=one_case, default=None, metavar='N',
                               help=f'the Table I case, {FIRST_CASE} to {LAST_CASE} (default '
                                    f'{default})')
    else:
        container.add_argument('--cases', default=None, metavar='CASES',
                               help="Table I cases: 'all', N, N-M or a comma list (default "
                                    f'{default})')
    if old:
        container.add_argument(old, dest='cases', type=one_case if one else str,
                               action=cli.DeprecatedAlias, use='--cases')


def add_release_altitude(container, *, default=None, text=None, old=None):
    """
    Add ``--release-altitude M`` (dest ``release_altitude``), typed by the scene's range.

    :param default: the option's default (``None``: the tool fills it in later).
    :param old: a deprecated spelling to keep (``'--altitude'``), or ``None``.
    """
    accepted = QUANTITIES['release_altitude_m'].accepted()
    container.add_argument(
        '--release-altitude', metavar='M', type=quantity_type('release_altitude_m'),
        default=default, help=(text or "the aircraft's altitude above the drop-zone ground at "
                               'release, m') + f', in {accepted} (default '
                                               f'{DEFAULT_RELEASE_ALTITUDE_M:g})')
    if old:
        container.add_argument(old, dest='release_altitude', metavar='M',
                               type=quantity_type('release_altitude_m'),
                               action=cli.DeprecatedAlias, use='--release-altitude')


def add_target(container, *, geodetic=False, old_relative=False, note=''):
    """
    Add ``--target-x M`` and ``--target-y M`` in ``map`` (and ``--target-lat/--target-lon``).

    Dests ``target_x``, ``target_y`` (``target_lat``, ``target_lon``), default ``None``:
    :func:`target_of` reads them back.

    :param geodetic: add ``--target-lat`` and ``--target-lon`` (WGS-84, on the drop zone).
    :param old_relative: keep ``--target-east`` / ``--target-north`` (the target relative to
        the release point, which is the map origin) as deprecated spellings.
    :param note: what the tool adds to the help of ``--target-x``.
    """
    container.add_argument('--target-x', metavar='M', type=quantity_type('target_x'),
                           default=None, help='map x (east) of the target, m' + note)
    container.add_argument('--target-y', metavar='M', type=quantity_type('target_y'),
                           default=None, help='map y (north) of the target, m (default 0 '
                                              'with --target-x)')
    if geodetic:
        container.add_argument('--target-lat', metavar='DEG', default=None,
                               type=cli.bounded_float(-90.0, 90.0, 'deg', low_closed=True),
                               help='WGS-84 latitude of the target, deg (instead of '
                                    '--target-x/-y)')
        container.add_argument('--target-lon', metavar='DEG', default=None,
                               type=cli.bounded_float(-180.0, 180.0, 'deg', low_closed=True),
                               help='WGS-84 longitude of the target, deg')
    if old_relative:
        for old, new in (('--target-east', '--target-x'), ('--target-north', '--target-y')):
            container.add_argument(old, dest=new[2:].replace('-', '_'), metavar='M',
                                   type=quantity_type(new[2:].replace('-', '_')),
                                   action=cli.DeprecatedAlias, use=new,
                                   note='map, whose origin is the release point: the same '
                                        'number')


def target_of(parser, args, plane=None, default=None):
    """
    Return the target's map point ``(x, y)`` of the :func:`add_target` options.

    :param plane: the drop zone's :class:`~.physics.geodesy.LocalTangentPlane`, for
        ``--target-lat/--target-lon``.
    :param default: the target when none is given (``None``: no target).
    :returns: ``(x, y)`` in m, or ``default``; a missing half of a map point is 0.
    """
    geodetic = (getattr(args, 'target_lat', None), getattr(args, 'target_lon', None))
    local = (args.target_x, args.target_y)
    if any(v is not None for v in geodetic):
        if any(v is not None for v in local):
            parser.error('--target-lat/--target-lon and --target-x/--target-y exclude each '
                         'other: give the target one way')
        if None in geodetic:
            parser.error('--target-lat and --target-lon go together: give both')
        x, y, _ = plane.local(*geodetic)
        if not (abs(x) <= MAP_EXTENT_M and abs(y) <= MAP_EXTENT_M):
            parser.error(f'--target-lat/--target-lon {geodetic[0]:g}, {geodetic[1]:g} deg is '
                         f'{max(abs(x), abs(y)) / 1e3:.0f} km from the drop-zone origin: '
                         f'accepted within {MAP_EXTENT_M / 1e3:g} km along each axis')
        return x, y
    if all(v is None for v in local):
        return default
    return tuple(0.0 if v is None else v for v in local)


def add_heading(container, *, default=None,
                text='ENU yaw of the track, rad (0 east, pi/2 north; default 0)'):
    """Add ``--heading RAD`` (dest ``heading``), typed by the scene's range."""
    container.add_argument('--heading', metavar='RAD', default=default,
                           type=quantity_type('heading'), help=text)


def add_aircraft_track(container, *, defaults=False):
    """
    Add ``--aircraft-track {ground,air}`` (dest ``aircraft_track``), the scene's run-in.

    :param defaults: give it the scene's default (else ``None``: the tool fills it in).
    """
    track = DEFAULT.aircraft_track
    container.add_argument(
        '--aircraft-track', choices=AIRCRAFT_TRACKS, default=track if defaults else None,
        help="'ground': the aircraft holds its ground track along --heading, crabbing into the "
             "mean wind at its altitude (the cargo leaves with that air velocity); 'air': its "
             f'airspeed along --heading, drifting with the wind (default {track})')


def add_wind(container, *, defaults=False, turbulence_help=None):
    """
    Add the options of the scene's wind.

    ``--wind-east``, ``--wind-north``, ``--wind-profile``, ``--wind-reference-height``,
    ``--wind-shear-exponent``, ``--turbulence``.

    :param defaults: give each the scene's default (else ``None``: the tool fills them in).
    :param turbulence_help: the help of ``--turbulence``.
    """
    wind = DEFAULT.wind

    def given(value):
        return value if defaults else None
    container.add_argument('--wind-east', metavar='M/S', type=quantity_type('wind_east'),
                           default=given(wind.east),
                           help='east component of the mean wind (where the air moves to), at '
                                'all heights or at --wind-reference-height, m/s (default 0)')
    container.add_argument('--wind-north', metavar='M/S', type=quantity_type('wind_north'),
                           default=given(wind.north),
                           help='north component of the mean wind, m/s (default 0)')
    container.add_argument('--wind-profile', metavar='FILE',
                           help='add the wind of a CSV or YAML altitude profile (altitude_m,'
                                'east_mps,north_mps or altitude_m,speed_mps,from_deg)')
    container.add_argument('--wind-reference-height', metavar='M',
                           type=quantity_type('wind_reference_height'),
                           default=given(wind.reference_height),
                           help='height of --wind-east/--wind-north with a shear exponent, m '
                                f'(default {wind.reference_height:g})')
    container.add_argument('--wind-shear-exponent', metavar='ALPHA',
                           type=quantity_type('wind_shear_exponent'),
                           default=given(wind.shear_exponent),
                           help='power-law boundary layer exponent (default 0: the same wind '
                                'at all heights)')
    container.add_argument('--turbulence', choices=TURBULENCE_LEVELS,
                           default=given(wind.turbulence),
                           help=turbulence_help or 'Dryden turbulence level (default none)')


def add_drop_zone(container, *, defaults=False, use=''):
    """
    Add ``--drop-zone-latitude``, ``--drop-zone-longitude`` and ``--drop-zone-elevation``.

    :param defaults: give each the scene's default (else ``None``: the tool fills them in).
    :param use: what the tool places with it, for the help.
    """
    zone = DEFAULT.drop_zone
    for name, unit, what in (('latitude', 'DEG', 'WGS-84 latitude'),
                             ('longitude', 'DEG', 'WGS-84 longitude'),
                             ('elevation', 'M', 'height above the WGS-84 ellipsoid')):
        value = getattr(zone, name)
        container.add_argument(f'--drop-zone-{name}', metavar=unit,
                               type=quantity_type(f'drop_zone_{name}'),
                               default=value if defaults else None,
                               help=f"{what} of map's origin (the drop-zone ground){use} "
                                    f'(default {value:g})')


def base_configuration(parser, args, default=1):
    """
    Return ``(case, config)`` of ``--cases`` (one case) or ``--params-file``, refused in one line.

    :param default: the case without either.
    """
    if args.params_file and args.cases is not None:
        parser.error('--cases and --params-file exclude each other: give one')
    if args.params_file:
        from . import scans
        try:
            return scans.base_from_params(args.params_file)
        except scans.ScanError as error:
            parser.error(f'--params-file: {error}')
    case = default if args.cases is None else args.cases
    return case, table1.case(case)


def exit_intervals_type(text):
    """Argparse type of ``--exit-interval``: one interval, or K - 1 separated by commas, s."""
    from ..physics import stick
    q = stick.EXIT_INTERVAL
    accepted = f'accepted {q.accepted()} (one for every pair of bundles, or one per pair, ' \
               'separated by commas)'
    values = []
    for part in str(text).split(','):
        try:
            value = float(part)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{cli.shown(part)} is not a number: {accepted}')
        if not q.contains(value):
            raise argparse.ArgumentTypeError(f'{cli.shown(part)} is out of range: {accepted}')
        values.append(value)
    return tuple(values)


def add_stick(container):
    """Add ``--bundles K`` (dest ``bundles``) and ``--exit-interval S`` (``exit_interval``)."""
    from ..physics import stick
    container.add_argument('--bundles', metavar='K', default=1,
                           type=cli.integer_in(1, stick.MAX_BUNDLES),
                           help='bundles in the stick, leaving in sequence from the green light '
                                f'(1 to {stick.MAX_BUNDLES}; default 1: one drop)')
    container.add_argument('--exit-interval', metavar='S', default=(1.0,),
                           type=exit_intervals_type,
                           help='time from one exit to the next, s: one for all, or K - 1 '
                                'separated by commas (default 1)')


def stick_intervals(parser, args):
    """Return the K - 1 exit intervals of ``--bundles`` and ``--exit-interval`` (checked)."""
    from ..physics import InvalidConfigError, stick
    try:
        return stick.check_intervals(args.exit_interval, args.bundles)
    except InvalidConfigError as error:
        parser.error(f'--exit-interval: {error}')
