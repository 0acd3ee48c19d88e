"""
The parameter table of ``sim_node``: names, defaults, units, ranges and when each may change.

Three kinds of parameters:

* **node** parameters (:data:`NODE_PARAMS`): time, rates, lockstep and automatic commands;
* **run** parameters (:data:`RUN_PARAMS`): ``case`` (read-only: the Table I case the physics
  starts from) and ``release_altitude_m``;
* **physics** parameters: one per field of :class:`~para2body_ros.physics.AirdropConfig`,
  its name, SI unit and range (from :data:`~para2body_ros.physics.FIELDS`), plus
  ``momentum_form``; defaults from the Table I case ``case``.

``release_altitude_m``, ``step_size_s`` and the physics parameters describe a drop: they may
change only while the cargo is ``carried``, and a change starts a new run with the new
configuration. Ranges are given to rclpy as ``FloatingPointRange``/``IntegerRange`` with step 0
(closed; rclpy cannot express an open end) and checked exactly, open ends and cross-field rules
included, by :func:`check` and :func:`config_with`.
"""

import dataclasses
import difflib
import math
import numbers
import re

from para2body_ros.errors import Para2BodyError
from para2body_ros.physics import FIELDS, MOMENTUM_FORMS, reefing, scenario, table1
from para2body_ros.physics.wind import build_wind, TURBULENCE_LEVELS
from para2body_ros.ros.param_spec import ParamSpec
from rclpy.parameter import Parameter

DEFAULT_RELEASE_ALTITUDE_M = scenario.DEFAULT_RELEASE_ALTITUDE_M
"""1500 ft, the default altitude of the aircraft at the start of a run (the scene's: 457.2 m)."""

CLOCK_MODES = ('own', 'follow')
"""``clock_mode`` values: publish ``/clock`` (own), or step with an external one (follow)."""


class ParameterConfigError(Para2BodyError, ValueError):
    """A start-up parameter value (params file, ``-p``) of the wrong type or out of range."""


SIM_NODE_TABLE = ('the parameter table in doc/sim_node.md, section "Parameters" (a params '
                  "file's /** section is given to every node)")
"""Where ``sim_node``'s parameters are listed (:class:`UnknownParameterError`)."""


class UnknownParameterError(ParameterConfigError):
    """
    An override (params file, ``-p``) names a parameter the node does not have.

    rclpy would ignore it silently, so a misspelt name would run with the default.

    :param unknown: the names of the unknown overrides.
    :param known: the node's parameter names (for the hints).
    :param node: the node's name, in the message.
    :param table: where the node's parameters are listed, in the message.
    """

    def __init__(self, unknown, known, node='sim_node', table=SIM_NODE_TABLE):
        hints = {}
        for name in unknown:
            close = difflib.get_close_matches(name, known, n=1)
            if close:
                hints[name] = close[0]
        self.unknown = list(unknown)
        if len(unknown) == 1 and hints:
            hint = f' (did you mean {hints[unknown[0]]}?)'
        elif hints:
            hint = ' (' + '; '.join(f'{name}: did you mean {close}?'
                                    for name, close in hints.items()) + ')'
        else:
            hint = ''
        super().__init__(
            f'unknown parameter{"s" if len(unknown) > 1 else ""} {", ".join(unknown)}{hint}: '
            f'{node} has no such parameter; see {table}')


def _scene(name, description, **flags):
    """
    Return the spec of the scene quantity ``name``: its default, unit and range are the scene's.

    (:data:`~para2body_ros.physics.scenario.QUANTITIES`); the node adds its words and flags.
    """
    quantity = scenario.QUANTITIES[name]
    return ParamSpec(name, quantity.default, quantity.unit, description, quantity.low,
                     quantity.high, quantity.low_closed, quantity.high_closed, **flags)


