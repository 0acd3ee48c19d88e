"""
``sim_node``: the two-body parachute-cargo model as a ROS 2 node that owns simulated time.

The node wraps one :class:`~para2body_ros.physics.Simulator` per *run*. It steps it by the fixed
``step_size_s``, publishes ``/clock`` and the state in the ``map`` frame (REP-103, see
:mod:`.conversions`) and takes ``release`` and ``reefing_cut`` commands on topics and services.
Peers run with ``use_sim_time:=true``.

Time. Stepping is driven by a timer on the **steady** (wall) clock, never by a timer on the sim
time the node itself publishes. With ``real_time_factor`` > 0 each tick catches up with the
wall-clock schedule (step k is due ``k * step_size_s / real_time_factor`` after the schedule's
anchor); with 0 the timer is always ready and each tick runs a bounded batch of steps, so
subscriptions, services and parameter requests are served between batches. ``pause`` stops the
timer; ``step`` then advances ``steps_per_trigger`` steps per call (lockstep). Sim time never
goes back: ``reset`` starts a new run at the current sim time.

Commands. The executor is single-threaded and steps happen inside one callback, so every other
callback sees the simulator *between* two steps: a command is applied at that step boundary
(while paused: at once), its sim time is published on ``events``, and a command that does not
apply in the current phase is refused with the reason (on ``events``, in the log and in the
service answer) and changes nothing.

Recording (issue 4; :mod:`.run_log`). With ``record`` (default true) every run is written to
``<record_dir>/<run name>/<run name>_0.mcap`` with a rosbag2 ``metadata.yaml``; ``reset`` (or an
accepted change of a parameter that describes the drop: physics, ``release_altitude_m``,
``step_size_s``) closes the log and starts the next one. Every accepted parameter set is also
an ``events`` entry (``"event": "parameters"``, ``changes``). The log holds every
message of :data:`OUTPUTS` on its resolved name with its QoS (all go out through
:meth:`SimNode._publish`, which serialises each once, publishes and records those bytes, then
hands ``(topic, message, sim time in ns)`` to the hooks of :meth:`SimNode.add_publish_hook`),
every ``release``/``reefing_cut`` command received on a topic or a service (as
``std_msgs/msg/Empty`` on the command's resolved name, at the sim time it was handled) and the
run configuration as the MCAP metadata record ``para2body_ros/config``
(:data:`.run_log.CONFIG_METADATA_NAME`; keys in :mod:`.run_log`). ``record`` and
``record_dir`` are read-only. An unusable ``record_dir`` stops the node at start-up (exit code
2, one line); a write fault later (disk full) is logged once and reported on ``/diagnostics``
(status ``<node>: recording``, level ERROR, reason and dropped count) while the simulation goes
on. :func:`main` turns SIGINT and SIGTERM into a clean shutdown that finishes the log; after a
SIGKILL, ``recover`` restores every closed chunk (at most about 1 s of sim time is lost).
``exit_on_landing`` ends :func:`main` when the cargo lands.
"""

import collections
import difflib
import json
import math
import signal
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Empty, Float64, String
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from para2body_ros.physics import (
    CommandRejectedError,
    EventKind,
    InvalidConfigError,
    Phase,
    SimulationError,
    Simulator,
    table1,
)
from para2body_ros.recording import qos, RecordingError
from para2body_ros.ros import conversions, parameters, session

CLOCK_QOS = qos.CLOCK.to_rclpy()
STATE_QOS = qos.STATE.to_rclpy()
COMMAND_QOS = qos.COMMAND.to_rclpy()
EVENTS_QOS = qos.EVENTS.to_rclpy()
LATCHED_QOS = qos.LATCHED_STATE.to_rclpy()

NODE_NAME = 'sim_node'

OUTPUTS = {
    '/clock': (ClockMsg, CLOCK_QOS),
    'cargo/pose': (PoseStamped, STATE_QOS),
    'parachute/pose': (PoseStamped, STATE_QOS),
    'cargo/twist': (TwistStamped, STATE_QOS),
    'parachute/twist': (TwistStamped, STATE_QOS),
    'line/tension': (Float64, STATE_QOS),
    'line/wrench': (WrenchStamped, STATE_QOS),
    'aircraft/pose': (PoseStamped, STATE_QOS),
    'markers': (MarkerArray, STATE_QOS),
    'cargo/path': (Path, STATE_QOS),
    'phase': (String, LATCHED_QOS),
    'events': (String, EVENTS_QOS),
    '/diagnostics': (DiagnosticArray, STATE_QOS),
}
"""Every topic ``sim_node`` publishes: ``{name: (message type, QoS profile)}``."""

NEW_RUN_NODE_PARAMS = frozenset(
    spec.name for spec in parameters.NODE_PARAMS + parameters.RUN_PARAMS if spec.carried_only)
