"""
``sim_node``'s parameters, commands and services, over real DDS (node in a subprocess).

Each test starts the node paused (lockstep), so that what it checks depends on the calls alone.
"""

import math

from helpers.sim_node_harness import NS, Peer, SimNodeProcess, stamp_ns
from para2body_ros.physics import Simulator, table1
from para2body_ros.physics.spatial import SpatialSimulator

PAUSED = {'start_paused': True, 'auto_release_time': -1.0, 'reefing_cut_delay': -1.0,
          'step_size_s': 0.01, 'publish_rate_hz': 100.0, 'steps_per_trigger': 10}


def start(tmp_path, **params):
    node = SimNodeProcess(tmp_path, {**PAUSED, **params})
    peer = None
    try:
        peer = Peer()
        peer.wait_for_node(node)
    except BaseException:
        if peer is not None:
            peer.close()
        node.close()
        raise
    return node, peer


def last(peer, topic):
    return peer.received[topic][-1]


def wait_run(peer, number):
    """Wait for the ``run`` event of run ``number`` and return it."""
    def runs():
        return [e for e in peer.events('run') if e['run'] == number]
    peer.spin_until(runs, 10.0, f'run {number}')
    return runs()[0]


def step_and_wait(peer, steps_before):
    """Call step (10 steps) and wait for the pose at the new time; return that pose."""
    answer = peer.call('step')
    assert answer.success, answer.message
    target = (steps_before + 10) * round(0.01 * NS)
    peer.spin_until(lambda: peer.received['cargo/pose']
                    and stamp_ns(last(peer, 'cargo/pose')) >= target, 10.0, 'pose after step')
    return last(peer, 'cargo/pose')


def test_bad_parameters_are_rejected_with_a_reason(tmp_path):
    """Range, NaN, inf, type, read-only, cross-field and wrong-phase sets change nothing."""
    node, peer = start(tmp_path)
    try:
        cases = [
            # The node's own answer, before rclpy's descriptor check: value, range and unit.
            ('cargo_mass', -1.0, ['cargo_mass = -1.0 kg', 'accepted (0, inf) kg']),
            ('line_length', 0.0, ['line_length = 0.0 m', 'accepted (0, inf) m']),
            ('line_stiffness', math.nan, ['line_stiffness', 'nan']),
            ('canopy_diameter', math.inf, ['canopy_diameter = inf m', 'not finite']),
            ('step_size_s', 0.0, ['step_size_s = 0.0 s', 'accepted [1e-06, 1] s']),
            ('real_time_factor', -1.0, ['real_time_factor = -1.0', 'accepted [0, 1000]']),
            ('steps_per_trigger', 0, ['steps_per_trigger = 0', 'accepted [1, 1e+06]']),
            ('steps_per_trigger', 2.5, ['steps_per_trigger = 2.5', 'expected integer',
                                        'accepted [1, 1e+06]']),
            ('momentum_form', 'bogus', ["'bogus'", "'paper', 'conservative'"]),
            ('release_speed', 100.0, ['release_speed = 100.0 m/s', 'aircraft_speed']),
            ('cargo_mass', 'heavy', ["cargo_mass = 'heavy' kg", 'wrong type',
                                     'expected double', 'accepted (0, inf) kg']),
            ('release_altitude_m', -600, ['release_altitude_m = -600.0 m',
                                          'accepted (0, 100000] m']),
            ('case', 2, ['read-only', 'case']),
            ('start_paused', False, ['read-only', 'start_paused']),
        ]
        names = sorted({name for name, _, _ in cases})
        before = peer.get_parameters(*names)
        for name, value, words in cases:
            result, = peer.set_parameters(**{name: value})
            assert not result.successful, f'{name} = {value!r} was accepted'
            for word in words:
                assert word in result.reason, f'{word!r} not in {result.reason!r}'
        assert peer.get_parameters(*names) == before
        assert [e for e in peer.events('run') if e['run'] > 1] == []  # no new run

        # The sim is unchanged: it steps exactly like the core with the default config.
        core = Simulator(table1.case(1), released=False, initial_altitude=457.2)
        pose = step_and_wait(peer, 0)
        for _ in range(10):
            core.step(0.01)
        assert math.isclose(pose.pose.position.x, core.sample().x_c, rel_tol=1e-12)
        # and exactly like the spatial model the node runs (still air, heading 0).
        spatial = SpatialSimulator(table1.case(1), release_altitude=457.2, released=False)
        for _ in range(10):
            spatial.step(0.01)
        assert pose.pose.position.x == spatial.sample().position_c[0]

        # A valid change while carried starts a new run with the new configuration; an integer
        # (as `ros2 param set ... cargo_mass 2000` sends it) is taken as the double.
        result, = peer.set_parameters(cargo_mass=2000)
        assert result.successful, result.reason
        run = wait_run(peer, 2)
        assert 'cargo_mass' in run['reason']
        assert peer.get_parameters('cargo_mass') == {'cargo_mass': 2000.0}

        # After release the physics cannot change: rejected, naming the phase and the range.
        assert peer.call('release').success
        for name, value in (('cargo_mass', 1500.0), ('release_altitude_m', 600.0)):
            result, = peer.set_parameters(**{name: value})
            assert not result.successful
            assert 'phase reefed' in result.reason and 'reset' in result.reason, result.reason
            assert 'accepted (0, ' in result.reason, result.reason
        # Node parameters may change at any time.
        for result in peer.set_parameters(publish_rate_hz=20.0, auto_release_time=5.0):
            assert result.successful, result.reason
    finally:
        peer.close()
        node.close()


