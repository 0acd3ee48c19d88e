"""
``sim_node``: the two-body parachute-cargo model as a ROS 2 node in simulated time.

The wiring: :class:`SimNode` makes the parts and connects them: the parameters
(:mod:`.parameter_gate`), the runs and commands (:mod:`.run`), the stepping (:mod:`.stepping`),
the outputs (:mod:`.publishing`), the scene (:mod:`.scene`), the watched files (:mod:`.watch`),
``/diagnostics`` (:mod:`.diagnostics`) and the Foxglove server (:mod:`.foxglove_server`).
Topics, services, parameters, time and recording: doc/sim_node.md.
"""

import sys

from geometry_msgs.msg import PointStamped
from para2body_ros import cli
from para2body_ros.physics import engine, InvalidConfigError
from para2body_ros.recording import RecordingError
from para2body_ros.ros import (
    diagnostics,
    foxglove_server,
    guards,
    parameter_gate,
    parameters,
    publishing,
    run,
    scene,
    stepping,
    watch,
)
from para2body_ros.ros.parameters import (  # noqa: F401 (UnknownParameterError: public)
    ParameterConfigError,
    UnknownParameterError,
)
from para2body_ros.ros.publishing import (  # noqa: F401 (the QoS profiles: public)
    CLOCK_QOS,
    COMMAND_QOS,
    LATCHED_QOS,
    OUTPUTS,
    STATE_QOS,
)
from para2body_ros.ros.run import COMMANDS
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Empty
from std_srvs.srv import SetBool, Trigger

