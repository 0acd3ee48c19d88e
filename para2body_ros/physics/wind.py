"""
Wind models: constant, altitude profile, boundary layer, Dryden turbulence, discrete gust.

A wind model is any object with ``velocity(altitude_m, t) -> (east, north, up)``: the velocity
of the air (where it moves to), m/s, in the drop zone's ENU frame (``map``), at ``altitude_m``
above the drop-zone ground and sim time ``t`` (s). Models add up with ``+``. See
doc/physics.md, "Beyond the report: wind and atmosphere".
"""

import bisect
import csv
import io
import math

import yaml

from .errors import InvalidConfigError, Para2BodyError


def _finite(field, value, unit):
    """Return value as a float, or raise InvalidConfigError when it is not a finite number."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InvalidConfigError(field, value, unit, 'a finite number') from None
    if not math.isfinite(value):
        raise InvalidConfigError(field, value, unit, 'a finite number')
    return value


class WindModel:
    """
    Base of the wind models: composition with ``+`` and the steady flag.

    ``steady`` is True when the velocity does not depend on time; then ``mean_velocity`` is the
    velocity itself. Subclasses implement ``velocity(altitude_m, t)`` and
    ``mean_velocity(altitude_m)``.
    """

    steady = True

    def velocity(self, altitude_m, t):
        """Return the air velocity (east, north, up), m/s, at altitude_m (m) and time t (s)."""
        raise NotImplementedError

    def mean_velocity(self, altitude_m):
        """Return the time-averaged air velocity (east, north, up), m/s, at altitude_m (m)."""
        raise NotImplementedError

    def __add__(self, other):
        """Sum two wind models."""
        if not hasattr(other, 'velocity'):
            return NotImplemented
        return CompositeWind([self, other])

    def __radd__(self, other):
        """Let sum() start from 0."""
        if other == 0:
            return self
        return NotImplemented


class ConstantWind(WindModel):
    """The same air velocity at every altitude and time."""

    def __init__(self, east, north, up=0.0):
        """
        Hold one air velocity.

        :param east: east component, m/s (positive: the air moves east).
        :param north: north component, m/s.
        :param up: vertical component, m/s (0 for horizontal wind).
        """
        self.east = _finite('wind_east', east, 'm/s')
        self.north = _finite('wind_north', north, 'm/s')
        self.up = _finite('wind_up', up, 'm/s')
        self._v = (self.east, self.north, self.up)

    def velocity(self, altitude_m, t):
        """Return the constant velocity (east, north, up), m/s."""
        return self._v

    def mean_velocity(self, altitude_m):
        """Return the constant velocity (east, north, up), m/s."""
        return self._v

    def __repr__(self):
        """Show the components."""
        return f'ConstantWind(east={self.east!r}, north={self.north!r}, up={self.up!r})'


CALM = ConstantWind(0.0, 0.0, 0.0)
"""Still air: the report's case."""


class CompositeWind(WindModel):
    """The sum of several wind models (e.g. a profile plus turbulence plus a gust)."""

    def __init__(self, parts):
        """
        Sum the given models; nested composites are flattened.

        :param parts: wind models (objects with ``velocity`` and ``mean_velocity``).
        """
        flat = []
        for part in parts:
            if isinstance(part, CompositeWind):
                flat.extend(part.parts)
            elif hasattr(part, 'velocity'):
                flat.append(part)
            else:
                raise TypeError(f'not a wind model: {part!r}')
        self.parts = tuple(flat)
        self.steady = all(getattr(p, 'steady', False) for p in self.parts)

    def velocity(self, altitude_m, t):
        """Return the sum of the parts' velocities (east, north, up), m/s."""
        e = n = u = 0.0
        for part in self.parts:
            de, dn, du = part.velocity(altitude_m, t)
            e += de
            n += dn
            u += du
        return e, n, u

    def mean_velocity(self, altitude_m):
        """Return the sum of the parts' mean velocities (east, north, up), m/s."""
        e = n = u = 0.0
        for part in self.parts:
            de, dn, du = part.mean_velocity(altitude_m)
            e += de
            n += dn
            u += du
        return e, n, u

    def __repr__(self):
        """Show the parts."""
        return f'CompositeWind({list(self.parts)!r})'


class WindFileError(InvalidConfigError):
    """A wind profile file cannot be read or parsed; the message names the file and the row."""

    def __init__(self, path, where, problem):
        """
        Describe what is wrong in a wind file, in one line.

        :param path: the file.
        :param where: the place in it ('line 4', 'row 2'), or '' for the whole file.
        :param problem: what is wrong and what is accepted, as a phrase.
        """
        self.field = 'wind_profile_file'
        self.value = str(path)
        self.unit = ''
        self.accepted = problem
        self.given = None
        self.path = str(path)
        self.where = where
        place = f'{path}, {where}' if where else f'{path}'
        Para2BodyError.__init__(self, f'wind profile {place}: {problem}')


