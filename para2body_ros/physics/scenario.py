"""
The scene of one drop, beside its :class:`~.config.AirdropConfig`: where, in what air, when.

An :class:`AirdropConfig` says what falls (cargo, canopy, line, aircraft speed); a
:class:`Scenario` says how it is dropped: the aircraft's track (``heading``), its altitude at
release, where it starts and what it aims at in the ``map`` frame, the wind
(:class:`WindSettings`), the atmosphere, where the drop zone lies on Earth (:class:`DropZone`)
and when the reefing line is cut. Both are immutable and validated when built; every refused
value raises :class:`~.errors.InvalidConfigError`, one line naming the value and the accepted
range.

Each scalar of the scene is described once in :data:`QUANTITIES` (name, unit, default, range),
under the name of the ``sim_node`` parameter that sets it; the nodes' parameter tables, the
command-line options of ``carp``, ``sweep`` and ``montecarlo`` and the scan fields take their
defaults and ranges from there.

Frames and units: SI; ``map`` is ENU (x east, y north, z up) with its origin on the drop-zone
ground (:class:`DropZone` places it on the WGS-84 ellipsoid); altitudes are above that ground.

Growing the scene is adding data with a default that flies today's drop: a canopy of several
reefing stages takes one entry of :attr:`Scenario.cut_delays` per stage; a stick of bundles
adds the exit intervals (no interval: one bundle); a run-in held over the ground adds the
aircraft's track mode. Each new field is a :data:`QUANTITIES` entry (or a tuple of them) and a
check in ``__post_init__``; nothing else here changes.
"""

import dataclasses
from dataclasses import dataclass
import math
import numbers

from .errors import InvalidConfigError
from .units import FT
from .wind import TURBULENCE_LEVELS

DEFAULT_RELEASE_ALTITUDE_M = round(1500.0 * FT, 6)
"""1500 ft, the default release altitude: 457.2 m, rounded to the micrometre so that it reads
back as printed (1500 * 0.3048 is 457.20000000000005 in binary)."""

MAX_RELEASE_ALTITUDE_M = 1.0e5
"""The highest release altitude, m."""

MAP_EXTENT_M = 1.0e6
"""The largest |x| or |y| of a map point (aircraft start, target), m."""

MAX_WIND_MPS = 100.0
"""The largest |east| or |north| component of the nominal wind, m/s."""

MAX_CUT_DELAY_S = 1.0e6
"""The longest delay from release to a reefing cut, s."""

MAX_TURBULENCE_SEED = 2**32 - 1
"""The largest seed of a gust history."""

AIRCRAFT_TRACKS = ('ground', 'air')
"""``aircraft_track`` values (:data:`.engine.AIRCRAFT_TRACKS`): hold the ground track along
``heading`` by crabbing into the mean wind (as crews fly a run-in), or fly the airspeed along
``heading`` and drift with the wind."""

TRACK_TEXT = ("'ground': hold the ground track along heading, crabbing into the mean wind at "
              "the aircraft's altitude; 'air': airspeed along heading, drifting with the wind")
"""What ``aircraft_track`` means, in the nodes' parameter tables."""

ATMOSPHERES = ('constant', 'isa')
"""``atmosphere`` values: the report's constant density, or the US Standard Atmosphere 1976."""


