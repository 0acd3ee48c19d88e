"""
Hardware-in-the-loop tests of ``sim_node``: the node in a subprocess, a peer with use_sim_time.

The peer publishes ``release`` and ``reefing_cut`` when its sim clock reaches chosen times, as
a user's release logic would. The tests check, from the received topics only, that each
command took effect at that sim time within one step, that every received pose, twist, wrench
and tension equals the physics core's trajectory for the same commands (the core is run here
with the same step and the same release and cut step indices), that ``/clock`` increases
monotonically and that the landing summary is logged; and that lockstep (pause + step) gives
bit-identical outputs in two runs.
"""

import math
import re

from helpers.env import CONFIG_DIR
from helpers.sim_node_harness import node_and_peer, NS, stamp_ns
from mcap.reader import make_reader
from para2body_ros.physics import EventKind, Simulator, table1
from para2body_ros.physics.spatial import SpatialSimulator
from rclpy.serialization import deserialize_message
from std_msgs.msg import String

DT = 0.01
DT_NS = round(DT * NS)
COMMAND_RTF = 0.1
"""Real-time factor while the peer sends commands: one step is 100 ms of wall time, ample for
a DDS round trip (clock to the peer, command back) on a loaded 2-core machine, so "applied
within one step of the sim time it was sent at" can stay strict."""
RELEASE_AT_S = 0.2
CUT_AFTER_S = 0.3
ALTITUDE = 457.2
STATE_TOPICS = ('cargo/pose', 'parachute/pose', 'cargo/twist', 'parachute/twist',
                'line/wrench')


def core_replay(release_index, cut_index, n_steps, altitude=ALTITUDE, spatial=False):
    """
    Run the physics core as the node does: commands at boundaries, fixed step ``DT``.

    :param spatial: run the node's own :class:`SpatialSimulator` (still air, heading 0)
        instead of the report's planar :class:`Simulator`.
    :returns: ``(samples, simulator)``: ``samples[k]`` is the sample after step k, before the
        commands applied at boundary k (what the node publishes at boundary k).
    """
    if spatial:
        sim = SpatialSimulator(table1.case(1), release_altitude=altitude, released=False)
    else:
        sim = Simulator(table1.case(1), released=False, initial_altitude=altitude)
    samples = [sim.sample()]
    for k in range(n_steps):
        if k == release_index:
            sim.release()
        if k == cut_index:
            sim.reefing_cut()
        sim.step(DT)
        samples.append(sim.sample())
        if sim.landing is not None and len(samples) > sim.landing / DT + 5:
            break
    return samples, sim


def close(actual, expected, what):
    assert math.isclose(actual, expected, rel_tol=1e-9, abs_tol=1e-9), \
        f'{what}: node {actual!r} != core {expected!r}'


def expected_state(topic, sample, altitude=ALTITUDE):
    """Return the REP-103 numbers the node must publish on ``topic`` for a core sample."""
    if topic == 'cargo/pose':
        return (sample.x_c, 0.0, altitude - sample.z_c)
    if topic == 'parachute/pose':
        return (sample.x_p, 0.0, altitude - sample.z_p)
    if topic == 'cargo/twist':
        return (sample.u_c, 0.0, -sample.w_c)
    if topic == 'parachute/twist':
        return (sample.u_p, 0.0, -sample.w_p)
    # line/wrench: tension along the line from the cargo to the parachute
    if sample.tension == 0.0:
        return (0.0, 0.0, 0.0)
    scale = sample.tension / sample.distance
    return (scale * (sample.x_p - sample.x_c), 0.0, scale * (sample.z_c - sample.z_p))


def received_state(topic, msg):
    if topic.endswith('pose'):
        p = msg.pose.position
    elif topic.endswith('twist'):
        p = msg.twist.linear
    else:
        p = msg.wrench.force
    return (p.x, p.y, p.z)