"""The non-physics parameters that describe the drop (``release_altitude_m``, ``step_size_s``):
changeable only while carried, an accepted change starts a new run."""

COMMANDS = ('release', 'reefing_cut')
"""The command topics (``std_msgs/Empty``) and Trigger services of the same names."""

MIN_TIMER_PERIOD_S = 0.001
"""Shortest period of the stepping timer in real-time mode; faster schedules step in batches."""

BATCH_WALL_NS = 5_000_000
"""Wall time one timer tick may step for (as fast as possible, or catching up), in ns."""

MAX_LAG_S = 0.5
"""Wall time the real-time schedule may lag before it is re-anchored (with a warning)."""

ON_SCHEDULE_S = 1.0
"""Wall time the schedule must be kept (every due step done in its tick) to clear the lag
warning on ``/diagnostics``."""

PATH_MAX_POSES = 10_000
"""Longest ``cargo/path``; older poses are dropped."""

DIAGNOSTICS_PERIOD_S = 1.0
"""Wall-clock period of ``/diagnostics``."""

LATENCY_WINDOW = 4096
"""Number of recent real-time steps whose lateness ``/diagnostics`` summarises."""

_NS = 1_000_000_000
_EMPTY_CDR = serialize_message(Empty())

USAGE = """\
usage: sim_node [-h] [--ros-args ARGS...]

Simulate a parachute and its cargo (Natick TR 69-80-AD two-body model) in simulated time:
publishes /clock and the state in the map frame, takes release and reefing_cut commands
(topics std_msgs/Empty and services std_srvs/Trigger), and pause, step and reset services.
Peers run with use_sim_time:=true. Every run is recorded as a rosbag2 MCAP log in
runs/<run name>/ (parameters record, record_dir); SIGINT and SIGTERM finish the log.

options:
  -h, --help   show this help and exit
  --ros-args   ROS arguments, e.g.
               --ros-args --params-file config/sim_node.yaml
               --ros-args -p case:=26 -p auto_release_time:=-1.0 -r __ns:=/drop1

The parameters, topics and services are listed in the README, section "sim_node".
"""


class ParameterConfigError(ValueError):
    """A start-up parameter value (params file, ``-p``) of the wrong type or out of range."""


class UnknownParameterError(ParameterConfigError):
    """
    An override (params file, ``-p``) names a parameter the node does not have.

    rclpy would ignore it silently, so a misspelt name would run with the default.
    """

    def __init__(self, unknown, known):
        hints = []
        for name in unknown:
            close = difflib.get_close_matches(name, known, n=1)
            if close:
                hints.append(f'{name} -> {close[0]}?')
        self.unknown = list(unknown)
        super().__init__(
            f'unknown parameter{"s" if len(unknown) > 1 else ""} {", ".join(unknown)}'
            + (f' (did you mean: {"; ".join(hints)})' if hints else '')
            + ': sim_node has no such parameter; see the parameter table in README.md, '
            'section "sim_node" (a params file\'s /** section is given to every node)')


def _fmt(value, spec='.3f', unit=''):
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return 'n/a'
    return f'{value:{spec}}{unit}'.rstrip()


def summary_line(summary):
    """Return the one-line text of a :meth:`SimNode.summary` (``n/a`` for what is missing)."""
    return (f'release t = {_fmt(summary["release_time_s"], unit=" s")}, '
            f'cut t = {_fmt(summary["cut_time_s"], unit=" s")}, '
            'altitude loss to equilibrium '
            f'{_fmt(summary["altitude_loss_to_equilibrium_m"], ".2f", " m")}, '
            f'time to equilibrium {_fmt(summary["time_to_equilibrium_s"], unit=" s")}, '
            f'peak tension {_fmt(summary["peak_tension_n"], ".0f", " N")}, '
            f'landing speed {_fmt(summary["landing_speed_m_s"], ".3f", " m/s")}')


