"""
Wind models: constant, altitude profile, boundary layer, Dryden turbulence, discrete gust.

A wind model gives ``velocity(altitude_m, t) -> (east, north, up)``: the velocity of the air
(where it moves to), m/s, in the drop zone's ENU frame (``map``), at ``altitude_m`` above the
drop-zone ground and sim time ``t`` (s). Models add up with ``+``. Each model is data for the
flight kernel: :meth:`WindModel.terms` lists its terms (:mod:`.state`), which the kernel
evaluates inside its step and which ``velocity`` evaluates here with the same code
(:func:`.kernel.air`). See doc/physics.md, "Beyond the report: wind and atmosphere".
"""

import array
import math
import operator

import numpy as np

from . import kernel
from . import state as layout
from .errors import ConfigFileError, InvalidConfigError
from .kernel import (  # noqa: F401 (the Dryden tables, here since before the kernel)
    HIGH_ALTITUDE_FT,
    HIGH_ALTITUDE_SCALE_FT,
    LOW_ALTITUDE_TOP_FT,
    LOWEST_SCALE_ALTITUDE_FT,
    MEDIUM_ALTITUDE_BOTTOM_FT,
    TURBULENCE_LEVELS,
)
from .units import FT
from .. import user_files

MAX_HISTORY_S = 1e7
"""The longest gust history generated, s (a run past it sees NaN gusts)."""


