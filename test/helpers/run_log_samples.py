"""
Run logs made the way ``sim_node`` makes them, for the replay and analyze tests.

:func:`record_case` drives the physics core exactly as ``sim_node`` does (release and
reefing cut at ``auto_release_time``, fixed 1 ms steps, state on the 50 Hz grid, ``/clock`` on
its own grid), builds the node's messages with the node's own
:mod:`para2body_ros.ros.conversions`, serialises them with rclpy and records them with
:class:`~para2body_ros.recording.RunRecorder` at sim-time stamps. The topic table mirrors
``sim_node.OUTPUTS`` (names resolved in the root namespace) and ``para2body_ros.recording.qos``.

It also returns the physics core's own numbers (:class:`Truth`) for the same run.
"""

from dataclasses import dataclass, field
import json
import math

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from para2body_ros.physics import EventKind, Phase, Simulator, table1
from para2body_ros.recording import CONFIG_METADATA_NAME, QosProfile, RunRecorder
from para2body_ros.ros import conversions

NS = 1_000_000_000

STATE = QosProfile(depth=10)
LATCHED = QosProfile(depth=1, durability='transient_local')
EVENTS = QosProfile(depth=100)
CLOCK = QosProfile(depth=1, reliability='best_effort')

#: topic -> (type name, offered QoS): sim_node.OUTPUTS in the root namespace.
TOPICS = {
    '/clock': ('rosgraph_msgs/msg/Clock', CLOCK),
    '/cargo/pose': ('geometry_msgs/msg/PoseStamped', STATE),
    '/parachute/pose': ('geometry_msgs/msg/PoseStamped', STATE),
    '/cargo/twist': ('geometry_msgs/msg/TwistStamped', STATE),
    '/parachute/twist': ('geometry_msgs/msg/TwistStamped', STATE),
    '/line/tension': ('std_msgs/msg/Float64', STATE),
    '/line/wrench': ('geometry_msgs/msg/WrenchStamped', STATE),
    '/aircraft/pose': ('geometry_msgs/msg/PoseStamped', STATE),
    '/markers': ('visualization_msgs/msg/MarkerArray', STATE),
    '/cargo/path': ('nav_msgs/msg/Path', STATE),
    '/phase': ('std_msgs/msg/String', LATCHED),
    '/events': ('std_msgs/msg/String', EVENTS),
    '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray', STATE),
}

CONFIG_METADATA = CONFIG_METADATA_NAME
"""The metadata record name proposed to the node for the run configuration."""


@dataclass
class Truth:
    """The physics core's numbers for a recorded run (sim time, SI, map frame)."""

    events: dict
    peak_tension: float = 0.0
    peak_tension_time: float = math.nan
    theta_max: float = -math.inf
    cargo_weight: float = math.nan
    written: dict = field(default_factory=dict)