class SimNode(Node):
    """
    The simulator node (see the module docstring).

    :param node_name: the node's name.
    :param kwargs: passed to :class:`rclpy.node.Node` (namespace, parameter_overrides, ...).
    :raises InvalidConfigError: if the parameters give an invalid configuration.
    """

    def __init__(self, node_name=NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self._values, self._config = self._declare_parameters()
        self._publish_hooks = []
        self._outputs = {topic: self.create_publisher(msg_type, topic, qos)
                            for topic, (msg_type, qos) in OUTPUTS.items()}
        command_names = {}
        for kind in COMMANDS:
            subscription = self.create_subscription(
                Empty, kind, lambda _msg, kind=kind: self._received(kind, 'topic'), COMMAND_QOS)
            command_names[kind] = subscription.topic_name
            self.create_service(
                Trigger, kind,
                lambda _req, resp, kind=kind: self._answer(resp, *self._received(kind, 'service')))
        self._run_log = None
        if self._values['record']:
            topics = {topic: (self._outputs[topic].topic_name, msg_type, qos)
                      for topic, (msg_type, qos) in OUTPUTS.items()}
            topics.update({kind: (name, Empty, COMMAND_QOS)
                           for kind, name in command_names.items()})
            self._run_log = session.RecordingSession(
                self._values['record_dir'], session.node_prefix(self.get_fully_qualified_name()),
                topics, self.get_logger())
        self.create_service(Trigger, 'reset', self._on_reset)
        self.create_service(Trigger, 'step', self._on_step)
        self.create_service(SetBool, 'pause', self._on_pause)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._step_timer = None
        self._paused = self._values['start_paused']
        self._stop_batch = False
        self._failure = None
        self._finished = False
        self._exit_pending = False
        self._state_ns = -1
        self._lagging = False
        self._on_schedule_since_ns = None
        self._diagnostics_key = None
        self._lateness_ns = collections.deque(maxlen=LATENCY_WINDOW)
        self._last_clock_ns = -1
        self._clock_msg = conversions.clock(0)
        self._run = 0
        self._run_offset_ns = 0
        self._sim = None
        self._update_rates()
        self._new_run('start')
        self._rtf_mark = (time.monotonic_ns(), self.now_ns)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=self._steady)
        self._refused = {}
        self.add_pre_set_parameters_callback(self._pre_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._reschedule()
        self.get_logger().info(
            f'case {self._values["case"]}, release altitude '
            f'{self._values["release_altitude_m"]:.1f} m, step {self._dt:g} s, '
            + ('paused (lockstep: call step)' if self._paused else
               f'real_time_factor {self._values["real_time_factor"]:g}'))

    # Public API.

    @property
    def simulator(self):
        """The :class:`~para2body_ros.physics.Simulator` of the current run."""
        return self._sim

    @property
    def config(self):
        """The :class:`~para2body_ros.physics.AirdropConfig` of the current run."""
        return self._config

    @property
    def run(self):
        """The number of the current run (1 for the first)."""
        return self._run

    @property
    def paused(self):
        """Whether stepping is paused (lockstep: advance with the ``step`` service)."""
        return self._paused

    @property
    def finished(self):
        """Whether the node is done (``exit_on_landing`` and the cargo has landed)."""
        return self._finished

    @property
    def run_log(self):
        """The :class:`~.run_log.RunLog` (``None`` with ``record: false``)."""
        return self._run_log

    def close_run_log(self):
        """
        Finish the current run log (idempotent; also done by :meth:`destroy_node`).

        :returns: ``True`` if nothing is recorded or every run's log was finished without fault.
        """
        if self._run_log is None:
            return True
        if self._run_log.recorder is not None:
            self._publish_diagnostics_once()  # the final values, into the log
        self._run_log.close()
        return self._run_log.faults == 0

    def destroy_node(self):
        """Finish the run log, then destroy the node."""
        self.close_run_log()
        return super().destroy_node()

    @property
    def now_ns(self):
        """The sim time of the current step boundary, in ns (what ``/clock`` shows)."""
        return self._run_offset_ns + round(self._sim.t * _NS)

    def step_lateness_ns(self):
        """Return the lateness of recent real-time steps against their schedule, in ns."""
        return list(self._lateness_ns)

    def add_publish_hook(self, hook):
        """
        Call ``hook(topic, message, time_ns)`` for every message the node publishes.

        ``topic`` is a key of :data:`OUTPUTS`; ``time_ns`` the sim time of the message (the
        recorder's log time). Hooks run in the executor thread, right after the publish. The
        state messages are reused for the next publish: serialise the message in the hook
        (``rclpy.serialization.serialize_message``), do not keep it.
        """
        self._publish_hooks.append(hook)

    def remove_publish_hook(self, hook):
        """Stop calling a hook added with :meth:`add_publish_hook`."""
        self._publish_hooks.remove(hook)

    # Parameters.

    def _declare_parameters(self):
        # rclpy applies overrides (params files, -p, parameter_overrides) inside
        # declare_parameter, where a mismatch raises with neither range nor unit. Check them
        # first: an int for a double is taken as that double, anything else refused with the
        # parameter, the value, the expected type and the accepted range. Node keeps the
        # overrides in _parameter_overrides (Jazzy has no public accessor).
        overrides = self._parameter_overrides
        for name, param in list(overrides.items()):
            spec = parameters.SPECS.get(name)
            if spec is None:
                continue
            value = parameters.coerce(spec, param.value)
            if value is not param.value:
                overrides[name] = Parameter(name, value=value)
            reason = parameters.check(spec, value)
            if reason is not None:
                raise ParameterConfigError(reason)
        values = {}
        for spec in parameters.NODE_PARAMS + parameters.RUN_PARAMS:
            values[spec.name] = self.declare_parameter(
                spec.name, spec.default, spec.descriptor()).value
        number = values['case']
        base = table1.case(number)
        defaults = parameters.physics_values(base)
        for spec in parameters.PHYSICS_PARAMS:
            values[spec.name] = self.declare_parameter(
                spec.name, defaults[spec.name], spec.descriptor()).value
        for name, value in values.items():
            spec = parameters.SPECS[name]
            reason = parameters.check(spec, value)
            if reason is not None:
                raise InvalidConfigError(name, value, spec.unit, spec.accepted())
        unknown = sorted(set(overrides) - set(self._parameters))
        if unknown:
            raise UnknownParameterError(unknown, self._parameters)
        changes = {name: values[name] for name in parameters.PHYSICS_NAMES
                   if values[name] != defaults[name]}
        return values, parameters.config_with(base, changes)

    def _refusal(self, spec, value):
        """Return why ``value`` is refused for ``spec`` now (type, range, phase), or ``None``."""
        reason = parameters.check(spec, value)
        if reason is None and spec.carried_only and self._sim.phase is not Phase.CARRIED:
            shown = f'{value!r} {spec.unit}'.rstrip()
            reason = (f'{spec.name} = {shown} is not accepted in phase '
                      f'{self._sim.phase.value}: it may change only while the cargo is '
                      f'carried (accepted {spec.accepted()}); call the reset service first')
        return reason

    def _pre_set_parameters(self, params):
        """
        Coerce and pre-check a set before rclpy's descriptor checks (pre-set callback).

        An int for a double parameter becomes that double (``ros2 param set ... 600``). A value
        the node refuses (type, exact range, NaN, phase) is replaced by the current value,
        which passes rclpy's type and range checks, and its reason kept for
        :meth:`_on_set_parameters` to return: so the answer is always the node's own, naming
        the value, the accepted range and the unit, and nothing changes. Read-only parameters
        are left to rclpy (``Trying to set a read-only parameter``).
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
                value = self._values[param.name]
            out.append(param if value is param.value else Parameter(param.name, value=value))
        return out

    def _on_set_parameters(self, params):
        refused, self._refused = self._refused, {}
        physics = {}
        for param in params:
            spec = parameters.SPECS.get(param.name)
            if spec is None:
                continue
            reason = refused.get(param.name) or self._refusal(spec, param.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            if param.name in parameters.PHYSICS_NAMES:
                physics[param.name] = param.value
        if physics:
            try:
                parameters.config_with(self._config, physics)
            except InvalidConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params):
        changes = {}
        for param in params:
            if param.name in parameters.SPECS:
                self._values[param.name] = param.value
                changes[param.name] = param.value
        names = set(changes)
        physics = names & parameters.PHYSICS_NAMES
        if physics:
            self._config = parameters.config_with(
                self._config, {name: self._values[name] for name in physics})
        if names & {'step_size_s', 'publish_rate_hz', 'clock_rate_hz'}:
            self._update_rates()
        drop = physics | (names & NEW_RUN_NODE_PARAMS)
        if drop:
            self._new_run('parameters changed: ' + ', '.join(sorted(drop)))
        if changes:
            # After the new run's 'run' event, so that the log of the run it applies to says so.
            self._emit({'event': 'parameters', 'run': self._run, 't': self.now_ns / _NS,
                        'phase': self._sim.phase.value, 'changes': changes})
        if names & {'step_size_s', 'real_time_factor'}:
            self._reschedule()

    def _update_rates(self):
        self._dt = self._values['step_size_s']
        self._publish_every = max(1, round(1.0 / (self._values['publish_rate_hz'] * self._dt)))
        self._clock_every = max(1, round(1.0 / (self._values['clock_rate_hz'] * self._dt)))

    # Runs and time.

    def _new_run(self, reason):
        """Start a new run (``carried``) at the current sim time."""
        if self._sim is not None:
            self._publish_diagnostics_once()  # the last values of the run, into its log
        start_ns = 0 if self._sim is None else self.now_ns
        self._run += 1
        self._run_offset_ns = start_ns
        self._sim = Simulator(self._config, released=False,
                              initial_altitude=self._values['release_altitude_m'])
        if self._run_log is not None:
            config, values, run = self._config, dict(self._values), self._run
            self._run_log.start(run, lambda name: session.config_metadata(
                config, values, name, run=run, node=self.get_fully_qualified_name(),
                start_time_ns=start_ns), strict=run == 1)
        self._run_steps = 0
        self._consumed = 0
        self._peak_tension = 0.0
        self._peak_tension_run_time = None
        self._failure = None
        self._path = collections.deque(maxlen=PATH_MAX_POSES)
        self._next_path_time = 0.0
        self._phase = None
        self._messages = conversions.StateMessages(self._config,
                                                   self._values['release_altitude_m'])
        self._emit({'event': 'run', 'run': self._run, 't': start_ns / _NS,
                    'phase': self._sim.phase.value, 'reason': reason,
                    'case': self._values['case']})
        if self._run > 1:
            self.get_logger().info(f'run {self._run} started at t = {start_ns / _NS:.3f} s '
                                   f'({reason})')
        self._publish_phase()
        self._publish_clock()
        self._publish_state()

    def _reschedule(self):
        """(Re)create the stepping timer for the current rate, anchoring the schedule now."""
        if self._step_timer is not None:
            self.destroy_timer(self._step_timer)
            self._step_timer = None
        if self._paused:
            return
        rtf = self._values['real_time_factor']
        period = 0.0 if rtf == 0.0 else max(self._dt / rtf, MIN_TIMER_PERIOD_S)
        self._anchor_wall_ns = time.monotonic_ns()
        self._anchor_steps = 0
        self._lagging = False
        self._on_schedule_since_ns = None
        self._step_timer = self.create_timer(period, self._on_step_timer, clock=self._steady)

    def _on_step_timer(self):
        if self._paused or self._failure is not None or self._finished:
            return
        now = time.monotonic_ns()
        deadline = now + BATCH_WALL_NS
        rtf = self._values['real_time_factor']
        if rtf == 0.0:
            while not self._paused and time.monotonic_ns() < deadline:
                if self._advance(self._publish_every) < self._publish_every:
                    break
            return
        step_ns = self._dt * _NS / rtf
        behind = int((now - self._anchor_wall_ns) / step_ns) - self._anchor_steps
        if behind * step_ns > MAX_LAG_S * _NS:
            if not self._lagging:
                self.get_logger().warning(
                    f'cannot keep up with real_time_factor {rtf:g} (step {self._dt:g} s): '
                    'the schedule is re-anchored and sim time runs slower')
            self._lagging = True
            self._on_schedule_since_ns = None
            self._anchor_wall_ns = now
            self._anchor_steps = 0
            return
        while behind > 0 and not self._paused:
            target = self._anchor_wall_ns + (self._anchor_steps + 1) * step_ns
            self._lateness_ns.append(time.monotonic_ns() - target)
            if self._advance(1) < 1:
                break
            self._anchor_steps += 1
            behind -= 1
            if time.monotonic_ns() >= deadline:
                break
        if self._lagging:
            self._check_back_on_schedule(now, behind)

    def _check_back_on_schedule(self, now, behind):
        """Clear the lag warning once every tick has done all its due steps for a while."""
        if behind > 0:
            self._on_schedule_since_ns = None
        elif self._on_schedule_since_ns is None:
            self._on_schedule_since_ns = now
        elif now - self._on_schedule_since_ns >= ON_SCHEDULE_S * _NS:
            self._lagging = False
            self._on_schedule_since_ns = None
            self.get_logger().info(
                f'back on schedule with real_time_factor {self._values["real_time_factor"]:g} '
                f'for {ON_SCHEDULE_S:g} s of wall time')

    def _advance(self, count):
        """
        Step up to ``count`` times, publishing on the rate grids; return the steps done.

        Stops early at a failure, or at landing with ``pause_at_landing``.
        """
        sim = self._sim
        dt = self._dt
        self._stop_batch = False
        for done in range(count):
            self._check_automatic()
            try:
                sim.step(dt)
            except SimulationError as exc:
                self._fail(exc)
                return done
            self._run_steps += 1
            tension = sim.tension
            if tension > self._peak_tension:
                self._peak_tension = tension
                self._peak_tension_run_time = sim.t
            if len(sim.events) > self._consumed:
                self._drain_events()
            n = self._run_steps
            if n % self._clock_every == 0:
                self._publish_clock()
            if n % self._publish_every == 0:
                self._publish_state()
            if self._stop_batch:
                if self._exit_pending:
                    self._finish()
                return done + 1
        return count

    def _check_automatic(self):
        """Apply the automatic release and reefing cut that are due at this step boundary."""
        sim = self._sim
        if sim.cut_time is not None or sim.landing is not None:
            return
        due = sim.t + 0.5 * self._dt
        if sim.release_time is None:
            release_at = self._values['auto_release_time']
            if 0.0 <= release_at <= due:
                self._command('release', 'auto')  # which checks the cut in turn
            return
        delay = self._values['reefing_cut_delay']
        if 0.0 <= delay and sim.release_time + delay <= due:
            self._command('reefing_cut', 'auto')

    def _fail(self, exc):
        self._failure = exc
        self.get_logger().error(f'run {self._run}: simulation failed: {exc}; call reset')
        self._emit({'event': 'failed', 'run': self._run, 't': self.now_ns / _NS,
                    'phase': self._sim.phase.value, 'reason': str(exc)})
        self._publish_diagnostics_once()
        self._stop_batch = True

    def _finish(self):
        """End the session at landing (``exit_on_landing``): last state, then stop stepping."""
        self._exit_pending = False
        self._publish_clock()
        if self._state_ns != self.now_ns:
            self._publish_state()
        self._finished = True
        self.get_logger().info(f'landed at t = {self.now_ns / _NS:.3f} s: exit_on_landing, '
                               'shutting down')

    # Commands and services.

    def _received(self, kind, source):
        """Record a received command (topic or service) at this step boundary, then apply it."""
        if self._run_log is not None:
            self._run_log.write(kind, _EMPTY_CDR, self.now_ns)
        return self._command(kind, source)

    def _command(self, kind, source):
        """
        Apply ``release`` or ``reefing_cut`` now, at the current step boundary.

        :returns: ``(success, message)``.
        """
        sim = self._sim
        t = self.now_ns / _NS
        reason = None
        if self._failure is not None:
            reason = (f'{kind} refused at t = {t:.3f} s: the simulation failed '
                      f'({self._failure}); call reset')
        elif sim.phase is Phase.LANDED:
            reason = f'{kind} refused at t = {t:.3f} s: the cargo has landed (phase landed)'
        else:
            try:
                getattr(sim, kind)()
            except CommandRejectedError as exc:
                reason = str(exc)
        if reason is not None:
            self.get_logger().warning(f'{kind} ({source}) refused: {reason}')
            self._emit({'event': 'refused', 'command': kind, 'source': source,
                        'run': self._run, 't': t, 'phase': sim.phase.value, 'reason': reason})
            return False, reason
        self._drain_events(source)
        self._check_automatic()
        return True, (f'{kind} applied at t = {t:.6f} s (run {self._run}, run time '
                      f'{sim.t:.6f} s); phase {sim.phase.value}')

    @staticmethod
    def _answer(response, success, message):
        response.success = success
        response.message = message
        return response

    def _on_reset(self, _request, response):
        self._new_run('reset')
        self._reschedule()
        return self._answer(response, True, f'run {self._run} started at t = '
                            f'{self.now_ns / _NS:.6f} s (phase carried)')

    def _on_step(self, _request, response):
        if not self._paused:
            return self._answer(response, False, 'step refused: the simulation is running; '
                                'pause it first (service pause, data: true)')
        if self._failure is not None:
            return self._answer(response, False, f'step refused: the simulation failed '
                                f'({self._failure}); call reset')
        wanted = self._values['steps_per_trigger']
        done = self._advance(wanted)
        self._publish_clock()
        return self._answer(response, True, f'advanced {done} of {wanted} step(s) to t = '
                            f'{self.now_ns / _NS:.6f} s (phase {self._sim.phase.value})')

    def _on_pause(self, request, response):
        t = self.now_ns / _NS
        if bool(request.data) == self._paused:
            state = 'paused' if self._paused else 'running'
            return self._answer(response, True, f'already {state} at t = {t:.6f} s')
        self._set_paused(bool(request.data))
        state = 'paused' if self._paused else 'resumed'
        return self._answer(response, True, f'{state} at t = {t:.6f} s')

    def _set_paused(self, paused):
        self._paused = paused
        if paused:
            self._stop_batch = True
            if self._step_timer is not None:
                self._step_timer.cancel()
            self._publish_clock()
            self._publish_diagnostics_once()
        else:
            self._reschedule()

    # Events and outputs.

    def _drain_events(self, source=None):
        events = self._sim.events
        while self._consumed < len(events):
            event = events[self._consumed]
            self._consumed += 1
            self._on_event(event, source)
        self._publish_phase()

    def _on_event(self, event, source):
        sample = event.sample
        kind = event.kind
        if kind is not EventKind.GROUND and sample.tension > self._peak_tension:
            self._peak_tension = sample.tension
            self._peak_tension_run_time = event.t
        t = (self._run_offset_ns + round(event.t * _NS)) / _NS
        # The phase after the event, as for every event (the sample's own phase is the one
        # before a full open or an equilibrium, the one after a release).
        fields = {'event': kind.value, 'run': self._run, 't': t, 'run_time': event.t,
                  'phase': self._sim.phase_at(event.t).value}
        if kind in (EventKind.RELEASE, EventKind.REEFING_CUT):
            fields['source'] = source or 'auto'
        if kind is EventKind.RELEASE:
            fields['altitude_m'] = sample.altitude_c
        summary = None
        if kind is EventKind.EQUILIBRIUM or kind is EventKind.GROUND:
            summary = self.summary()
            fields.update(summary)
        self._emit(fields)
        if summary is None:
            self.get_logger().info(f'{kind.value} at t = {t:.3f} s (run {self._run})')
            return
        label = 'equilibrium' if kind is EventKind.EQUILIBRIUM else 'landed'
        self.get_logger().info(f'{label} (run {self._run}): ' + summary_line(summary))
        self._publish_diagnostics_once()
        if kind is EventKind.GROUND and self._values['pause_at_landing'] and not self._paused:
            self._set_paused(True)
        if kind is EventKind.GROUND and self._values['exit_on_landing']:
            self._exit_pending = True
        self._stop_batch = self._stop_batch or kind is EventKind.GROUND

    def summary(self):
        """
        Return the current run's summary so far (``None`` for what has not happened).

        Keys: ``release_time_s`` and ``cut_time_s`` (sim time), ``altitude_loss_to_equilibrium_m``
        (cargo altitude at release minus at equilibrium), ``time_to_equilibrium_s`` (from
        release), ``peak_tension_n`` (largest step-end or event tension),
        ``peak_tension_time_s`` (sim time of that step end or event) and ``landing_speed_m_s``
        (cargo speed at ground contact).
        """
        sim = self._sim
        found = {e.kind: e for e in sim.events}

        def sim_time(run_time):
            if run_time is None:
                return None
            return (self._run_offset_ns + round(run_time * _NS)) / _NS

        release, equilibrium = found.get(EventKind.RELEASE), found.get(EventKind.EQUILIBRIUM)
        ground = found.get(EventKind.GROUND)
        loss = to_eq = None
        if release is not None and equilibrium is not None:
            loss = release.sample.altitude_c - equilibrium.sample.altitude_c
            to_eq = equilibrium.t - release.t
        return {
            'release_time_s': sim_time(sim.release_time),
            'cut_time_s': sim_time(sim.cut_time),
            'altitude_loss_to_equilibrium_m': loss,
            'time_to_equilibrium_s': to_eq,
            'peak_tension_n': self._peak_tension,
            'peak_tension_time_s': sim_time(self._peak_tension_run_time),
            'landing_speed_m_s': None if ground is None else ground.sample.speed_c,
        }

    def _emit(self, fields):
        self._publish('events', String(data=json.dumps(fields)))

    def _publish_phase(self):
        phase = self._sim.phase
        if phase is not self._phase:
            self._phase = phase
            self._publish('phase', String(data=phase.value))

    def _publish_clock(self):
        now = self.now_ns
        if now > self._last_clock_ns:
            self._last_clock_ns = now
            stamp = self._clock_msg.clock
            stamp.sec, stamp.nanosec = divmod(now, _NS)
            self._publish('/clock', self._clock_msg)

    def _publish_state(self):
        now = self.now_ns
        sample = self._sim.sample()
        carried = sample.phase is Phase.CARRIED
        out = self._messages
        self._state_ns = now
        out.fill(now, sample, carried)
        self._publish('cargo/pose', out.cargo_pose)
        self._publish('parachute/pose', out.parachute_pose)
        self._publish('cargo/twist', out.cargo_twist)
        self._publish('parachute/twist', out.parachute_twist)
        self._publish('line/tension', out.tension)
        self._publish('line/wrench', out.wrench)
        if carried:
            self._publish('aircraft/pose', out.aircraft_pose)
        self._publish('markers', out.markers)
        if sample.t + 0.5 * self._dt >= self._next_path_time:
            cargo = out.cargo_pose
            self._path.append(conversions.pose(
                now, sample.x_c, sample.z_c, out.release_altitude,
                (cargo.pose.orientation.y, cargo.pose.orientation.w)))
            self._next_path_time = sample.t + self._values['path_interval_s']
            self._publish('cargo/path', conversions.path(now, self._path))

    def _publish_diagnostics_once(self):
        """
        Publish ``/diagnostics`` now, unless already done for this run, sim time and state.

        Called at equilibrium, at ground contact, at a failure, at pause and before a run's log
        closes, so that a short run (flat out, shorter than the 1 s wall-clock period) still
        has its final values on the topic and in its log.
        """
        key = (self._run, self.now_ns, self._sim.phase, self._paused, self._lagging)
        if key != self._diagnostics_key:
            self._publish_diagnostics()

    def _publish_diagnostics(self):
        wall, now = time.monotonic_ns(), self.now_ns
        self._diagnostics_key = (self._run, now, self._sim.phase, self._paused, self._lagging)
        wall0, now0 = self._rtf_mark
        self._rtf_mark = (wall, now)
        measured = (now - now0) / (wall - wall0) if wall > wall0 else 0.0
        summary = self.summary()
        status = DiagnosticStatus(name=f'{self.get_name()}: simulation',
                                  hardware_id='para2body_ros')
        if self._failure is not None:
            status.level, status.message = DiagnosticStatus.ERROR, f'failed: {self._failure}'
        elif self._lagging:
            status.level = DiagnosticStatus.WARN
            status.message = f'{self._sim.phase.value}; cannot keep up with real_time_factor'
        else:
            status.level = DiagnosticStatus.OK
            status.message = self._sim.phase.value + (' (paused)' if self._paused else '')
        lateness = sorted(self._lateness_ns)
        values = {
            'phase': self._sim.phase.value,
            'run': self._run,
            'paused': self._paused,
            'sim_time_s': now / _NS,
            'run_time_s': self._sim.t,
            'real_time_factor': self._values['real_time_factor'],
            'measured_real_time_factor': measured,
            'step_lateness_p50_ms': lateness[len(lateness) // 2] / 1e6 if lateness else None,
            'step_lateness_p99_ms': lateness[int(0.99 * (len(lateness) - 1))] / 1e6
            if lateness else None,
        }
        values.update(summary)
        status.values = [KeyValue(key=key, value=_fmt(value, 'g') if isinstance(value, float)
                                  else ('n/a' if value is None else str(value)).lower())
                         for key, value in values.items()]
        if self._run_log is None:
            recording = session.off_status(self.get_name())
        else:
            self._run_log.check()
            recording = self._run_log.status(self.get_name())
        array = DiagnosticArray(status=[status, recording])
        array.header.stamp = conversions.stamp(now)
        self._publish('/diagnostics', array)

    def _publish(self, topic, msg):
        """
        Publish ``msg`` on ``topic`` (a key of :data:`OUTPUTS`), record it, call the hooks.

        While recording, the message is serialised once and those bytes are both published and
        recorded.
        """
        log = self._run_log
        if log is None:
            self._outputs[topic].publish(msg)
        elif log.active:
            data = serialize_message(msg)
            self._outputs[topic].publish(data)
            log.write(topic, data, self.now_ns)
        else:
            self._outputs[topic].publish(msg)
            log.write(topic, None, self.now_ns)
        if self._publish_hooks:
            time_ns = self.now_ns
            for hook in self._publish_hooks:
                hook(topic, msg, time_ns)


def wants_help(argv):
    """Return whether the non-ROS part of ``argv`` (program name excluded) asks for help."""
    for arg in argv:
        if arg == '--ros-args':
            return False
        if arg in ('-h', '--help'):
            return True
    return False


class _Stop:
    """SIGINT/SIGTERM handling of :func:`main`: the first signal asks for a clean shutdown."""

    def __init__(self):
        self.signal = None
        self.node = None

    def install(self):
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._handle)

    def _handle(self, signum, _frame):
        # Runs in the main thread between two bytecodes: only set flags here. A second signal
        # terminates at once (the log can then be repaired with `recover`).
        self.signal = signum
        if self.node is not None:
            self.node._stop_batch = True
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def main(args=None):
    """
    Run ``sim_node`` until shut down (``--help`` prints the usage without starting ROS).

    SIGINT and SIGTERM stop the executor between two callbacks and finish the run log (rclpy's
    own signal handlers are not installed: they invalidate the context while a batch of steps
    is still publishing). With ``exit_on_landing`` the node also stops when the cargo lands.

    :param args: command-line arguments, ``sys.argv`` when ``None``.
    :returns: the exit code: 0; 1 if a run could not be recorded completely; 2 for an invalid
        configuration or an unusable ``record_dir``.
    """
    argv = sys.argv if args is None else args
    if wants_help(argv[1:]):
        print(USAGE, end='')
        return 0
    stop = _Stop()
    stop.install()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = SimNode()
    except (InvalidConfigError, ParameterConfigError, InvalidParameterValueException,
            InvalidParameterTypeException, ParameterException) as exc:
        rclpy.logging.get_logger(NODE_NAME).fatal(f'invalid configuration: {exc}')
        rclpy.try_shutdown()
        return 2
    except RecordingError as exc:
        rclpy.logging.get_logger(NODE_NAME).fatal(
            f'cannot start: {exc} (set record_dir to a writable directory, or record:=false)')
        rclpy.try_shutdown()
        return 2
    stop.node = node
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while stop.signal is None and not node.finished:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if stop.signal is not None:
            node.get_logger().info(f'{signal.Signals(stop.signal).name}: shutting down')
        clean = node.close_run_log()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0 if clean else 1


if __name__ == '__main__':
    sys.exit(main())