_COMPONENT_KEYS = ('altitude_m', 'east_mps', 'north_mps')
_POLAR_KEYS = ('altitude_m', 'speed_mps', 'from_deg')
_ACCEPTED_HEADERS = ('accepted columns altitude_m,east_mps,north_mps or '
                     'altitude_m,speed_mps,from_deg')
MAX_PROFILE_ROWS = 100000
"""Most rows a profile file may have (a sounding has a few hundred)."""
MAX_PROFILE_BYTES = 16 * 1024 * 1024
"""Largest profile file read, in bytes."""


def wind_from_direction(speed_mps, from_deg):
    """
    Return (east, north), m/s, of a wind given as soundings print it.

    :param speed_mps: wind speed, m/s (>= 0).
    :param from_deg: meteorological direction: degrees the wind blows FROM, clockwise from
        north (270: a west wind, blowing toward the east).
    """
    toward = math.radians(from_deg)
    return -speed_mps * math.sin(toward), -speed_mps * math.cos(toward)


class ProfileWind(WindModel):
    """
    Horizontal wind tabulated against altitude above the ground.

    East and north components are interpolated linearly in altitude between rows (components,
    not speed and direction: a veering wind passes through the chord, never a spurious calm
    unless the table says so) and held at the first or last row outside the table.
    """

    def __init__(self, rows):
        """
        Tabulate a profile.

        :param rows: (altitude_m, east_mps, north_mps) triples, altitudes strictly increasing.
        """
        table = []
        for i, row in enumerate(rows, start=1):
            try:
                altitude, east, north = row
            except (TypeError, ValueError):
                raise InvalidConfigError(f'wind profile row {i}', row, '',
                                         '(altitude_m, east_mps, north_mps)') from None
            altitude = _finite(f'wind profile row {i} altitude_m', altitude, 'm')
            east = _finite(f'wind profile row {i} east_mps', east, 'm/s')
            north = _finite(f'wind profile row {i} north_mps', north, 'm/s')
            if table and altitude <= table[-1][0]:
                raise InvalidConfigError(
                    f'wind profile row {i} altitude_m', altitude, 'm',
                    f'> {table[-1][0]!r} (the previous row): rows sorted by altitude')
            table.append((altitude, east, north))
        if not table:
            raise InvalidConfigError('wind profile', [], '', 'at least one row')
        self.rows = tuple(table)
        self._z = [r[0] for r in table]
        self._e = [r[1] for r in table]
        self._n = [r[2] for r in table]
        self._bottom = (self._e[0], self._n[0], 0.0)
        self._top = (self._e[-1], self._n[-1], 0.0)

    @classmethod
    def from_speed_direction(cls, rows):
        """Tabulate (altitude_m, speed_mps, from_deg) rows (meteorological direction)."""
        table = []
        for i, (altitude, speed, from_deg) in enumerate(rows, start=1):
            speed = _finite(f'wind profile row {i} speed_mps', speed, 'm/s')
            from_deg = _finite(f'wind profile row {i} from_deg', from_deg, 'deg')
            if speed < 0.0:
                raise InvalidConfigError(f'wind profile row {i} speed_mps', speed, 'm/s', '>= 0')
            table.append((altitude, *wind_from_direction(speed, from_deg)))
        return cls(table)

    @classmethod
    def from_file(cls, path):
        """
        Read a profile from a CSV or YAML file (chosen by the suffix: .csv, .yaml or .yml).

        CSV: a header ``altitude_m,east_mps,north_mps`` or ``altitude_m,speed_mps,from_deg``
        (other columns are ignored), one row per altitude; blank lines and lines starting with
        ``#`` are skipped. YAML: a list of mappings with the same keys, or ``{rows: [...]}``.

        :raises WindFileError: naming the file and the row, for anything it cannot use.
        """
        return cls(read_profile_rows(path))

    def velocity(self, altitude_m, t):
        """Return the interpolated air velocity (east, north, 0), m/s, at altitude_m (m)."""
        z = self._z
        if altitude_m <= z[0]:
            return self._bottom
        if altitude_m >= z[-1]:
            return self._top
        i = bisect.bisect_right(z, altitude_m)
        z0 = z[i - 1]
        f = (altitude_m - z0) / (z[i] - z0)
        e0, n0 = self._e[i - 1], self._n[i - 1]
        return e0 + f * (self._e[i] - e0), n0 + f * (self._n[i] - n0), 0.0

    def mean_velocity(self, altitude_m):
        """Return the profile's velocity (east, north, 0), m/s, at altitude_m (m)."""
        return self.velocity(altitude_m, 0.0)

    def __repr__(self):
        """Show the table's extent."""
        return (f'ProfileWind({len(self.rows)} rows, {self._z[0]!r} m to '
                f'{self._z[-1]!r} m)')


