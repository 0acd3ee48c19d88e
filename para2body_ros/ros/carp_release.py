"""
``carp_release``: a release controller that drops the cargo at its computed air release point.

The kind of component users write against ``sim_node``: it listens to the aircraft
(``aircraft/pose``, ``aircraft/twist``), plans the CARP from its own knowledge of the wind (its
forecast, which need not be the simulator's wind) with :func:`~para2body_ros.physics.carp.
compute_carp`, and publishes ``release`` when the aircraft reaches the CARP, early by the
latency it measures (the age of the poses it receives) plus ``command_latency_s``; optionally
``reefing_cut`` ``reefing_cut_delay`` later. It publishes its CARP (``carp``, ``carp/fix``) and
its state as JSON on ``carp/events``. Shared parameters have ``sim_node``'s names, ranges and
meaning, so one set of ``-p`` values describes the drop to both. doc/release_point.md.
"""

import collections
import json
import math
import statistics
import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
from para2body_ros import cli, limits
from para2body_ros.physics import InvalidConfigError, Para2BodyError, scenario, table1
from para2body_ros.physics.carp import (
    compute_carp,
    DEFAULT_DT,
    fall_bound,
    PlanningCancelledError,
)
from para2body_ros.physics.geodesy import LocalTangentPlane
from para2body_ros.recording import qos
from para2body_ros.ros import conversions, guards, parameter_gate, parameters, stick_params
from para2body_ros.ros.parameters import ParameterConfigError, ParamSpec, UnknownParameterError
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import NavSatFix, NavSatStatus
from std_msgs.msg import Empty, String

NODE_NAME = 'carp_release'

NS = 1_000_000_000

SHARED_NAMES = ('case', 'release_altitude_m', 'heading', 'aircraft_track', 'target_x', 'target_y',
                'drop_zone_latitude', 'drop_zone_longitude', 'drop_zone_elevation',
                'wind_east', 'wind_north', 'wind_profile_file', 'wind_reference_height',
                'wind_shear_exponent', 'bundles', 'exit_interval_s')
"""The parameters ``carp_release`` shares with ``sim_node`` (same spec), besides the physics
ones: the drop, the scene, the (forecast) wind and a stick (its release: the green light)."""

WIND_NAMES = ('wind_east', 'wind_north', 'wind_profile_file', 'wind_reference_height',
              'wind_shear_exponent')
"""The forecast wind's parameters (planned in their mean: no turbulence here)."""

OWN_PARAMS = (
    ParamSpec('reefing_cut_delay', 0.0, 's',
              "release to reefing cut that the CARP is planned for (as sim_node's automatic "
              'cut)', 0.0, scenario.MAX_CUT_DELAY_S),
    ParamSpec('send_reefing_cut', False, '',
              'publish reefing_cut reefing_cut_delay after the release (run sim_node with '
              'reefing_cut_delay:=-1.0 then)'),
    ParamSpec('command_latency_s', 0.0, 's',
              'sim time from publishing a command to its effect, added to the measured age '
              'of the aircraft poses', 0.0, 10.0),
    ParamSpec('planning_step_s', DEFAULT_DT, 's', 'step of the planning drop', 1.0e-4, 1.0),
    ParamSpec('replan_altitude_m', 1.0, 'm',
              'plan again when the predicted release altitude moves this far from the planned '
              'one', 0.0, 1.0e4, low_closed=False),
    ParamSpec('late_tolerance_s', 0.5, 's',
              'release at once when the CARP is at most this far behind the aircraft (else: '
              'passed, no release)', 0.0, 60.0),
)
"""The parameters of ``carp_release`` alone."""

SPECS = {name: parameters.SPECS[name] for name in SHARED_NAMES}
SPECS.update({spec.name: spec for spec in OWN_PARAMS})
SPECS.update({spec.name: spec for spec in parameters.PHYSICS_PARAMS})
"""Every parameter of ``carp_release`` by name."""