def record_case(record_dir, name, *, case=1, release_altitude=457.2, release_time=1.0,
                t_end=None, step=0.001, publish_rate_hz=50.0, clock_rate_hz=1000.0,
                path_interval=0.5, config_record=True, events=True):
    """
    Record one run of a Table I case as ``sim_node`` would publish it.

    :param t_end: stop at this sim time, in s (default: the step after ground contact).
    :param config_record: write the run configuration as the ``para2body_ros/config``
        metadata record.
    :param events: record the ``events`` topic.
    :returns: ``(recorder, truth)``.
    """
    config = table1.case(case)
    sim = Simulator(config, released=False, initial_altitude=release_altitude)
    out = conversions.StateMessages(config, release_altitude)
    rec = RunRecorder(record_dir, name)
    for topic, (type_name, qos) in TOPICS.items():
        if events or topic != '/events':
            rec.add_topic(topic, type_name, qos)
    if config_record:
        values = {key: repr(getattr(config, key)) for key in (
            'cargo_mass', 'gravity', 'cargo_drag_area', 'canopy_diameter', 'line_length',
            'line_stiffness', 'aircraft_speed', 'flight_path_angle')}
        values.update(case=str(case), release_altitude_m=repr(release_altitude),
                      step_size_s=repr(step), publish_rate_hz=repr(publish_rate_hz))
        rec.add_metadata(CONFIG_METADATA, values)
    truth = Truth(events={}, cargo_weight=config.cargo_mass * config.gravity)
    publish_every = max(1, round(1.0 / (publish_rate_hz * step)))
    clock_every = max(1, round(1.0 / (clock_rate_hz * step)))
    state = {'phase': None, 'path': [], 'next_path': 0.0, 'last_clock': -1}

    def now_ns():
        return round(sim.t * NS)

    def write(topic, msg, time_ns=None):
        time_ns = now_ns() if time_ns is None else time_ns
        assert rec.write(topic, serialize_message(msg), time_ns)
        truth.written[topic] = truth.written.get(topic, 0) + 1

    def emit(fields):
        if events:
            write('/events', String(data=json.dumps(fields)))

    def publish_phase():
        if sim.phase is not state['phase']:
            state['phase'] = sim.phase
            write('/phase', String(data=sim.phase.value))

    def publish_clock():
        if now_ns() > state['last_clock']:
            state['last_clock'] = now_ns()
            write('/clock', conversions.clock(now_ns()))

    def publish_state():
        t_ns = now_ns()
        sample = sim.sample()
        carried = sample.phase is Phase.CARRIED
        out.fill(t_ns, sample, carried)
        for topic, msg in (('/cargo/pose', out.cargo_pose),
                           ('/parachute/pose', out.parachute_pose),
                           ('/cargo/twist', out.cargo_twist),
                           ('/parachute/twist', out.parachute_twist),
                           ('/line/tension', out.tension), ('/line/wrench', out.wrench)):
            write(topic, msg, t_ns)
        if carried:
            write('/aircraft/pose', out.aircraft_pose, t_ns)
        write('/markers', out.markers, t_ns)
        if sample.t + 0.5 * step >= state['next_path']:
            cargo = out.cargo_pose
            state['path'].append(conversions.pose(
                t_ns, sample.x_c, sample.z_c, release_altitude,
                (cargo.pose.orientation.y, cargo.pose.orientation.w)))
            state['next_path'] = sample.t + path_interval
            write('/cargo/path', conversions.path(t_ns, state['path']), t_ns)
        if sample.phase is not Phase.CARRIED:
            theta = conversions.line_angle(sample, config.flight_path_angle)
            if truth.events.get(EventKind.EQUILIBRIUM) is None:
                truth.theta_max = max(truth.theta_max, theta)

    def on_event(event):
        kind = event.kind
        truth.events[kind] = event
        if kind is not EventKind.GROUND and event.sample.tension > truth.peak_tension:
            truth.peak_tension = event.sample.tension
            truth.peak_tension_time = event.t
        fields = {'event': kind.value, 'run': 1, 't': event.t, 'run_time': event.t,
                  'phase': sim.phase_at(event.t).value}  # the phase after, as the node
        if kind in (EventKind.RELEASE, EventKind.REEFING_CUT):
            fields['source'] = 'auto'
        if kind is EventKind.RELEASE:
            fields['altitude_m'] = event.sample.altitude_c
        if kind in (EventKind.EQUILIBRIUM, EventKind.GROUND):
            fields.update(summary(sim, truth))
        emit(fields)

    emit({'event': 'run', 'run': 1, 't': 0.0, 'reason': 'start', 'case': case})
    publish_phase()
    publish_clock()
    publish_state()
    n = 0
    consumed = 0
    while True:
        if sim.release_time is None and release_time <= sim.t + 0.5 * step:
            sim.release()
            sim.reefing_cut()
        if len(sim.events) > consumed:
            for event in sim.events[consumed:]:
                on_event(event)
            consumed = len(sim.events)
            publish_phase()
        if sim.landing is not None or (t_end is not None and sim.t >= t_end - 0.5 * step):
            break
        sim.step(step)
        n += 1
        if sim.release_time is not None and sim.landing is None:
            y = sim.state.tolist()
            tension = config.line_stiffness * max(
                0.0, math.hypot(y[0] - y[4], y[1] - y[5]) - config.line_length)
            if tension > truth.peak_tension:
                truth.peak_tension = tension
                truth.peak_tension_time = sim.t
        if len(sim.events) > consumed:
            for event in sim.events[consumed:]:
                on_event(event)
            consumed = len(sim.events)
            publish_phase()
        if n % clock_every == 0:
            publish_clock()
        if n % publish_every == 0:
            publish_state()
        if n % 1000 == 0:
            diag = DiagnosticArray()
            diag.header.stamp = conversions.stamp(now_ns())
            write('/diagnostics', diag)
    publish_clock()
    publish_state()
    assert rec.close()
    return rec, truth


def summary(sim, truth):
    """Return the summary fields ``sim_node`` adds to its equilibrium and ground events."""
    release = truth.events.get(EventKind.RELEASE)
    equilibrium = truth.events.get(EventKind.EQUILIBRIUM)
    ground = truth.events.get(EventKind.GROUND)
    loss = to_eq = None
    if release is not None and equilibrium is not None:
        loss = release.sample.altitude_c - equilibrium.sample.altitude_c
        to_eq = equilibrium.t - release.t
    return {
        'release_time_s': sim.release_time,
        'cut_time_s': sim.cut_time,
        'altitude_loss_to_equilibrium_m': loss,
        'time_to_equilibrium_s': to_eq,
        'peak_tension_n': truth.peak_tension,
        'peak_tension_time_s': truth.peak_tension_time,
        'landing_speed_m_s': None if ground is None else ground.sample.speed_c,
    }