def test_commands_services_pause_step_and_reset(tmp_path):
    """Wrong-phase commands are refused with the reason; services answer; reset keeps time."""
    node, peer = start(tmp_path)
    try:
        # Cut before release: refused on the topic (event) and the service (answer).
        peer.commands['reefing_cut'].publish(peer.commands['reefing_cut'].msg_type())
        refused = peer.wait_event('refused')
        assert refused['command'] == 'reefing_cut' and refused['source'] == 'topic'
        assert 'has not been released' in refused['reason']
        answer = peer.call('reefing_cut')
        assert not answer.success and 'has not been released' in answer.message

        # step works only while paused; pause answers idempotently.
        answer = peer.call('step')
        assert answer.success and 'advanced 10 of 10 step(s) to t = 0.100000 s' in answer.message
        assert peer.pause(True).message.startswith('already paused')
        answer = peer.pause(False)
        assert answer.success and answer.message.startswith('resumed')
        answer = peer.call('step')
        assert not answer.success and 'running' in answer.message
        assert peer.pause(True).message.startswith('paused')

        # Release by service at a step boundary; a second release (topic) is refused.
        answer = peer.call('release')
        assert answer.success and answer.message.startswith('release applied at t = ')
        release = peer.wait_event('release')
        assert release['source'] == 'service'
        peer.commands['release'].publish(peer.commands['release'].msg_type())
        refused = peer.wait_event('refused', count=3)
        assert refused['command'] == 'release' and 'already released' in refused['reason']
        peer.spin_until(lambda: peer.received['phase'][-1].data == 'reefed', 5.0, 'reefed')
        # The phase is latched: a late subscriber gets it at once.
        late = Peer(use_sim_time=False)
        try:
            late.spin_until(lambda: late.received['phase'], 10.0, 'latched phase')
            assert late.received['phase'][-1].data == 'reefed'
        finally:
            late.close()

        # Cut by service, twice.
        assert peer.call('reefing_cut').success
        answer = peer.call('reefing_cut')
        assert not answer.success and 'already cut' in answer.message
        for _ in range(3):
            answer = peer.call('step')
            assert answer.success, answer.message
        peer.spin_for(0.2)
        clock_before = peer.now_ns()
        pose_before = last(peer, 'cargo/pose')
        assert clock_before > 0 and pose_before.pose.position.x > 0.0

        # Reset: a new run, carried again, at the current sim time (never back).
        answer = peer.call('reset')
        assert answer.success and answer.message.startswith('run 2 started'), answer.message
        run = wait_run(peer, 2)
        assert run['reason'] == 'reset' and round(run['t'] * NS) == clock_before
        peer.spin_until(lambda: peer.received['phase'][-1].data == 'carried', 5.0, 'carried')
        peer.spin_until(lambda: stamp_ns(last(peer, 'cargo/pose')) == clock_before
                        and last(peer, 'cargo/pose').pose.position.x == 0.0, 5.0, 'new run')
        answer = peer.call('step')
        assert answer.success
        end = clock_before + round(0.1 * NS)
        peer.spin_until(lambda: stamp_ns(last(peer, 'cargo/pose')) == end, 5.0, 'step')
        assert peer.now_ns() > clock_before
        clock = [m.clock.sec * NS + m.clock.nanosec for m in peer.received['/clock']]
        assert all(a < b for a, b in zip(clock, clock[1:]))
        stamps = [stamp_ns(m) for m in peer.received['cargo/pose']]
        assert all(a <= b for a, b in zip(stamps, stamps[1:]))
        # The carried cargo moves with the aircraft again, from x = 0 of the new run.
        # (the spatial model's aircraft, integrated on its own grid: V_a t to rounding).
        x = last(peer, 'cargo/pose').pose.position.x
        spatial = SpatialSimulator(table1.case(1), release_altitude=457.2, released=False)
        assert x == spatial.aircraft_state(0.1)[0][0]
        assert math.isclose(x, table1.case(1).aircraft_speed * 0.1, rel_tol=1e-12)
        # The log: HIL mode says what it waits for; each refusal says "refused" once.
        log = node.log()
        assert 'waiting for the release command and the reefing_cut command' in log, log
        refusals = [line for line in log.splitlines() if 'refused' in line]
        assert len(refusals) >= 3 and all(line.count('refused') == 1 for line in refusals), log
    finally:
        peer.close()
        node.close()


