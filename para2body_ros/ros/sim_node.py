"""
``sim_node``: the two-body parachute-cargo model as a ROS 2 node in simulated time.

Wiring and callbacks: the step schedule is :mod:`.pacing`, the run's figures
:class:`~para2body_ros.physics.summary.RunTracker`, ``/diagnostics`` :mod:`.diagnostics`, the
parameter table :mod:`.parameters`, the messages :mod:`.conversions` and the run logs
:mod:`.session`. Topics, services, parameters, time and recording: README, section "sim_node".
"""

import collections
import dataclasses
import json
import math
import os
import signal
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import (
    PointStamped,
    PoseStamped,
    TwistStamped,
    Vector3Stamped,
    WrenchStamped,
)
from nav_msgs.msg import Path
from para2body_ros.physics import (
    CommandRejectedError,
    EventKind,
    InvalidConfigError,
    kernel,
    Phase,
    SimulationError,
)
from para2body_ros.physics.atmosphere import StandardAtmosphere
from para2body_ros.physics.landing_ellipse import read_summary
from para2body_ros.physics.spatial import SpatialSimulator
from para2body_ros.physics.summary import RunTracker
from para2body_ros.recording import qos, RecordingError
from para2body_ros.ros import (
    cdr,
    command_line,
    conversions,
    diagnostics,
    foxglove_server,
    pacing,
    parameter_gate,
    parameters,
    session,
)
from para2body_ros.ros.diagnostics import summary_line
from para2body_ros.ros.parameter_gate import (  # noqa: F401 (UnknownParameterError: public)
    ParameterConfigError,
    UnknownParameterError,
)
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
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
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import NavSatFix
from std_msgs.msg import Empty, Float64, String
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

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
    'aircraft/twist': (TwistStamped, STATE_QOS),
    'wind': (Vector3Stamped, STATE_QOS),
    'cargo/fix': (NavSatFix, STATE_QOS),
    'parachute/fix': (NavSatFix, STATE_QOS),
    'aircraft/fix': (NavSatFix, STATE_QOS),
    'target': (PointStamped, LATCHED_QOS),
    'markers': (MarkerArray, STATE_QOS),
    'cargo/path': (Path, STATE_QOS),
    'phase': (String, LATCHED_QOS),
    'events': (String, EVENTS_QOS),
    '/diagnostics': (DiagnosticArray, STATE_QOS),
}
"""Every topic ``sim_node`` publishes: ``{name: (message type, QoS profile)}``."""

NEW_RUN_NODE_PARAMS = frozenset(
    spec.name for spec in parameters.SETTINGS_PARAMS if spec.carried_only)
"""The non-physics parameters that describe the drop (``release_altitude_m``, ``step_size_s``,
the heading, the map points, the drop zone, the atmosphere): changeable only while carried, an
accepted change starts a new run."""

COMMANDS = ('release', 'reefing_cut')
"""The command topics (``std_msgs/Empty``) and Trigger services of the same names."""

PATH_MAX_POSES = 10_000
"""Longest ``cargo/path``; older poses are dropped."""

DIAGNOSTICS_PERIOD_S = 1.0
"""Wall-clock period of ``/diagnostics``."""

WIND_FILE_PERIOD_S = 0.5
"""Wall-clock period at which ``wind_profile_file`` and ``dispersion_summary_file`` are checked
for a change on disk."""

LATENCY_WINDOW = 4096
"""Number of recent real-time steps whose lateness ``/diagnostics`` summarises."""

NS = conversions.NS
_NO_MESSAGES = (None,) * len(cdr.StatePacker.TOPICS)
_EMPTY_CDR = serialize_message(Empty())

USAGE = """\
usage: sim_node [-h] [--ros-args ARGS...]

Simulate a parachute and its cargo (Natick TR 69-80-AD two-body model) in simulated time:
publishes /clock and the state in the map frame, takes release and reefing_cut commands
(topics std_msgs/Empty and services std_srvs/Trigger), and pause, step and reset services.
Peers run with use_sim_time:=true. Every run is recorded as a rosbag2 MCAP log in
runs/<run name>/ (parameters record, record_dir); SIGINT and SIGTERM finish the log.
-p foxglove_port:=8765 also serves the drop to Foxglove (ws://127.0.0.1:8765).

options:
  -h, --help   show this help and exit
  --ros-args   ROS arguments, e.g.
               --ros-args --params-file config/sim_node.yaml
               --ros-args -p case:=26 -p auto_release_time:=-1.0 -r __ns:=/drop1
               --ros-args -r __ns:=/drop2 -p clock_mode:=follow   (step with another /clock)

Anything else on the command line, or a params file that cannot be read, is an error (exit 2).

The parameters, topics and services are listed in the README, section "sim_node".
"""


@dataclasses.dataclass
class _StepCall:
    """A ``step`` service call in progress: stepped in slices by the stepping timer."""

    wanted: int
    future: Future
    done: int = 0


