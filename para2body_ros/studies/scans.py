"""
Parameter scans without ROS: ``NAME=SPEC`` parsing, params files, grids and their reports.

Used by ``sweep --scan``, ``figures`` and ``optimize``. Names, units, ranges and params files:
doc/studies.md, "Parameter scans and the batch engine".
"""

import dataclasses
from dataclasses import dataclass
import itertools
import math
import os
import tempfile

from .. import cli, user_files
from ..errors import Para2BodyError
from ..physics import AirdropConfig, batch, FIELDS, InvalidConfigError, reefing, table1
from ..physics.config import FieldSpec
from ..physics.scenario import DEFAULT as DEFAULT_SCENARIO
from ..physics.scenario import MAX_TURBULENCE_SEED, QUANTITIES
from ..physics.units import FT, LBF

MAX_GRID = 1_000_000
"""The largest grid a scan may build."""

MAX_SEED = MAX_TURBULENCE_SEED
"""The largest turbulence seed a scan accepts."""


def _flight_field(name):
    q = QUANTITIES[name]
    return FieldSpec(name, q.unit, name, q.description, q.low, q.high, q.low_closed,
                     q.high_closed)


FLIGHT_FIELDS = {name: _flight_field(name) for name in (
    'wind_east', 'wind_north', 'heading', 'wind_reference_height', 'wind_shear_exponent',
    'turbulence_seed')}
"""Fields of the flight, not of :class:`~.physics.config.AirdropConfig`: the wind and the
heading, flown by the spatial core (``sweep --to-ground``). SI, no report symbols; units,
ranges and defaults those of the scene (:data:`~.physics.scenario.QUANTITIES`)."""


def flight_of(scene):
    """Return the flight fields (:data:`FLIGHT_FIELDS` keys) of a :class:`~.physics.Scenario`."""
    wind = scene.wind
    return {'wind_east': wind.east, 'wind_north': wind.north, 'heading': scene.heading,
            'wind_reference_height': wind.reference_height,
            'wind_shear_exponent': wind.shear_exponent, 'turbulence_seed': wind.turbulence_seed}


FLIGHT_DEFAULTS = flight_of(DEFAULT_SCENARIO)
"""The flight fields' values when not scanned: the default scene's (still air, heading east)."""

_INTEGER_FIELDS = {'turbulence_seed'}

_BY_SYMBOL = {spec.symbol: spec for spec in FIELDS.values()}
_FIELD_NAMES = {f.name for f in dataclasses.fields(AirdropConfig)}


class ScanError(Para2BodyError, ValueError):
    """A scan, a params file or a grid point is not acceptable; the message is one line."""


@dataclass(frozen=True)
class Scan:
    """
    One scanned field.

    :ivar label: the name as the user wrote it (a report symbol or an SI name).
    :ivar field: the :class:`~.physics.config.FieldSpec` scanned.
    :ivar imperial: whether the values are in the report's imperial units.
    :ivar values: the values in the user's units.
    """

    label: str
    field: object
    imperial: bool
    values: tuple

    @property
    def unit(self):
        """Return the unit of :attr:`values`."""
        return self.field.imperial_unit if self.imperial else self.field.unit

    @property
    def factor(self):
        """Multiply a value by this to get SI."""
        return self.field.imperial if self.imperial else 1.0

    def si(self, value):
        """Return ``value`` (user units) in SI."""
        return value * self.factor

    def accepted(self):
        """Return the field's accepted range in the user's units."""
        spec = self.field
        lo = '[' if spec.low_closed else '('
        hi = ']' if spec.high_closed else ')'
        return (f'{lo}{spec.low / self.factor:g}, {spec.high / self.factor:g}{hi} '
                f'{self.unit}').rstrip()