def test_automatic_release_and_cut_and_diagnostics(tmp_path):
    """auto_release_time and reefing_cut_delay apply at the nearest step; diagnostics report."""
    node, peer = start(tmp_path, auto_release_time=0.25, reefing_cut_delay=0.5,
                       steps_per_trigger=100)
    try:
        assert peer.call('step').success
        release = peer.wait_event('release')
        cut = peer.wait_event('reefing_cut')
        assert release['source'] == 'auto' and release['t'] == 0.25
        assert cut['source'] == 'auto' and cut['t'] == 0.75

        def after_the_step():
            # The last /diagnostics published after the step (the one from before the step,
            # still carried, may be the last received for a while on a loaded machine).
            for msg in reversed(peer.received['/diagnostics']):
                if any(kv.key == 'cut_time_s' and kv.value != 'n/a'
                       for kv in msg.status[0].values):
                    return msg
            return None

        peer.spin_until(after_the_step, 10.0, 'diagnostics after the step')
        # One status for the simulation, one for the recording, one for the inputs (nothing
        # dropped here), named after the node.
        status, recording, inputs = after_the_step().status
        assert status.name == '/sim_node: simulation'
        assert recording.name == '/sim_node: recording'
        assert inputs.name == '/sim_node: inputs' and inputs.level == inputs.OK
        values = {kv.key: kv.value for kv in status.values}
        assert values['phase'] == 'inflating' and values['paused'] == 'true'
        assert values['release_time_s'] == '0.25' and values['cut_time_s'] == '0.75'
        assert float(values['peak_tension_n']) > 0.0
    finally:
        peer.close()
        node.close()


def test_invalid_configuration_exits_with_a_reason(tmp_path, run_main):
    """A params file the core refuses stops the node at start with exit code 2."""
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    release_speed: 500.0\n'
                      '    aircraft_speed: 60.0\n')
    done = run_main(['sim_node', '--ros-args', '--params-file', params])  # (in-process)
    assert done.returncode == 2, str(done)
    assert 'invalid configuration' in done.stderr and 'release_speed' in done.stderr, str(done)


def test_the_harness_stops_the_node_when_the_peer_cannot_start(tmp_path, monkeypatch):
    """A test never leaves a sim_node subprocess behind, even if its peer fails to start."""
    from helpers import sim_node_harness
    import pytest
    started = []

    class Recorded(sim_node_harness.SimNodeProcess):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            started.append(self)

    def broken_peer(**_options):
        raise RuntimeError('no peer')
    monkeypatch.setattr(sim_node_harness, 'SimNodeProcess', Recorded)
    monkeypatch.setattr(sim_node_harness, 'Peer', broken_peer)
    with pytest.raises(RuntimeError, match='no peer'):
        with sim_node_harness.node_and_peer(tmp_path, PAUSED):
            pass
    node, = started
    assert node.process.poll() is not None