@dataclass(frozen=True)
class Quantity:
    """
    One scalar of the scene: its name, unit, default and accepted range.

    The range runs from ``low`` to ``high``, each end closed where ``low_closed`` /
    ``high_closed`` says so; an ``integer`` quantity accepts whole numbers only.
    """

    name: str
    unit: str
    description: str
    default: float
    low: float
    high: float
    low_closed: bool = True
    high_closed: bool = True
    integer: bool = False

    def accepted(self):
        """Return the accepted range as a phrase, e.g. ``'(0, 100000] m'``."""
        lo = '[' if self.low_closed else '('
        hi = ']' if self.high_closed else ')'
        if self.integer:
            return f'an integer in {lo}{self.low:d}, {self.high:d}{hi} {self.unit}'.rstrip()
        return f'{lo}{self.low:g}, {self.high:g}{hi} {self.unit}'.rstrip()

    def contains(self, value):
        """Return whether ``value`` is a finite number (whole, if integer) in the range."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return False
        value = float(value)
        if not math.isfinite(value) or (self.integer and not value.is_integer()):
            return False
        above = value >= self.low if self.low_closed else value > self.low
        below = value <= self.high if self.high_closed else value < self.high
        return above and below

    def check(self, value, field=None):
        """
        Return ``value`` as a float (an int if integer) if it is accepted.

        :param field: the name to give in the message (default :attr:`name`).
        :raises InvalidConfigError: naming the value and the accepted range.
        """
        if not self.contains(value):
            raise InvalidConfigError(field or self.name, value, self.unit, self.accepted())
        return int(value) if self.integer else float(value)


QUANTITIES = {q.name: q for q in (
    Quantity('release_altitude_m', 'm', 'altitude above the drop-zone ground of the aircraft '
             '(and the cargo in it) at release', DEFAULT_RELEASE_ALTITUDE_M, 0.0,
             MAX_RELEASE_ALTITUDE_M, low_closed=False),
    Quantity('heading', 'rad', 'ENU yaw of the aircraft track (0 east, pi/2 north)', 0.0,
             -2.0 * math.pi, 2.0 * math.pi),
    Quantity('aircraft_start_x', 'm', 'map x (east) of the aircraft at the start', 0.0,
             -MAP_EXTENT_M, MAP_EXTENT_M),
    Quantity('aircraft_start_y', 'm', 'map y (north) of the aircraft at the start', 0.0,
             -MAP_EXTENT_M, MAP_EXTENT_M),
    Quantity('target_x', 'm', 'map x (east) of the target', 0.0, -MAP_EXTENT_M, MAP_EXTENT_M),
    Quantity('target_y', 'm', 'map y (north) of the target', 0.0, -MAP_EXTENT_M, MAP_EXTENT_M),
    Quantity('wind_east', 'm/s', 'east wind (where the air moves to), at all heights or at '
             'wind_reference_height', 0.0, -MAX_WIND_MPS, MAX_WIND_MPS),
    Quantity('wind_north', 'm/s', 'north wind (where the air moves to), at all heights or at '
             'wind_reference_height', 0.0, -MAX_WIND_MPS, MAX_WIND_MPS),
    Quantity('wind_reference_height', 'm', 'height of wind_east, wind_north with a shear '
             'exponent', 10.0, 0.0, 1.0e4, low_closed=False),
    Quantity('wind_shear_exponent', '', 'power-law shear exponent of wind_east, wind_north (0: '
             'the same at all heights)', 0.0, 0.0, 1.0),
    Quantity('turbulence_seed', '', 'seed of the Dryden gust history (same seed: same gusts)',
             0, 0, MAX_TURBULENCE_SEED, integer=True),
    Quantity('drop_zone_latitude', 'deg', 'WGS-84 latitude of the map origin', 0.0, -90.0,
             90.0),
    Quantity('drop_zone_longitude', 'deg', 'WGS-84 longitude of the map origin', 0.0, -180.0,
             180.0),
    Quantity('drop_zone_elevation', 'm', 'height of the map origin (the ground plane) above '
             'the WGS-84 ellipsoid', 0.0, -500.0, 9000.0),
    Quantity('reefing_cut_delay', 's', 'delay from release to the reefing cut', 0.0, 0.0,
             MAX_CUT_DELAY_S),
)}
"""Every scalar of the scene, by the name of its ``sim_node`` parameter."""


def default(name):
    """Return the default of the quantity ``name`` (:data:`QUANTITIES`)."""
    return QUANTITIES[name].default


def _choice(field, value, choices):
    if value not in choices:
        raise InvalidConfigError(field, value, '', 'one of ' + ', '.join(map(repr, choices)))
    return value


def _point(field, value, x_name, y_name):
    """Return ``value`` as an ``(x, y)`` pair of floats, each checked by its quantity."""
    try:
        x, y = value
    except (TypeError, ValueError):
        raise InvalidConfigError(field, value, 'm', '(x, y), two numbers in m') from None
    return (QUANTITIES[x_name].check(x, f'{field} x'), QUANTITIES[y_name].check(y, f'{field} y'))


@dataclass(frozen=True)
class WindSettings:
    """
    The wind of a scene, as settings (the node's wind parameters), not as a model.

    The mean wind is ``(east, north)`` at every height (``shear_exponent`` 0) or the power law
    from it at ``reference_height``; the profile file, when named, is added to it; turbulence of
    ``turbulence`` level is drawn from ``turbulence_seed``. :meth:`model` builds the wind model.

    :ivar east: m/s, where the air moves to.
    :ivar north: m/s.
    :ivar reference_height: m.
    :ivar shear_exponent: the power-law exponent, in [0, 1].
    :ivar profile_file: a CSV or YAML wind profile added to the mean wind ('' for none).
    :ivar turbulence: one of :data:`TURBULENCE_LEVELS`.
    :ivar turbulence_seed: the seed of the gust history.
    """

    east: float = default('wind_east')
    north: float = default('wind_north')
    reference_height: float = default('wind_reference_height')
    shear_exponent: float = default('wind_shear_exponent')
    profile_file: str = ''
    turbulence: str = 'none'
    turbulence_seed: int = default('turbulence_seed')

    def __post_init__(self):
        """Check every value (:data:`QUANTITIES`), one line naming the first bad one."""
        for attribute, name in (('east', 'wind_east'), ('north', 'wind_north'),
                                ('reference_height', 'wind_reference_height'),
                                ('shear_exponent', 'wind_shear_exponent'),
                                ('turbulence_seed', 'turbulence_seed')):
            object.__setattr__(self, attribute,
                               QUANTITIES[name].check(getattr(self, attribute)))
        if not isinstance(self.profile_file, str):
            raise InvalidConfigError('wind_profile_file', self.profile_file, '',
                                     "a file name ('' for none)")
        _choice('turbulence', self.turbulence, TURBULENCE_LEVELS)

    @property
    def calm(self):
        """Return whether the settings give still air (no wind, no profile, no turbulence)."""
        return (self.east == 0.0 and self.north == 0.0 and not self.profile_file
                and self.turbulence == 'none')

    def model(self):
        """
        Return the wind model of these settings (:func:`.wind.build_wind`).

        :raises InvalidConfigError: for an unreadable profile file (``WindFileError``).
        """
        from .wind import build_wind
        return build_wind(self.east, self.north, reference_height_m=self.reference_height,
                          shear_exponent=self.shear_exponent, profile_file=self.profile_file,
                          turbulence=self.turbulence, turbulence_seed=self.turbulence_seed)


@dataclass(frozen=True)
class DropZone:
    """
    Where ``map``'s origin lies on Earth: WGS-84 latitude and longitude (deg), height (m).

    The origin is on the drop-zone ground, which is ``elevation`` above the ellipsoid; the
    ``isa`` atmosphere starts there.
    """

    latitude: float = default('drop_zone_latitude')
    longitude: float = default('drop_zone_longitude')
    elevation: float = default('drop_zone_elevation')

    def __post_init__(self):
        """Check every value (:data:`QUANTITIES`)."""
        for attribute in ('latitude', 'longitude', 'elevation'):
            object.__setattr__(self, attribute, QUANTITIES[f'drop_zone_{attribute}'].check(
                getattr(self, attribute)))

    def plane(self):
        """Return the :class:`~.geodesy.LocalTangentPlane` of ``map`` at this origin."""
        from .geodesy import LocalTangentPlane
        return LocalTangentPlane((self.latitude, self.longitude, self.elevation))


@dataclass(frozen=True)
class Scenario:
    """
    How one drop is flown: the aircraft, the target, the air, the drop zone, the cut schedule.

    :ivar heading: ENU yaw of the aircraft's track, rad (0 east, pi/2 north).
    :ivar release_altitude: the aircraft's altitude above the drop-zone ground at release, m.
    :ivar aircraft_start: the aircraft's map point (x, y) at the start, m (the release point
        of a drop released at once).
    :ivar target: the map point (x, y) aimed at, m, or ``None`` for none (no miss distance;
        the node, which always reports one, aims at the map origin).
    :ivar wind: the :class:`WindSettings`.
    :ivar atmosphere: ``'constant'`` (the configuration's ``air_density``) or ``'isa'``.
    :ivar drop_zone: the :class:`DropZone`.
    :ivar cut_delays: the delay from release to each reefing cut, s, one per reefed stage
        (today one); ``None`` for a cut left to a command.
    :ivar aircraft_track: the aircraft's run-in, one of :data:`AIRCRAFT_TRACKS` ('ground': its
        ground track along ``heading``, crabbing into the mean wind; 'air': its airspeed
        along ``heading``, drifting). The same in still air.
    """

    heading: float = default('heading')
    release_altitude: float = DEFAULT_RELEASE_ALTITUDE_M
    aircraft_start: tuple = (default('aircraft_start_x'), default('aircraft_start_y'))
    target: object = None
    wind: WindSettings = WindSettings()
    atmosphere: str = 'constant'
    drop_zone: DropZone = DropZone()
    cut_delays: tuple = (default('reefing_cut_delay'),)
    aircraft_track: str = 'ground'

    def __post_init__(self):
        """Check every value, one line naming the first bad one and the accepted range."""
        def put(name, value):
            object.__setattr__(self, name, value)
        put('heading', QUANTITIES['heading'].check(self.heading))
        put('release_altitude', QUANTITIES['release_altitude_m'].check(self.release_altitude,
                                                                       'release_altitude'))
        put('aircraft_start', _point('aircraft_start', self.aircraft_start,
                                     'aircraft_start_x', 'aircraft_start_y'))
        if self.target is not None:
            put('target', _point('target', self.target, 'target_x', 'target_y'))
        if not isinstance(self.wind, WindSettings):
            raise InvalidConfigError('wind', self.wind, '', 'a WindSettings')
        _choice('atmosphere', self.atmosphere, ATMOSPHERES)
        _choice('aircraft_track', self.aircraft_track, AIRCRAFT_TRACKS)
        if not isinstance(self.drop_zone, DropZone):
            raise InvalidConfigError('drop_zone', self.drop_zone, '', 'a DropZone')
        try:
            delays = tuple(self.cut_delays)
        except TypeError:
            raise InvalidConfigError('cut_delays', self.cut_delays, 's',
                                     'a sequence of delays (s) or None') from None
        if len(delays) != 1:
            raise InvalidConfigError('cut_delays', delays, 's',
                                     'one delay (one reefed stage)')
        spec = QUANTITIES['reefing_cut_delay']
        put('cut_delays', tuple(None if d is None else spec.check(d, 'reefing_cut_delay')
                                for d in delays))

    @property
    def cut_delay(self):
        """Return the delay from release to the (first) reefing cut, s, or ``None``."""
        return self.cut_delays[0]

    @property
    def aimed_at(self):
        """Return the target, or the map origin when there is none."""
        return self.target if self.target is not None else (0.0, 0.0)

    def replace(self, **changes):
        """Return a copy with ``changes`` (fields of :class:`Scenario`), validated again."""
        return dataclasses.replace(self, **changes)

    def with_wind(self, **changes):
        """Return a copy whose wind has ``changes`` (fields of :class:`WindSettings`)."""
        return dataclasses.replace(self, wind=dataclasses.replace(self.wind, **changes))

    def atmosphere_model(self):
        """Return the atmosphere model: ``None`` (constant density) or the standard one."""
        if self.atmosphere == 'constant':
            return None
        from .atmosphere import StandardAtmosphere
        return StandardAtmosphere(self.drop_zone.elevation)

    @classmethod
    def from_parameters(cls, values, base=None):
        """
        Return the scenario of ``sim_node`` parameter values (:data:`PARAMETERS` names).

        Names not given keep ``base``'s values (default: :class:`Scenario`'s defaults); a
        negative ``reefing_cut_delay`` (the node's "wait for the command") is ``None``.

        :raises InvalidConfigError: naming the parameter and what it accepts.
        """
        base = cls() if base is None else base
        flat = base.parameters()
        unknown = sorted(set(values) - set(flat))
        if unknown:
            raise InvalidConfigError(unknown[0], values[unknown[0]], '',
                                     'a scene parameter: ' + ', '.join(sorted(flat)))
        flat.update(values)
        delay = flat['reefing_cut_delay']
        if isinstance(delay, numbers.Real) and not isinstance(delay, bool) and delay < 0.0:
            delay = None
        has_target = base.target is not None or {'target_x', 'target_y'} & set(values)
        return cls(
            heading=flat['heading'], release_altitude=flat['release_altitude_m'],
            aircraft_start=(flat['aircraft_start_x'], flat['aircraft_start_y']),
            target=(flat['target_x'], flat['target_y']) if has_target else None,
            wind=WindSettings(flat['wind_east'], flat['wind_north'],
                              flat['wind_reference_height'], flat['wind_shear_exponent'],
                              flat['wind_profile_file'], flat['turbulence'],
                              flat['turbulence_seed']),
            atmosphere=flat['atmosphere'],
            drop_zone=DropZone(flat['drop_zone_latitude'], flat['drop_zone_longitude'],
                               flat['drop_zone_elevation']),
            cut_delays=(delay,), aircraft_track=flat['aircraft_track'])

    def parameters(self):
        """Return the scene as ``sim_node`` parameter values ``{name: value}`` (SI)."""
        target = self.aimed_at
        return {
            'heading': self.heading, 'release_altitude_m': self.release_altitude,
            'aircraft_start_x': self.aircraft_start[0],
            'aircraft_start_y': self.aircraft_start[1],
            'target_x': target[0], 'target_y': target[1],
            'wind_east': self.wind.east, 'wind_north': self.wind.north,
            'wind_reference_height': self.wind.reference_height,
            'wind_shear_exponent': self.wind.shear_exponent,
            'wind_profile_file': self.wind.profile_file, 'turbulence': self.wind.turbulence,
            'turbulence_seed': self.wind.turbulence_seed, 'atmosphere': self.atmosphere,
            'drop_zone_latitude': self.drop_zone.latitude,
            'drop_zone_longitude': self.drop_zone.longitude,
            'drop_zone_elevation': self.drop_zone.elevation,
            'reefing_cut_delay': -1.0 if self.cut_delay is None else self.cut_delay,
            'aircraft_track': self.aircraft_track,
        }


class ScenarioView:
    """The scene's figures, read off an object (a study's plan) that holds it as ``scenario``."""

    @property
    def release_altitude(self):
        """Return the release altitude above the ground plane, m."""
        return self.scenario.release_altitude

    @property
    def target(self):
        """Return the target in ``map``, ``(x, y)`` in m, or ``None``."""
        return self.scenario.target

    @property
    def profile_file(self):
        """Return the wind profile file added to the wind ('' for none)."""
        return self.scenario.wind.profile_file

    @property
    def turbulence(self):
        """Return the Dryden turbulence level."""
        return self.scenario.wind.turbulence

    @property
    def turbulence_seed(self):
        """Return the seed of the gust history."""
        return self.scenario.wind.turbulence_seed


PARAMETERS = tuple(Scenario().parameters())
"""The ``sim_node`` parameters that describe the scene (:meth:`Scenario.from_parameters`)."""

DEFAULT = Scenario()
"""The default scene: 1500 ft, heading east, still air, the constant density, no target."""
