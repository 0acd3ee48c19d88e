"""
Parameter scans without ROS: parse ``NAME=SPEC``, read params files, build grids, report runs.

Used by ``sweep --scan``, ``figures`` and ``optimize``.

**Names and units.** A scanned field is named by its report symbol (``l``, ``t_f``, ``Phi_0``,
``W_c``, ``V_a``, ``k``, ``mu`` ..., the ``symbol`` of :data:`~.physics.FIELDS`) or by its SI
name (``line_length``, ``filling_time`` ...). Values given with a report symbol are in the
report's imperial units (ft, lbf, fps, deg, lbf/ft, s); values given with an SI name are SI
(m, kg, m/s, rad, N/m, s). ``l=80`` and ``line_length=24.384`` are the same line.

**Values.** ``start:stop:step`` (inclusive of ``stop`` when it falls on a step, to 1e-9 of a
step), a comma list ``a,b,c``, or one value. A step <= 0, ``stop < start``, an unknown name or
a value outside the field's range raise :class:`ScanError`, whose one-line message names the
value and the accepted range in the units the user wrote.

**Params files.** Either a ROS 2 params file of ``sim_node`` (``<node or /**>:
ros__parameters: {...}``; ``case`` picks the Table I case to start from, physics parameters
override it, node settings such as rates and altitude are ignored) or a plain YAML mapping of
SI fields of :class:`~.physics.AirdropConfig` (optionally with ``case``; any other key is an
error). ``equilibrium_speed: 0`` means the model's V_e, as for the node.
"""

import dataclasses
from dataclasses import dataclass
import itertools
import math

from ..physics import AirdropConfig, FIELDS, InvalidConfigError, table1
from ..physics.units import FT, LBF

MAX_GRID = 1_000_000
"""The largest grid a scan may build."""

_BY_SYMBOL = {spec.symbol: spec for spec in FIELDS.values()}
_FIELD_NAMES = {f.name for f in dataclasses.fields(AirdropConfig)}


class ScanError(ValueError):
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
        """The unit of :attr:`values`."""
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
    if name == 'L':
        raise ScanError("unknown field 'L': L = l / S_De is a result, not an input; scan l "
                        '(ft) or line_length (m)')
    symbols = ', '.join(spec.symbol for spec in FIELDS.values())
    raise ScanError(f'unknown field {name!r}: accepted report symbols ({symbols}; imperial '
                    f'units) or SI names ({", ".join(FIELDS)})')


def _number(text, what):
    try:
        value = float(text)
    except ValueError:
        raise ScanError(f'{what} {text.strip()!r} is not a number') from None
    if not math.isfinite(value):
        raise ScanError(f'{what} {text.strip()!r} is not finite')
    return value


def parse_values(text):
    """
    Parse ``start:stop:step``, ``a,b,c`` or ``a`` into a tuple of floats.

    :raises ScanError: for a step <= 0, ``stop < start``, or a non-number.
    """
    text = text.strip()
    if ':' in text:
        parts = text.split(':')
        if len(parts) != 3:
            raise ScanError(f'range {text!r} is not start:stop:step')
        start, stop, step = (_number(p, w) for p, w in zip(parts, ('start', 'stop', 'step')))
        if step <= 0.0:
            raise ScanError(f'range {text!r}: step {step:g} is out of range: accepted > 0')
        if stop < start:
            raise ScanError(f'range {text!r}: stop {stop:g} is below start {start:g}: '
                            'accepted start <= stop')
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > MAX_GRID:
            raise ScanError(f'range {text!r} has {count} values: accepted at most {MAX_GRID}')
        return tuple(float(f'{start + k * step:.12g}') for k in range(count))
    if not text:
        raise ScanError('no values: accepted start:stop:step, a,b,c or one value')
    return tuple(_number(p, 'value') for p in text.split(','))


def parse_scan(text):
    """
    Parse one ``NAME=SPEC`` (see the module docstring) into a :class:`Scan`.

    :raises ScanError: naming the bad part and what is accepted.
    """
    name, sep, spec = text.partition('=')
    if not sep or not name.strip():
        raise ScanError(f'{text!r} is not NAME=SPEC (e.g. l=20:220:5 or t_f=3,5,7)')
    name = name.strip()
    field, imperial = resolve(name)
    try:
        values = parse_values(spec)
    except ScanError as error:
        raise ScanError(f'{name}: {error}') from None
    scan = Scan(name, field, imperial, values)
    for value in values:
        if not field.contains(scan.si(value)):
            shown = f'{value:g} {scan.unit}'.rstrip()
            raise ScanError(f'{name} = {shown} is out of range: accepted {scan.accepted()}')
    return scan