def resolve(name):
    """
    Return ``(FieldSpec, imperial)`` for a report symbol or an SI field name.

    :raises ScanError: for an unknown name, listing the accepted ones.
    """
    if name in _BY_SYMBOL:
        return _BY_SYMBOL[name], True
    if name in FIELDS:
        return FIELDS[name], False
    if name in FLIGHT_FIELDS:
        return FLIGHT_FIELDS[name], False
    if name == 'L':
        raise ScanError("unknown field 'L': L = l / S_De is a result, not an input; scan l "
                        '(ft) or line_length (m)')
    symbols = ', '.join(spec.symbol for spec in FIELDS.values())
    raise ScanError(f'unknown field {cli.shown(name)}: accepted report symbols ({symbols}; '
                    f'imperial units), SI names ({", ".join(FIELDS)}) or flight fields '
                    f'({", ".join(FLIGHT_FIELDS)}; SI, with --to-ground)')


def _number(text, what):
    try:
        return cli.number(text, what)
    except ValueError as error:
        raise ScanError(str(error)) from None


def parse_values(text):
    """
    Parse ``start:stop:step``, ``a,b,c`` or ``a`` into a tuple of floats.

    :raises ScanError: for a step <= 0, ``stop < start``, more than :data:`MAX_GRID` values or a
        non-number.
    """
    text = text.strip()
    if ':' in text:
        parts = text.split(':')
        if len(parts) != 3:
            raise ScanError(f'range {cli.shown(text)} is not start:stop:step')
        start, stop, step = (_number(p, w) for p, w in zip(parts, ('start', 'stop', 'step')))
        try:
            return tuple(cli.inclusive_range(start, stop, step, MAX_GRID))
        except ValueError as error:
            raise ScanError(f'range {cli.shown(text)}: {error}') from None
    if not text:
        raise ScanError('no values: accepted start:stop:step, a,b,c or one value')
    return tuple(_number(p, 'value') for p in text.split(','))


def parse_scan(text):
    """
    Parse one ``NAME=SPEC`` into a :class:`Scan`.

    ``NAME`` is a report symbol (values in the report's imperial units) or an SI field name
    (values in SI); ``SPEC`` is ``start:stop:step``, ``a,b,c`` or one value.

    :raises ScanError: naming the bad part and what is accepted.
    """
    name, sep, spec = text.partition('=')
    if not sep or not name.strip():
        raise ScanError(f'{cli.shown(text)} is not NAME=SPEC (e.g. l=20:220:5 or t_f=3,5,7)')
    name = name.strip()
    field, imperial = resolve(name)
    try:
        values = parse_values(spec)
    except ScanError as error:
        raise ScanError(f'{name}: {error}') from None
    scan = Scan(name, field, imperial, values)
    for value in values:
        if name in _INTEGER_FIELDS:
            accepted = f'accepted the integers {field.low:.0f} to {field.high:.0f}'
            if not float(value).is_integer():
                raise ScanError(f'{name} = {value:g} is not an integer: {accepted}')
            if not field.contains(value):
                raise ScanError(f'{name} = {value:.0f} is out of range: {accepted}')
        if not field.contains(scan.si(value)):
            shown = f'{value:g} {scan.unit}'.rstrip()
            raise ScanError(f'{name} = {shown} is out of range: accepted {scan.accepted()}')
    return scan


def is_flight(scan):
    """Return whether ``scan`` sets a flight field (:data:`FLIGHT_FIELDS`), not a config one."""
    return scan.field.name in FLIGHT_FIELDS


def _read_yaml(path):
    """
    Return the YAML document of ``path``, or raise :class:`ScanError` in one line.

    Read by :func:`para2body_ros.user_files.load_yaml`: a regular file, at most
    :data:`~para2body_ros.user_files.MAX_DOCUMENT_BYTES`, nested at most
    :data:`~para2body_ros.user_files.MAX_DEPTH` deep, text keys only.
    """
    try:
        return user_files.load_yaml(path)
    except user_files.UserFileError as error:
        where = f', {error.where}' if error.where else ''
        raise ScanError(f'{str(path)!r}{where}: {error.problem}') from None


def _is_ros(data):
    return any(isinstance(v, dict) and 'ros__parameters' in v for v in data.values())