def _finite(field, value, unit):
    """Return value as a float, or raise InvalidConfigError when it is not a finite number."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InvalidConfigError(field, value, unit, 'a finite number') from None
    if not math.isfinite(value):
        raise InvalidConfigError(field, value, unit, 'a finite number')
    return value


_WIND_FIELDS = ('windy', 'profile', 'constant', 'shear', 'shear_term', 'gust', 'gust_term',
                'dryden', 'dryden_term', 'wind_first', 'wind_count')


class WindData:
    """
    The kernel's form of the winds of one drop or many: slots, term lists, tables, histories.

    :meth:`add` writes a model into a drop's parameter row: the first term of each kind into
    its slot (:data:`.state.SLOTS`; constant terms add up in theirs), the tables into the
    values, any further term into the term list; :meth:`arrays` gives ``(kinds, starts,
    values)`` for the kernel. A gust history is stored once however many drops read it, each
    at its own time offset.
    """

    def __init__(self):
        self.kinds = []
        self.starts = []
        self._chunks = []
        self._size = 0
        self._histories = {}

    def put(self, values):
        """Append floats to the values; return where they start."""
        start = self._size
        chunk = np.asarray(values, dtype=float)
        self._chunks.append(chunk)
        self._size += chunk.size
        return start

    def history(self, model, until):
        """Return ``(start, samples)`` of ``model``'s gust history in the values, stored once."""
        key = id(model)
        if key not in self._histories:
            history = model.history(until)
            self._histories[key] = (model, self.put(history), history.size // 3)
        _, start, samples = self._histories[key]
        return start, samples

    def add(self, model, row, until=0.0, steady_only=False, offset=0.0):
        """
        Write the terms of ``model`` (``None``: still air) into the parameter row ``row``.

        :param until: the latest sim time the drop flies to, s (gust histories cover it).
        :param offset: a time offset added to the Dryden terms' own (a member's place in the
            shared history), s.
        """
        P = layout.PARAMETERS
        for name in _WIND_FIELDS:
            row[P[name]:P[name] + (3 if name == 'constant' else 5 if name == 'shear_term'
                                   else 6 if name == 'gust_term'
                                   else 8 if name == 'dryden_term' else 1)] = 0.0
        row[P['profile']] = -1.0
        extra = []
        for term in ([] if model is None else model.terms(steady_only)):
            kind, values = term[0], list(term[1])
            if kind == layout.WIND_DRYDEN:
                values[7] += offset
                values[0], values[1] = self.history(term[2], until + values[7])
            row[P['windy']] = 1.0
            if kind == layout.WIND_CONSTANT:
                row[P['constant']:P['constant'] + 3] += values
            elif kind == layout.WIND_PROFILE and row[P['profile']] < 0.0:
                row[P['profile']] = self.put(values)
            elif kind in (layout.WIND_POWER, layout.WIND_LOG) and not row[P['shear']]:
                row[P['shear']] = kind
                row[P['shear_term']:P['shear_term'] + 5] = values
            elif kind == layout.WIND_GUST and not row[P['gust']]:
                row[P['gust']] = 1.0
                row[P['gust_term']:P['gust_term'] + 6] = values
            elif kind == layout.WIND_DRYDEN and not row[P['dryden']]:
                row[P['dryden']] = 1.0
                row[P['dryden_term']:P['dryden_term'] + 8] = values
            else:
                extra.append((kind, values))
        row[P['wind_first']] = len(self.kinds)
        row[P['wind_count']] = len(extra)
        for kind, values in extra:
            self.kinds.append(kind)
            self.starts.append(self.put(values))

    def arrays(self):
        """Return ``(kinds, starts, values)``: int64, int64 and float64 arrays."""
        values = np.concatenate(self._chunks) if self._chunks else np.zeros(1)
        return (np.array(self.kinds, dtype=np.int64), np.array(self.starts, dtype=np.int64),
                values)


def hints_for(row):
    """Return the profile-row hints a drop's parameter row needs (two per table)."""
    return np.zeros(2 + 2 * int(row[layout.PARAMETERS['wind_count']]), dtype=np.int64)


class WindModel:
    """
    Base of the wind models: evaluation, composition with ``+`` and the steady flag.

    ``steady`` is True when the velocity does not depend on time; then ``mean_velocity`` is the
    velocity itself. Subclasses implement :meth:`terms`.
    """

    steady = True
    _cached = None

    def terms(self, steady_only=False):
        """
        Return the model's kernel terms: ``[(kind, [floats])]`` (a gust history's: + model).

        :param steady_only: only the time-averaged part (no gusts, no turbulence).
        """
        raise NotImplementedError

    def _data(self, t, steady_only):
        """Return this model's kernel data as ``velocity`` evaluates it, covering time ``t``."""
        cached = self._cached or {}
        entry = cached.get(steady_only)
        if entry is None or t > entry[0]:
            until = max(2.0 * t, 60.0) if math.isfinite(t) else 60.0
            if self.steady or steady_only:
                until = math.inf
            data = WindData()
            row = np.zeros(layout.PARAMETER_SIZE)
            data.add(self, row, 0.0 if until == math.inf else until, steady_only)
            entry = (until, (row, *data.arrays(), hints_for(row)))
            cached[steady_only] = entry
            self._cached = cached
        return entry[1]

    def velocity(self, altitude_m, t):
        """Return the air velocity: (east, north, up), m/s, at altitude_m (m) and time t (s)."""
        return tuple(float(v) for v in kernel.air_velocity(*self._data(t, False),
                                                           float(altitude_m), float(t)))

    def mean_velocity(self, altitude_m):
        """Return the time-averaged air velocity: (east, north, up), m/s, at altitude_m (m)."""
        return tuple(float(v) for v in kernel.air_velocity(*self._data(0.0, True),
                                                           float(altitude_m), 0.0))

    def __add__(self, other):
        """Sum two wind models."""
        if not isinstance(other, WindModel):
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

    def terms(self, steady_only=False):
        """Return one constant term (none for still air)."""
        if self._v == (0.0, 0.0, 0.0):
            return []
        return [(layout.WIND_CONSTANT, list(self._v))]

    def velocity(self, altitude_m, t):
        """Return the constant velocity: (east, north, up), m/s."""
        return self._v

    def mean_velocity(self, altitude_m):
        """Return the constant velocity: (east, north, up), m/s."""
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

        :param parts: wind models of this module.
        """
        flat = []
        for part in parts:
            if isinstance(part, CompositeWind):
                flat.extend(part.parts)
            elif isinstance(part, WindModel):
                flat.append(part)
            else:
                raise TypeError(f'not a wind model: {part!r} (accepted the models of '
                                'para2body_ros.physics.wind and their sums)')
        self.parts = tuple(flat)
        self.steady = all(getattr(p, 'steady', False) for p in self.parts)

    def terms(self, steady_only=False):
        """Return the parts' terms, in order."""
        return [term for part in self.parts for term in part.terms(steady_only)]

    def __repr__(self):
        """Show the parts."""
        return f'CompositeWind({list(self.parts)!r})'


class WindFileError(ConfigFileError):
    """A wind profile file cannot be read or parsed; the message names the file and the row."""

    def __init__(self, path, where, problem):
        """
        Describe what is wrong in a wind file, in one line.

        :param path: the file.
        :param where: the place in it ('line 4', 'row 2'), or '' for the whole file.
        :param problem: what is wrong and what is accepted, as a phrase.
        """
        self.where = where
        place = f'{path}, {where}' if where else f'{path}'
        super().__init__('wind_profile_file', path, problem, f'wind profile {place}: {problem}')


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

    def terms(self, steady_only=False):
        """Return the table as one profile term (:data:`.state.WIND_PROFILE`)."""
        return [(layout.WIND_PROFILE, [float(len(self.rows))] + self._z + self._e + self._n)]

    def __repr__(self):
        """Show the table's extent."""
        return (f'ProfileWind({len(self.rows)} rows, {self._z[0]!r} m to '
                f'{self._z[-1]!r} m)')


def read_profile_rows(path):
    """
    Read a wind profile file into (altitude_m, east_mps, north_mps) rows, sorted and checked.

    Read by :mod:`para2body_ros.user_files`: a regular file only (a FIFO, a device or a
    directory is refused unread), CSV up to :data:`MAX_PROFILE_BYTES`, YAML up to
    :data:`~para2body_ros.user_files.MAX_DOCUMENT_BYTES` and nested at most
    :data:`~para2body_ros.user_files.MAX_DEPTH` deep.

    :raises WindFileError: naming the file and the row (CSV: 'line N' of the file; YAML:
        'row N' of the list), for anything it cannot use.
    """
    suffix = str(path).rsplit('.', 1)[-1].lower() if '.' in str(path) else ''
    if suffix not in ('csv', 'yaml', 'yml'):
        raise WindFileError(path, '', 'unknown file type: accepted a .csv, .yaml or .yml file')
    try:
        if suffix == 'csv':
            records = _csv_records(path, user_files.read_text(path, MAX_PROFILE_BYTES))
        else:
            records = _yaml_records(path, user_files.load_yaml(path))
        if not records:
            raise WindFileError(path, '', 'no data rows: accepted at least one row')
        if len(records) > MAX_PROFILE_ROWS:
            raise WindFileError(path, '', f'more than {MAX_PROFILE_ROWS} rows: accepted at '
                                f'most {MAX_PROFILE_ROWS}')
        rows = []
        for where, keys, values in records:
            altitude, a, b = (user_files.number(path, where, key, value, text=True)
                              for key, value in zip(keys, values))
            if keys == _POLAR_KEYS:
                if a < 0.0:
                    raise WindFileError(path, where, f'speed_mps = {a!r} is negative: accepted '
                                        '>= 0')
                a, b = wind_from_direction(a, b)
            if rows and altitude <= rows[-1][0]:
                raise WindFileError(
                    path, where, f'altitude_m = {altitude!r} is not above the previous row '
                    f'({rows[-1][0]!r}): accepted rows sorted by strictly increasing altitude')
            rows.append((altitude, a, b))
    except user_files.UserFileError as error:
        raise WindFileError(path, error.where, error.problem) from None
    return rows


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
    shown = user_files.shown(','.join(str(n) for n in names))
    raise WindFileError(path, where, f'columns {shown}: {_ACCEPTED_HEADERS}')


def _csv_records(path, text):
    """Split CSV text into (where, keys, values) records; check the header and row lengths."""
    records = []
    header = None
    for line_number, row in user_files.csv_rows(path, text):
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
        if len(records) > MAX_PROFILE_ROWS:
            break
    if header is None:
        raise WindFileError(path, '', f'no header: {_ACCEPTED_HEADERS}')
    return records


def _yaml_records(path, document):
    """Split a YAML document into (where, keys, values) records; check the structure."""
    if isinstance(document, dict) and set(document) == {'rows'}:
        document = document['rows']
    if document is None:
        return []
    if not isinstance(document, list):
        raise WindFileError(path, '', f'{user_files.kind_of(document)}: accepted a YAML list '
                            'of rows, or a mapping {rows: [...]}')
    records = []
    for i, item in enumerate(document, start=1):
        where = f'row {i}'
        if not isinstance(item, dict):
            raise WindFileError(path, where, f'{user_files.shown(item)} is not a mapping: '
                                'accepted {altitude_m: ..., east_mps: ..., north_mps: ...} or '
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

    def terms(self, steady_only=False):
        """Return the law as one power-law or log-law term (:mod:`.state`)."""
        return [self._term(self.east_ref, self.north_ref)]

    def _term(self, east, north):
        ceiling = math.inf if self.ceiling_m is None else self.ceiling_m
        if self.law == 'power':
            return (layout.WIND_POWER, [east, north, self.reference_height_m, self.exponent,
                                        ceiling])
        return (layout.WIND_LOG, [east, north, self.roughness_length_m, self._log_ref, ceiling])

    def factor(self, altitude_m):
        """Return u(z) / u_ref at altitude_m (m): 0 at and below the ground."""
        kind, values = self._term(1.0, 0.0)
        return float(kernel.shear_factor(kind, values, 0, altitude_m))

    def __repr__(self):
        """Show the law and its parameters."""
        law = (f'exponent={self.exponent!r}' if self.law == 'power'
               else f'roughness_length_m={self.roughness_length_m!r}')
        return (f'BoundaryLayerWind({self.east_ref!r}, {self.north_ref!r}, '
                f'{self.reference_height_m!r}, {law}, ceiling_m={self.ceiling_m!r})')


KNOT = 1852.0 / 3600.0
"""Metres per second in one knot (exact)."""

W20_KNOTS = {'light': 15.0, 'moderate': 30.0, 'severe': 45.0}
"""Wind speed at 20 ft of each level, kt (MIL-F-8785C section 3.7, low-altitude model)."""

HIGH_ALTITUDE_SIGMA_FTPS = dict(zip(TURBULENCE_LEVELS[1:], kernel.HIGH_ALTITUDE_SIGMA_FTPS))
"""MIL-F-8785C Figure 7: rms intensity (ft/s) at :data:`HIGH_ALTITUDE_FT` of each level."""


def dryden_parameters(altitude_m, w20_mps, level='moderate'):
    """
    Return the Dryden (L_u, L_v, L_w) in m and (sigma_u, sigma_v, sigma_w) in m/s.

    MIL-F-8785C section 3.7 (MIL-HDBK-1797 writes the same spectra with 2 L_v and 2 L_w, and
    halves its L_v and L_w to match): below 1000 ft, with h
    in ft, L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2, sigma_w = 0.1 W20 and sigma_u =
    sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4; above 2000 ft, L = 1750 ft and sigma_u =
    sigma_v = sigma_w from Figure 7 at the level's probability of exceedance; linear in h
    between 1000 ft and 2000 ft. Heights below 10 ft use the values at 10 ft. The intensities
    are the kernel's (:func:`.kernel.dryden_sigmas`).

    :param altitude_m: height above the ground, m.
    :param w20_mps: mean wind speed at 20 ft (6.1 m), m/s.
    :param level: 'light', 'moderate' or 'severe' (selects the high-altitude intensity).
    """
    sigma_uv, sigma_w = kernel.dryden_sigmas(altitude_m, w20_mps,
                                             TURBULENCE_LEVELS.index(level))
    h = altitude_m / FT
    if not h > LOWEST_SCALE_ALTITUDE_FT:
        h = LOWEST_SCALE_ALTITUDE_FT
    L_uv_low = min(h, LOW_ALTITUDE_TOP_FT) / (0.177 + 0.000823 * min(
        h, LOW_ALTITUDE_TOP_FT)) ** 1.2 * FT
    L_w_low = min(h, LOW_ALTITUDE_TOP_FT) * FT
    L_high = HIGH_ALTITUDE_SCALE_FT * FT
    if h <= LOW_ALTITUDE_TOP_FT:
        L_uv, L_w = L_uv_low, L_w_low
    elif h >= MEDIUM_ALTITUDE_BOTTOM_FT:
        L_uv = L_w = L_high
    else:
        f = (h - LOW_ALTITUDE_TOP_FT) / (MEDIUM_ALTITUDE_BOTTOM_FT - LOW_ALTITUDE_TOP_FT)
        L_uv, L_w = L_uv_low + f * (L_high - L_uv_low), L_w_low + f * (L_high - L_w_low)
    return L_uv, L_uv, L_w, float(sigma_uv), float(sigma_uv), float(sigma_w)


def dryden_autocorrelation(kind, lag_s, time_scale_s):
    """
    Return the Dryden autocorrelation of a unit-variance gust component at a time lag.

    'longitudinal' (u): exp(-|tau|/T); 'lateral' or 'vertical' (v, w): (1 - |tau|/(2T))
    exp(-|tau|/T), with T = L / V.
    """
    x = abs(lag_s) / time_scale_s
    if kind == 'longitudinal':
        return math.exp(-x)
    return (1.0 - 0.5 * x) * math.exp(-x)


def dryden_psd(kind, omega, time_scale_s):
    """
    Return the one-sided Dryden power spectral density of a unit-variance gust component.

    MIL-F-8785C, in temporal frequency omega (rad/s) with T = L / V: longitudinal
    (2T/pi) / (1 + (T omega)^2); lateral and vertical (T/pi) (1 + 3 (T omega)^2) / (1 + (T
    omega)^2)^2. Each integrates to 1 over omega in [0, inf).
    """
    x2 = (time_scale_s * omega) ** 2
    if kind == 'longitudinal':
        return 2.0 * time_scale_s / math.pi / (1.0 + x2)
    return time_scale_s / math.pi * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2


_NAN3 = (math.nan, math.nan, math.nan)


class _FirstOrder:
    """Exact discretisation of the unit-variance Dryden longitudinal filter 1 / (1 + T s)."""

    def __init__(self, T, dt):
        self.phi = math.exp(-dt / T)
        self.gain = math.sqrt(1.0 - self.phi**2)
        self.noise_dims = 1

    def initial(self, z):
        """Draw the state from the stationary distribution (unit variance)."""
        return [z[0]]

    def run(self, state, z, out):
        """Advance the state through the noise rows z, appending the outputs to out."""
        phi, gain = self.phi, self.gain
        x = state[0]
        for (z0,) in z:
            x = phi * x + gain * z0
            out.append(x)
        state[0] = x


class _SecondOrder:
    """
    Exact discretisation of the unit-variance Dryden lateral/vertical filter.

    (1 + sqrt(3) T s) / (1 + T s)^2 as two first-order lags in series, x1 = n / (1 + T s),
    x2 = x1 / (1 + T s), output y = sqrt(3) x1 + (1 - sqrt(3)) x2, driven by white noise of
    intensity T (unit output variance). Stationary covariance P = [[1/2, 1/4], [1/4, 1/4]];
    transition e^(A dt) = e^(-dt/T) [[1, 0], [dt/T, 1]]; step noise covariance P - Phi P Phi^T.
    """

    def __init__(self, T, dt):
        phi = math.exp(-dt / T)
        r = dt / T
        self.phi, self.phi_r = phi, phi * r
        # Phi P Phi^T with Phi = phi [[1, 0], [r, 1]], P = [[1/2, 1/4], [1/4, 1/4]].
        q11 = 0.5 - phi**2 * 0.5
        q21 = 0.25 - phi**2 * (0.5 * r + 0.25)
        q22 = 0.25 - phi**2 * (0.5 * r * r + 0.5 * r + 0.25)
        self.l11 = math.sqrt(q11)
        self.l21 = q21 / self.l11
        self.l22 = math.sqrt(max(q22 - self.l21**2, 0.0))
        self.noise_dims = 2

    def initial(self, z):
        """Draw the state from the stationary distribution P (Cholesky factor of P)."""
        a = math.sqrt(0.5)
        x1 = a * z[0]
        x2 = 0.5 * x1 + math.sqrt(0.125) * z[1]  # Cholesky of P: var 1/8 + 1/8, cov 1/4
        return [x1, x2]

    def run(self, state, z, out):
        """Advance the state through the noise rows z, appending the outputs to out."""
        phi, phi_r, l11, l21, l22 = self.phi, self.phi_r, self.l11, self.l21, self.l22
        c1, c2 = math.sqrt(3.0), 1.0 - math.sqrt(3.0)
        x1, x2 = state
        for z1, z2 in z:
            x1, x2 = phi * x1 + l11 * z1, phi_r * x1 + phi * x2 + l21 * z1 + l22 * z2
            out.append(c1 * x1 + c2 * x2)
        state[0], state[1] = x1, x2

    @staticmethod
    def output(state):
        """Return the filter output of a state."""
        return math.sqrt(3.0) * state[0] + (1.0 - math.sqrt(3.0)) * state[1]

class DrydenTurbulence(WindModel):
    """
    Dryden turbulence (MIL-F-8785C / MIL-HDBK-1797), seeded and independent of the step size.

    Three unit-variance gust histories (longitudinal u, lateral v, vertical w) are generated on
    a fixed time grid of ``sample_period_s`` with numpy's ``default_rng(seed)``, by the exact
    discretisation of the Dryden shaping filters (first order for u, second order for v and w),
    with time scales T = L / V taken at ``reference_altitude_m`` and the reference speed V; they
    are generated lazily in blocks as t grows and interpolated linearly in time, so one seed
    gives the same gusts whatever the step that queries them. At a query the unit histories are
    scaled by the intensities sigma_u, sigma_v, sigma_w of MIL-F-8785C at the query altitude;
    u is along ``axis_yaw_rad`` (ENU yaw: the standard aligns u with the mean wind), v 90 deg to
    its left, w up. Its mean is zero.
    """

    steady = False

    def __init__(self, level='moderate', seed=0, *, w20_mps=None, axis_yaw_rad=0.0,
                 reference_speed_mps=7.0, reference_altitude_m=150.0, sample_period_s=0.02,
                 block_size=2048):
        """
        Set up a turbulence field; no gust is drawn before the first query.

        :param level: 'light', 'moderate' or 'severe' (W20 = 15, 30, 45 kt and the
            high-altitude intensities at exceedance 1e-2, 1e-3, 1e-5).
        :param seed: the seed (a non-negative integer) of the gust history.
        :param w20_mps: wind speed at 20 ft, m/s, to use instead of the level's.
        :param axis_yaw_rad: ENU yaw of the longitudinal axis u (0: east), rad.
        :param reference_speed_mps: speed V through the frozen turbulence field, m/s (7: about
            the report's descent speed V_e = 22.8 fps), for the time scales T = L / V.
        :param reference_altitude_m: height at which L is taken for the time scales, m.
        :param sample_period_s: the generation grid's step, s (independent of the sim's dt).
        :param block_size: grid samples generated at a time.
        """
        if level not in W20_KNOTS:
            accepted = ', '.join(repr(v) for v in TURBULENCE_LEVELS[1:])
            raise InvalidConfigError('turbulence', level, '', f'one of {accepted}')
        try:
            whole = operator.index(seed)  # int and numpy integers, not 1.5 or '3'
        except TypeError:
            whole = -1
        if isinstance(seed, bool) or whole < 0:
            raise InvalidConfigError('turbulence_seed', seed, '', 'an integer >= 0')
        self.level = level
        self.seed = whole
        self.w20_mps = (W20_KNOTS[level] * KNOT if w20_mps is None
                        else _finite('w20', w20_mps, 'm/s'))
        if self.w20_mps < 0.0:
            raise InvalidConfigError('w20', self.w20_mps, 'm/s', '>= 0')
        self.axis_yaw_rad = _finite('axis_yaw', axis_yaw_rad, 'rad')
        self._cos, self._sin = math.cos(self.axis_yaw_rad), math.sin(self.axis_yaw_rad)
        self.reference_speed_mps = _finite('reference_speed', reference_speed_mps, 'm/s')
        if self.reference_speed_mps <= 0.0:
            raise InvalidConfigError('reference_speed', self.reference_speed_mps, 'm/s', '> 0')
        self.reference_altitude_m = _finite('reference_altitude', reference_altitude_m, 'm')
        self.sample_period_s = _finite('sample_period', sample_period_s, 's')
        if not 0.0 < self.sample_period_s <= 1.0:
            raise InvalidConfigError('sample_period', self.sample_period_s, 's', 'in (0, 1]')
        if isinstance(block_size, bool) or not isinstance(block_size, int) or block_size < 1:
            raise InvalidConfigError('block_size', block_size, '', 'an integer >= 1')
        self.block_size = block_size
        L_u, L_v, L_w = dryden_parameters(self.reference_altitude_m, self.w20_mps, level)[:3]
        V = self.reference_speed_mps
        self.time_scales_s = (L_u / V, L_v / V, L_w / V)
        dt = self.sample_period_s
        self._filters = (_FirstOrder(L_u / V, dt), _SecondOrder(L_v / V, dt),
                         _SecondOrder(L_w / V, dt))
        self._rng = None
        self._states = None
        self._series = (array.array('d'), array.array('d'), array.array('d'))  # 24 B/sample
        self._history = np.empty(0)  # the series interleaved (u, v, w) as the kernel reads it
        self._inv_dt = 1.0 / dt

    def _extend(self, count):
        """Generate grid samples until there are at least count of them."""
        if self._rng is None:
            self._rng = np.random.default_rng(np.random.SeedSequence(self.seed))
            dims = [f.noise_dims for f in self._filters]
            z0 = self._rng.standard_normal(sum(dims)).tolist()
            self._states = []
            start = 0
            for f, series in zip(self._filters, self._series):
                state = f.initial(z0[start:start + f.noise_dims])
                start += f.noise_dims
                self._states.append(state)
                series.append(state[0] if f.noise_dims == 1 else _SecondOrder.output(state))
        while len(self._series[0]) < count:
            z = self._rng.standard_normal((self.block_size, 5)).tolist()
            columns = ([row[0:1] for row in z], [row[1:3] for row in z], [row[3:5] for row in z])
            for f, state, rows, series in zip(self._filters, self._states, columns,
                                              self._series):
                f.run(state, rows, series)

    def grid(self, count):
        """Return the first count grid samples of (u, v, w), unit variance, as numpy arrays."""
        self._extend(count)
        return tuple(np.asarray(s[:count]) for s in self._series)

    def history(self, until):
        """
        Return the gust history interleaved (u0, v0, w0, u1, ...), covering times up to ``until``.

        Generated as far as needed (the same samples whenever they are generated).
        """
        count = int(min(max(until, 0.0), MAX_HISTORY_S) * self._inv_dt) + 3
        if self._history.size < 3 * count:
            self._extend(count)
            n = len(self._series[0])
            history = np.empty(3 * n)
            for i, series in enumerate(self._series):
                history[i::3] = np.frombuffer(series, dtype=float)
            self._history = history
        return self._history

    def terms(self, steady_only=False):
        """Return the gusts as one Dryden term (none when only the steady part is asked for)."""
        if steady_only:
            return []
        return [(layout.WIND_DRYDEN, [0.0, 0.0, self._inv_dt, self.w20_mps,
                                      float(TURBULENCE_LEVELS.index(self.level)), self._cos,
                                      self._sin, 0.0], self)]

    def unit_gusts(self, t):
        """Return the unit-variance gust components (u, v, w) at time t (s), interpolated."""
        row, _, _, values, _ = self._data(t, False)
        return tuple(float(v) for v in kernel.dryden_unit(
            row, layout.PARAMETERS['dryden_term'], values, t))

    def __repr__(self):
        """Show the level and the seed."""
        return (f'DrydenTurbulence({self.level!r}, seed={self.seed!r}, '
                f'w20_mps={self.w20_mps!r})')


def make_turbulence(level, seed=0, **options):
    """Return DrydenTurbulence(level, seed, **options), or CALM for level 'none'."""
    if level == 'none':
        return CALM
    return DrydenTurbulence(level, seed, **options)


GUST_SHAPES = ('ramp', 'pulse')
"""Discrete gust shapes: the MIL-F-8785C ramp to a held value, and the full 1-cosine pulse."""


class DiscreteGust(WindModel):
    """
    A discrete 1-cosine gust, the same at every altitude, starting at a chosen time.

    'ramp' (the discrete gust of MIL-F-8785C section 3.7 and MIL-HDBK-1797): v = (v_m/2) (1 -
    cos(pi tau / t_m)) for 0 <= tau <= t_m, then v_m held, with tau = t - start_s and t_m =
    d_m / V the time to build up over the gust length d_m. 'pulse' (the 1-cosine of FAR/CS
    25.341): v = (v_m/2) (1 - cos(pi tau / t_m)) for 0 <= tau <= 2 t_m, zero after: it peaks
    at t_m (the gust gradient H / V) and dies out. Before start_s the gust is zero.
    """

    steady = False

    def __init__(self, east, north, up=0.0, *, start_s, rise_s, shape='ramp'):
        """
        Define the gust.

        :param east: east component of the peak gust velocity v_m, m/s.
        :param north: north component of v_m, m/s.
        :param up: vertical component of v_m, m/s.
        :param start_s: sim time at which the gust starts, s.
        :param rise_s: time from start to peak t_m, s (> 0).
        :param shape: 'ramp' (rise, then hold) or 'pulse' (rise and fall back to zero).
        """
        self.peak = (_finite('gust_east', east, 'm/s'), _finite('gust_north', north, 'm/s'),
                     _finite('gust_up', up, 'm/s'))
        self.start_s = _finite('gust_start', start_s, 's')
        self.rise_s = _finite('gust_rise', rise_s, 's')
        if self.rise_s <= 0.0:
            raise InvalidConfigError('gust_rise', self.rise_s, 's', '> 0')
        if shape not in GUST_SHAPES:
            raise InvalidConfigError('gust_shape', shape, '', "one of 'ramp', 'pulse'")
        self.shape = shape
        self.end_s = self.start_s + (2.0 * self.rise_s if shape == 'pulse' else math.inf)

    def terms(self, steady_only=False):
        """Return the gust as one gust term (none when only the steady part is asked for)."""
        if steady_only:
            return []
        return [(layout.WIND_GUST, [*self.peak, self.start_s, self.rise_s,
                                    float(self.shape == 'pulse')])]

    def factor(self, t):
        """Return v / v_m at time t (s): 0 before the start, 1 at the peak."""
        return float(kernel.gust_factor(self.terms()[0][1], 0, t))

    def __repr__(self):
        """Show the gust."""
        e, n, u = self.peak
        return (f'DiscreteGust({e!r}, {n!r}, {u!r}, start_s={self.start_s!r}, '
                f'rise_s={self.rise_s!r}, shape={self.shape!r})')


W20_HEIGHT_M = 20.0 * FT
"""The height of the Dryden model's reference wind W20, m (20 ft)."""


def build_wind(east=0.0, north=0.0, *, reference_height_m=10.0, shear_exponent=0.0,
               profile_file='', turbulence='none', turbulence_seed=0, **turbulence_options):
    """
    Compose the wind that a set of simple settings describes (the node's wind parameters).

    The mean wind is (east, north) at every height when shear_exponent is 0, else the power
    law from (east, north) at reference_height_m; a profile file, when given, is added to it
    (leave east and north 0 to fly the profile alone). Turbulence of the given level, when not
    'none', is added with its longitudinal axis along the mean wind at 20 ft (east when that is
    calm) unless turbulence_options say otherwise.

    :returns: a wind model (CALM when every part is zero).
    :raises InvalidConfigError: for a bad value, WindFileError for a bad profile file.
    """
    east = _finite('wind_east', east, 'm/s')
    north = _finite('wind_north', north, 'm/s')
    shear_exponent = _finite('wind_shear_exponent', shear_exponent, '')
    parts = []
    if shear_exponent != 0.0:
        parts.append(BoundaryLayerWind(east, north, reference_height_m, exponent=shear_exponent))
    elif east != 0.0 or north != 0.0:
        parts.append(ConstantWind(east, north))
    if profile_file:
        parts.append(ProfileWind.from_file(profile_file))
    if turbulence not in TURBULENCE_LEVELS:
        accepted = ', '.join(repr(v) for v in TURBULENCE_LEVELS)
        raise InvalidConfigError('turbulence', turbulence, '', f'one of {accepted}')
    if turbulence != 'none':
        mean = CompositeWind(parts).mean_velocity(W20_HEIGHT_M) if parts else (0.0, 0.0, 0.0)
        if mean[0] != 0.0 or mean[1] != 0.0:
            turbulence_options.setdefault('axis_yaw_rad', math.atan2(mean[1], mean[0]))
        parts.append(DrydenTurbulence(turbulence, turbulence_seed, **turbulence_options))
    if not parts:
        return CALM
    if len(parts) == 1:
        return parts[0]
    return CompositeWind(parts)
