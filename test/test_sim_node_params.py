"""
Parameter sets on ``sim_node`` as ``ros2 param`` makes them, over real DDS (node in a subprocess).

``ros2 param set`` sends one ``set_parameters`` request, ``ros2 param load`` one request with
every parameter of the file, ``ros2 param dump`` writes every parameter (read-only ones too):
the peer here calls the node's ``set_parameters`` and ``set_parameters_atomically`` services
the same way.
"""

from helpers.sim_node_harness import node_and_peer
from rcl_interfaces.srv import ListParameters

PAUSED = {'start_paused': True, 'auto_release_time': -1.0, 'reefing_cut_delay': -1.0,
          'step_size_s': 0.01, 'steps_per_trigger': 10}


def dump(peer):
    """Return every parameter of the node, ``{name: value}``, as ``ros2 param dump`` has it."""
    client = peer.node.create_client(ListParameters, 'sim_node/list_parameters')
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(ListParameters.Request())
    peer.executor.spin_until_future_complete(future, timeout_sec=10.0)
    names = list(future.result().result.names)
    return peer.get_parameters(*names)


def run_dirs(tmp_path):
    return sorted(p.name for p in (tmp_path / 'runs').iterdir())


def test_sets_to_the_current_value_and_multi_parameter_sets(tmp_path):
    with node_and_peer(tmp_path, PAUSED) as (node, peer):
        peer.wait_for_node(node)
        values = dump(peer)
        assert {'case', 'record', 'record_dir', 'start_paused', 'clock_mode',
                'use_sim_time'} <= set(values)

        # `ros2 param set /sim_node cargo_mass <its value>`, twice: nothing changes.
        for _ in range(2):
            result, = peer.set_parameters(cargo_mass=values['cargo_mass'])
            assert result.successful, result.reason
        # `ros2 param load` of the dump (read-only parameters included), twice: 0 runs.
        for _ in range(2):
            results = peer.set_parameters(**values)
            assert all(r.successful for r in results), [r.reason for r in results]
        assert peer.set_parameters_atomically(**values).successful
        peer.spin_for(0.5)
        assert [e['run'] for e in peer.events('run')] in ([], [1])
        assert peer.events('parameters') == []
        assert len(run_dirs(tmp_path)) == 1
        assert 'run 2' not in node.log()

        # A read-only parameter set to another value: the node's own reason.
        result, = peer.set_parameters(case=2)
        assert not result.successful
        for word in ('case = 2', 'read-only', 'it is 1'):
            assert word in result.reason, result.reason
        assert 'Trying to set' not in result.reason
        result, = peer.set_parameters(use_sim_time=True)
        assert not result.successful and 'clock_mode' in result.reason, result.reason

        # Several changes in one request (a loaded file): one new run, one parameters event.
        results = peer.set_parameters(cargo_mass=2000.0, line_length=40.0,
                                      release_altitude_m=600.0, publish_rate_hz=20.0)
        assert all(r.successful for r in results), [r.reason for r in results]
        peer.spin_until(lambda: any(e['run'] == 2 for e in peer.events('run')), 10.0,
                        'run 2')
        run, = [e for e in peer.events('run') if e['run'] == 2]
        for name in ('cargo_mass', 'line_length', 'release_altitude_m'):
            assert name in run['reason']
        changed = peer.wait_event('parameters')
        assert changed['run'] == 2 and changed['changes'] == {
            'cargo_mass': 2000.0, 'line_length': 40.0, 'release_altitude_m': 600.0,
            'publish_rate_hz': 20.0}
        # The same with set_parameters_atomically; and the dump of the new state reloads
        # without a run.
        assert peer.set_parameters_atomically(cargo_mass=2500.0, canopy_mass=120.0).successful
        peer.spin_until(lambda: any(e['run'] == 3 for e in peer.events('run')), 10.0, 'run 3')
        values = dump(peer)
        assert peer.call('release').success  # also after release, in any phase
        results = peer.set_parameters(**values)
        assert all(r.successful for r in results), [r.reason for r in results]
        peer.spin_for(0.5)
        assert max(e['run'] for e in peer.events('run')) == 3
        assert len(peer.events('parameters')) == 2
        # A real change after release is still refused, naming the phase.
        result, = peer.set_parameters(cargo_mass=3000.0)
        assert not result.successful and 'phase reefed' in result.reason, result.reason
        assert node.close() == 0
    assert len(run_dirs(tmp_path)) == 3