def _check_ros_values(name, node, values, prefix=''):
    """Refuse what is no ROS parameter value (before rclpy turns every value into text)."""
    if not isinstance(values, dict):
        raise ScanError(f'{name}: ros__parameters of {cli.shown(node)} is not a mapping')
    for key, value in values.items():
        label = f'{prefix}{key}'
        if isinstance(value, dict):
            _check_ros_values(name, node, value, f'{label}.')
        elif isinstance(value, list) and any(isinstance(v, (list, dict)) for v in value):
            raise ScanError(f'{name}: {cli.shown(label)} is a nested list: accepted a number, '
                            'a string, a bool or a list of one of them')


def _ros_parameters(path, data):
    """
    Return ``{name: value}`` of a ROS 2 params file, as ``sim_node`` in any namespace reads it.

    rclpy's own reader: ``/**`` first, then every node's entries over it (a file is taken as the
    parameters of one ``sim_node``; ``target_nodes`` would match node names only exactly, and
    without ``use_wildcard`` it drops ``/**``), nested names joined with dots. Two node entries
    that set one parameter to different values are refused.
    """
    name = repr(str(path))
    seen = {}
    for key, node in data.items():
        if isinstance(node, dict) and 'ros__parameters' in node:
            _check_ros_values(name, key, node['ros__parameters'])
            if key == '/**':
                continue
            # rclpy applies the node entries in no defined order: a conflict would be a coin toss.
            for param, value in node['ros__parameters'].items():
                other = seen.setdefault(param, (key, value))
                if other[1] != value:
                    raise ScanError(f'{name}: nodes {cli.shown(other[0])} and {cli.shown(key)} '
                                    f'both set {cli.shown(param)}, to different values: accepted '
                                    'one value per parameter (or put it under /**)')
    try:
        from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python
    except ImportError as error:
        raise ScanError(f'{name} is a ROS params file, which needs rclpy: {error}') from None
    try:
        # rclpy opens the file by name: hand it a copy of the text read here (a regular file,
        # within the limits), never the path, which may have become a FIFO since.
        with tempfile.TemporaryDirectory(prefix='para2body_params_') as folder:
            copy = os.path.join(folder, 'params.yaml')
            with open(copy, 'w', encoding='utf-8') as stream:
                stream.write(user_files.read_text(path, user_files.MAX_DOCUMENT_BYTES))
            messages = parameter_dict_from_yaml_file(copy, use_wildcard=True)
        values = {key: parameter_value_to_python(msg.value) for key, msg in messages.items()}
    except user_files.UserFileError as error:
        raise ScanError(f'{name}: {error.problem}') from None
    except Exception as error:  # noqa: BLE001 - rclpy's reader on a hostile value's text
        # rclpy parses each value's text again with PyYAML and catches only its ParserError: a
        # text value holding a control character, an undefined alias or a bad tag raises
        # another YAMLError (or what a tag's constructor meets: '!!timestamp x' an
        # AttributeError); an integer array beyond int64 raises OverflowError.
        first = (str(error).strip().splitlines() or [type(error).__name__])[0]
        raise ScanError(f'{name} is not a ROS params file: {first}') from None
    # rclpy rebuilds each value from its text, so a double such as 0.00001 (text '1e-05', which
    # YAML 1.1 reads as a string) comes back a string: take the file's own double then.
    raw = {}
    for key in sorted(data, key=lambda k: k != '/**'):
        node = data[key]
        if isinstance(node, dict) and isinstance(node.get('ros__parameters'), dict):
            raw.update(node['ros__parameters'])
    for key, value in values.items():
        if isinstance(value, str) and isinstance(raw.get(key), float):
            values[key] = raw[key]
    return values


