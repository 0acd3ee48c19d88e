"""
Wind profile files: CSV and YAML soundings read through :mod:`para2body_ros.user_files`.

Rows of ``altitude_m,east_mps,north_mps`` or ``altitude_m,speed_mps,from_deg`` (meteorological
direction), checked and sorted; every refusal names the file, the line or row and what is
accepted (:class:`WindFileError`).
"""

import math

from ..errors import ConfigFileError
from ... import user_files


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
MAX_PROFILE_WIND_MPS = 100.0
"""The largest wind speed and |east| or |north| component of a row, m/s (the nominal wind's
bound, ``scenario.MAX_WIND_MPS``; a jet stream's core is about 100 m/s)."""
MAX_PROFILE_ALTITUDE_M = 1.0e5
"""The largest |altitude_m| of a row, m (the highest release altitude)."""


def wind_from_direction(speed_mps, from_deg):
    """
    Return (east, north), m/s, of a wind given as soundings print it.

    :param speed_mps: wind speed, m/s (>= 0).
    :param from_deg: meteorological direction: degrees the wind blows FROM, clockwise from
        north (270: a west wind, blowing toward the east).
    """
    toward = math.radians(from_deg)
    return -speed_mps * math.sin(toward), -speed_mps * math.cos(toward)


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
            if not abs(altitude) <= MAX_PROFILE_ALTITUDE_M:
                raise WindFileError(path, where, f'altitude_m = {altitude!r} is out of range: '
                                    f'accepted [-{MAX_PROFILE_ALTITUDE_M:g}, '
                                    f'{MAX_PROFILE_ALTITUDE_M:g}] m')
            if keys == _POLAR_KEYS:
                if not 0.0 <= a <= MAX_PROFILE_WIND_MPS:
                    raise WindFileError(path, where, f'speed_mps = {a!r} is out of range: '
                                        f'accepted [0, {MAX_PROFILE_WIND_MPS:g}] m/s')
                a, b = wind_from_direction(a, b)
            else:
                for key, value in (('east_mps', a), ('north_mps', b)):
                    if not abs(value) <= MAX_PROFILE_WIND_MPS:
                        raise WindFileError(path, where, f'{key} = {value!r} is out of range: '
                                            f'accepted [-{MAX_PROFILE_WIND_MPS:g}, '
                                            f'{MAX_PROFILE_WIND_MPS:g}] m/s')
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
