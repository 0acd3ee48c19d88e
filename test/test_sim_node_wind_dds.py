"""
The wind of ``sim_node`` changed and refused at run time, over real DDS (node in a subprocess).

The peer sets parameters through the node's ``set_parameters`` service (as ``ros2 param set``
does), rewrites the wind profile file under the running node, reads the ``wind`` and ``events``
topics, and the run log is read back with the ``mcap`` reader.
"""

import json

from helpers.sim_node_harness import node_and_peer
from mcap.reader import make_reader
import pytest
from rclpy.serialization import deserialize_message
from std_msgs.msg import String

DT = 0.01
LOCKSTEP = {'start_paused': True, 'auto_release_time': -1.0, 'reefing_cut_delay': -1.0,
            'step_size_s': DT, 'steps_per_trigger': 10, 'publish_rate_hz': 10.0,
            'release_altitude_m': 300.0}
HEADER = 'altitude_m,east_mps,north_mps\n'


def last_wind(peer):
    """Step once (10 steps, one state publish) and return the wind of that publish."""
    count = len(peer.received['wind'])
    answer = peer.call('step')
    assert answer.success, answer.message
    peer.spin_until(lambda: len(peer.received['wind']) > count, 10.0, 'wind')
    vector = peer.received['wind'][-1].vector
    return vector.x, vector.y, vector.z


def logged_events(tmp_path):
    """Return the ``events`` of the run logs under ``tmp_path/runs``, decoded, in order."""
    found = []
    for path in sorted((tmp_path / 'runs').glob('*/*.mcap')):
        with open(path, 'rb') as stream:
            for _, channel, message in make_reader(stream).iter_messages(topics=['/events']):
                found.append(json.loads(deserialize_message(message.data, String).data))
    return found


def test_wind_changes_and_refusals_at_run_time(tmp_path):
    profile = tmp_path / 'profile.csv'
    profile.write_text(HEADER + '0,2,0\n2000,2,0\n')
    params = dict(LOCKSTEP, wind_profile_file=str(profile))
    with node_and_peer(tmp_path, params) as (node, peer):
        peer.wait_for_node(node)
        assert peer.call('release').success and peer.call('reefing_cut').success
        assert last_wind(peer) == (2.0, 0.0, 0.0)

        # A parameter: effective from the next step, a wind event at the step boundary.
        result, = peer.set_parameters(wind_north=3.0)
        assert result.successful, result.reason
        event = peer.wait_event('wind')
        assert event['changes'] == {'wind_north': 3.0}
        assert event['run_time'] == pytest.approx(0.1, abs=1e-9)
        assert last_wind(peer) == (2.0, 3.0, 0.0)

        # Turbulence on and off again, each recorded.
        result, = peer.set_parameters(turbulence='moderate')
        assert result.successful, result.reason
        assert peer.wait_event('wind', count=2)['changes'] == {'turbulence': 'moderate'}
        assert last_wind(peer) != (2.0, 3.0, 0.0)
        result, = peer.set_parameters(turbulence='none')
        assert result.successful, result.reason
        peer.wait_event('wind', count=3)
        assert last_wind(peer) == (2.0, 3.0, 0.0)

        # The profile file rewritten under the running node: read again, flown from then on.
        profile.write_text(HEADER + '0,5,0\n2000,5,0\n')
        event = peer.wait_event('wind', count=4)
        assert event['changes'] == {'wind_profile_file': str(profile)}
        assert event['reason'] == 'file changed'
        assert last_wind(peer) == (5.0, 3.0, 0.0)

        # Rewritten again, no longer parsing: one line naming the file and the row; the sim
        # keeps its last good wind.
        profile.write_text(HEADER + '0,5,0\n1000,x,0\n')
        text = f"wind profile file '{profile}' changed and is refused"
        log = node.wait_for_log(text, 10.0)
        line, = [line for line in log.splitlines() if text in line]
        assert 'line 3' in line and 'the last good wind stays' in line, line
        assert last_wind(peer) == (5.0, 3.0, 0.0)

        # Values out of range: refused, naming the value and what is accepted; nothing changes.
        result, = peer.set_parameters(drop_zone_latitude=91.0)
        assert not result.successful
        assert 'drop_zone_latitude = 91.0 deg' in result.reason, result.reason
        assert 'accepted [-90, 90] deg' in result.reason, result.reason
        result, = peer.set_parameters(turbulence='gusty')
        assert not result.successful
        assert "'gusty'" in result.reason, result.reason
        assert "one of 'none', 'light', 'moderate', 'severe'" in result.reason, result.reason
        assert last_wind(peer) == (5.0, 3.0, 0.0)
        peer.spin_for(0.3)
        assert len(peer.events('wind')) == 4
        assert [e['run'] for e in peer.events('run')] in ([], [1])
        received = [e for e in peer.events() if e['event'] == 'wind']
        assert node.close() == 0, node.log()
    # The run log has the same wind events.
    assert [e for e in logged_events(tmp_path) if e['event'] == 'wind'] == received


@pytest.mark.parametrize('params, words', [
    ({'drop_zone_latitude': 95.0}, ['drop_zone_latitude = 95.0 deg', 'accepted [-90, 90] deg']),
    ({'turbulence': 'gusty'}, ["'gusty'", "one of 'none', 'light', 'moderate', 'severe'"]),
    ({'wind_profile_file': 'profile.csv'}, ['profile.csv', 'line 3']),
])
def test_bad_wind_and_drop_zone_values_stop_sim_node_with_one_line(
        run_main, tmp_path, params, words):
    (tmp_path / 'profile.csv').write_text(HEADER + '0,1,0\n100,1\n')
    args = [item for name, value in params.items() for item in ('-p', f'{name}:={value}')]
    done = run_main(['sim_node', '--ros-args', *args], timeout=60)  # (in-process)
    assert done.returncode == 2, str(done)
    lines = [line for line in (done.stdout + done.stderr).splitlines() if line.strip()]
    assert len(lines) == 1 and 'invalid configuration' in lines[0], str(done)
    for word in words:
        assert word in lines[0], lines[0]
    assert not (tmp_path / 'runs').exists()