NODE_PARAMS = (
    ParamSpec('step_size_s', 0.001, 's', 'physics step (fixed; sim time advances by it)',
              1.0e-6, 1.0, carried_only=True),
    ParamSpec('real_time_factor', 1.0, '',
              'sim time per wall time; 0 runs as fast as possible', 0.0, 1000.0),
    ParamSpec('publish_rate_hz', 50.0, 'Hz',
              'rate, in sim time, of the state topics (poses, twists, line, markers)',
              0.0, 1.0e6, low_closed=False),
    ParamSpec('clock_rate_hz', 1000.0, 'Hz',
              'rate, in sim time, of /clock (at most once per step)', 0.0, 1.0e6,
              low_closed=False),
    ParamSpec('path_interval_s', 0.5, 's', 'sim time between two poses of cargo/path',
              0.0, 3600.0, low_closed=False),
    ParamSpec('steps_per_trigger', 1, '',
              'steps that one call of the step service advances (while paused)', 1, 1_000_000),
    ParamSpec('start_paused', False, '',
              'start paused (lockstep: advance with the step service, resume with pause)',
              read_only=True),
    ParamSpec('pause_at_landing', False, '', 'pause when the cargo lands'),
    ParamSpec('exit_on_landing', False, '',
              'shut the node down (log closed, exit code 0) when the cargo lands'),
    ParamSpec('record', True, '',
              'record every run as a rosbag2 MCAP log in record_dir', read_only=True),
    ParamSpec('record_dir', 'runs/', '',
              'directory of the run logs (<record_dir>/<run name>/<run name>_0.mcap)',
              read_only=True),
    ParamSpec('clock_mode', 'own', '',
              "'own': publish /clock; 'follow': step with an external /clock (use_sim_time)",
              read_only=True, choices=CLOCK_MODES),
    ParamSpec('auto_release_time', 1.0, 's',
              'run time of an automatic release; negative: wait for the release command',
              -1.0e6, 1.0e6),
    ParamSpec('reefing_cut_delay', 0.0, 's',
              'delay from release to an automatic reefing cut (0: with the release, as in the '
              'report); negative: wait for the reefing_cut command',
              -scenario.MAX_CUT_DELAY_S, scenario.MAX_CUT_DELAY_S),
)
"""Parameters of the node itself (time, rates, lockstep, automatic commands, recording)."""

RUN_PARAMS = (
    ParamSpec('case', 1, '', 'Table I case the physics parameters start from',
              min(table1.CASES), max(table1.CASES), read_only=True),
    _scene('release_altitude_m',
           'altitude above ground of the aircraft (and the cargo in it) at the start of a '
           'run; with Phi_0 = 0 it is the release altitude', carried_only=True),
)
"""Parameters that choose the drop: the Table I case and the altitude."""

ATMOSPHERES = scenario.ATMOSPHERES
"""``atmosphere`` values: the report's constant density, or the US Standard Atmosphere 1976."""

MAP_EXTENT_M = scenario.MAP_EXTENT_M
"""Largest |x| or |y| of a map point parameter (target, aircraft start), in m."""

SCENE_PARAMS = (
    _scene('heading', 'ENU yaw of the aircraft track (0 east, pi/2 north)', carried_only=True),
    ParamSpec('aircraft_track', scenario.DEFAULT.aircraft_track, '', scenario.TRACK_TEXT,
              carried_only=True, choices=scenario.AIRCRAFT_TRACKS),
    _scene('aircraft_start_x', 'map x (east) of the aircraft at the start of a run',
           carried_only=True),
    _scene('aircraft_start_y', 'map y (north) of the aircraft at the start of a run',
           carried_only=True),
    _scene('target_x', 'map x (east) of the target point (miss distance)', carried_only=True),
    _scene('target_y', 'map y (north) of the target point (miss distance)', carried_only=True),
    _scene('drop_zone_latitude', 'WGS-84 latitude of the map origin', carried_only=True),
    _scene('drop_zone_longitude', 'WGS-84 longitude of the map origin', carried_only=True),
    _scene('drop_zone_elevation',
           'height of the map origin (the ground plane) above the WGS-84 ellipsoid; the '
           'isa atmosphere starts there', carried_only=True),
    ParamSpec('atmosphere', 'constant', '',
              "'constant': the report's density (air_density); 'isa': US Standard Atmosphere "
              '1976 from drop_zone_elevation', carried_only=True, choices=ATMOSPHERES),
    ParamSpec('dispersion_summary_file', '', '',
              'montecarlo --summary JSON whose landing ellipses (1, 2, 3 sigma about the mean '
              "point of impact) are drawn on the ground in markers; '' for none"),
)
"""Parameters that place the drop: track, map points, the drop zone on Earth, the air."""

WIND_PARAMS = (
    _scene('wind_east',
           'east wind (where the air moves to), at all heights or at wind_reference_height'),
    _scene('wind_north',
           'north wind (where the air moves to), at all heights or at wind_reference_height'),
    ParamSpec('wind_profile_file', '', '',
              'wind profile file (CSV or YAML: altitude_m,east_mps,north_mps or '
              "altitude_m,speed_mps,from_deg), added to the wind; '' for none"),
    _scene('wind_reference_height', 'height of wind_east, wind_north with a shear exponent'),
    _scene('wind_shear_exponent',
           'power-law shear exponent of wind_east, wind_north (0: the same at all heights)'),
    ParamSpec('turbulence', 'none', '', 'Dryden turbulence level (MIL-F-8785C)',
              choices=TURBULENCE_LEVELS),
    ParamSpec('turbulence_seed', 0, '', 'seed of the turbulence (same seed: same gusts)',
              0, 2 ** 31 - 1),
)
"""The wind: may change at any time, effective at the next step (an ``events`` entry)."""

