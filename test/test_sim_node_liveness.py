"""
``sim_node`` stays responsive: bounded batches, a long step call in slices, floods and resets.

The bounds checked are a hundred times what the node needs (a batch is 5 ms of wall time),
so that a loaded machine cannot make them fail; before, the same calls blocked for 5 s to 51 s.
"""

import time

from helpers.sim_node_harness import node_and_peer
import pytest
import rclpy
from rclpy.parameter import Parameter
from std_msgs.msg import Empty
from std_srvs.srv import SetBool, Trigger

RESPONSIVE_S = 0.5


@pytest.fixture
def node():
    from para2body_ros.ros.sim_node import SimNode
    context = rclpy.Context()
    rclpy.init(context=context)
    made = SimNode(context=context, parameter_overrides=[
        Parameter('record', value=False), Parameter('real_time_factor', value=0.0),
        Parameter('publish_rate_hz', value=0.01), Parameter('clock_rate_hz', value=0.01),
        Parameter('auto_release_time', value=-1.0)])
    yield made
    made.destroy_node()
    rclpy.shutdown(context=context)


def test_a_flat_out_tick_is_bounded_between_rare_publishes(node):
    """publish_rate_hz 0.01: 100,000 steps between publishes, yet each tick ends in ms."""
    longest = 0.0
    for _ in range(20):
        start = time.monotonic()
        node._stepping.on_timer()
        longest = max(longest, time.monotonic() - start)
    assert node.now_ns > 0
    assert longest < RESPONSIVE_S, longest


def test_a_long_step_call_runs_in_slices(node):
    """While a step call of many steps runs, other callbacks run between its slices."""
    node._stepping.on_pause(SetBool.Request(data=True), SetBool.Response())
    node.set_parameters([Parameter('steps_per_trigger', value=1_000_000)])
    call = node._stepping.on_step(None, Trigger.Response())
    start = time.monotonic()
    call.send(None)  # the first slice, then it waits for the stepping timer
    assert time.monotonic() - start < RESPONSIVE_S
    first = node.now_ns
    assert 0 < first < 1000 * 10**9
    # Between slices: a second step call is refused with the progress, commands apply.
    second = node._stepping.on_step(None, Trigger.Response())
    with pytest.raises(StopIteration) as refused:
        second.send(None)
    answer = refused.value.value
    assert not answer.success and 'still running' in answer.message, answer.message
    ok, message = node._runs.received('release', 'service')
    assert ok, message
    for _ in range(3):
        start = time.monotonic()
        node._stepping.on_timer()
        assert time.monotonic() - start < RESPONSIVE_S
    assert node.now_ns > first
    # To the end: it stops early at landing (1 ms steps, about a minute of sim time).
    while True:
        try:
            call.send(None)
        except StopIteration as done:
            answer = done.value
            break
        node._stepping.on_timer()
    assert answer.success and 'phase landed' in answer.message, answer.message
    assert 'of 1000000 step(s)' in answer.message


def test_a_long_step_call_over_dds_answers_other_requests(tmp_path):
    params = {'start_paused': True, 'auto_release_time': -1.0, 'reefing_cut_delay': -1.0,
              'steps_per_trigger': 1_000_000, 'step_size_s': 0.001, 'publish_rate_hz': 1.0,
              'clock_rate_hz': 1.0, 'record': False}
    with node_and_peer(tmp_path, params) as (node, peer):
        peer.wait_for_node(node)
        step = peer.clients['step'].call_async(Trigger.Request())
        peer.spin_until(lambda: peer.now_ns() > 0, 30.0, 'steps under way')
        assert not step.done()
        answer = peer.pause(True)
        assert answer.success and answer.message.startswith('already paused')
        assert peer.get_parameters('steps_per_trigger') == {'steps_per_trigger': 1_000_000}
        assert not step.done(), 'the step call ended before the requests were answered'
        peer.executor.spin_until_future_complete(step, timeout_sec=120.0)
        assert step.done()
        assert step.result().message.startswith('advanced 1000000 of 1000000 step(s)'), \
            step.result().message


def test_a_flood_of_commands_and_a_hundred_resets(tmp_path):
    params = {'real_time_factor': 0.0, 'auto_release_time': -1.0, 'reefing_cut_delay': -1.0,
              'pause_at_landing': True, 'release_altitude_m': 100.0}
    with node_and_peer(tmp_path, params) as (node, peer):
        peer.wait_for_node(node)
        publisher = peer.commands['release']
        for _ in range(40_000):
            publisher.publish(Empty())
        peer.wait_event('release', timeout=60.0)
        # How many of the burst reach the node depends on the load (keep-last 10 on both
        # sides): go on publishing, one per spin, until a hundred refusals are back.
        deadline = time.monotonic() + 120.0
        while len(peer.events('refused')) < 100:
            assert time.monotonic() < deadline, len(peer.events('refused'))
            publisher.publish(Empty())
            peer.spin_for(0.002)
        assert len(peer.events('release')) == 1
        answer = peer.call('reset', timeout=60.0)  # still answering after the flood
        assert answer.success, answer.message
        for _ in range(99):
            answer = peer.call('reset', timeout=30.0)
            assert answer.success, answer.message
        assert answer.message.startswith('run 101 started'), answer.message
        assert node.close() == 0, node.log()[-2000:]
    logs = sorted((tmp_path / 'runs').iterdir())
    assert len(logs) == 101
    assert all((bag / 'metadata.yaml').exists() for bag in logs)