READ_ONLY = frozenset({'case'})

INPUTS = {
    'aircraft/pose': (PoseStamped, qos.STATE.to_rclpy()),
    'aircraft/twist': (TwistStamped, qos.STATE.to_rclpy()),
    'events': (String, qos.EVENTS.to_rclpy()),
}
"""The topics ``carp_release`` subscribes to (``events``: sim_node's, for its runs and its
release time)."""

OUTPUTS = {
    'release': (Empty, qos.COMMAND.to_rclpy()),
    'reefing_cut': (Empty, qos.COMMAND.to_rclpy()),
    'carp': (PointStamped, qos.LATCHED_STATE.to_rclpy()),
    'carp/fix': (NavSatFix, qos.LATCHED_STATE.to_rclpy()),
    'carp/landing': (PointStamped, qos.LATCHED_STATE.to_rclpy()),
    'carp/events': (String, qos.EVENTS.to_rclpy()),
    '/diagnostics': (DiagnosticArray, qos.STATE.to_rclpy()),
}
"""The topics ``carp_release`` publishes (``/diagnostics``: its ``<node>: inputs`` status)."""

DIAGNOSTICS_PERIOD_S = 1.0
"""Wall time between two ``/diagnostics`` messages, s."""

POSE_EXTENT_M = 10.0 * parameters.MAP_EXTENT_M
"""Largest |x|, |y| or |z| of an aircraft pose taken, m (ten times the map's extent)."""

MAX_SPEED_MPS = 1000.0
"""Largest |component| of the aircraft's velocity taken, m/s."""

MAX_ARM_S = 3600.0
"""Longest sim time to a release that is armed on a timer; a later one waits for more poses."""

AGE_WINDOW = 20
"""Poses over which the latency (the age of a pose on arrival, sim time) is averaged."""

STATES = ('planned', 'armed', 'released', 'passed', 'failed')
"""The controller's states: planned (no track yet), armed (the release is ahead), released
(sent), passed (the track went by the CARP), failed (the plan cannot be made)."""