def load_params(path):
    """
    Read a params file (ROS 2 params of ``sim_node``, or a plain YAML of SI fields).

    :returns: ``(case, overrides)``: the Table I case to start from (``None``: none given) and
        ``{field: SI value}``.
    :raises ScanError: for an unreadable file, a bad structure or an unknown key (plain YAML).
    """
    import yaml
    try:
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
    except OSError as error:
        raise ScanError(f'cannot read {str(path)!r}: {error.strerror}') from None
    except yaml.YAMLError as error:
        first = str(error).strip().splitlines()[0]
        raise ScanError(f'{str(path)!r} is not YAML: {first}') from None
    if not isinstance(data, dict):
        raise ScanError(f'{str(path)!r} holds no mapping of parameters')
    nodes = [v['ros__parameters'] for v in data.values()
             if isinstance(v, dict) and isinstance(v.get('ros__parameters'), dict)]
    ros = bool(nodes)
    values = {}
    for node in nodes if ros else [data]:
        values.update(node)
    case = values.pop('case', None)
    if case is not None and (isinstance(case, bool) or case not in table1.CASES):
        raise ScanError(f'{str(path)!r}: case = {case!r} is out of range: accepted 1 to 58')
    overrides = {}
    for key, value in values.items():
        if key in _FIELD_NAMES:
            if key == 'equilibrium_speed' and value == 0:
                value = None
            overrides[key] = value
        elif not ros:
            raise ScanError(f'{str(path)!r}: unknown key {key!r}: accepted case and the SI '
                            f'fields {", ".join(sorted(_FIELD_NAMES))}')
    if case is None and not overrides:
        raise ScanError(f'{str(path)!r} sets neither case nor any field')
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
    """One configuration of a grid: its base case (or ``None``), scan values and config."""

    case: object
    values: tuple
    config: AirdropConfig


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
        raise ScanError(f'the grid has {size} configurations: accepted at most {MAX_GRID}')
    points = []
    for case, base in bases:
        for values in itertools.product(*(s.values for s in scans)):
            changes = {s.field.name: s.si(v) for s, v in zip(scans, values)}
            try:
                config = dataclasses.replace(base, **changes) if changes else base
            except InvalidConfigError as error:
                where = ', '.join(f'{s.label} = {v:g} {s.unit}'.rstrip()
                                  for s, v in zip(scans, values))
                prefix = f'case {case}, ' if case is not None else ''
                raise ScanError(f'{prefix}{where}: {error}') from None
            points.append(Point(case, values, config))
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

    def finite(value, scale=1.0):
        value = float(value)
        return value / scale if math.isfinite(value) else None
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
        'L': config.line_length / s_de,
        't_f_s': config.filling_time,
        'momentum_form': config.momentum_form,
        'dt_s': dt,
        'S_De_ft': s_de / FT,
        'V_e_fps': config.model_equilibrium_speed / FT,
        'S_De_table_ft': reference[0] if reference else None,
        'V_e_table_fps': reference[1] if reference else None,
        'reef_time_s': config.reef_time,
        'reef_time_clamped': config.reef_time_clamped,
        'initial_tension_over_W_c': float(result.initial_tension[i])
        / (config.cargo_mass * config.gravity),
        'z_eq_ft': finite(result.altitude_loss[i], FT),
        'z_eq_over_SDe': finite(result.altitude_loss[i], s_de),
        't_eq_s': finite(result.t_eq[i]),
        'theta_max_deg': finite(math.degrees(result.theta_max[i])),
        'peak_tension_lbf': finite(result.peak_tension[i], LBF),
        'peak_tension_time_s': finite(result.peak_tension_time[i]),
        'class': result.approach[i] if status == 'equilibrium' else None,
        'state_5s': state,
    }


CSV_COLUMNS = ('case', 'status', 'L', 't_f_s', 'S_De_ft', 'V_e_fps', 'z_eq_ft', 'z_eq_over_SDe',
               't_eq_s', 'theta_max_deg', 'peak_tension_lbf', 'peak_tension_time_s', 'class',
               'initial_tension_over_W_c', 'reef_time_s', 'reef_time_clamped', 'momentum_form',
               'dt_s')
"""The CSV columns after the scanned values (one column per scan, named ``label [unit]``)."""


def csv_header(scans):
    """Return the CSV header of a scan."""
    return [f'{s.label} [{s.unit}]' if s.unit else s.label for s in scans] + list(CSV_COLUMNS)


def csv_row(obj, scans):
    """Return the CSV cells of a :func:`record` object."""
    cells = [obj['scan'][s.label] for s in scans]
    return cells + ['' if obj[c] is None else obj[c] for c in CSV_COLUMNS]
