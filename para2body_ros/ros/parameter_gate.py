"""
The parameters of ``sim_node`` at start-up and at run time: what is accepted, and when.

:func:`declare` declares every parameter of :mod:`.parameters` and checks the start-up values;
:class:`ParameterGate` judges every later set (type, exact range, phase, read-only, what the
physics core can run) with the node's own reasons, and hands the node one batch of real
changes per request. doc/sim_node.md, section "Parameters".
"""

import array
import contextlib
import dataclasses

from para2body_ros.physics import (
    engine,
    InvalidConfigError,
    Para2BodyError,
    Phase,
    Simulator,
    table1,
)
from para2body_ros.physics.landing_ellipse import DispersionFileError, read_summary
from para2body_ros.physics.wind import WindFileError
from para2body_ros.ros import parameters, stick_params
from para2body_ros.ros.parameters import ParameterConfigError, UnknownParameterError
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.node import Node as RclpyNode
from rclpy.parameter import Parameter


def unrunnable(config, release_altitude_m):
    """Return why the physics core cannot start a run of ``config``, or ``None``."""
    try:
        Simulator(config, released=False, initial_altitude=release_altitude_m)
    except (ArithmeticError, ValueError) as exc:
        return f'the physics core cannot run this configuration ({type(exc).__name__}: {exc})'
    return None


TRACK_NAMES = frozenset({'aircraft_track', 'heading', 'release_altitude_m'})
"""The parameters besides the wind and the physics that decide whether the track can be held."""


def untrackable(config, wind_values, heading, altitude, track):
    """
    Return why the aircraft cannot fly ``track`` at ``altitude`` (one line), or ``None``.

    'ground' cannot be flown where the mean wind's crosswind is at least the horizontal
    airspeed or its headwind leaves no ground speed (:func:`.engine.check_flyable`).
    """
    if track != 'ground':
        return None
    try:
        wind = parameters.wind_of(wind_values)
    except (InvalidConfigError, WindFileError):
        return None  # refused as a wind, with its own reason
    try:
        engine.check_flyable(config, wind, heading, altitude, track)
    except ValueError as exc:
        return str(exc)
    return None


def refuse_untrackable(config, wind, values):
    """Raise ParameterConfigError (one line) if ``values``' ground track cannot be held."""
    try:
        engine.check_flyable(config, wind, values['heading'], values['release_altitude_m'],
                             values['aircraft_track'])
    except ValueError as exc:
        raise ParameterConfigError(str(exc)) from None


def parameter(spec, value):
    """Return an rclpy ``Parameter`` of ``spec`` holding ``value`` (a double array typed)."""
    if spec.is_array:
        return Parameter(spec.name, Parameter.Type.DOUBLE_ARRAY, list(value))
    return Parameter(spec.name, value=value)


def declare_one(node, spec, default, descriptor=None):
    """
    Declare ``spec`` on ``node`` with ``default``; return its value.

    A double array with an empty default is declared with its type (rclpy would take ``[]``
    for a byte array) and, when no override set it, set to ``[]``.
    """
    descriptor = spec.descriptor() if descriptor is None else descriptor
    if not (spec.is_array and not default):
        value = node.declare_parameter(spec.name, default, descriptor).value
        return list(value) if spec.is_array else value
    value = node.declare_parameter(spec.name, Parameter.Type.DOUBLE_ARRAY, descriptor).value
    if value is None:
        RclpyNode.set_parameters(node, [Parameter(spec.name, Parameter.Type.DOUBLE_ARRAY, [])])
        value = []
    return list(value)