WIND_NAMES = frozenset(spec.name for spec in WIND_PARAMS)
"""The names of the wind parameters."""

EQUILIBRIUM_SPEED_MODEL = 0.0
"""The ``equilibrium_speed`` parameter value meaning "the model's V_e" (the core's ``None``)."""


def _physics_spec(field):
    description = field.description
    if field.name == 'equilibrium_speed':
        description = ('V_e of the equilibrium test (D7); 0: the model value sqrt(g eps S_De)')
        return ParamSpec(field.name, 0.0, field.unit, description, 0.0, field.high,
                         high_closed=field.high_closed, carried_only=True)
    return ParamSpec(field.name, 0.0, field.unit, description, field.low, field.high,
                     field.low_closed, field.high_closed, carried_only=True)


REEFING_PARAMS = tuple(ParamSpec(name, [], unit, description, carried_only=True)
                       for name, unit, description in (
    ('reefing_stage_ratios', '',
     'reefing stages: each reefed projected (= drag) area over full open, increasing to 1; 0: '
     'stage 1 from reefing_line_length'),
    ('reefing_stage_fill_times', 's',
     "each stage's filling time of the opening its disreef starts; 0: filling_time (or its "
     'fill constant)'),
    ('reefing_stage_cut_delays', 's',
     "each stage's cutter delay from release; negative: no cutter (reefing_cut command only)"),
    ('reefing_stage_fill_constants', '',
     "each stage's fill constant n instead of a fill time (t_f = n D0 / v at the disreef); 0: "
     'none'),
    ('reefing_stage_growths', '',
     "each stage's growth law: 0 eq 1 (the report's), else the exponent e of (t/t_f)^e (2 "
     'solid cloth, 1 ribbon, 0.5 reefed extended skirt)'),
))
"""The reefing stages as parallel arrays (:func:`.reefing.from_arrays`); all empty: today's
single stage."""

REEFING_NAMES = frozenset(spec.name for spec in REEFING_PARAMS)
"""The names of the reefing-stage array parameters."""

PHYSICS_PARAMS = tuple(_physics_spec(field) for field in FIELDS.values()) + (
    ParamSpec('momentum_form', 'paper', '',
              "parachute momentum equation: 'paper' m_p dV_p/dt (eq 4), 'conservative' "
              'd(m_p V_p)/dt (D6)', carried_only=True, choices=MOMENTUM_FORMS),
) + REEFING_PARAMS
"""One parameter per :class:`AirdropConfig` field, same name; defaults from ``case``; the
reefing stages as arrays."""

STICK_PARAMS = (
    ParamSpec('bundles', 1, '', 'bundles in the stick: they leave in sequence from one release '
              "(the green light); K > 1 publishes each bundle's topics under bundle_<k>/", 1,
              64, read_only=True),
    ParamSpec('exit_interval_s', [1.0], 's', "time from one bundle's exit to the next: one "
              'for every pair, or one per pair', carried_only=True,
              items='a list of 1 or bundles - 1 intervals in [0, 600] s'),
    ParamSpec('bundle_cases', [], '', "each bundle's Table I case (the node's reefing stages "
              "and momentum form); [] every bundle the node's configuration", carried_only=True,
              items="[] or bundles whole numbers in [1, 58], cases of the node's aircraft speed "
                    'and flight-path angle'),
)
"""A stick of bundles (physics.stick): K, the exit intervals, each bundle's case."""

STICK_NAMES = frozenset(spec.name for spec in STICK_PARAMS)
"""The names of the stick's parameters."""

FOXGLOVE_PARAMS = (
    ParamSpec('foxglove_port', 0, '',
              'TCP port of the Foxglove WebSocket server (0: no server; e.g. 8765)', 0, 65535,
              read_only=True),
    ParamSpec('foxglove_address', '127.0.0.1', '',
              'address the Foxglove server binds to (loopback by default; another address '
              'exposes it, without authentication)', read_only=True),
    ParamSpec('foxglove_allow_commands', False, '',
              'let Foxglove clients call release, reefing_cut, pause, step, reset and set '
              'parameters (false: read-only)', read_only=True),
    ParamSpec('record_foxglove_frames', False, '',
              'record the map -> cargo, parachute, aircraft transforms (Foxglove '
              "FrameTransform) in a second MCAP file of each run's bag directory",
              read_only=True),
)
"""The live view in Foxglove (doc/foxglove.md, "Live from sim_node")."""