def _field_value(name, key, value):
    """Return a numeric field's value from a params file, or raise a one-line ScanError."""
    spec = FIELDS.get(key)
    if spec is None:  # momentum_form: AirdropConfig names the accepted values
        return value
    shown = f'{key} = {cli.shown(value) if isinstance(value, str) else cli.brief(repr(value))}'
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            number = None
        if number is not None:
            mantissa, e, exponent = value.strip().lower().partition('e')
            better = f'{mantissa}.0e{exponent}' if e and '.' not in mantissa else f'{number!r}'
            raise ScanError(f'{name}: {shown} is a string (YAML reads it as text): write '
                            f'{better}; accepted {spec.accepted()}')
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScanError(f'{name}: {shown} has the wrong type: expected a number, accepted '
                        f'{spec.accepted()}')
    try:
        float(value)
    except OverflowError:
        raise ScanError(f'{name}: {key} = {cli.brief(value)} is out of range: accepted '
                        f'{spec.accepted()}') from None
    return value


def _array(name, key, value):
    """Return a reefing-stage array of a params file as a list, or raise a one-line ScanError."""
    if not isinstance(value, (list, tuple)) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        shown = cli.shown(value) if isinstance(value, str) else cli.brief(repr(value))
        raise ScanError(f'{name}: {key} = {shown} is not accepted: accepted a list of numbers, '
                        'one per reefing stage')
    return list(value)


def load_params(path):
    """
    Read a params file: ROS 2 params of ``sim_node``, or a plain YAML mapping of SI fields.

    A ROS file is read with rclpy (imported only then); node settings in it (rates, altitude)
    are ignored. ``equilibrium_speed: 0`` means the model's V_e, as for the node. The reefing
    stages are the node's ``reefing_stage_*`` arrays (:func:`.reefing.from_arrays`); a plain
    YAML may give them so too, or as ``reefing_stages``, a list of mappings of
    :class:`~..physics.reefing.ReefingStage` fields (``ratio``, ``fill_time``,
    ``fill_constant``, ``growth``, ``cut_delay``).

    :returns: ``(case, overrides)``: the Table I case to start from (``None``: none given) and
        ``{field: SI value}``.
    :raises ScanError: one line, for a file that cannot be read or parsed, a bad structure, a
        value of the wrong type or an unknown key (plain YAML).
    """
    name = repr(str(path))
    data = _read_yaml(path)
    if not isinstance(data, dict):
        raise ScanError(f'{name} holds no mapping of parameters')
    ros = _is_ros(data)
    values = _ros_parameters(path, data) if ros else dict(data)
    case = values.pop('case', None)
    if case is not None and (isinstance(case, bool) or not isinstance(case, int)):
        shown = cli.shown(case) if isinstance(case, str) else cli.brief(repr(case))
        raise ScanError(f'{name}: case = {shown} has the wrong type: expected an integer, '
                        'accepted 1 to 58')
    if case is not None and case not in table1.CASES:
        raise ScanError(f'{name}: case = {cli.brief(case)} is out of range: accepted 1 to 58')
    overrides = {}
    arrays = {}
    for key, value in values.items():
        if key in reefing.ARRAY_NAMES:
            arrays[key] = value
        elif key == 'reefing_stages':
            if ros:
                raise ScanError(f'{name}: reefing_stages is no sim_node parameter: accepted the '
                                f'arrays {", ".join(reefing.ARRAY_NAMES)}')
            overrides[key] = value
        elif key in _FIELD_NAMES:
            value = _field_value(name, key, value)
            if key == 'equilibrium_speed' and value == 0:
                value = None
            overrides[key] = value
        elif not ros:
            raise ScanError(f'{name}: unknown key {cli.shown(key)}: accepted case, the SI '
                            f'fields {", ".join(sorted(_FIELD_NAMES))} and the arrays '
                            f'{", ".join(reefing.ARRAY_NAMES)}')
    if arrays:
        if 'reefing_stages' in overrides:
            raise ScanError(f'{name}: reefing_stages and the {", ".join(sorted(arrays))} '
                            'arrays exclude each other: give the stages one way')
        try:
            overrides['reefing_stages'] = reefing.from_named_arrays(
                {key: _array(name, key, value) for key, value in arrays.items()})
        except InvalidConfigError as error:
            raise ScanError(f'{name}: {error}') from None
    if case is None and not overrides:
        raise ScanError(f'{name} sets neither case nor any field')
    return case, overrides