def declare(node):
    """
    Declare every parameter on ``node`` and check the start-up values.

    :returns: ``(settings, config)``: the :class:`~.parameters.Settings` and the
        :class:`~para2body_ros.physics.AirdropConfig`.
    :raises ParameterConfigError: for a value of the wrong type, out of range, of an unknown
        parameter, or a combination the node refuses.
    :raises InvalidConfigError: for a configuration the physics core refuses.
    """
    reason = parameters.check_overrides(node, parameters.SPECS)
    if reason is not None:
        raise ParameterConfigError(reason)
    values = {}
    for spec in parameters.SETTINGS_PARAMS:
        values[spec.name] = declare_one(node, spec, spec.default)
    base = table1.case(values['case'])
    defaults = parameters.physics_values(base)
    for spec in parameters.PHYSICS_PARAMS:
        values[spec.name] = declare_one(node, spec, defaults[spec.name])
    for name, value in values.items():
        spec = parameters.SPECS[name]
        reason = parameters.check(spec, value)
        if reason is not None:
            raise InvalidConfigError(name, value, spec.unit, spec.accepted())
    # rclpy ignores an override it has no parameter for, and keeps the overrides only in
    # _parameter_overrides (Jazzy has no public accessor; see parameters.check_overrides).
    unknown = sorted(name for name in node._parameter_overrides if not node.has_parameter(name))
    if unknown:
        raise UnknownParameterError(unknown, list(node.get_parameters_by_prefix('')))
    if values['clock_mode'] == 'own' and node.get_parameter('use_sim_time').value:
        raise ParameterConfigError(
            'use_sim_time = true is refused with clock_mode own: sim_node publishes /clock '
            'itself; set clock_mode:=follow to step with an external /clock')
    if values['clock_mode'] == 'follow' and values['start_paused']:
        raise ParameterConfigError(
            'start_paused = true is refused with clock_mode follow: the external /clock '
            'drives the steps (pause the node once it runs, if needed)')
    changes = {name: values[name] for name in parameters.PHYSICS_NAMES
               if values[name] != defaults[name]}
    config = parameters.config_with(base, changes)
    reason = unrunnable(config, values['release_altitude_m']) or untrackable(
        config, {name: values[name] for name in parameters.WIND_NAMES}, values['heading'],
        values['release_altitude_m'], values['aircraft_track'])
    if reason is not None:
        raise ParameterConfigError(reason)
    reason = _stick_refusal(values['bundles'], values['exit_interval_s'],
                            values['bundle_cases'], config)
    if reason is not None:
        raise ParameterConfigError(reason)
    settings = parameters.Settings(**{name: values[name] for name in parameters.SETTINGS_NAMES})
    return settings, config


def _stick_refusal(bundles, intervals, cases, config):
    """Return why the stick's parameters are refused together (one line), or ``None``."""
    reason = stick_params.stick_reason(bundles, list(intervals), list(cases))
    if reason is not None:
        return reason
    try:
        stick_params.bundle_configs(config, bundles, list(cases))
    except InvalidConfigError as exc:
        return f'bundle_cases = {list(cases)!r} is refused: {exc}'
    return None


def _same(a, b):
    if isinstance(a, (list, array.array)) and isinstance(b, (list, array.array)):
        return list(a) == list(b)  # a double array (rclpy gives lists or array.array)
    return type(a) is type(b) and a == b