def read_profile_rows(path):
    """
    Read a wind profile file into (altitude_m, east_mps, north_mps) rows, sorted and checked.

    :raises WindFileError: naming the file and the row (CSV: 'line N' of the file; YAML:
        'row N' of the list), for anything it cannot use.
    """
    suffix = str(path).rsplit('.', 1)[-1].lower() if '.' in str(path) else ''
    if suffix not in ('csv', 'yaml', 'yml'):
        raise WindFileError(path, '', 'unknown file type: accepted a .csv, .yaml or .yml file')
    try:
        with open(path, 'rb') as stream:
            data = stream.read(MAX_PROFILE_BYTES + 1)
    except OSError as error:
        raise WindFileError(path, '', f'cannot read it ({error.strerror or error})') from None
    if len(data) > MAX_PROFILE_BYTES:
        raise WindFileError(path, '', f'larger than {MAX_PROFILE_BYTES} bytes')
    try:
        text = data.decode('utf-8-sig')
    except UnicodeDecodeError as error:
        line = data[:error.start].count(b'\n') + 1
        raise WindFileError(path, f'line {line}',
                            f'not UTF-8 text (byte 0x{data[error.start]:02x})') from None
    if suffix == 'csv':
        records = _csv_records(path, text)
    else:
        records = _yaml_records(path, text)
    if not records:
        raise WindFileError(path, '', 'no data rows: accepted at least one row')
    if len(records) > MAX_PROFILE_ROWS:
        raise WindFileError(path, '', f'more than {MAX_PROFILE_ROWS} rows')
    rows = []
    for where, keys, values in records:
        altitude, a, b = (_file_number(path, where, key, value)
                          for key, value in zip(keys, values))
        if keys == _POLAR_KEYS:
            if a < 0.0:
                raise WindFileError(path, where, f'speed_mps = {a!r} is negative: accepted >= 0')
            a, b = wind_from_direction(a, b)
        if rows and altitude <= rows[-1][0]:
            raise WindFileError(
                path, where, f'altitude_m = {altitude!r} is not above the previous row '
                f'({rows[-1][0]!r}): accepted rows sorted by strictly increasing altitude')
        rows.append((altitude, a, b))
    return rows