class CarpRelease(Node):
    """
    The release controller (module docstring; doc/release_point.md).

    :param kwargs: passed to :class:`rclpy.node.Node` (namespace, parameter_overrides, ...).
    :raises ParameterConfigError: for an unknown parameter or a bad value at start-up.
    """

    def __init__(self, node_name=NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        if 'use_sim_time' not in self._parameter_overrides:
            # It acts on sim_node's stamps: sim time unless told otherwise.
            self.set_parameters([Parameter('use_sim_time', value=True)])
        self._values = self._declare()
        self._outputs = {topic: self.create_publisher(msg_type, topic, profile)
                         for topic, (msg_type, profile) in OUTPUTS.items()}
        self._ages = collections.deque(maxlen=AGE_WINDOW)
        self._twist = None
        self._timer = None
        self._cut_timer = None
        self._run = None
        self.state = 'planned'
        self.plan = None
        self.sent_ns = None
        self._crossing = None
        self._command_latency_ns = None
        self._last_pose_ns = None
        self._stop_requested = False
        self.guard = guards.InputGuard(self)
        guards.guard_clock(self, self.guard, self._on_clock_back)
        self._plan(self._values['release_altitude_m'], 'start')
        for topic, (msg_type, profile) in INPUTS.items():
            callback = {'aircraft/pose': self._on_pose, 'aircraft/twist': self._on_twist,
                        'events': self._on_sim_event}[topic]
            self.create_subscription(msg_type, topic, self.guard.callback(topic, callback),
                                     profile)
        self.add_on_set_parameters_callback(self._on_set)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    # Parameters.

    def _declare(self):
        reason = parameters.check_overrides(self, SPECS)
        if reason is not None:
            raise ParameterConfigError(reason)
        unknown = sorted(set(self._parameter_overrides) - set(SPECS) - set(self._parameters))
        if unknown:
            raise UnknownParameterError(unknown, [*SPECS, *self._parameters], NODE_NAME,
                                        'doc/release_point.md, "The carp_release node"')
        values = {}
        for name in SHARED_NAMES + tuple(spec.name for spec in OWN_PARAMS):
            spec = SPECS[name]
            descriptor = spec.descriptor()
            descriptor.read_only = name in READ_ONLY
            values[name] = parameter_gate.declare_one(self, spec, spec.default, descriptor)
        defaults = parameters.physics_values(table1.case(values['case']))
        for spec in parameters.PHYSICS_PARAMS:
            values[spec.name] = parameter_gate.declare_one(self, spec, defaults[spec.name])
        self._defaults = defaults
        # Refuse what the core refuses: the configuration, the wind, a track it cannot hold.
        parameter_gate.refuse_untrackable(self._config_of(values), self._wind_of(values), values)
        return values

    def _config_of(self, values):
        stick_params.check(values)  # bundles and exit_interval_s together
        changes = {name: values[name] for name in parameters.PHYSICS_NAMES
                   if values[name] != self._defaults[name]}
        try:
            return parameters.config_with(table1.case(values['case']), changes)
        except InvalidConfigError as error:
            raise ParameterConfigError(str(error)) from None

    @staticmethod
    def _wind_of(values):
        wind_values = {name: values[name] for name in WIND_NAMES}
        wind_values.update(turbulence='none', turbulence_seed=0)
        try:
            return parameters.wind_of(wind_values)
        except InvalidConfigError as error:
            raise ParameterConfigError(f'wind_profile_file = {values["wind_profile_file"]!r}: '
                                       f'{error}') from None

    def _on_set(self, params):
        values = dict(self._values)
        for param in params:
            spec = SPECS.get(param.name)
            if spec is None:
                continue  # use_sim_time and the like: rclpy's own
            value = parameters.coerce(spec, param.value)
            reason = parameters.check(spec, value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            values[param.name] = value
        try:
            parameter_gate.refuse_untrackable(self._config_of(values), self._wind_of(values),
                                              values)
        except ParameterConfigError as error:
            named = ', '.join(f'{p.name} = {p.value!r}' for p in params if p.name in SPECS)
            return SetParametersResult(successful=False, reason=f'{named} refused: {error}')
        changed = any(values[name] != self._values[name] for name in values)
        self._values = values
        if changed and self.state in ('planned', 'armed', 'failed'):
            altitude = self.plan.drop.altitude if self.plan else values['release_altitude_m']
            self._plan(altitude, 'parameters')
        return SetParametersResult(successful=True)

    # Planning.

    def _plan(self, altitude, why):
        """Plan the CARP at ``altitude``; publish it and a ``planned`` event."""
        values = self._values
        try:
            self.plan = stick_params.plan(values, self._config_of(values), self._wind_of(values),
                                          altitude, self._stopping)  # SIGTERM: given up
        except PlanningCancelledError:
            return
        except (Para2BodyError, ValueError) as error:
            self.plan = None
            self.state = 'failed'
            self.get_logger().error(f'no CARP: {error}')
            self._event('failed', reason=str(error))
            return
        if self.state == 'failed':
            self.state = 'planned'
        plan = self.plan
        now_ns = self._now_ns()
        x, y = plan.point
        self._outputs['carp'].publish(conversions.point_stamped(now_ns, x, y, altitude))
        plane = LocalTangentPlane((values['drop_zone_latitude'], values['drop_zone_longitude'],
                                   values['drop_zone_elevation']))
        fix = NavSatFix()
        fix.header.frame_id = conversions.FRAME_ID
        conversions.set_stamp(fix.header, now_ns)
        fix.status.status = NavSatStatus.STATUS_FIX
        fix.status.service = NavSatStatus.SERVICE_GPS
        fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
        fix.latitude, fix.longitude, fix.altitude = plane.geodetic(x, y, altitude)
        self._outputs['carp/fix'].publish(fix)
        self.get_logger().info(
            f'CARP ({why}): x {x:.2f} m, y {y:.2f} m at {altitude:.1f} m for the target '
            f'({plan.target[0]:.2f}, {plan.target[1]:.2f}) m; forward throw '
            f'{math.hypot(*plan.forward_throw):.1f} m, drift {math.hypot(*plan.drift):.1f} m, '
            f'time of fall {plan.drop.time_of_fall:.2f} s')
        self._event('planned', why=why, carp_x_m=x, carp_y_m=y, release_altitude_m=altitude,
                    carp_latitude_deg=fix.latitude, carp_longitude_deg=fix.longitude,
                    forward_throw_east_m=plan.forward_throw[0],
                    forward_throw_north_m=plan.forward_throw[1],
                    drift_east_m=plan.drift[0], drift_north_m=plan.drift[1],
                    time_of_fall_s=plan.drop.time_of_fall)

    def request_stop(self):
        """Ask the node to stop (a signal handler may call it): a plan in flight is given up."""
        self._stop_requested = True

    def _stopping(self):
        return self._stop_requested or not self.context.ok()

    # Inputs.

    def _on_twist(self, msg):
        guards.stamp_ns(msg.header.stamp, 'header.stamp')
        self._twist = guards.point(msg.twist.linear, 'twist.linear', MAX_SPEED_MPS, 'm/s')

    def _on_pose(self, msg):
        """Take a pose of the aircraft: arm, replan or release (:mod:`.guards` checks it)."""
        stamp = guards.stamp_ns(msg.header.stamp, 'header.stamp')
        x, y, z = guards.point(msg.pose.position, 'pose.position', POSE_EXTENT_M)
        guards.quaternion(msg.pose.orientation, 'pose.orientation')
        if self._last_pose_ns is not None and stamp < self._last_pose_ns:
            raise guards.InputError(
                f'header.stamp went back from {self._last_pose_ns / NS:.3f} s to '
                f'{stamp / NS:.3f} s: accepted stamps that do not go back (unless /clock does)')
        now_ns = self._now_ns()
        if self.plan is None or self._twist is None or self.state not in ('planned', 'armed'):
            self._last_pose_ns = stamp
            self._ages.append(max(0, now_ns - stamp))
            return
        vx, vy, vz = self._twist
        plan = compute_carp(self._config_of(self._values), None, altitude=self.plan.drop.altitude,
                            heading=self.plan.drop.heading, target=self.plan.target,
                            aircraft=(x, y), ground_velocity_mps=(vx, vy),
                            drop=self.plan.drop, still_air=self.plan.still_air)
        altitude = z + vz * plan.release_time if math.isfinite(plan.release_time) else z
        spec = SPECS['release_altitude_m']
        if not spec.low < altitude <= spec.high:
            raise guards.InputError(
                f'the release altitude it predicts (with aircraft/twist) is {altitude!r} m, out '
                f'of range: accepted (0, {spec.high:g}] m')
        self._last_pose_ns = stamp
        self._ages.append(max(0, now_ns - stamp))
        if not math.isfinite(plan.release_time):
            return  # no ground speed: no track yet
        if abs(altitude - self.plan.drop.altitude) > self._values['replan_altitude_m']:
            self._check_replan(altitude)
            self._plan(altitude, 'altitude')
            return
        crossing_ns = stamp + round(plan.release_time * NS)
        fire_ns = crossing_ns - self.latency_ns()
        if self.state == 'planned':
            self.state = 'armed'
            self._event('armed', crossing_t=crossing_ns / NS, cross_track_m=plan.cross_track,
                        expected_miss_m=plan.miss_distance)
        self._crossing = (crossing_ns, plan)
        if fire_ns <= now_ns:
            if crossing_ns < now_ns - self._values['late_tolerance_s'] * NS:
                self.state = 'passed'
                self.get_logger().warning(
                    f'the aircraft passed the CARP {(now_ns - crossing_ns) / NS:.2f} s ago: '
                    'no release')
                self._event('passed', crossing_t=crossing_ns / NS)
                return
            self._release()
            return
        if fire_ns - now_ns <= MAX_ARM_S * NS:  # else: armed by a later pose
            self._arm_timer(fire_ns - now_ns)

    def _check_replan(self, altitude):
        """Refuse a replan at ``altitude`` over what a pose may ask (limits.replan_refusal)."""
        config, dt = self._config_of(self._values), self._values['planning_step_s']
        why = limits.replan_refusal(dt, fall_bound(config, altitude),
                                    fall_bound(config, self.plan.drop.altitude))
        if why:
            raise guards.InputError(f'the release altitude it predicts, {altitude:.6g} m, '
                                    f'{why}; set release_altitude_m near it')

    def _on_clock_back(self, previous_ns, now_ns):
        """ROS time went back (the clock source restarted): time the aircraft afresh."""
        self._ages.clear()
        self._last_pose_ns = None
        self._cancel(self._timer)
        self._timer = None  # armed again by the next pose

    def _on_sim_event(self, msg):
        """Take an event of sim_node (JSON object; :func:`.guards.json_object` checks it)."""
        fields = guards.json_object(msg.data, 'data')
        kind = guards.field(fields, 'event', 'data', 'text')
        run = guards.field(fields, 'run', 'data', 'int')
        t = guards.field(fields, 't', 'data', 'number', low=0.0, high=(2 ** 63 - 1) / NS)
        landing = stick_params.landing(kind, fields, self._values['bundles'])
        if landing is not None:  # one drop's ground, or a stick's centre
            for key in ('landing_x_m', 'landing_y_m'):
                guards.field(landing, key, 'data', 'number', required=True,
                             low=-POSE_EXTENT_M, high=POSE_EXTENT_M)
        if kind == 'release':
            guards.field(fields, 'source', 'data', 'text')
        if kind == 'run' and run != self._run:
            # A new run of sim_node (a reset, or a change of its drop parameters): the aircraft
            # starts again. The first run seen needs no new plan unless this one was used up.
            if self._run is not None or self.state not in ('planned', 'armed'):
                self._rearm()
            self._run = run
        elif landing is not None:
            self._landed(landing, t)
        elif kind == 'release' and self.sent_ns is None and self.state in ('planned', 'armed'):
            # Released by someone else (sim_node's automatic release, another controller).
            self._cancel(self._timer)
            self._timer = None
            self.state = 'released'
            self.get_logger().warning(
                f'the cargo was released at t = {fields.get("t")} s by {fields.get("source")}, '
                'not by carp_release')
            self._event('released_elsewhere', release_t=fields.get('t'),
                        source=fields.get('source'))
        elif kind == 'release' and self.sent_ns is not None and self._crossing is not None:
            t = math.nan if t is None else t
            crossing_ns, _ = self._crossing
            if math.isfinite(t):
                self._command_latency_ns = max(0, round(t * NS) - self.sent_ns)
            self._event('release_applied', release_t=t, sent_t=self.sent_ns / NS,
                        crossing_t=crossing_ns / NS, late_s=t - crossing_ns / NS)

    def _landed(self, fields, t):
        """Publish where the cargo landed (sim_node's ground event) and the miss distance."""
        x, y = float(fields['landing_x_m']), float(fields['landing_y_m'])
        t = self._now_ns() / NS if t is None else t
        self._outputs['carp/landing'].publish(conversions.point_stamped(round(t * NS), x, y))
        target = (self._values['target_x'], self._values['target_y'])
        miss = math.dist((x, y), target)
        self.get_logger().info(f'landed at x {x:.2f} m, y {y:.2f} m: {miss:.2f} m from the '
                               'target')
        self._event('landed', landing_t=t, landing_x_m=x, landing_y_m=y, miss_distance_m=miss,
                    released_by_carp_release=self.sent_ns is not None)

    # Commands.

    def latency_ns(self):
        """Return the latency allowed for, ns (poses' mean age or last command latency, + own)."""
        measured = statistics.fmean(self._ages) if self._ages else 0.0
        if self._command_latency_ns is not None:
            measured = max(measured, self._command_latency_ns)
        return round(measured + self._values['command_latency_s'] * NS)

    def _arm_timer(self, delay_ns):
        self._cancel(self._timer)
        self._timer = self.create_timer(delay_ns / NS, self._on_timer)

    def _on_timer(self):
        self._timer = self._cancel(self._timer)
        if self.state == 'armed':
            self._release()

    def _release(self):
        self._timer = self._cancel(self._timer)
        now_ns = self._now_ns()
        self._outputs['release'].publish(Empty())
        self.sent_ns = now_ns
        self.state = 'released'
        crossing_ns, plan = self._crossing
        self.get_logger().info(
            f'release sent at t = {now_ns / NS:.3f} s (CARP crossing predicted at '
            f'{crossing_ns / NS:.3f} s, latency allowed {self.latency_ns() / NS * 1e3:.1f} ms)')
        self._event('release_sent', crossing_t=crossing_ns / NS,
                    latency_s=self.latency_ns() / NS, cross_track_m=plan.cross_track,
                    expected_miss_m=plan.miss_distance)
        if self._values['send_reefing_cut']:
            delay = self._values['reefing_cut_delay']
            if delay == 0.0:
                self._cut()
            else:
                self._cut_timer = self.create_timer(delay, self._cut)

    def _cut(self):
        self._cut_timer = self._cancel(self._cut_timer)
        self._outputs['reefing_cut'].publish(Empty())
        self._event('reefing_cut_sent')

    def _rearm(self):
        """Plan for a new run of sim_node and wait for the aircraft again."""
        self._timer = self._cut_timer = self._cancel(self._timer, self._cut_timer)
        self.sent_ns = None
        self.state = 'planned'
        self._ages.clear()
        self._plan(self._values['release_altitude_m'], 'new run')

    def _cancel(self, *timers):
        """Cancel and destroy the timers given (``None``: none); return ``None``."""
        for timer in timers:
            if timer is not None:
                timer.cancel()
                self.destroy_timer(timer)

    # Outputs.

    def _publish_diagnostics(self):
        msg = DiagnosticArray(status=[self.guard.status()])
        msg.header.stamp = conversions.stamp(self._now_ns())
        self._outputs['/diagnostics'].publish(msg)

    def _now_ns(self):
        return self.get_clock().now().nanoseconds

    def _event(self, kind, **fields):
        record = {'event': kind, 't': self._now_ns() / NS, 'state': self.state, **fields}
        record = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                  for k, v in record.items()}
        self._outputs['carp/events'].publish(String(data=json.dumps(record)))


USAGE = """usage: carp_release [--help] [--ros-args -p NAME:=VALUE ... --params-file FILE]

Release the cargo at the computed air release point: subscribes aircraft/pose, aircraft/twist
and events (of sim_node), publishes release (and reefing_cut with send_reefing_cut), carp,
carp/fix, carp/landing and carp/events. Parameters: doc/release_point.md.
"""


def main(args=None):
    """Run ``carp_release`` until shut down; return the exit code (2: bad parameters)."""
    return cli.run_node(NODE_NAME, args, USAGE, CarpRelease, [
        ((ParameterConfigError, InvalidConfigError),
         lambda exc: f'invalid configuration: {cli.one_line(exc)}')],
        on_signal=CarpRelease.request_stop)  # a plan in flight is given up at once


if __name__ == '__main__':
    sys.exit(main())