def base_from_params(path):
    """
    Return ``(case, config)`` built from a params file.

    Fields not given come from the file's ``case``, or from case 1 when it names none.
    """
    case, overrides = load_params(path)
    start = table1.case(case if case is not None else 1)
    try:
        return case, dataclasses.replace(start, **overrides)
    except (InvalidConfigError, TypeError) as error:
        raise ScanError(f'{str(path)!r}: {error}') from None


@dataclass(frozen=True)
class Point:
    """
    One configuration of a grid: its base case (or ``None``), scan values and config.

    ``flight`` holds the scanned flight fields (:data:`FLIGHT_FIELDS`, SI), the others at
    :data:`FLIGHT_DEFAULTS`.
    """

    case: object
    values: tuple
    config: AirdropConfig
    flight: dict = dataclasses.field(default_factory=dict)


def grid(bases, scans):
    """
    Return the :class:`Point` list of every base crossed with every scan (last scan fastest).

    :param bases: ``[(case or None, AirdropConfig)]``.
    :param scans: :class:`Scan` list (may be empty).
    :raises ScanError: for a grid larger than :data:`MAX_GRID`, or a point the core refuses
        (naming the point and the core's reason).
    """
    size = len(bases) * math.prod(len(s.values) for s in scans)
    if size > MAX_GRID:
        raise ScanError(f'the grid has {cli.format_count(size)} configurations: accepted at most '
                        f'{cli.format_count(MAX_GRID)}')
    points = []
    for case, base in bases:
        for values in itertools.product(*(s.values for s in scans)):
            changes = {s.field.name: s.si(v) for s, v in zip(scans, values) if not is_flight(s)}
            flight = dict(FLIGHT_DEFAULTS)
            flight.update((s.field.name, s.si(v)) for s, v in zip(scans, values) if is_flight(s))
            flight['turbulence_seed'] = int(flight['turbulence_seed'])
            try:
                config = dataclasses.replace(base, **changes) if changes else base
            except InvalidConfigError as error:
                where = ', '.join(f'{s.label} = {v:g} {s.unit}'.rstrip()
                                  for s, v in zip(scans, values))
                prefix = f'case {case}, ' if case is not None else ''
                raise ScanError(f'{prefix}{where}: {error}') from None
            points.append(Point(case, values, config, flight))
    return points


def record(point, scans, result, i, dt, reference=None):
    """
    Return the JSON object of grid point ``i`` of a :class:`~.physics.batch.BatchResult`.

    The keys of ``sweep``'s single-case objects (imperial, as in the report), plus ``scan``
    (the scanned values in the user's units), ``status`` and ``error``.

    :param reference: the table's ``(S_De ft, V_e fps)`` to report, or ``None``.
    """
    config = point.config
    s_de = config.penetration
    status = result.status_name(i)
    probe = result.probe_state[:, i]
    state = None
    if math.isfinite(probe[0]):
        x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p = (float(v) for v in probe)
        dx, dz = x_c - x_p, z_c - z_p
        distance = math.hypot(dx, dz)
        stretch = distance - config.line_length
        state = {
            't_s': float(result.probe_t[i]), 'x_c_ft': x_c / FT, 'z_c_ft': z_c / FT,
            'V_c_fps': math.hypot(u_c, w_c) / FT, 'phi_c_deg': math.degrees(math.atan2(w_c, u_c)),
            'x_p_ft': x_p / FT, 'z_p_ft': z_p / FT, 'V_p_fps': math.hypot(u_p, w_p) / FT,
            'phi_p_deg': math.degrees(math.atan2(w_p, u_p)),
            'theta_deg': math.degrees(math.atan2(dz, dx)),
            'tension_lbf': config.line_stiffness * max(stretch, 0.0) / LBF,
        }
    return {
        'case': point.case,
        'scan': {s.label: v for s, v in zip(scans, point.values)},
        'status': status,
        'error': result.errors[i],
        'L': finite(config.line_length / s_de),
        't_f_s': config.filling_time,
        'momentum_form': config.momentum_form,
        'dt_s': dt,
        'S_De_ft': finite(s_de, FT),
        'V_e_fps': finite(config.model_equilibrium_speed, FT),
        'S_De_table_ft': reference[0] if reference else None,
        'V_e_table_fps': reference[1] if reference else None,
        'reef_time_s': config.reef_time,
        'reef_time_clamped': config.reef_time_clamped,
        'initial_tension_over_W_c': per_weight(result.initial_tension[i], config),
        'z_eq_ft': finite(result.altitude_loss[i], FT),
        'z_eq_over_SDe': finite(result.altitude_loss[i], s_de),
        't_eq_s': finite(result.t_eq[i]),
        'theta_max_deg': finite(math.degrees(result.theta_max[i])),
        'peak_tension_lbf': finite(result.peak_tension[i], LBF),
        'peak_tension_time_s': finite(result.peak_tension_time[i]),
        'class': result.approach[i] if status == 'equilibrium' else None,
        'state_5s': state,
    }