def _file_number(path, where, key, value):
    """Return a finite float from a file's field, or raise WindFileError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise WindFileError(path, where, f'{key} = {value!r} is not a number: accepted a '
                            'finite number')
    try:
        number = float(value)
    except ValueError:
        raise WindFileError(path, where, f'{key} = {value!r} is not a number: accepted a '
                            'finite number') from None
    if not math.isfinite(number):
        raise WindFileError(path, where, f'{key} = {value!r} is not finite: accepted a finite '
                            'number')
    return number


def _pick_keys(path, where, names):
    """Return which of the two accepted column sets the names hold, or raise WindFileError."""
    has_components = all(k in names for k in _COMPONENT_KEYS)
    has_polar = all(k in names for k in _POLAR_KEYS)
    if has_components and has_polar:
        raise WindFileError(path, where, 'both east_mps,north_mps and speed_mps,from_deg: '
                            f'{_ACCEPTED_HEADERS}, not both')
    if has_components:
        return _COMPONENT_KEYS
    if has_polar:
        return _POLAR_KEYS
    shown = ','.join(str(n) for n in names)
    raise WindFileError(path, where, f'columns {shown!r}: {_ACCEPTED_HEADERS}')


def _csv_records(path, text):
    """Split CSV text into (where, keys, values) records; check the header and row lengths."""
    records = []
    header = None
    for line_number, row in enumerate(csv.reader(io.StringIO(text)), start=1):
        if not row or not ''.join(row).strip() or row[0].lstrip().startswith('#'):
            continue
        row = [cell.strip() for cell in row]
        where = f'line {line_number}'
        if header is None:
            keys = _pick_keys(path, where, row)
            header = [row.index(k) for k in keys], keys, len(row)
            continue
        columns, keys, width = header
        if len(row) != width:
            raise WindFileError(path, where, f'{len(row)} fields: accepted {width}, as in the '
                                'header')
        records.append((where, keys, [row[c] for c in columns]))
    if header is None:
        raise WindFileError(path, '', f'no header: {_ACCEPTED_HEADERS}')
    return records


def _yaml_records(path, text):
    """Split YAML text into (where, keys, values) records; check the structure."""
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f'line {mark.line + 1}' if mark is not None else ''
        problem = getattr(error, 'problem', None) or 'invalid'
        raise WindFileError(path, where, f'not valid YAML ({problem})') from None
    if isinstance(document, dict) and set(document) == {'rows'}:
        document = document['rows']
    if document is None:
        return []
    if not isinstance(document, list):
        raise WindFileError(path, '', 'accepted a YAML list of rows, or a mapping {rows: '
                            '[...]}')
    records = []
    for i, item in enumerate(document, start=1):
        where = f'row {i}'
        if not isinstance(item, dict):
            raise WindFileError(path, where, f'{item!r} is not a mapping: accepted '
                                '{altitude_m: ..., east_mps: ..., north_mps: ...} or '
                                '{altitude_m: ..., speed_mps: ..., from_deg: ...}')
        keys = _pick_keys(path, where, list(item))
        records.append((where, keys, [item[k] for k in keys]))
    return records


class BoundaryLayerWind(WindModel):
    """
    Wind that grows with height in the surface layer, in a fixed direction.

    Power law u(z) = u_ref (z / z_ref)^alpha, or log law u(z) = u_ref ln(z / z0) / ln(z_ref /
    z0), from a reference wind (east_ref, north_ref) at the reference height z_ref. The wind is
    zero at and below the ground (the log law: at and below z0); above ``ceiling_m`` (the top of
    the boundary layer, optional) it is held at its value there.
    """

    def __init__(self, east_ref, north_ref, reference_height_m=10.0, *, exponent=None,
                 roughness_length_m=None, ceiling_m=None):
        """
        Set the law and its reference.

        :param east_ref: east component at the reference height, m/s.
        :param north_ref: north component at the reference height, m/s.
        :param reference_height_m: reference height z_ref above the ground, m (> 0).
        :param exponent: power-law exponent alpha in [0, 1] (1/7: open country). The default
            law when neither this nor roughness_length_m is given, with alpha = 1/7.
        :param roughness_length_m: log-law roughness length z0, m, in (0, z_ref).
        :param ceiling_m: height above which the wind stays constant, m (None: no ceiling).
        """
        self.east_ref = _finite('wind_east', east_ref, 'm/s')
        self.north_ref = _finite('wind_north', north_ref, 'm/s')
        z_ref = _finite('wind_reference_height', reference_height_m, 'm')
        if z_ref <= 0.0:
            raise InvalidConfigError('wind_reference_height', z_ref, 'm', '> 0')
        self.reference_height_m = z_ref
        if exponent is not None and roughness_length_m is not None:
            raise InvalidConfigError('wind_shear_exponent', exponent, '',
                                     'None when a roughness length (log law) is given')
        if roughness_length_m is None:
            alpha = 1.0 / 7.0 if exponent is None else _finite('wind_shear_exponent',
                                                               exponent, '')
            if not 0.0 <= alpha <= 1.0:
                raise InvalidConfigError('wind_shear_exponent', alpha, '', 'in [0, 1]')
            self.law, self.exponent, self.roughness_length_m = 'power', alpha, None
            self._floor = 0.0
        else:
            z0 = _finite('wind_roughness_length', roughness_length_m, 'm')
            if not 0.0 < z0 < z_ref:
                raise InvalidConfigError('wind_roughness_length', z0, 'm',
                                         f'in (0, {z_ref!r}) (below the reference height)')
            self.law, self.exponent, self.roughness_length_m = 'log', None, z0
            self._floor = z0
            self._log_ref = math.log(z_ref / z0)
        if ceiling_m is not None:
            ceiling_m = _finite('wind_ceiling', ceiling_m, 'm')
            if ceiling_m <= self._floor:
                raise InvalidConfigError('wind_ceiling', ceiling_m, 'm', f'> {self._floor!r}')
        self.ceiling_m = ceiling_m

    def factor(self, altitude_m):
        """Return u(z) / u_ref at altitude_m (m): 0 at and below the ground."""
        if self.ceiling_m is not None and altitude_m > self.ceiling_m:
            altitude_m = self.ceiling_m
        if altitude_m <= self._floor:
            return 0.0
        if self.law == 'power':
            return (altitude_m / self.reference_height_m) ** self.exponent
        return math.log(altitude_m / self.roughness_length_m) / self._log_ref

    def velocity(self, altitude_m, t):
        """Return the air velocity (east, north, 0), m/s, at altitude_m (m)."""
        f = self.factor(altitude_m)
        return f * self.east_ref, f * self.north_ref, 0.0

    def mean_velocity(self, altitude_m):
        """Return the air velocity (east, north, 0), m/s, at altitude_m (m)."""
        return self.velocity(altitude_m, 0.0)

    def __repr__(self):
        """Show the law and its parameters."""
        law = (f'exponent={self.exponent!r}' if self.law == 'power'
               else f'roughness_length_m={self.roughness_length_m!r}')
        return (f'BoundaryLayerWind({self.east_ref!r}, {self.north_ref!r}, '
                f'{self.reference_height_m!r}, {law}, ceiling_m={self.ceiling_m!r})')