SETTINGS_PARAMS = (NODE_PARAMS + RUN_PARAMS + SCENE_PARAMS + WIND_PARAMS + FOXGLOVE_PARAMS
                   + STICK_PARAMS)
"""The parameters held in :class:`Settings` (every one but the physics ones)."""

SPECS = {spec.name: spec for spec in SETTINGS_PARAMS + PHYSICS_PARAMS}
"""Every parameter of ``sim_node`` by name."""

PHYSICS_NAMES = frozenset(spec.name for spec in PHYSICS_PARAMS)
"""The names of the physics parameters (the :class:`AirdropConfig` fields)."""


ROS_TYPE_NAMES = {bool: 'bool', int: 'integer', float: 'double', str: 'string',
                  list: 'double array'}
"""The ROS parameter type name of each Python type of a default."""


def coerce(spec, value):
    """
    Return ``value`` as the parameter's type where that loses nothing: an int for a double.

    ``ros2 param set /sim_node release_altitude_m 600`` and ``-p release_altitude_m:=600`` send
    an integer; a double parameter takes it as 600.0. Anything else is returned unchanged
    (:func:`check` then names the type).
    """
    if (isinstance(spec.default, float) and isinstance(value, int)
            and not isinstance(value, bool)):
        return float(value)
    if spec.is_array and not isinstance(value, (str, bytes)) and hasattr(value, '__iter__'):
        items = list(value)
        if all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in items):
            return [float(v) for v in items]  # an integer array, an array.array
    return value


def _check(spec, value):
    shown = f'{value!r} {spec.unit}'.rstrip()
    expected = type(spec.default)
    if spec.is_array:
        if not isinstance(value, list) or not all(
                isinstance(v, float) and math.isfinite(v) for v in value):
            return (f'{spec.name} = {shown} is not accepted: accepted {spec.accepted()}')
        if spec.name in STICK_NAMES:
            return _check_stick_items(spec, value, shown)
        if len(value) > reefing.MAX_STAGES:
            return (f'{spec.name} = {shown} is out of range: accepted at most '
                    f'{reefing.MAX_STAGES} stages')
        return None
    if expected is float and isinstance(value, numbers.Real) and not isinstance(value, bool):
        value = float(value)
    elif not isinstance(value, expected) or (expected is int and isinstance(value, bool)):
        return (f'{spec.name} = {shown} has the wrong type: expected '
                f'{ROS_TYPE_NAMES[expected]}, accepted {spec.accepted()}')
    if spec.choices and value not in spec.choices:
        return f'{spec.name} = {shown} is not accepted: accepted {spec.accepted()}'
    if spec.low is None or expected is bool:
        return None
    if isinstance(value, float) and not math.isfinite(value):
        return f'{spec.name} = {shown} is not finite: accepted {spec.accepted()}'
    above = value >= spec.low if spec.low_closed else value > spec.low
    below = value <= spec.high if spec.high_closed else value < spec.high
    if not (above and below):
        return f'{spec.name} = {shown} is out of range: accepted {spec.accepted()}'
    return None


def _check_stick_items(spec, value, shown):
    """Return why a stick array (``exit_interval_s``, ``bundle_cases``) is refused, or None."""
    from para2body_ros.physics import stick
    if spec.name == 'exit_interval_s':
        if not 1 <= len(value) <= stick.MAX_BUNDLES - 1:
            return f'{spec.name} = {shown} is out of range: accepted {spec.accepted()}'
        for v in value:
            if not stick.EXIT_INTERVAL.contains(v):
                return (f'{spec.name} = {shown} is out of range: {v!r} s; accepted '
                        f'{spec.accepted()}')
        return None
    for v in value:
        if not (float(v).is_integer() and int(v) in table1.CASES):
            return f'{spec.name} = {shown} is out of range: {v!r}; accepted {spec.accepted()}'
    return None