class SimNode(Node):
    """
    The simulator node (README, section "sim_node").

    :param node_name: the node's name.
    :param kwargs: passed to :class:`rclpy.node.Node` (namespace, parameter_overrides, ...).
    :raises InvalidConfigError: if the parameters give an invalid configuration.
    :raises ParameterConfigError: for a start-up value of the wrong type, out of range or of
        an unknown parameter.
    """

    def __init__(self, node_name=NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self._settings, self._config = parameter_gate.declare(self)
        settings = self._settings
        self._wind = parameters.wind_of(dataclasses.asdict(settings))
        self._wind_file_stamp = _file_stamp(settings.wind_profile_file)
        self._follow = settings.clock_mode == 'follow'
        if self._follow:
            super().set_parameters_atomically([Parameter('use_sim_time', value=True)])
        self._publish_hooks = []
        # A follower never publishes /clock, so it offers no /clock publisher either.
        outputs = {topic: spec for topic, spec in OUTPUTS.items()
                   if not (self._follow and topic == '/clock')}
        self._outputs = {topic: self.create_publisher(msg_type, topic, qos)
                         for topic, (msg_type, qos) in outputs.items()}
        self._state_publishers = [self._outputs[topic].handle
                                  for topic in cdr.StatePacker.TOPICS]
        command_names = {}
        for kind in COMMANDS:
            subscription = self.create_subscription(
                Empty, kind, lambda _msg, kind=kind: self._received(kind, 'topic'), COMMAND_QOS)
            command_names[kind] = subscription.topic_name
            self.create_service(
                Trigger, kind,
                lambda _req, resp, kind=kind: self._answer(resp, *self._received(kind, 'service')))
        # The scene drawn after the bodies in markers: a CARP published on carp (carp_release's
        # latched PointStamped) stays across runs, the landing point is the run's own.
        # The landing ellipses of a dispersion study, about its planned release point: drawn
        # once a release point is known (the CARP received, then the run's own release).
        self._scene = {}
        self._dispersion_file_stamp = _file_stamp(settings.dispersion_summary_file)
        self._dispersion = _dispersion(settings.dispersion_summary_file)
        self._release_point = None
        self.create_subscription(PointStamped, 'carp', self._on_carp, LATCHED_QOS)
        self._run_log = None
        if settings.record:
            topics = {topic: (self._outputs[topic].topic_name, msg_type, qos)
                      for topic, (msg_type, qos) in outputs.items()}
            topics.update({kind: (name, Empty, COMMAND_QOS)
                           for kind, name in command_names.items()})
            self._run_log = session.RecordingSession(
                settings.record_dir, session.node_prefix(self.get_fully_qualified_name()),
                topics, self.get_logger())
        self.create_service(Trigger, 'reset', self._on_reset)
        # A group of its own: while a long step call awaits its slices, the default group's
        # callbacks (the stepping timer among them) go on.
        self.create_service(Trigger, 'step', self._on_step,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(SetBool, 'pause', self._on_pause)
        self._last_clock_ns = -1  # before the Foxglove server's sender thread asks for it
        self._foxglove = None
        if settings.record_foxglove_frames and not settings.record:
            self.get_logger().warning('record_foxglove_frames: no transforms file without a '
                                      'run log (record is false)')
        if settings.foxglove_port or settings.record_foxglove_frames and settings.record:
            self._foxglove = self._start_foxglove(outputs)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._step_timer = None
        self._step_call = None
        self._paused = settings.start_paused
        self._stop_batch = False
        self._stop_requested = False
        self._failure = None
        self._finished = False
        self._exit_pending = False
        self._diagnostics_key = None
        self._lateness_ns = collections.deque(maxlen=LATENCY_WINDOW)
        self._clock_msg = conversions.clock(0)
        self._clock_target_ns = None
        self._clock_went_back = False
        self._run = 0
        self._run_offset_ns = 0
        self._sim = None
        self._scheduler = pacing.StepScheduler(
            settings.step_size_s, settings.real_time_factor, time.monotonic_ns())
        self._update_rates()
        if self._follow:
            if self._run_log is not None:
                self._run_log.probe()
            self._make_run()  # run 1 starts with the first /clock message
            self.create_subscription(ClockMsg, '/clock', self._on_clock, CLOCK_QOS)
        else:
            self._new_run('start')
        self._rate = diagnostics.RateMeter(time.monotonic_ns(), self.now_ns)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=self._steady)
        self.create_timer(WIND_FILE_PERIOD_S, self._check_files, clock=self._steady)
        self._gate = parameter_gate.ParameterGate(self, self._apply_changes)
        self._reschedule()
        self._log_start()

    def _start_foxglove(self, outputs):
        """Start the Foxglove server on every output (README, "Foxglove live view")."""
        settings = self._settings
        services = {kind: (Trigger, lambda _req, resp, kind=kind: self._answer(
            resp, *self._received(kind, 'foxglove'))) for kind in COMMANDS}
        services.update(reset=(Trigger, self._on_reset), step=(Trigger, self._on_step),
                        pause=(SetBool, self._on_pause))
        return foxglove_server.FoxgloveServer(
            self, {topic: (self._outputs[topic].topic_name, msg_type)
                   for topic, (msg_type, _) in outputs.items()},
            {self.resolve_service_name(name): spec for name, spec in services.items()},
            latched=[topic for topic, (_, qos) in outputs.items() if qos is LATCHED_QOS],
            conflated={topic: self._latest_clock for topic, (_, qos) in outputs.items()
                       if qos is CLOCK_QOS},
            host=settings.foxglove_address, port=settings.foxglove_port or None,
            allow_commands=settings.foxglove_allow_commands,
            record_frames=settings.record_foxglove_frames)

    def _log_start(self):
        settings = self._settings
        if self._paused:
            pacing_text = 'paused (lockstep: call step)'
        elif self._follow:
            pacing_text = 'clock_mode follow: stepping with /clock (waiting for it)'
        else:
            pacing_text = f'real_time_factor {settings.real_time_factor:g}'
        if (note := kernel.cold_start_note()) is not None:
            self.get_logger().info(note)
        self.get_logger().info(
            f'case {settings.case}, release altitude {settings.release_altitude_m:.1f} m, '
            f'step {settings.step_size_s:g} s, {pacing_text}')
        waits = [kind for kind, value in (('release', settings.auto_release_time),
                                          ('reefing_cut', settings.reefing_cut_delay))
                 if value < 0.0]
        if waits:
            self.get_logger().info(
                'waiting for ' + ' and '.join(f'the {kind} command' for kind in waits)
                + ' (topic or Trigger service '
                + ', '.join(self.resolve_topic_name(kind) for kind in waits) + ')')

    # Public API.

    @property
    def simulator(self):
        """Return the :class:`~para2body_ros.physics.spatial.SpatialSimulator` of the run."""
        return self._sim

    @property
    def wind(self):
        """Return the wind model in effect (the last good one of the wind parameters)."""
        return self._wind

    @property
    def config(self):
        """Return the :class:`~para2body_ros.physics.AirdropConfig` of the current run."""
        return self._config

    @property
    def settings(self):
        """Return the node and run parameter values (:class:`~.parameters.Settings`)."""
        return self._settings

    @property
    def run(self):
        """Return the current run's number: 1 for the first, 0 while waiting for ``/clock``."""
        return self._run

    @property
    def paused(self):
        """Whether stepping is paused: lockstep, advanced with the ``step`` service."""
        return self._paused

    @property
    def finished(self):
        """Whether the node is done (``exit_on_landing`` and the cargo has landed)."""
        return self._finished

    @property
    def stop_requested(self):
        """Whether :meth:`request_stop` was called."""
        return self._stop_requested

    @property
    def run_log(self):
        """Return the :class:`~.session.RecordingSession` (``None`` with ``record: false``)."""
        return self._run_log

    def request_stop(self):
        """
        Ask the node to stop: the current batch of steps ends, :attr:`stop_requested` is set.

        Safe to call from a signal handler (it only sets flags).
        """
        self._stop_batch = True
        self._stop_requested = True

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
        """Finish the run log, stop the Foxglove server, then destroy the node."""
        self.close_run_log()
        if self._foxglove is not None:
            self._foxglove.close()
        return super().destroy_node()

    @property
    def now_ns(self):
        """Return the sim time of the current step boundary, in ns (what ``/clock`` shows)."""
        return self._run_offset_ns + round(self._sim.t * NS)

    def summary(self):
        """
        Return the current run's summary so far (``None`` for what has not happened).

        Keys as :meth:`~para2body_ros.physics.summary.RunTracker.summary`, plus the landing
        (:func:`landing_fields`); times are sim time.
        """
        summary = self._tracker.summary(self._sim_time)
        summary.update(landing_fields(self._sim.touchdown))
        return summary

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

    def set_parameters(self, parameter_list):
        """Set parameters one by one (see rclpy), as one batch: at most one new run."""
        with self._gate.batch():
            return [self.set_parameters_atomically([param]) for param in parameter_list]

    def set_parameters_atomically(self, parameter_list):
        """
        Set parameters all at once (see rclpy), as one batch.

        A read-only parameter set to its current value is accepted and changes nothing;
        another value is refused with the node's reason (:meth:`.ParameterGate.screen`).
        """
        with self._gate.batch():
            kept, refusal = self._gate.screen(parameter_list)
            if refusal is not None:
                return refusal
            if not kept:
                return SetParametersResult(successful=True)
            return super().set_parameters_atomically(kept)

    # Parameters, runs and time.

    def _apply_changes(self, changes):
        """Apply one batch of accepted parameter changes (``{name: value}``)."""
        names = set(changes)
        physics = names & parameters.PHYSICS_NAMES
        self._settings = dataclasses.replace(
            self._settings, **{name: changes[name] for name in names - physics})
        if physics:
            self._config = parameters.config_with(
                self._config, {name: changes[name] for name in physics})
        if names & {'step_size_s', 'publish_rate_hz', 'clock_rate_hz'}:
            self._update_rates()
        wind_changed = bool(names & parameters.WIND_NAMES) and self._set_wind()
        if 'dispersion_summary_file' in names:
            self._set_ellipses()
        drop = physics | (names & NEW_RUN_NODE_PARAMS)
        if drop:
            self._new_run('parameters changed: ' + ', '.join(sorted(drop)))
        elif wind_changed:
            self._fly_new_wind({name: changes[name] for name in
                                sorted(names & parameters.WIND_NAMES)})
        if self._run > 0:
            # After the new run's 'run' event, so that the log of the run it applies to says so.
            self._emit({'event': 'parameters', 'run': self._run, 't': self.now_ns / NS,
                        'phase': self._sim.phase.value, 'changes': changes})
        if names & {'step_size_s', 'real_time_factor'}:
            self._reschedule()
        self._auto_at = self._next_auto_time()

    def _set_wind(self, refusal='wind refused'):
        """
        Build the wind of the wind parameters; return whether it replaced the wind.

        The gate has read the profile file already; should it have changed since and no longer
        parse, the sim keeps its last good wind and the node says so, in one line.
        """
        path = self._settings.wind_profile_file
        self._wind_file_stamp = _file_stamp(path)
        try:
            self._wind = parameters.wind_of(dataclasses.asdict(self._settings))
        except InvalidConfigError as exc:
            self.get_logger().error(f'{refusal}, the last good wind stays: {exc}')
            return False
        return True

    def _fly_new_wind(self, changes, reason='parameters changed'):
        """Fly the run in :attr:`wind` from the next step on; record it as a ``wind`` event."""
        if self._run == 0:
            return  # (clock_mode follow, no /clock yet: the first run starts in it)
        self._sim.set_wind(self._wind)
        self._emit({'event': 'wind', 'run': self._run, 't': self.now_ns / NS,
                    'run_time': self._sim.t, 'phase': self._sim.phase.value,
                    'wind': repr(self._wind), 'changes': changes, 'reason': reason})

    def _check_files(self):
        """Take the wind profile and dispersion summary files again if they changed on disk."""
        self._check_wind_file()
        self._check_dispersion_file()

    def _check_wind_file(self):
        """Read the wind profile file again if it changed on disk (a wall-clock timer)."""
        path = self._settings.wind_profile_file
        if not path or _file_stamp(path) == self._wind_file_stamp:
            return
        if self._set_wind(f"wind profile file '{path}' changed and is refused"):
            self.get_logger().info(f"wind profile file '{path}' changed: flying in it from "
                                   f't = {self.now_ns / NS:.3f} s')
            self._fly_new_wind({'wind_profile_file': path}, 'file changed')

    def _set_ellipses(self, refusal='dispersion summary refused'):
        """
        Draw the landing ellipses of ``dispersion_summary_file`` (none for ''); return success.

        The gate has read the file already; should it have changed since and no longer be
        drawable, the last good ellipses stay and the node says so, in one line.
        """
        path = self._settings.dispersion_summary_file
        self._dispersion_file_stamp = _file_stamp(path)
        try:
            self._dispersion = _dispersion(path)
        except InvalidConfigError as exc:
            self.get_logger().error(f'{refusal}, the last good ellipses stay: {exc}')
            return False
        self._set_scene()
        return True

    def _check_dispersion_file(self):
        """Draw the dispersion summary file again if it changed on disk (a wall-clock timer)."""
        path = self._settings.dispersion_summary_file
        if not path or _file_stamp(path) == self._dispersion_file_stamp:
            return
        if self._set_ellipses(f"dispersion summary file '{path}' changed and is refused"):
            self.get_logger().info(f"dispersion summary file '{path}' changed: its landing "
                                   'ellipses are drawn')

    def _update_rates(self):
        settings = self._settings
        self._dt = settings.step_size_s
        self._dt_ns = round(self._dt * NS)
        self._publish_every = pacing.steps_per_period(settings.publish_rate_hz, self._dt)
        self._clock_every = pacing.steps_per_period(settings.clock_rate_hz, self._dt)

    def _sim_time(self, run_time):
        """Return the sim time (s) of a run time (s) of the current run."""
        return (self._run_offset_ns + round(run_time * NS)) / NS

    def _make_run(self):
        """Make the simulator and the per-run state of a new run (nothing is published)."""
        settings = self._settings
        atmosphere = None
        if settings.atmosphere == 'isa':
            atmosphere = StandardAtmosphere(settings.drop_zone_elevation)
        self._sim = SpatialSimulator(
            self._config, heading=settings.heading,
            release_altitude=settings.release_altitude_m,
            aircraft_start=(settings.aircraft_start_x, settings.aircraft_start_y),
            target=(settings.target_x, settings.target_y), wind=self._wind,
            atmosphere=atmosphere, released=False)
        self._tracker = RunTracker()
        self._run_steps = 0
        self._failure = None
        self._final_published = False
        self._state_ns = None
        self._path = collections.deque(maxlen=PATH_MAX_POSES)
        self._path_cdr = cdr.PathPacker(PATH_MAX_POSES)
        self._next_path_time = 0.0
        self._phase = None
        origin = (settings.drop_zone_latitude, settings.drop_zone_longitude,
                  settings.drop_zone_elevation)
        self._messages = conversions.SpatialMessages(self._config, settings.heading, origin)
        self._packer = cdr.StatePacker(self._config, settings.heading, origin)
        self._scene.pop('landing', None)
        self._release_point = None
        self._set_scene()
        self._auto_at = self._next_auto_time()

    def _set_scene(self, **changes):
        """Update the scene markers after the bodies' in ``markers`` (the target, and more)."""
        self._scene.update(changes)
        self._scene['ellipses'] = self._placed_ellipses()
        settings = self._settings
        target = (settings.target_x, settings.target_y)
        self._messages.set_scene(target=target, **self._scene)
        self._packer.set_scene(target=target, **self._scene)

    def _placed_ellipses(self):
        """
        Return the landing ellipses about the release point, ``()`` while it is unknown.

        A study's landing points are from the ground point below its planned release point:
        the run's release point once released, before that the CARP received on ``carp``
        (where carp_release will release).
        """
        anchor = self._release_point
        if anchor is None and self._scene.get('carp') is not None:
            anchor = self._scene['carp'][:2]
        if anchor is None:
            return ()
        x, y = anchor
        return tuple((x + e.east, y + e.north, e.semi_major, e.semi_minor, e.yaw)
                     for e in self._dispersion)

    def _on_carp(self, msg):
        """Draw a CARP received on ``carp`` (a ``PointStamped`` in ``map``)."""
        p = msg.point
        self._set_scene(carp=(p.x, p.y, p.z))

    def _new_run(self, reason, start_ns=None):
        """Start a new run (``carried``) at the current sim time (or ``start_ns``)."""
        if self._follow and self._run == 0 and start_ns is None:
            self._make_run()  # still waiting for the first /clock
            return
        self._end_step_call()
        if self._run > 0:
            self._publish_diagnostics_once()  # the last values of the run, into its log
            start_ns = self.now_ns
        elif start_ns is None:
            start_ns = 0
        self._run += 1
        self._run_offset_ns = start_ns
        self._make_run()
        if self._run_log is not None:
            config, values, run = self._config, dataclasses.asdict(self._settings), self._run
            bag_dir = self._run_log.start(run, lambda name: session.config_metadata(
                config, values, name, run=run, node=self.get_fully_qualified_name(),
                start_time_ns=start_ns), strict=run == 1)
            if self._foxglove is not None:
                self._foxglove.start_run(bag_dir)
        self._emit({'event': 'run', 'run': self._run, 't': start_ns / NS,
                    'phase': self._sim.phase.value, 'reason': reason,
                    'case': self._settings.case})
        if self._run > 1:
            self.get_logger().info(f'run {self._run} started at t = {start_ns / NS:.3f} s '
                                   f'({reason})')
        self._publish_phase()
        self._publish_clock()
        target = conversions.point_stamped(start_ns, self._settings.target_x,
                                           self._settings.target_y)
        self._publish('target', target, data=cdr.point_stamped(target))
        self._publish_state()

    def _reschedule(self):
        """(Re)create the stepping timer for the current mode and rate, anchoring it now."""
        if self._step_timer is not None:
            self.destroy_timer(self._step_timer)
            self._step_timer = None
        settings = self._settings
        self._scheduler = pacing.StepScheduler(
            settings.step_size_s, settings.real_time_factor, time.monotonic_ns())
        if self._step_call is not None or self._follow:
            # Slices of a step call, or catching up with /clock: ready at once, while needed.
            self._step_timer = self.create_timer(0.0, self._on_step_timer, clock=self._steady)
            if self._step_call is None and not self._behind_clock():
                self._step_timer.cancel()
        elif not self._paused:
            self._step_timer = self.create_timer(
                self._scheduler.timer_period_s, self._on_step_timer, clock=self._steady)

    def _on_step_timer(self):
        if self._step_call is not None:
            self._continue_step_call()
            return
        if self._paused or self._failure is not None or self._finished or self._run == 0:
            return
        if self._follow:
            self._follow_clock()
            return
        now = time.monotonic_ns()
        scheduler = self._scheduler
        tick = scheduler.begin(now)
        if tick.started_lagging:
            self.get_logger().warning(
                f'cannot keep up with real_time_factor {scheduler.real_time_factor:g} '
                f'(step {self._dt:g} s): the schedule is re-anchored and sim time runs slower')
        if scheduler.flat_out:
            self._advance(pacing.NEVER, tick.deadline_ns)
            return
        left = tick.steps
        while left > 0 and not self._paused:
            self._lateness_ns.append(time.monotonic_ns() - scheduler.due_ns())
            if self._advance(1) < 1:
                break
            scheduler.stepped()
            left -= 1
            if self._stop_batch or time.monotonic_ns() >= tick.deadline_ns:
                break
        if scheduler.end(now, left):
            self.get_logger().info(
                f'back on schedule with real_time_factor {scheduler.real_time_factor:g} '
                f'for {pacing.ON_SCHEDULE_S:g} s of wall time')

    def _advance(self, count, deadline_ns=None):
        """
        Step up to ``count`` times, publishing on the rate grids; return the steps done.

        Stops at ``deadline_ns`` of wall time (``time.monotonic_ns``) if given, and early at a
        failure, at landing, at a pause or at :meth:`request_stop`.
        """
        sim, tracker, dt = self._sim, self._tracker, self._dt
        half_dt = 0.5 * dt
        clock_every, publish_every = self._clock_every, self._publish_every
        monotonic_ns = time.monotonic_ns
        self._stop_batch = False
        done = 0
        while done < count:
            if sim.t + half_dt >= self._auto_at:
                self._check_automatic()
            try:
                events = sim.step(dt)
            except (SimulationError, ArithmeticError, InvalidConfigError) as exc:
                # InvalidConfigError: the air left the atmosphere's table (a diverging state).
                self._fail(exc)
                break
            done += 1
            self._run_steps += 1
            tension = sim.tension
            if events or tension > tracker.peak_tension:
                tracker.step(sim.t, tension, events)
            if events:
                self._on_events(events)
            n = self._run_steps
            # After landing the state holds: the next grid boundary publishes it once, then
            # only /clock goes on (and is no longer recorded).
            state = n % publish_every == 0 and not self._final_published
            if n % clock_every == 0:
                self._publish_clock(record=state)
            if state:
                self._publish_state()
                self._final_published = sim.landing is not None
            if self._stop_batch or (deadline_ns is not None and monotonic_ns() >= deadline_ns):
                break
        if self._exit_pending:
            self._finish()
        return done

    def _next_auto_time(self):
        """Return the run time at which an automatic command is next due (``inf``: none)."""
        sim, settings = self._sim, self._settings
        if sim.cut_time is not None or sim.landing is not None:
            return float('inf')
        if sim.release_time is None:
            at = settings.auto_release_time
        else:
            at = sim.release_time + settings.reefing_cut_delay
            if settings.reefing_cut_delay < 0.0:
                return float('inf')
        return at if at >= 0.0 else float('inf')

    def _check_automatic(self):
        """Apply the automatic release and reefing cut that are due at this step boundary."""
        sim = self._sim
        due = sim.t + 0.5 * self._dt
        if sim.release_time is None:
            release_at = self._settings.auto_release_time
            if 0.0 <= release_at <= due:
                self._command('release', 'auto')  # which checks the cut in turn
        elif sim.cut_time is None and sim.landing is None:
            delay = self._settings.reefing_cut_delay
            if 0.0 <= delay and sim.release_time + delay <= due:
                self._command('reefing_cut', 'auto')
        self._auto_at = self._next_auto_time()

    def _fail(self, exc):
        self._failure = exc
        self.get_logger().error(f'run {self._run}: simulation failed: {exc}; call reset')
        self._emit({'event': 'failed', 'run': self._run, 't': self.now_ns / NS,
                    'phase': self._sim.phase.value, 'reason': str(exc)})
        self._publish_diagnostics_once()
        self._stop_batch = True

    def _finish(self):
        """End the session at landing (``exit_on_landing``): last state, then stop stepping."""
        self._exit_pending = False
        self._publish_clock()
        if self._state_ns != self.now_ns:
            self._publish_state()
            self._final_published = True
        self._finished = True
        self.get_logger().info(f'landed at t = {self.now_ns / NS:.3f} s: exit_on_landing, '
                               'shutting down')

    # clock_mode follow.

    def _on_clock(self, msg):
        target = msg.clock.sec * NS + msg.clock.nanosec
        if self._run == 0:
            self._new_run('start', start_ns=target)
            self.get_logger().info(f'following /clock from t = {target / NS:.3f} s')
        previous, self._clock_target_ns = self._clock_target_ns, target
        if previous is not None and target < previous:
            if not self._clock_went_back:
                self.get_logger().warning(
                    f'/clock went back from {previous / NS:.3f} s to {target / NS:.3f} s: sim '
                    f'time never goes back, the node holds at {self.now_ns / NS:.3f} s until '
                    '/clock passes it')
            self._clock_went_back = True
        elif self._clock_went_back and target >= self.now_ns:
            self._clock_went_back = False
        self._follow_clock()

    def _behind_clock(self):
        return (self._clock_target_ns is not None and self._run > 0
                and self._clock_target_ns - self.now_ns >= self._dt_ns)

    def _follow_clock(self):
        """Step until the next step would pass ``/clock`` (a wall-time bounded batch)."""
        if (self._paused or self._failure is not None or self._finished or self._run == 0
                or self._step_call is not None):
            return
        behind = (self._clock_target_ns - self.now_ns) // self._dt_ns
        if behind > 0:
            self._advance(behind, time.monotonic_ns() + pacing.BATCH_WALL_NS)
        timer = self._step_timer
        if timer is not None:
            if self._behind_clock() and not self._paused and self._failure is None:
                if timer.is_canceled():
                    timer.reset()
            elif not timer.is_canceled():
                timer.cancel()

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
        t = self.now_ns / NS
        reason = None
        if self._run == 0:
            reason = (f'{kind} refused: clock_mode follow and no /clock received yet (the run '
                      'starts with the first /clock message)')
        elif self._failure is not None:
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
            self.get_logger().warning(f'{reason} ({kind} from {source})')
            self._emit({'event': 'refused', 'command': kind, 'source': source,
                        'run': self._run, 't': t, 'phase': sim.phase.value, 'reason': reason})
            return False, reason
        event = sim.events[-1]
        self._tracker.add(event)
        self._on_events([event], source)
        self._check_automatic()
        return True, (f'{kind} applied at t = {t:.6f} s (run {self._run}, run time '
                      f'{sim.t:.6f} s); phase {sim.phase.value}')

    @staticmethod
    def _answer(response, success, message):
        response.success = success
        response.message = message
        return response

    def _on_reset(self, _request, response):
        if self._run == 0:
            return self._answer(response, False, 'reset refused: clock_mode follow and no '
                                '/clock received yet')
        self._new_run('reset')
        self._reschedule()
        return self._answer(response, True, f'run {self._run} started at t = '
                            f'{self.now_ns / NS:.6f} s (phase carried)')

    async def _on_step(self, _request, response):
        """
        Advance ``steps_per_trigger`` steps while paused, then answer.

        The steps run in slices of at most :data:`~.pacing.BATCH_WALL_NS` of wall time from the
        stepping timer, so that other requests are served while a long call runs.
        """
        refusal = None
        if self._follow:
            refusal = ('step refused: clock_mode follow steps with the external /clock; '
                       'advance that clock')
        elif not self._paused:
            refusal = ('step refused: the simulation is running; pause it first (service '
                       'pause, data: true)')
        elif self._failure is not None:
            refusal = f'step refused: the simulation failed ({self._failure}); call reset'
        elif self._step_call is not None:
            call = self._step_call
            refusal = (f'step refused: the previous step call is still running ({call.done} '
                       f'of {call.wanted} steps done)')
        if refusal is not None:
            return self._answer(response, False, refusal)
        call = _StepCall(self._settings.steps_per_trigger, Future())
        self._step_call = call
        self._continue_step_call()
        if not call.future.done():
            self._reschedule()
            await call.future
        return self._answer(response, True, f'advanced {call.done} of {call.wanted} step(s) to '
                            f't = {self.now_ns / NS:.6f} s (phase {self._sim.phase.value})')

    def _continue_step_call(self):
        call = self._step_call
        deadline = time.monotonic_ns() + pacing.BATCH_WALL_NS
        call.done += self._advance(call.wanted - call.done, deadline)
        if call.done >= call.wanted or self._stop_batch or self._failure is not None:
            self._end_step_call()

    def _end_step_call(self):
        call, self._step_call = self._step_call, None
        if call is None:
            return
        self._publish_clock()
        call.future.set_result(call.done)
        if self._step_timer is not None:
            self._step_timer.cancel()  # (not destroyed: this may run in its own callback)

    def _on_pause(self, request, response):
        t = self.now_ns / NS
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
            if self._step_timer is not None and self._step_call is None:
                self._step_timer.cancel()
            self._publish_clock()
            self._publish_diagnostics_once()
        else:
            self._end_step_call()
            self._reschedule()
            if self._follow:
                self._follow_clock()

    # Events and outputs.

    def _on_events(self, events, source=None):
        for event in events:
            self._on_event(event, source)
        self._publish_phase()

    def _on_event(self, event, source):
        kind = event.kind
        t = self._sim_time(event.t)
        # The phase after the event, as for every event (the sample's own phase is the one
        # before a full open or an equilibrium, the one after a release).
        fields = {'event': kind.value, 'run': self._run, 't': t, 'run_time': event.t,
                  'phase': self._sim.phase_at(event.t).value}
        if kind in (EventKind.RELEASE, EventKind.REEFING_CUT):
            fields['source'] = source or 'auto'
        if kind is EventKind.RELEASE:
            fields['altitude_m'] = event.sample.altitude_c
            self._release_point = tuple(event.sample.position_c[:2])
            self._set_scene()
        summary = None
        if kind is EventKind.EQUILIBRIUM or kind is EventKind.GROUND:
            summary = self.summary()
            fields.update(summary)
        if kind is EventKind.GROUND and self._sim.touchdown is not None:
            self._set_scene(landing=self._sim.touchdown.point[:2])
        self._emit(fields)
        if summary is None:
            self.get_logger().info(f'{kind.value} at t = {t:.3f} s (run {self._run})')
            return
        label = 'equilibrium' if kind is EventKind.EQUILIBRIUM else 'landed'
        self.get_logger().info(f'{label} (run {self._run}): ' + summary_line(summary))
        self._publish_diagnostics_once()
        if kind is not EventKind.GROUND:
            return
        if self._settings.pause_at_landing and not self._paused:
            self._set_paused(True)
        if self._settings.exit_on_landing:
            self._exit_pending = True
        self._stop_batch = True

    def _emit(self, fields):
        self._publish('events', String(data=json.dumps(fields)))

    def _publish_phase(self):
        phase = self._sim.phase
        if phase is not self._phase:
            self._phase = phase
            self._publish('phase', String(data=phase.value))

    def _publish_clock(self, record=True):
        """Publish ``/clock`` at the current sim time (``clock_mode: own``), once per time."""
        now = self.now_ns
        if now <= self._last_clock_ns or self._follow:
            return
        self._last_clock_ns = now
        sec, nanosec = divmod(now, NS)
        data = cdr.clock(sec, nanosec)
        if record and self._run_log is not None or self._publish_hooks:
            stamp = self._clock_msg.clock
            stamp.sec, stamp.nanosec = sec, nanosec
            self._publish('/clock', self._clock_msg, record, data)
        else:
            # The common case flat out (1 kHz of sim time, not recorded): the bytes, directly.
            self._outputs['/clock'].handle.publish_raw(data)

    def _latest_clock(self):
        """
        Return ``(CDR, sim time ns)`` of the last ``/clock`` published, or ``None`` (any thread).

        The Foxglove server's sender thread asks for it once per period, so the node's 1 kHz
        ``/clock`` costs the node nothing more with a server; the bytes are those published
        (:func:`.cdr.clock` of the same time).
        """
        now = self._last_clock_ns
        if now < 0:
            return None
        return cdr.clock(*divmod(now, NS)), now

    def _publish_state(self):
        now = self.now_ns
        self._state_ns = now
        sim = self._sim
        t = sim.t
        try:
            y = sim.state.tolist()
            wind_c = sim.wind.velocity(y[2], t)
            aircraft = sim.aircraft_state()
        except InvalidConfigError as exc:
            # The state left the atmosphere's table (-5 km to 86 km): the run has diverged.
            if self._failure is None:
                self._fail(exc)
            return
        carried = sim.release_time is None
        radius = math.sqrt(sim.canopy_at(t)[0] / math.pi)
        packed, rotation = self._packer.pack(now, y, sim.tension, radius, wind_c, carried,
                                             aircraft)
        # The bytes go out and into the log directly; message objects only for the hooks.
        hooks = self._publish_hooks
        messages = _NO_MESSAGES
        if hooks:
            out = self._messages
            out.fill(now, sim.sample(), carried, aircraft)
            messages = (out.cargo_pose, out.parachute_pose, out.cargo_twist,
                        out.parachute_twist, out.tension, out.wrench, out.aircraft_pose,
                        out.aircraft_twist, out.wind, out.cargo_fix, out.parachute_fix,
                        out.aircraft_fix, out.markers)
        log = self._run_log
        active = log is not None and log.active
        for topic, data, publisher, msg in zip(cdr.StatePacker.TOPICS, packed,
                                               self._state_publishers, messages):
            publisher.publish_raw(data)  # the C publisher itself, as in _publish
            if log is not None:
                log.write(topic, data if active else None, now)
            for hook in hooks:
                hook(topic, msg, now)
        if self._foxglove is not None:
            self._foxglove.write_all(cdr.StatePacker.TOPICS, packed, now)
        if t + 0.5 * self._dt >= self._next_path_time or sim.landing is not None:
            self._path.append(conversions.spatial_pose(now, y[0:3], rotation))
            self._path_cdr.append(now, y[0:3], rotation)
            self._next_path_time = t + self._settings.path_interval_s
            self._publish('cargo/path', conversions.path(now, self._path) if hooks else None,
                          data=self._path_cdr.pack(now))

    def _diagnostics_state(self):
        return (self._run, self.now_ns, self._sim.phase, self._paused, self._scheduler.lagging)

    def _publish_diagnostics_once(self):
        """
        Publish ``/diagnostics`` now, unless already done for this run, sim time and state.

        Called at equilibrium, at ground contact, at a failure, at pause and before a run's log
        closes, so that a short run (flat out, shorter than the 1 s wall-clock period) still
        has its final values on the topic and in its log.
        """
        if self._diagnostics_state() != self._diagnostics_key:
            self._publish_diagnostics()

    def _publish_diagnostics(self):
        now = self.now_ns
        self._diagnostics_key = self._diagnostics_state()
        name = self.get_fully_qualified_name()
        state = diagnostics.SimulationState(
            run=self._run, phase=self._sim.phase, paused=self._paused,
            lagging=self._scheduler.lagging, failure=self._failure,
            waiting='waiting for /clock (clock_mode follow)' if self._run == 0 else '',
            sim_time_ns=now, run_time_s=self._sim.t,
            real_time_factor=self._settings.real_time_factor,
            measured_real_time_factor=self._rate.read(time.monotonic_ns(), now),
            lateness_ns=tuple(self._lateness_ns), summary=self.summary())
        if self._run_log is None:
            recording = session.off_status(name)
        else:
            self._run_log.check()
            recording = self._run_log.status(name)
        self._publish('/diagnostics', diagnostics.array(
            now, [diagnostics.simulation_status(name, state), recording]))

    def _publish(self, topic, msg, record=True, data=None):
        """
        Publish ``msg`` on ``topic`` (a key of :data:`OUTPUTS`), record it, call the hooks.

        ``data``: the message's CDR, if the caller packed it (:mod:`.cdr`); ``msg`` may then
        be ``None`` while no hook is added. While recording, the message is serialised once
        and those bytes are both published and recorded.
        ``record=False`` publishes without recording (``/clock`` between two state publishes,
        README "Recording in sim_node"). The Foxglove server serves the same bytes.
        """
        log = self._run_log if record else None
        now = self.now_ns
        serve = self._foxglove
        if data is None and (serve is not None or log is not None and log.active):
            data = serialize_message(msg)
        if data is None:
            self._outputs[topic].publish(msg)
        else:
            # The C publisher itself: Publisher.publish adds a type check and a handle guard
            # worth more than the publish of a small message; the node's one executor thread
            # is also the only one that could destroy the publisher.
            self._outputs[topic].handle.publish_raw(data)
        if log is not None:
            log.write(topic, data if log.active else None, now)
        if serve is not None:
            serve.write(topic, data, now)
        for hook in self._publish_hooks:
            hook(topic, msg, now)


def _dispersion(path):
    """
    Return the landing ellipses of a dispersion summary file, 1 sigma first; ``()`` for ''.

    :raises DispersionFileError: (an ``InvalidConfigError``) for a file that cannot be drawn.
    """
    return read_summary(path) if path else ()


def _file_stamp(path):
    """Return what tells a change of the file at ``path`` (``None``: no path, or no file)."""
    if not path:
        return None
    try:
        stat = os.stat(path)
    except OSError:
        return None
    return (stat.st_ino, stat.st_size, stat.st_mtime_ns)


def landing_fields(touchdown):
    """
    Return the landing's figures of a :class:`~para2body_ros.physics.spatial.Touchdown`.

    ``landing_x_m``, ``landing_y_m`` (map), ``landing_velocity_east_mps``,
    ``landing_velocity_north_mps``, ``landing_velocity_up_mps`` (ground-relative),
    ``time_of_fall_s`` (release to contact) and ``miss_distance_m`` to (target_x, target_y);
    all ``None`` before the landing.
    """
    if touchdown is None:
        return dict.fromkeys(LANDING_KEYS)
    east, north, up = touchdown.velocity
    return {'landing_x_m': touchdown.point[0], 'landing_y_m': touchdown.point[1],
            'landing_velocity_east_mps': east, 'landing_velocity_north_mps': north,
            'landing_velocity_up_mps': up, 'time_of_fall_s': touchdown.time_of_fall,
            'miss_distance_m': touchdown.miss_distance}


LANDING_KEYS = ('landing_x_m', 'landing_y_m', 'landing_velocity_east_mps',
                'landing_velocity_north_mps', 'landing_velocity_up_mps', 'time_of_fall_s',
                'miss_distance_m')
"""The landing figures of the ``ground`` event, ``/diagnostics`` and the landing log line."""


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
            self.node.request_stop()
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _start_error(text):
    """Print a one-line start-up error the way the node's fatal log line reads."""
    rclpy.logging.get_logger(NODE_NAME).fatal(text)


def main(args=None):
    """
    Run ``sim_node`` until shut down (``--help`` prints the usage without starting ROS).

    SIGINT and SIGTERM stop the executor between two callbacks and finish the run log (rclpy's
    own signal handlers are not installed: they invalidate the context while a batch of steps
    is still publishing). With ``exit_on_landing`` the node also stops when the cargo lands.

    :param args: command-line arguments, ``sys.argv`` when ``None``.
    :returns: the exit code: 0; 1 if a run could not be recorded completely; 2 for an invalid
        command line or configuration or an unusable ``record_dir``.
    """
    argv = list(sys.argv if args is None else args)
    stop_now = command_line.check(NODE_NAME, argv, USAGE)
    if stop_now is not None:
        return stop_now
    stop = _Stop()
    stop.install()
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl reports a bad params file as RCLError
        print('sim_node: error: cannot start ROS with these arguments: '
              f'{command_line.one_line(exc)}', file=sys.stderr)
        return 2
    try:
        node = SimNode()
    except (InvalidConfigError, ParameterConfigError, InvalidParameterValueException,
            InvalidParameterTypeException, ParameterException) as exc:
        _start_error(f'invalid configuration: {command_line.one_line(exc)}')
        rclpy.try_shutdown()
        return 2
    except RecordingError as exc:
        _start_error(f'cannot start: {exc} (set record_dir to a writable directory, or '
                     'record:=false)')
        rclpy.try_shutdown()
        return 2
    except foxglove_server.FoxgloveError as exc:
        _start_error(str(exc))
        rclpy.try_shutdown()
        return 2
    stop.node = node
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not node.stop_requested and not node.finished:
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