def test_hil_commands_at_sim_times_follow_the_core(tmp_path):
    """Release and cut from a use_sim_time peer, slow real time, then as fast as possible."""
    params = {'auto_release_time': -1.0, 'reefing_cut_delay': -1.0, 'step_size_s': DT,
              'real_time_factor': COMMAND_RTF, 'clock_rate_hz': 100.0,
              'publish_rate_hz': 50.0, 'pause_at_landing': True}
    with node_and_peer(tmp_path, params, [CONFIG_DIR / 'sim_node.yaml']) as (node, peer):
        peer.wait_for_node(node)
        # Release when the peer's sim clock reads 0.2 s, cut when it reads 0.3 s later.
        peer.spin_until(lambda: peer.now_ns() >= round(RELEASE_AT_S * NS), 30.0,
                        f'sim time {RELEASE_AT_S} s')
        release_sent = peer.now_ns()
        peer.commands['release'].publish(peer.commands['release'].msg_type())
        release = peer.wait_event('release')
        cut_at = round((release['t'] + CUT_AFTER_S) * NS)
        peer.spin_until(lambda: peer.now_ns() >= cut_at, 30.0, 'cut time')
        cut_sent = peer.now_ns()
        peer.commands['reefing_cut'].publish(peer.commands['reefing_cut'].msg_type())
        cut = peer.wait_event('reefing_cut')
        # Fast-forward to the ground.
        result, = peer.set_parameters(real_time_factor=0.0)
        assert result.successful, result.reason
        ground = peer.wait_event('ground', timeout=60.0)
        log = node.wait_for_log('landed (run 1)', timeout=10.0)
        peer.spin_for(0.3)

    # The commands took effect at the sim time the peer sent them, within one step.
    for event, sent in ((release, release_sent), (cut, cut_sent)):
        assert event['source'] == 'topic'
        applied = round(event['t'] * NS)
        assert sent <= applied <= sent + DT_NS, (event, sent)
    assert release_sent >= round(RELEASE_AT_S * NS)

    # The core, run with the same commands at the same step indices.
    release_index = round(release['run_time'] / DT)
    cut_index = round(cut['run_time'] / DT)
    samples, core = core_replay(release_index, cut_index, 10_000)
    assert core.landing is not None
    # The node runs the spatial model: its landing is that model's exactly, and the report's
    # planar run's to 1e-9 (still air, heading 0).
    _, spatial = core_replay(release_index, cut_index, 10_000, spatial=True)
    assert ground['run_time'] == spatial.landing
    assert ground['landing_speed_m_s'] == spatial.events[-1].sample.speed_c
    close(ground['run_time'], core.landing, 'landing time')
    close(ground['landing_speed_m_s'], core.events[-1].sample.speed_c, 'landing speed')
    assert ground['landing_x_m'] == spatial.touchdown.point[0]
    assert ground['landing_y_m'] == 0.0
    close(ground['landing_x_m'], core.events[-1].sample.x_c, 'landing x')
    assert ground['miss_distance_m'] == abs(ground['landing_x_m'])
    assert ground['peak_tension_n'] > 0.0

    # Every received state message equals the core at its stamp.
    for topic in STATE_TOPICS:
        messages = peer.received[topic]
        assert len(messages) > 20, f'{topic}: only {len(messages)} messages'
        for msg in messages:
            k, rest = divmod(stamp_ns(msg), DT_NS)
            assert rest == 0 and k % 2 == 0, f'{topic}: stamp {stamp_ns(msg)} off the grid'
            for axis, actual, expected in zip('xyz', received_state(topic, msg),
                                              expected_state(topic, samples[k])):
                close(actual, expected, f'{topic} {axis} at step {k}')
    # Orientation along the line: the body z axis points from the cargo to the parachute.
    for msg in peer.received['cargo/pose'][-50:]:
        k = stamp_ns(msg) // DT_NS
        s = samples[k]
        q = msg.pose.orientation
        beta = 2.0 * math.atan2(q.y, q.w)
        if s.distance > 0.0:
            close(math.sin(beta), (s.x_p - s.x_c) / s.distance, 'line direction x')
            close(math.cos(beta), (s.z_c - s.z_p) / s.distance, 'line direction z')
    # Tension (Float64 has no stamp): the received values are, in order, core tensions at
    # publish boundaries.
    expected = iter(s.tension for s in samples[::2])
    for msg in peer.received['line/tension']:
        assert any(math.isclose(msg.data, value, rel_tol=1e-9, abs_tol=1e-9)
                   for value in expected), f'tension {msg.data} not in the core trajectory'

    # /clock increases monotonically.
    clock = [m.clock.sec * NS + m.clock.nanosec for m in peer.received['/clock']]
    assert len(clock) > 20
    assert all(a < b for a, b in zip(clock, clock[1:]))

    # The aircraft pose for the whole run (it flies on after the release, level at V_a), the
    # latched phase sequence, the summary.
    flown = [m for m in peer.received['aircraft/pose'] if stamp_ns(m) > round(release['t'] * NS)]
    assert len(flown) > 20
    last = flown[-1]
    close(last.pose.position.x, table1.case(1).aircraft_speed * stamp_ns(last) / NS,
          'aircraft x')
    close(last.pose.position.z, ALTITUDE, 'aircraft altitude')
    # The phases in order: the log has each one the node published. A DDS reader of the
    # latched topic gets them in order and the last one surely, but may miss one (seen once
    # flat out): the writer keeps only its latest sample (keep last 1, as a latched topic
    # does), so a sample lost on the way is replaced before it is repaired.
    sequence = ['carried', 'reefed', 'inflating', 'open', 'equilibrium', 'landed']
    (path,) = sorted(tmp_path.glob('runs/*/*_0.mcap'))
    with open(path, 'rb') as stream:
        logged = [deserialize_message(message.data, String).data for _, _, message in
                  make_reader(stream).iter_messages(topics=['/phase'])]
    assert logged == sequence
    phases = [m.data for m in peer.received['phase']]
    assert phases[0] == 'carried' and phases[-1] == 'landed'
    assert phases == [phase for phase in sequence if phase in phases], phases
    summary = re.search(
        r'landed \(run 1\): release t = ([\d.]+) s, cut t = ([\d.]+) s, altitude loss to '
        r'equilibrium ([\d.]+) m, time to equilibrium ([\d.]+) s, peak tension (\d+) N, '
        r'landing speed ([\d.]+) m/s', log)
    assert summary, log
    equilibrium = next(e for e in core.events if e.kind is EventKind.EQUILIBRIUM)
    released = next(e for e in core.events if e.kind is EventKind.RELEASE)
    assert float(summary[1]) == round(release['t'], 3)
    assert float(summary[2]) == round(cut['t'], 3)
    assert float(summary[3]) == round(released.sample.altitude_c
                                      - equilibrium.sample.altitude_c, 2)
    assert float(summary[4]) == round(equilibrium.t - released.t, 3)
    assert float(summary[6]) == round(core.events[-1].sample.speed_c, 3)
    assert 'equilibrium (run 1): release t' in log