def check_overrides(node, specs):
    """
    Check the start-up values given to ``node`` before it declares its parameters.

    rclpy applies the overrides (params files, ``-p``) inside ``declare_parameter``, where a
    mismatch raises with neither range nor unit. Checked here first, each as a set at run time
    is: an int for a double is taken as that double, anything else refused naming the value, the
    type and the range; a params file's ``[]`` for an array (rcl's reader gives it no type) is
    the default ``[]``. The overrides are ``_parameter_overrides`` (Jazzy has no accessor).

    :param specs: ``{name: ParamSpec}`` of the parameters the node declares.
    :returns: the reason of the first refused value, or ``None``.
    """
    overrides = node._parameter_overrides
    for name, param in list(overrides.items()):
        spec = specs.get(name)
        if spec is None:
            continue
        if spec.is_array and param.type_ is Parameter.Type.NOT_SET:
            del overrides[name]  # a params file's []: untyped, no value; the default is []
            continue
        value = coerce(spec, param.value)
        if value is not param.value:
            overrides[name] = (Parameter(name, Parameter.Type.DOUBLE_ARRAY, value)
                               if spec.is_array else Parameter(name, value=value))
        reason = check(spec, value)
        if reason is not None:
            return reason
    return None


def physics_values(config):
    """Return ``{name: ROS parameter value}`` of a configuration (SI; V_e None -> 0)."""
    values = reefing.to_arrays(config.reefing_stages)
    for spec in PHYSICS_PARAMS:
        if spec.is_array:
            continue
        value = getattr(config, spec.name)
        if spec.name == 'equilibrium_speed' and value is None:
            value = EQUILIBRIUM_SPEED_MODEL
        values[spec.name] = value
    return values


def config_with(config, changes):
    """
    Return ``config`` with physics parameter values applied, validated by the core.

    :param changes: ``{name: ROS parameter value}`` of physics parameters.
    :raises InvalidConfigError: naming the field, the value and the accepted range, for a value
        or a combination (e.g. ``release_speed >= aircraft_speed``) the core refuses.
    """
    fields = {}
    arrays = {}
    for name, value in changes.items():
        if name in REEFING_NAMES:
            arrays[name] = value
            continue
        if name == 'equilibrium_speed' and value == EQUILIBRIUM_SPEED_MODEL:
            value = None
        fields[name] = value
    if arrays:  # the stages as the arrays will be: the changed ones, the others as they are
        current = reefing.to_arrays(config.reefing_stages)
        current.update(arrays)
        fields['reefing_stages'] = reefing.from_named_arrays(current)
    return dataclasses.replace(config, **fields)


_YAML_EXPONENT = re.compile(r'[+-]?\d+[eE][+-]?\d+')


def check(spec, value):
    """
    Check one value against its parameter's type and exact range.

    :returns: ``None`` when the value is accepted, else the reason, naming the parameter, the
        value and the accepted range.
    """
    reason = _check(spec, value)
    if (reason is not None and isinstance(spec.default, float) and isinstance(value, str)
            and _YAML_EXPONENT.fullmatch(value.strip())):
        mantissa, exponent = re.split('[eE]', value.strip())
        reason += (f' (YAML reads {value} as a string: write {float(mantissa)!r}e{exponent})')
    return reason


SETTINGS_NAMES = tuple(spec.name for spec in SETTINGS_PARAMS)
"""The parameters held in :class:`Settings` (the physics ones live in the configuration)."""

NEW_RUN_NAMES = PHYSICS_NAMES | {spec.name for spec in SETTINGS_PARAMS if spec.carried_only}
"""The parameters that describe the drop (the physics ones, ``release_altitude_m``,
``step_size_s``, the heading, the map points, the drop zone, the atmosphere): changeable only
while carried, an accepted change starts a new run."""


def wind_of(values):
    """
    Return the wind model of the wind parameter values (``{name: value}``, a Settings dict).

    :raises InvalidConfigError: for a value the wind models refuse; ``WindFileError`` (one
        line naming the file and the row) for a profile file that cannot be read.
    """
    return build_wind(
        values['wind_east'], values['wind_north'],
        reference_height_m=values['wind_reference_height'],
        shear_exponent=values['wind_shear_exponent'],
        profile_file=values['wind_profile_file'], turbulence=values['turbulence'],
        turbulence_seed=values['turbulence_seed'])


Settings = dataclasses.make_dataclass(
    'Settings', [(spec.name, type(spec.default)) for spec in SETTINGS_PARAMS],
    frozen=True, namespace={'__module__': __name__, '__doc__': (
        'The node, run, scene and wind parameter values of ``sim_node``, one field per '
        'parameter of :data:`SETTINGS_PARAMS` (frozen: a set makes a new record '
        'with :func:`dataclasses.replace`).')})