NODE_NAME = 'sim_node'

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
Parameters, topics and services: doc/sim_node.md.
"""


class SimNode(Node):
    """
    The simulator node (doc/sim_node.md).

    :param node_name: the node's name.
    :param kwargs: passed to :class:`rclpy.node.Node` (namespace, parameter_overrides, ...).
    :raises InvalidConfigError: if the parameters give an invalid configuration.
    :raises ParameterConfigError: for a start-up value of the wrong type, out of range or of
        an unknown parameter.
    """

    def __init__(self, node_name=NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        # Every subscription and service goes through the guard (.guards): a bad message is
        # dropped, warned about and counted on /diagnostics; no callback ends the node.
        self.guard = guard = guards.InputGuard(self)
        guards.guard_clock(self, guard, quiet=True)  # (counted by the node's own /clock)
        self._gate = parameter_gate.ParameterGate(self, self._apply_changes)
        settings = self._gate.settings
        follow = settings.clock_mode == 'follow'
        if follow:
            super().set_parameters_atomically([Parameter('use_sim_time', value=True)])
        self._stop_requested = False
        self._out = out = publishing.Publishing(self, own_clock=not follow,
                                                bundles=settings.bundles)
        self._scene = scene.Scene()
        self._runs = runs = run.Runs(self, out, self._scene)
        self._files = watch.NodeFiles(self, runs, self._scene)
        commands = {kind: self.create_subscription(Empty, kind, guard.callback(
            kind, lambda _msg, kind=kind: runs.received(kind, 'topic')), COMMAND_QOS)
            for kind in COMMANDS}
        for kind in COMMANDS:
            self.create_service(Trigger, kind, guard.service(
                kind, runs.command_service(kind, 'service')))
        self.create_subscription(PointStamped, 'carp', guard.callback('carp', self._scene.on_carp),
                                 LATCHED_QOS)
        if settings.record:
            out.record_to(settings.record_dir, self, {
                kind: (subscription.topic_name, Empty, COMMAND_QOS)
                for kind, subscription in commands.items()})
        self._stepping = steps = stepping.Stepping(self, runs)
        services = {'reset': (Trigger, guard.service('reset', runs.on_reset)),
                    'step': (Trigger, guard.service('step', steps.on_step)),
                    'pause': (SetBool, guard.service('pause', steps.on_pause))}
        for name, (srv_type, callback) in services.items():
            # step in a group of its own: while a long call awaits its slices, the default
            # group's callbacks (the stepping timer among them) go on.
            self.create_service(srv_type, name, callback, callback_group=(
                MutuallyExclusiveCallbackGroup() if name == 'step' else None))
        out.foxglove = foxglove_server.serve(self, out.topics(), {
            **{kind: (Trigger, guard.service(kind, runs.command_service(kind, 'foxglove')))
               for kind in COMMANDS},
            **services}, settings, latest={'/clock': out.latest_clock})
        self._diagnostics = diagnostics.Diagnostics(self, runs, steps, out)
        runs.stepping, runs.diagnostics = steps, self._diagnostics
        steps.diagnostics = self._diagnostics
        if follow:
            if out.run_log is not None:
                out.run_log.probe()
            runs.make()  # run 1 starts with the first /clock message
            self.create_subscription(ClockMsg, '/clock', guard.callback('/clock', steps.on_clock),
                                     CLOCK_QOS)
        else:
            runs.start('start')
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(diagnostics.PERIOD_S, self._diagnostics.publish, clock=steady)
        self.create_timer(watch.PERIOD_S, self._files.check, clock=steady)
        steps.reschedule()
        if (note := engine.cold_start_note()) is not None:  # the flight kernel compiled now
            self.get_logger().info(note)
        runs.log_start(steps.paused)

    # Public API.

    @property
    def settings(self):
        """Return the node and run parameter values (:class:`~.parameters.Settings`)."""
        return self._gate.settings

    @property
    def wind(self):
        """Return the wind model in effect (the last good one of the wind parameters)."""
        return self._files.wind.value

    @property
    def config(self):
        """Return the :class:`~para2body_ros.physics.AirdropConfig` of the current run."""
        return self._gate.config

    def summary(self):
        """Return the run's summary so far: RunTracker.summary's keys and the landing, sim time."""
        return self._runs.summary()

    @property
    def simulator(self):
        """Return the :class:`~para2body_ros.physics.spatial.SpatialSimulator` of the run."""
        return self._runs.sim

    @property
    def run(self):
        """Return the current run's number: 1 for the first, 0 while waiting for ``/clock``."""
        return self._runs.number

    @property
    def now_ns(self):
        """Return the sim time of the current step boundary, in ns (what ``/clock`` shows)."""
        return self._runs.now_ns

    def step_lateness_ns(self):
        """Return the lateness of recent real-time steps against their schedule, in ns."""
        return list(self._stepping.lateness_ns)

    @property
    def paused(self):
        """Whether stepping is paused: lockstep, advanced with the ``step`` service."""
        return self._stepping.paused

    @property
    def stop_requested(self):
        """Whether :meth:`request_stop` was called."""
        return self._stop_requested

    def request_stop(self):
        """Ask the node to stop after the current batch of steps (only sets flags: signal-safe)."""
        self._runs.stop_batch = True
        self._stop_requested = True

    @property
    def finished(self):
        """Whether the node is done (``exit_on_landing`` and the cargo has landed)."""
        return self._runs.finished

    def destroy_node(self):
        """Finish the run log, stop the Foxglove server, then destroy the node."""
        self.close_run_log()
        if self._out.foxglove is not None:
            self._out.foxglove.close()
        return super().destroy_node()

    @property
    def run_log(self):
        """Return the :class:`~.session.RecordingSession` (``None`` with ``record: false``)."""
        return self._out.run_log

    def close_run_log(self):
        """Finish the run log (idempotent); ``True`` if nothing recorded or all without fault."""
        log = self._out.run_log
        if log is None:
            return True
        if log.recorder is not None:
            self._diagnostics.publish_once()  # the final values, into the log
        log.close()
        return log.faults == 0

    def add_publish_hook(self, hook, raw=False):
        """
        Call ``hook(topic, message, time_ns)`` for every message the node publishes.

        ``topic`` is a key of :data:`OUTPUTS`; ``time_ns`` the sim time of the message (the
        recorder's log time); ``message`` what the published bytes decode to, or with ``raw``
        the bytes themselves (CDR: decoding is left to the hook). Hooks run in the executor
        thread, right after the publish.
        """
        self._out.add_hook(hook, raw)

    def remove_publish_hook(self, hook):
        """Stop calling a hook added with :meth:`add_publish_hook`."""
        self._out.remove_hook(hook)

    # No rclpy callback can make one batch of a list (rclpy sets it one parameter at a time)
    # nor answer a read-only parameter (refused before any callback): the gate does both.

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
        return self._gate.set_atomically(parameter_list, super().set_parameters_atomically)

    def _apply_changes(self, changes):
        """React to one batch of accepted parameter changes (``{name: value}``)."""
        names, runs = set(changes), self._runs
        if names & {'step_size_s', 'publish_rate_hz', 'clock_rate_hz'}:
            runs.update_rates()
        wind_changed = self._files.take(names)
        drop = names & parameters.NEW_RUN_NAMES
        if drop:
            runs.start('parameters changed: ' + ', '.join(sorted(drop)))
        elif wind_changed:
            runs.fly_new_wind({name: changes[name] for name in
                               sorted(names & parameters.WIND_NAMES)})
        # After the new run's 'run' event, so that the log of the run it applies to says so.
        runs.parameters_changed(changes)
        if names & {'step_size_s', 'real_time_factor'}:
            self._stepping.reschedule()


def main(args=None):
    """
    Run ``sim_node`` until shut down (``--help`` prints the usage without starting ROS).

    SIGINT and SIGTERM stop the executor between two callbacks and finish the run log. With
    ``exit_on_landing`` the node also stops when the cargo lands.

    :param args: command-line arguments, ``sys.argv`` when ``None``.
    :returns: the exit code: 0; 1 if a run could not be recorded completely; 2 for an invalid
        command line or configuration or an unusable ``record_dir``.
    """
    return cli.run_node(NODE_NAME, args, USAGE, SimNode, [
        ((InvalidConfigError, ParameterConfigError, ParameterException),
         lambda exc: f'invalid configuration: {cli.one_line(exc)}'),
        ((RecordingError,), lambda exc: f'cannot start: {exc} (set record_dir to a writable '
                                        'directory, or record:=false)'),
        ((foxglove_server.FoxgloveError,), str),
    ], on_signal=SimNode.request_stop, done=lambda node: node.stop_requested or node.finished,
        finish=SimNode.close_run_log)


if __name__ == '__main__':
    sys.exit(main())
