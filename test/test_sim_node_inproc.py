"""
``sim_node`` in this process, without an executor: parameter sets, events and diagnostics.

The node is built in a private rclpy context, paused, and driven by calling its parameter API
and its service callbacks directly, so these tests are fast and deterministic. What it
publishes is seen through :meth:`SimNode.add_publish_hook`.
"""


from helpers.inproc import call
import pytest
from rclpy.parameter import Parameter


def test_step_size_changes_only_while_carried_and_starts_a_new_run(make_node):
    node, seen = make_node()
    assert call(node, 'step')[0]
    result, = node.set_parameters([Parameter('step_size_s', value=0.005)])
    assert result.successful, result.reason
    assert node.run == 2
    run, = [e for e in seen.events('run') if e['run'] == 2]
    assert 'step_size_s' in run['reason'] and run['t'] == 0.1
    ok, message = call(node, 'step')
    assert ok and 't = 0.150000 s' in message, message  # 10 steps of 5 ms
    assert call(node, 'release')[0]
    result, = node.set_parameters([Parameter('step_size_s', value=0.002)])
    assert not result.successful
    for word in ('step_size_s = 0.002 s', 'phase reefed', 'accepted [1e-06, 1] s', 'reset'):
        assert word in result.reason, result.reason
    assert node.get_parameter('step_size_s').value == 0.005 and node.run == 2
    ok, message = call(node, 'step')
    assert ok and 't = 0.200000 s' in message, message


def test_every_accepted_parameter_change_is_an_event(make_node):
    node, seen = make_node()
    result = node.set_parameters_atomically([
        Parameter('auto_release_time', value=2.5), Parameter('publish_rate_hz', value=20.0)])
    assert result.successful, result.reason
    changed, = seen.events('parameters')
    assert changed['run'] == 1 and changed['t'] == 0.0
    assert changed['changes'] == {'auto_release_time': 2.5, 'publish_rate_hz': 20.0}
    # A change that starts a new run is recorded in that run, after its 'run' event.
    result, = node.set_parameters([Parameter('cargo_mass', value=2000.0)])
    assert result.successful, result.reason
    assert [e['event'] for e in seen.events()][-2:] == ['run', 'parameters']
    assert seen.events('parameters')[-1]['changes'] == {'cargo_mass': 2000.0}
    assert seen.events('parameters')[-1]['run'] == 2
    # A refused set is not an accepted change.
    result, = node.set_parameters([Parameter('publish_rate_hz', value=-1.0)])
    assert not result.successful
    assert len(seen.events('parameters')) == 2


def test_an_integer_for_a_double_is_taken_and_bad_values_are_named(make_node):
    node, seen = make_node(release_altitude_m=100)  # as `-p release_altitude_m:=100` gives it
    assert node.get_parameter('release_altitude_m').value == 100.0
    assert node.simulator.sample().altitude_c == 100.0
    result, = node.set_parameters([Parameter('release_altitude_m', value=600)])
    assert result.successful, result.reason
    assert node.get_parameter('release_altitude_m').value == 600.0
    assert node.get_parameter('release_altitude_m').type_ is Parameter.Type.DOUBLE
    for value, words in (('high', ["release_altitude_m = 'high' m", 'expected double',
                                   'accepted (0, 100000] m']),
                         (0, ['release_altitude_m = 0.0 m', 'accepted (0, 100000] m']),
                         (float('nan'), ['nan m', 'not finite', 'accepted (0, 100000] m'])):
        result, = node.set_parameters([Parameter('release_altitude_m', value=value)])
        assert not result.successful
        for word in words:
            assert word in result.reason, result.reason
    # One refused parameter refuses an atomic set; the next set is judged on its own.
    result = node.set_parameters_atomically([Parameter('publish_rate_hz', value=10.0),
                                             Parameter('clock_rate_hz', value=0.0)])
    assert not result.successful and 'clock_rate_hz = 0.0 Hz' in result.reason
    assert node.get_parameter('publish_rate_hz').value == 50.0
    result, = node.set_parameters([Parameter('publish_rate_hz', value=10)])
    assert result.successful, result.reason
    assert node.get_parameter('release_altitude_m').value == 600.0


@pytest.mark.parametrize('value, words', [
    ('high', ["release_altitude_m = 'high' m", 'expected double', 'accepted (0, 100000] m']),
    (-5, ['release_altitude_m = -5.0 m', 'accepted (0, 100000] m']),
])
def test_a_bad_start_up_value_is_named(make_node, value, words):
    from para2body_ros.ros.sim_node import ParameterConfigError
    with pytest.raises(ParameterConfigError) as raised:
        make_node(release_altitude_m=value)
    for word in words:
        assert word in str(raised.value), str(raised.value)


def test_an_unknown_parameter_refuses_to_start(make_node):
    from para2body_ros.ros.sim_node import UnknownParameterError
    with pytest.raises(UnknownParameterError) as raised:
        make_node(relase_altitude_m=100.0, bogus=1)
    text = str(raised.value)
    assert raised.value.unknown == ['bogus', 'relase_altitude_m']
    assert 'relase_altitude_m: did you mean release_altitude_m?' in text, text
    assert '->' not in text and 'doc/sim_node.md' in text, text
    # rclpy's own parameters are known.
    node, _ = make_node(use_sim_time=False)
    assert node.get_parameter('use_sim_time').value is False


