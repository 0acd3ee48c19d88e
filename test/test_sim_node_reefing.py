"""
``sim_node`` with a staged canopy, in this process: the array parameters, cutters, commands.

The node flies the reefing stages of its ``reefing_stage_*`` parameters; each disreef is a
``reefing_cut`` event naming its stage (and whether a cutter or a command cut it), each stage's
size reached a ``stage_open`` event, and the summary (events at equilibrium and ground,
``/diagnostics``) has the stage and each stage's peak tension.
"""

from helpers.env import CONFIG_DIR
from helpers.inproc import call, STAGED
import pytest
from rclpy.parameter import Parameter


def fly(node):
    """Step the node flat out until it lands."""
    while node.simulator.landing is None:
        node._stepping.on_timer()


def test_the_cutters_disreef_and_the_events_name_the_stages(make_node):
    node, seen = make_node(start_paused=False, real_time_factor=0.0, release_altitude_m=300.0,
                           auto_release_time=0.5, reefing_cut_delay=0.0, **STAGED)
    assert len(node.config.stages) == 2
    fly(node)
    kinds = [(e['event'], e.get('stage'), e.get('source')) for e in seen.events()
             if e['event'] not in ('run', 'equilibrium')]
    assert kinds == [('release', None, 'auto'), ('reefing_cut', 1, 'cutter'),
                     ('stage_open', 2, None), ('reefing_cut', 2, 'cutter'),
                     ('full_open', 3, None), ('ground', None, None)]
    cuts = seen.events('reefing_cut')
    assert cuts[0]['t'] == pytest.approx(0.5) and cuts[1]['t'] == pytest.approx(3.5)
    assert [e['phase'] for e in cuts] == ['inflating', 'inflating']
    assert seen.events('stage_open')[0]['phase'] == 'reefed'  # held at stage 2's size
    ground, = seen.events('ground')
    assert ground['reefing_stage'] == 3
    assert ground['stage_cut_times_s'] == pytest.approx([0.5, 3.5])
    peaks = ground['stage_peak_tension_n']
    assert peaks[0] is None  # stage 1 was cut at release: no step of its own
    assert max(p for p in peaks if p is not None) == ground['peak_tension_n']
    assert peaks[1] > peaks[2] > 0.0  # the first opening at the release speed loads most
    summary = node.summary()
    assert summary['stage_peak_tension_n'] == peaks


def test_each_reefing_cut_command_cuts_the_next_stage(make_node):
    """No cutters: the commands disreef the stages in turn, then are refused."""
    node, seen = make_node(reefing_stage_ratios=[0.0, 0.3, 0.6])
    assert call(node, 'step')[0]
    assert call(node, 'release')[0]
    for stage in (1, 2, 3):
        assert call(node, 'step')[0]
        ok, message = call(node, 'reefing_cut')
        assert ok, message
        event = seen.events('reefing_cut')[-1]
        assert (event['stage'], event['source']) == (stage, 'service')
    ok, message = call(node, 'reefing_cut')
    assert not ok and 'every reefing stage (3) was already cut' in message
    assert node.summary()['reefing_stage'] == 4


def test_the_automatic_cut_leaves_a_canopy_with_a_first_cutter_to_its_cutters(make_node):
    node, seen = make_node(start_paused=False, real_time_factor=0.0, release_altitude_m=200.0,
                           auto_release_time=0.0, reefing_cut_delay=0.0,
                           reefing_stage_ratios=[0.0, 0.3], reefing_stage_cut_delays=[2.0, 4.0])
    fly(node)
    cuts = seen.events('reefing_cut')
    assert [(e['stage'], e['source']) for e in cuts] == [(1, 'cutter'), (2, 'cutter')]
    assert [e['t'] for e in cuts] == pytest.approx([2.0, 4.0])


def test_the_stage_arrays_change_while_carried_and_bad_ones_are_one_line(make_node):
    node, seen = make_node()
    assert len(node.config.stages) == 1
    assert node.get_parameter('reefing_stage_ratios').value == []
    result = node.set_parameters_atomically([
        Parameter('reefing_stage_ratios', value=[0.0, 0.4]),
        Parameter('reefing_stage_cut_delays', value=[1.0, 5.0])])
    assert result.successful, result.reason
    assert node.run == 2 and [s.cut_delay for s in node.config.stages] == [1.0, 5.0]
    assert seen.events('parameters')[-1]['changes'] == {
        'reefing_stage_ratios': [0.0, 0.4], 'reefing_stage_cut_delays': [1.0, 5.0]}
    result, = node.set_parameters([Parameter('reefing_stage_fill_times', value=[2.0])])
    assert not result.successful
    for words in ('reefing_stage_fill_times = [2.0]', 'accepted 2 entries'):
        assert words in result.reason, result.reason
    result, = node.set_parameters([Parameter('reefing_stage_ratios', value=[0.0, 0.001])])
    assert not result.successful and 'reefing_stages[2].ratio = 0.001' in result.reason
    result, = node.set_parameters([Parameter('reefing_stage_ratios', value=[1, 2])])
    assert not result.successful  # an integer array taken as doubles: 2 is above 1
    assert 'reefing_stages[2].ratio = 2.0' in result.reason, result.reason
    # Back to the report's single stage: empty arrays.
    result = node.set_parameters_atomically([
        Parameter('reefing_stage_ratios', Parameter.Type.DOUBLE_ARRAY, []),
        Parameter('reefing_stage_cut_delays', Parameter.Type.DOUBLE_ARRAY, [])])
    assert result.successful, result.reason
    assert node.config.reefing_stages == () and node.run == 3
    assert call(node, 'release')[0]
    result, = node.set_parameters([Parameter('reefing_stage_ratios', value=[0.0, 0.4])])
    assert not result.successful and 'phase reefed' in result.reason


def test_the_staged_preset_flies_its_two_stages(make_node):
    """config/sim_node_staged.yaml: its parameters on a node, flown to the ground."""
    import yaml
    values = yaml.safe_load((CONFIG_DIR / 'sim_node_staged.yaml').read_text())
    node, seen = make_node(start_paused=False, real_time_factor=0.0, release_altitude_m=200.0,
                           **values['/**']['ros__parameters'])
    assert [s.cut_delay for s in node.config.stages] == [0.0, 4.0]
    fly(node)
    assert [(e['stage'], e['t']) for e in seen.events('reefing_cut')] == [(1, 1.0), (2, 5.0)]


@pytest.mark.parametrize('node_class', ['sim_node', 'carp_release'])
def test_empty_stage_lists_in_a_params_file_are_the_single_stage(tmp_path, node_class):
    """A params file's `[]` (rcl's reader gives it no type and no value) is taken as []."""
    from para2body_ros.ros.carp_release import CarpRelease
    from para2body_ros.ros.sim_node import SimNode
    import rclpy
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n' + ''.join(
        f'    {name}: []\n' for name in STAGED))
    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '--params-file', str(params)])
    try:
        if node_class == 'sim_node':
            node = SimNode(context=context, parameter_overrides=[Parameter('record', value=False)])
        else:
            node = CarpRelease(context=context)
        try:
            for name in STAGED:
                assert list(node.get_parameter(name).value) == [], name
                assert node.get_parameter(name).type_ is Parameter.Type.DOUBLE_ARRAY, name
            result = node.set_parameters_atomically(
                [Parameter(name, value=value) for name, value in STAGED.items()])
            assert result.successful, result.reason  # and the lists set later fly
            if node_class == 'sim_node':
                assert len(node.config.stages) == 2
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
