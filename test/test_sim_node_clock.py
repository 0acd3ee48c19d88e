"""
``clock_mode``: two namespaced simulators on one time base, over real DDS (subprocesses).

One node owns ``/clock`` (``clock_mode: own``), the other follows it (``clock_mode: follow``);
a peer with ``use_sim_time`` checks that there is one ``/clock`` publisher, that the clock
never jumps back and that both simulators advance together with it.
"""

import time

from helpers.sim_node_harness import NS, Peer, SimNodeProcess, stamp_ns
from para2body_ros.ros.sim_node import CLOCK_QOS, STATE_QOS
from rosgraph_msgs.msg import Clock

COMMON = {'step_size_s': 0.01, 'publish_rate_hz': 20.0, 'clock_rate_hz': 100.0,
          'record': False, 'auto_release_time': 0.5}


def test_an_owner_and_a_follower_share_one_clock(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    owner = SimNodeProcess(tmp_path / 'a', {**COMMON, 'real_time_factor': 2.0},
                           ros_args=['-r', '__ns:=/a'])
    follower = SimNodeProcess(tmp_path / 'b', {**COMMON, 'clock_mode': 'follow',
                                               'real_time_factor': 0.0},
                              ros_args=['-r', '__ns:=/b'])
    peer = Peer()
    try:
        clock = []
        poses = {'a': [], 'b': []}
        peer.node.create_subscription(
            Clock, '/clock', lambda m: clock.append(m.clock.sec * NS + m.clock.nanosec),
            CLOCK_QOS)
        for ns in poses:
            peer.node.create_subscription(
                PoseStamped, f'/{ns}/cargo/pose',
                lambda m, ns=ns: poses[ns].append(stamp_ns(m)), STATE_QOS)
        statuses = set()
        peer.node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: statuses.update(status.name for status in m.status), STATE_QOS)
        follower.wait_for_log('clock_mode follow', 60.0)
        peer.spin_until(lambda: poses['b'] and poses['b'][-1] > 3 * NS, 60.0,
                        'the follower at 3 s of sim time')
        # At least half a second of the owner's 100 Hz /clock seen (slower on a loaded machine).
        peer.spin_until(lambda: len(clock) > 50, 30.0, 'more than 50 /clock messages')
        # One /clock publisher (the owner), and the clock never goes back.
        assert peer.node.count_publishers('/clock') == 1
        assert all(a <= b for a, b in zip(clock, clock[1:]))
        # Both advance together, as far as the peer sees them (its view of each topic lags by
        # the delivery time, up to about 0.1 s of wall time = 0.2 s of sim time on a loaded
        # machine): the follower is not ahead of the clock and keeps up with the owner. That
        # the follower never steps past /clock is checked exactly in-process below.
        assert poses['b'][-1] <= clock[-1] + 0.25 * NS
        assert abs(poses['a'][-1] - poses['b'][-1]) <= 0.5 * NS
        assert all(a <= b for a, b in zip(poses['b'], poses['b'][1:]))
        # The follower's first run starts at the first /clock it saw, not at 0.
        log = follower.log()
        assert 'following /clock from t = ' in log, log
        assert 'release at t = ' in log, log
        assert follower.process.poll() is None and owner.process.poll() is None
        # /diagnostics statuses carry each node's fully qualified name.
        peer.spin_until(lambda: {'/a/sim_node: simulation', '/b/sim_node: simulation',
                                 '/b/sim_node: recording'} <= statuses, 10.0, 'both statuses')
    finally:
        peer.close()
        assert follower.close() == 0, follower.log()
        assert owner.close() == 0, owner.log()


def test_use_sim_time_needs_clock_mode_follow(run_main):
    done = run_main(['sim_node', '--ros-args', '-p', 'use_sim_time:=true', '-p',
                     'record:=false'])  # (in-process)
    assert done.returncode == 2, str(done)
    lines = [line for line in (done.stdout + done.stderr).splitlines() if line.strip()]
    assert len(lines) == 1 and 'use_sim_time = true' in lines[0], str(done)
    assert 'clock_mode' in lines[0]


def test_a_follower_refuses_step_and_waits_for_the_clock(tmp_path):
    """In-process: before the first /clock nothing runs; step is refused in follow mode."""
    from para2body_ros.ros.sim_node import SimNode
    import rclpy
    import rclpy.executors
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = SimNode(context=context, parameter_overrides=[
            Parameter('clock_mode', value='follow'), Parameter('record', value=False),
            Parameter('auto_release_time', value=0.0)])
        assert node.get_parameter('use_sim_time').value is True
        assert node.run == 0
        ok, message = node._runs.received('release', 'service')
        assert not ok and 'no /clock received yet' in message
        msg = Clock()
        msg.clock.sec = 100
        node._stepping.on_clock(msg)
        assert node.run == 1 and node.now_ns == 100 * NS
        msg.clock.nanosec = 50_000_000
        node._stepping.on_clock(msg)  # 50 ms: the 1 ms steps follow to the clock
        # In wall-time bounded batches: what one callback leaves, the step timer does.
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 10.0
        while node.now_ns < 100 * NS + 50_000_000 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        executor.remove_node(node)
        assert node.now_ns == 100 * NS + 50_000_000
        assert node.simulator.release_time == 0.0
        msg.clock.sec, msg.clock.nanosec = 99, 0  # back: the node holds
        node._stepping.on_clock(msg)
        assert node.now_ns == 100 * NS + 50_000_000
        coroutine = node._stepping.on_step(None, Trigger.Response())
        try:
            coroutine.send(None)
        except StopIteration as done:
            answer = done.value
        assert not answer.success and 'clock_mode follow' in answer.message
        result, = node.set_parameters([Parameter('use_sim_time', value=False)])
        assert not result.successful and 'clock_mode follow' in result.reason
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