LOCKSTEP_PARAMS = {
    'auto_release_time': -1.0, 'reefing_cut_delay': -1.0, 'step_size_s': DT,
    'start_paused': True, 'steps_per_trigger': 50, 'publish_rate_hz': 10.0,
    'clock_rate_hz': 100.0, 'release_altitude_m': 150.0,
}
LOCKSTEP_TOPICS = ('cargo/pose', 'parachute/pose', 'cargo/twist', 'parachute/twist',
                   'line/tension', 'line/wrench', 'aircraft/pose', 'markers', 'cargo/path',
                   'phase', 'events')


def lockstep_run(tmp_path):
    """Drive one run in lockstep: release by topic at 1.5 s, cut by service at 2.0 s."""
    with node_and_peer(tmp_path, LOCKSTEP_PARAMS) as (node, peer):
        peer.wait_for_node(node)
        # What the node published at start-up may or may not have reached the peer (volatile
        # topics, discovery still going on): compare from the first step on.
        peer.spin_for(0.3)
        for messages in peer.received.values():
            messages.clear()
        publish_every = 10
        for trigger in range(1000):
            t_ns = trigger * 50 * DT_NS
            if t_ns == round(1.5 * NS):
                peer.commands['release'].publish(peer.commands['release'].msg_type())
                peer.wait_event('release')
            if t_ns == round(2.0 * NS):
                answer = peer.call('reefing_cut')
                assert answer.success, answer.message
            answer = peer.call('step')
            assert answer.success, answer.message
            steps = round(float(re.search(r't = ([\d.]+) s', answer.message)[1]) * NS) // DT_NS
            last = steps // publish_every * publish_every * DT_NS
            peer.spin_until(lambda last=last: all(
                peer.received[topic] and stamp_ns(peer.received[topic][-1]) == last
                for topic in STATE_TOPICS), 10.0, f'state at {last} ns')
            if 'phase landed' in answer.message:
                break
        peer.spin_for(0.2)
        # While paused, the clock stands still.
        clock = peer.now_ns()
        peer.spin_for(0.2)
        assert peer.now_ns() == clock
    assert 'phase landed' in answer.message
    return {topic: [canonical(m) for m in peer.received[topic]]
            for topic in LOCKSTEP_TOPICS}, peer


def canonical(value):
    """
    Return a message as nested tuples with every float as its exact bit pattern (hex).

    Serialised bytes cannot be compared: CDR padding bytes are not initialised.
    """
    if hasattr(value, 'get_fields_and_field_types'):
        return tuple((name, canonical(getattr(value, name)))
                     for name in value.get_fields_and_field_types())
    if isinstance(value, float):
        return value.hex()
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return tuple(canonical(v) for v in (value.tolist() if hasattr(value, 'tolist')
                                            else value))
    return value


def test_lockstep_is_bit_identical(tmp_path):
    """Two lockstep runs with the same commands publish bit-identical messages."""
    first, peer1 = lockstep_run(tmp_path / 'first')
    second, peer2 = lockstep_run(tmp_path / 'second')
    for topic in LOCKSTEP_TOPICS:
        assert first[topic], f'nothing received on {topic}'
        assert first[topic] == second[topic], f'{topic} differs between the two runs'
    release = peer1.events('release')[0]
    assert release['t'] == 1.5 and release['source'] == 'topic'
    assert peer1.events('reefing_cut')[0]['source'] == 'service'
    # The lockstep run follows the core too, message for message.
    altitude = LOCKSTEP_PARAMS['release_altitude_m']
    samples, core = core_replay(150, 200, 10_000, altitude)
    _, spatial = core_replay(150, 200, 10_000, altitude, spatial=True)
    assert peer1.events('ground')[0]['run_time'] == spatial.landing
    close(peer1.events('ground')[0]['run_time'], core.landing, 'landing time')
    for topic in STATE_TOPICS:
        for msg in peer1.received[topic]:
            k = stamp_ns(msg) // DT_NS
            for axis, actual, expected in zip('xyz', received_state(topic, msg),
                                              expected_state(topic, samples[k], altitude)):
                close(actual, expected, f'{topic} {axis} at step {k}')