def test_the_lag_warning_clears_once_back_on_schedule(make_node, monkeypatch):
    """WARN on /diagnostics after a stall; OK again after 1 s of wall time on schedule."""
    import time

    from diagnostic_msgs.msg import DiagnosticStatus
    node, _ = make_node(start_paused=False, real_time_factor=1.0)
    wall = [time.monotonic_ns()]
    monkeypatch.setattr(time, 'monotonic_ns', lambda: wall[0])
    node._stepping.scheduler.restart(wall[0])

    def tick(dt_s):
        wall[0] += round(dt_s * 1e9)
        node._stepping.on_timer()

    arrays = []
    node.add_publish_hook(lambda topic, msg, _t: topic == '/diagnostics' and arrays.append(
        (msg.status[0].level, msg.status[0].message)))
    tick(0.01)
    tick(0.6)  # a stall longer than MAX_LAG_S: re-anchored, WARN
    node._diagnostics.publish()
    assert arrays[-1][0] == DiagnosticStatus.WARN and 'cannot keep up' in arrays[-1][1]
    for _ in range(50):  # 0.5 s on schedule: still WARN
        tick(0.01)
    node._diagnostics.publish()
    assert arrays[-1][0] == DiagnosticStatus.WARN
    for _ in range(60):  # 1.1 s on schedule in all
        tick(0.01)
    node._diagnostics.publish()
    assert arrays[-1] == (DiagnosticStatus.OK, 'carried'), arrays[-1]
    assert node.simulator.t == pytest.approx(1.11)


def diagnostics_in_log(bag_dir):
    """Return the ``sim_node: simulation`` values of every /diagnostics in a run log."""
    from diagnostic_msgs.msg import DiagnosticArray
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    (path,) = bag_dir.glob('*.mcap')
    found = []
    with open(path, 'rb') as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.topic == '/diagnostics':
                array = deserialize_message(message.data, DiagnosticArray)
                found.append({kv.key: kv.value for kv in array.status[0].values})
    return found


def test_a_short_flat_out_run_records_its_final_diagnostics(make_node):
    """No 1 s wall-clock tick happens, yet the log has /diagnostics with the final values."""
    node, seen = make_node(start_paused=False, real_time_factor=0.0, record=True,
                           release_altitude_m=60.0, auto_release_time=0.0,
                           reefing_cut_delay=0.0)
    while node.simulator.landing is None:
        node._stepping.on_timer()  # what the executor would call, flat out
    bag = node.run_log.bag_dir
    assert node.close_run_log()
    found = diagnostics_in_log(bag)
    assert found, 'no /diagnostics in the log'
    final = found[-1]
    summary = node.summary()
    assert final['phase'] == 'landed'
    assert float(final['landing_speed_m_s']) == pytest.approx(
        summary['landing_speed_m_s'], rel=1e-5)
    assert float(final['peak_tension_n']) == pytest.approx(summary['peak_tension_n'], rel=1e-5)
    assert float(final['sim_time_s']) == pytest.approx(node.now_ns / 1e9, abs=0.01)
    # At equilibrium and at ground contact, once each: no duplicate for the same state.
    phases = [d['phase'] for d in found]
    assert phases.count('landed') == 1 and len(phases) <= 3, phases


def test_every_event_carries_the_phase_after_it(make_node):
    """Each event names the phase after it: release reefed, full_open open; refused unchanged."""
    node, seen = make_node(start_paused=False, real_time_factor=0.0,
                           auto_release_time=0.5, reefing_cut_delay=1.0)
    assert not call(node, 'reefing_cut')[0]  # refused while carried
    while node.simulator.landing is None:
        node._stepping.on_timer()
    assert call(node, 'reset')[0]
    after = {'refused': 'carried', 'release': 'reefed', 'reefing_cut': 'inflating',
             'full_open': 'open', 'equilibrium': 'equilibrium', 'ground': 'landed',
             'run': 'carried'}
    events = seen.events()
    assert [e['event'] for e in events] == list(after), events
    for event in events:
        assert event['phase'] == after[event['event']], event
    # The node's peak tension comes with the sim time of its step.
    ground, release = seen.events('ground')[0], seen.events('release')[0]
    assert release['t'] < ground['peak_tension_time_s'] < ground['t']
    assert ground['peak_tension_n'] > 0.0


def test_after_landing_only_the_final_state_is_recorded(make_node):
    """The landed state holds: published once on the grid, then nothing that does not change."""
    from mcap.reader import make_reader
    node, seen = make_node(start_paused=False, real_time_factor=0.0, record=True,
                           release_altitude_m=60.0, auto_release_time=0.0,
                           reefing_cut_delay=0.0, step_size_s=0.001, clock_rate_hz=1000.0,
                           publish_rate_hz=50.0)
    while node.simulator.landing is None:
        node._stepping.on_timer()
    landed_ns = node.now_ns
    while node.now_ns < landed_ns + 30 * 1_000_000_000:  # 30 s of sim time after landing
        node._stepping.on_timer()
    bag = node.run_log.bag_dir
    assert node.close_run_log()
    (path,) = bag.glob('*.mcap')
    after = {}
    with open(path, 'rb') as f:
        for _, channel, message in make_reader(f).iter_messages():
            if message.log_time > landed_ns:
                after.setdefault(channel.topic, []).append(message.log_time)
    grid = landed_ns + 20_000_000  # the next state boundary
    state = {topic: times for topic, times in after.items() if topic != '/diagnostics'}
    assert state, 'the landed state was never published'
    for topic, times in state.items():
        assert len(times) == 1 and times[0] <= grid, (topic, times)
    assert set(state) >= {'/cargo/pose', '/line/tension', '/clock', '/markers'}
    assert len(after.get('/diagnostics', [])) <= 3
    # Live, /clock goes on at 1 kHz of sim time (it is only not recorded).
    clocks = [t for topic, t, _ in seen.messages if topic == '/clock' and t > grid]
    assert len(clocks) >= 29_000