def finite(value, scale=1.0):
    """Return ``value / scale`` as a float, or ``None`` (JSON ``null``) where not finite."""
    value = float(value) / scale
    return value if math.isfinite(value) else None


def per_weight(force, config):
    """Return ``force / W_c`` (``None`` with gravity off: the cargo weighs nothing)."""
    weight = config.cargo_mass * config.gravity
    return finite(force / weight) if weight > 0.0 else None


CSV_COLUMNS = ('case', 'status', 'L', 't_f_s', 'S_De_ft', 'V_e_fps', 'z_eq_ft', 'z_eq_over_SDe',
               't_eq_s', 'theta_max_deg', 'peak_tension_lbf', 'peak_tension_time_s', 'class',
               'initial_tension_over_W_c', 'reef_time_s', 'reef_time_clamped', 'momentum_form',
               'dt_s')
"""The CSV columns after the scanned values (one column per scan, named ``label [unit]``)."""


def csv_header(scans, columns=CSV_COLUMNS):
    """Return the CSV header of a scan (``columns``: the columns after the scanned values)."""
    return [f'{s.label} [{s.unit}]' if s.unit else s.label for s in scans] + list(columns)


def csv_row(obj, scans, columns=CSV_COLUMNS):
    """Return the CSV cells of a :func:`record` object (empty: ``None`` or not in it)."""
    cells = [obj['scan'][s.label] for s in scans]
    return cells + ['' if obj.get(c) is None else obj[c] for c in columns]


WIDEST_SCAN = batch.WIDEST
"""Configurations per chunk of a scan at most by default: wide arrays for the batch engine, a
few chunks per worker."""

ScanPlan = batch.Plan
"""What every chunk of a scan on the batch engine shares (sent once to each worker)."""

scan_chunk = batch.run_chunk
"""Run configurations ``lo`` to ``hi - 1`` of a :class:`ScanPlan` on the batch engine."""


def run_scan(runner, plan, chunk_size=None, progress=None, name='scan'):
    """
    Return the :class:`~.physics.batch.BatchResult` of a scan, its chunks run by ``runner``.

    :func:`.physics.batch.run_on`: chunks of :meth:`.cluster.Runner.chunk_size` configurations
    (``chunk_size`` when given, else at most :data:`WIDEST_SCAN`), each taking every k-th
    configuration, merged back into the plan's order; any runner and chunking gives the same
    numbers bit for bit.

    :param runner: an entered :class:`.cluster.Runner`.
    :param progress: ``progress(done, total)``, called as the chunks finish.
    :raises cluster.DaskError: when the scheduler is lost.
    """
    return batch.run_on(runner, plan, chunk_size, progress, name, WIDEST_SCAN)