class ParameterGate:
    """
    Judges every parameter set on a ``sim_node`` and batches the accepted ones.

    The gate's pre-set, on-set and post-set callbacks (rclpy's public hooks) check and collect
    every set. Two things no rclpy callback can do are done around rclpy's own entry points:
    rclpy refuses a read-only parameter before any callback runs, so the node's
    ``set_parameters_atomically`` goes through :meth:`set_atomically` (a read-only parameter
    set to its current value is accepted, another refused with the node's reason); and rclpy
    sets a list, and the parameter service a request, one parameter at a time, so the node's
    ``set_parameters`` and each request of the two set services run inside :meth:`batch`. At
    the end of a batch the values that differ from what the simulation uses, if any, are
    taken (:attr:`settings`, :attr:`config`) and ``apply(changes)`` is called once with them:
    one request starts at most one new run.

    :param node: the node (its ``simulator``); its parameters are declared here
        (:func:`declare`, whose errors are raised).
    :param apply: ``callable({name: value})``, the node's reaction to a batch of changes.

    Attributes: ``settings``, the :class:`~.parameters.Settings` in use; ``config``, the
    :class:`~para2body_ros.physics.AirdropConfig` in use.
    """

    def __init__(self, node, apply):
        self.settings, self.config = declare(node)
        self._node = node
        self._apply = apply
        self._refused = {}
        self._pending = {}
        self._depth = 0
        node.add_pre_set_parameters_callback(self._pre_set)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)
        for service in node.services:
            # rclpy's set_parameters service sets the parameters of one request one at a time,
            # and has no hook at the end of a request: its callback (the executor calls
            # Service.callback) is wrapped, so that one request (a loaded file) is one batch.
            if service.srv_type in (SetParameters, SetParametersAtomically):
                service.callback = self._batched(service.callback)

    @contextlib.contextmanager
    def batch(self):
        """Collect the sets made inside and apply them at the end, as one change."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
            if self._depth == 0:
                self._flush()

    def set_atomically(self, parameter_list, set_atomically):
        """
        Set parameters all at once, as one batch, after :meth:`screen`.

        :param set_atomically: rclpy's ``Node.set_parameters_atomically`` of the node.
        :returns: the ``SetParametersResult``.
        """
        with self.batch():
            kept, refusal = self.screen(parameter_list)
            if refusal is not None:
                return refusal
            if not kept:
                return SetParametersResult(successful=True)
            return set_atomically(kept)

    def screen(self, parameter_list):
        """
        Take out of a set the parameters no set may change.

        A read-only parameter (or ``use_sim_time``) set to its current value is accepted and
        changes nothing (``ros2 param load`` of a dump sets them all); another value refuses
        the set with the node's reason.

        :returns: ``(kept, refusal)``: the parameters left to set, and a failed
            ``SetParametersResult`` or ``None``.
        """
        kept = []
        for param in parameter_list:
            fixed = self._fixed_value(param.name)
            if fixed is None:
                kept.append(param)
                continue
            value = param.value
            spec = parameters.SPECS.get(param.name)
            if spec is not None:
                value = parameters.coerce(spec, value)
            if not _same(value, fixed):
                return kept, SetParametersResult(
                    successful=False, reason=self._fixed_reason(param.name, value, fixed))
        return kept, None

    def _batched(self, callback):
        def batched(*args):
            with self.batch():
                return callback(*args)
        return batched

    def _follow(self):
        return self.settings.clock_mode == 'follow'

    def _fixed_value(self, name):
        if name == 'use_sim_time':
            return self._follow()
        spec = parameters.SPECS.get(name)
        if spec is not None:
            return getattr(self.settings, name) if spec.read_only else None
        node = self._node
        if node.has_parameter(name) and node.describe_parameter(name).read_only:
            return node.get_parameter(name).value  # rclpy's own, start_type_description_service
        return None

    def _fixed_reason(self, name, value, fixed):
        if name == 'use_sim_time':
            if self._follow():
                return (f'use_sim_time = {value!r} is refused: with clock_mode follow the node '
                        'steps with /clock and needs use_sim_time True')
            return (f'use_sim_time = {value!r} is refused: with clock_mode own the node '
                    'publishes /clock itself and keeps use_sim_time False (start it with '
                    'clock_mode:=follow to use an external /clock)')
        spec = parameters.SPECS.get(name)
        shown = f'{value!r} {spec.unit if spec else ""}'.rstrip()
        return (f'{name} = {shown} is refused: {name} is read-only (set it at start-up, with '
                f'--ros-args -p {name}:=... or a params file); it is {fixed!r}')

    def _current(self, name):
        """Return a parameter's value as set so far (this batch's sets included)."""
        return self._node.get_parameter(name).value

    def _applied(self, name):
        """Return the value the running simulation uses."""
        if name in parameters.PHYSICS_NAMES:
            return parameters.physics_values(self.config)[name]
        return getattr(self.settings, name)

    def _refusal(self, spec, value):
        """Return why ``value`` is refused for ``spec`` now (type, range, phase), or ``None``."""
        reason = parameters.check(spec, value)
        if reason is not None:
            return reason
        if _same(self._current(spec.name), value):
            return None  # a set to the current value changes nothing, in any phase
        phase = self._node.simulator.phase
        if spec.carried_only and phase is not Phase.CARRIED:
            shown = f'{value!r} {spec.unit}'.rstrip()
            return (f'{spec.name} = {shown} is not accepted in phase {phase.value}: it may '
                    f'change only while the cargo is carried (accepted {spec.accepted()}); '
                    'call the reset service first')
        return None

    def _pre_set(self, params):
        """
        Coerce and pre-check a set before rclpy's descriptor checks (pre-set callback).

        An int for a double parameter becomes that double (``ros2 param set ... 600``). A value
        the node refuses (type, exact range, NaN, phase) is replaced by the current value,
        which passes rclpy's type and range checks, and its reason kept for :meth:`_on_set`
        to return: so the answer is always the node's own, naming the value, the accepted
        range and the unit, and nothing changes.
        """
        self._refused = {}
        out = []
        for param in params:
            spec = parameters.SPECS.get(param.name)
            if spec is None or spec.read_only:
                out.append(param)
                continue
            value = parameters.coerce(spec, param.value)
            reason = self._refusal(spec, value)
            if reason is not None:
                self._refused[param.name] = reason
                value = self._current(param.name)
            out.append(param if value is param.value else parameter(spec, value))
        return out

    def _on_set(self, params):
        refused, self._refused = self._refused, {}
        physics = {}
        wind = {}
        altitude = self._current('release_altitude_m')
        for param in params:
            spec = parameters.SPECS.get(param.name)
            if spec is None:
                continue
            reason = refused.get(param.name) or self._refusal(spec, param.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            if param.name in parameters.PHYSICS_NAMES:
                physics[param.name] = param.value
            if param.name in parameters.WIND_NAMES:
                wind[param.name] = param.value
            if param.name == 'release_altitude_m':
                altitude = param.value
            if param.name == 'dispersion_summary_file' and param.value:
                # Read now: a file that cannot be drawn is refused, the ellipses stay as they were.
                try:
                    read_summary(param.value)
                except DispersionFileError as exc:
                    return SetParametersResult(successful=False, reason=(
                        f'{param.name} = {param.value!r} is refused: {exc}'))
        if physics:
            pending = {name: value for name, value in self._pending.items()
                       if name in parameters.PHYSICS_NAMES}
            shown = ', '.join(
                f'{name} = {value!r} {parameters.SPECS[name].unit}'.rstrip()
                for name, value in physics.items())
            try:
                config = parameters.config_with(self.config, {**pending, **physics})
            except InvalidConfigError as exc:
                reason = str(exc)
                if not any(reason.startswith(name) for name in physics):
                    reason = f'{shown} is refused with the other values: {reason}'
                return SetParametersResult(successful=False, reason=reason)
            reason = unrunnable(config, altitude)
            if reason is not None:
                accepted = '; '.join(f'{name} accepted {parameters.SPECS[name].accepted()}'
                                     for name in physics)
                return SetParametersResult(successful=False,
                                           reason=f'{shown}: {reason} ({accepted})')
        stick = {param.name: param.value for param in params
                 if param.name in parameters.STICK_NAMES}
        if stick or physics:
            values = {name: stick.get(name, self._current(name))
                      for name in ('exit_interval_s', 'bundle_cases')}
            try:
                config = parameters.config_with(self.config, {**{
                    name: value for name, value in self._pending.items()
                    if name in parameters.PHYSICS_NAMES}, **physics})
            except InvalidConfigError:
                config = self.config  # (refused above already)
            reason = _stick_refusal(self.settings.bundles, values['exit_interval_s'],
                                    values['bundle_cases'], config)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        if wind:
            # The wind as it would be: a profile file is read (again) now, so that a file that
            # no longer parses is refused here and the running sim keeps its wind.
            values = {name: self._current(name) for name in parameters.WIND_NAMES}
            values.update(wind)
            try:
                parameters.wind_of(values)
            except WindFileError as exc:
                shown = ', '.join(f'{name} = {value!r}' for name, value in wind.items())
                return SetParametersResult(successful=False,
                                           reason=f'{shown} is refused: {exc}')
            except InvalidConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        names = {param.name for param in params}
        if names & (TRACK_NAMES | parameters.WIND_NAMES | parameters.PHYSICS_NAMES):
            reason = self._track_refusal(params, altitude)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _track_refusal(self, params, altitude):
        """
        Return why the track could not be held with ``params`` set, or ``None``.

        At the release altitude of the run a change of the drop starts; at the aircraft's
        altitude now for a change of the wind alone (it applies to the run under way).
        """
        given = {param.name: param.value for param in params
                 if param.name in parameters.SPECS}
        values = {name: given.get(name, self._current(name))
                  for name in TRACK_NAMES | parameters.WIND_NAMES}
        physics = {name: value for name, value in {**self._pending, **given}.items()
                   if name in parameters.PHYSICS_NAMES}
        try:
            config = parameters.config_with(self.config, physics)
        except InvalidConfigError:
            return None  # refused as physics, with its own reason
        if not set(given) - parameters.WIND_NAMES:
            simulator = self._node.simulator
            try:
                altitude = simulator.aircraft_state()[0][2]
            except (AttributeError, Para2BodyError):
                pass  # no aircraft, or one that already failed: the release altitude
        reason = untrackable(config, {name: values[name] for name in parameters.WIND_NAMES},
                             values['heading'], altitude, values['aircraft_track'])
        if reason is None:
            return None
        named = ', '.join(f'{name} = {value!r}' for name, value in given.items())
        return f'{named} refused: {reason}'  # the values set, then why

    def _post_set(self, params):
        for param in params:
            if param.name in parameters.SPECS:
                self._pending[param.name] = param.value
        if self._depth == 0:
            self._flush()

    def _flush(self):
        pending, self._pending = self._pending, {}
        changes = {name: value for name, value in pending.items()
                   if not _same(self._applied(name), value)}
        if not changes:
            return
        physics = set(changes) & parameters.PHYSICS_NAMES
        self.settings = dataclasses.replace(
            self.settings, **{name: changes[name] for name in set(changes) - physics})
        if physics:
            self.config = parameters.config_with(
                self.config, {name: changes[name] for name in physics})
        self._apply(changes)
