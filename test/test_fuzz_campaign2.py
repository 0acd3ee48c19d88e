"""
The second, independent fuzz campaign of issue 17 (its own seeds and generators): regressions.

Each test here holds one mechanism that the campaign found missing (see the notes of the
campaign): generated, seeded inputs of one class, each of which must end in the documented
one-line refusal or a result, never in another exception.
"""

import random

from para2body_ros.physics.wind import read_profile_rows, WindFileError
from para2body_ros.studies import dispersions, scans
from para2body_ros.user_files import loads_yaml, UserFileError
import pytest

SEED = 20_917

# Text values that rclpy's params-file reader parses again with PyYAML and does not survive:
# control characters, aliases, tags, YAML syntax, integers beyond int64 in arrays.
_CONTROL = [chr(c) for c in (0, 1, 7, 8, 0x0b, 0x0c, 0x1b, 0x7f, 0x85, 0xfffe)]
_SYNTAX = ['*x', '&a', '!!binary x', '!!int x', '!!float x', '!!timestamp x', 'a: b: c', '? a',
           '%YAML 1.1', '@x', '`x', '- a\n- b: c\n d', '{a: 1', '"', "'"]


def _hostile_text(rng):
    kind = rng.randrange(3)
    if kind == 0:
        return rng.choice(['x', '', '1', 'a b']) + rng.choice(_CONTROL) + rng.choice(['', 'y'])
    if kind == 1:
        return rng.choice(_SYNTAX) + rng.choice(['', ' z', '1'])
    big = str(2 ** rng.randint(64, 200) + rng.randrange(1000))
    return f'[1, {"-" if rng.random() < 0.5 else ""}{big}]'


def _quoted(text):
    escaped = ''.join(c if c.isprintable() and c not in '"\\' else f'\\u{ord(c):04x}'
                      for c in text)
    return f'"{escaped}"'


@pytest.mark.parametrize('index', range(40))
def test_a_params_file_value_rclpy_cannot_parse_again_is_one_line(tmp_path, index):
    rng = random.Random(SEED * 1000 + index)
    name = rng.choice(['wind_profile_file', 'filling_time', 'case', 'turbulence', 'cargo_mass'])
    node = rng.choice(['sim_node', '/**', 'carp_release', '/drop1/sim_node'])
    path = tmp_path / 'params.yaml'
    path.write_text(f'{node}:\n  ros__parameters:\n    {name}: {_quoted(_hostile_text(rng))}\n'
                    '    case: 1\n', encoding='utf-8')
    try:
        scans.load_params(path)
    except scans.ScanError as error:
        assert '\n' not in str(error)
        assert str(path) in str(error)


_TAGS = ['!!int', '!!float', '!!bool', '!!null', '!!timestamp', '!!binary', '!!str', '!!set',
         '!!omap', '!!pairs', '!!seq', '!!map', '!!merge', '!!value', '!!python/none', '!x']
_SCALARS = ['', '""', '"-"', '"+"', '"_"', ':', 'x', '0x', '0b', '1:2:x', '.', '"1e400"', '~',
            '2001-02-30', '"\\t"', '1_0', '[a]', '{a: 1}', '"-0"', '.inf']


def _tagged(rng):
    return f'{rng.choice(_TAGS)} {rng.choice(_SCALARS)}'.rstrip()


@pytest.mark.parametrize('index', range(60))
def test_an_explicit_tag_on_any_scalar_is_a_one_line_refusal_in_every_yaml_reader(
        tmp_path, index):
    rng = random.Random(SEED * 2000 + index)
    value = _tagged(rng)
    try:
        loads_yaml('t.yaml', value)
    except UserFileError as error:
        assert '\n' not in str(error)
    profile = tmp_path / 'w.yaml'
    column = rng.choice(['altitude_m', 'east_mps', 'north_mps'])
    rows = {'altitude_m': '10', 'east_mps': '1', 'north_mps': '2', column: value}
    profile.write_text('- {altitude_m: 0, east_mps: 0, north_mps: 0}\n- {' + ', '.join(
        f'{k}: {v}' for k, v in rows.items()) + '}\n', encoding='utf-8')
    try:
        read_profile_rows(profile)
    except WindFileError as error:
        assert '\n' not in str(error) and str(profile) in str(error)
    spread = tmp_path / 'd.yaml'
    spread.write_text(f'filling_time: {{distribution: normal, sigma: {value}}}\n'
                      f'cargo_mass: {value}\n', encoding='utf-8')
    with pytest.raises(dispersions.DispersionError) as refused:
        dispersions.load(spread)
    assert '\n' not in str(refused.value)
    params = tmp_path / 'p.yaml'
    params.write_text(f'case: 1\nfilling_time: {value}\n', encoding='utf-8')
    try:
        scans.load_params(params)  # ('!!int 1_0' is ten)
    except scans.ScanError as error:
        assert '\n' not in str(error)


@pytest.fixture
def carp_node():
    from para2body_ros.ros.carp_release import CarpRelease
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    context = Context()
    rclpy.init(context=context)
    node = CarpRelease(context=context, parameter_overrides=[
        Parameter('release_altitude_m', value=300.0)])
    yield node, context
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def test_a_pose_predicting_a_far_altitude_neither_freezes_nor_fails_carp_release(carp_node):
    # A pose whose predicted release altitude is in range (0, 100 km] but far above the plan:
    # the replan would run in the callback, 13 s for 45 km (the node deaf, no /diagnostics)
    # and a failed plan (over the step budget) at 99,999 m. Dropped instead, the plan kept.
    import time

    from geometry_msgs.msg import PoseStamped, TwistStamped
    from para2body_ros.recording import qos
    from para2body_ros.ros import conversions
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    carp, context = carp_node
    rng = random.Random(SEED + 3)
    peer = rclpy.create_node('hostile_aircraft', context=context)
    clock = peer.create_publisher(Clock, '/clock', qos.CLOCK.to_rclpy())
    pose_pub = peer.create_publisher(PoseStamped, 'aircraft/pose', 10)
    twist_pub = peer.create_publisher(TwistStamped, 'aircraft/twist', 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(carp)
    executor.add_node(peer)
    for _ in range(500):
        if pose_pub.get_subscription_count() and twist_pub.get_subscription_count():
            break
        executor.spin_once(timeout_sec=0.01)
    x0 = carp.plan.point[0] - 67.0 * 30.0  # 30 s short of the CARP
    hostile = 0
    slowest = 0.0
    for i in range(60):
        ns = 10 ** 9 + i * 50_000_000
        clock.publish(conversions.clock(ns))
        twist = TwistStamped()
        conversions.set_stamp(twist.header, ns)
        twist.twist.linear.x = 67.0
        twist_pub.publish(twist)
        pose = PoseStamped()
        conversions.set_stamp(pose.header, ns)
        pose.pose.orientation.w = 1.0
        pose.pose.position.x = x0 + 67.0 * i * 0.05
        z = 300.0
        if i >= 10 and i % 3 == 0:
            z = rng.choice([rng.uniform(5000.0, 100000.0), 99999.0, 100000.0, 45000.0])
            hostile += 1
        pose.pose.position.z = z
        pose_pub.publish(pose)
        for _ in range(4):
            start = time.monotonic()
            executor.spin_once(timeout_sec=0.02)
            slowest = max(slowest, time.monotonic() - start)
        assert carp.state in ('planned', 'armed'), carp.state
    assert carp.plan is not None and carp.plan.drop.altitude == pytest.approx(300.0)
    counts = carp.guard.counts['aircraft/pose']
    assert counts['dropped'] >= hostile and counts['failed'] == 0, counts
    assert 'needs a planning drop of' in carp.guard.last_reason
    assert 'accepted a replan of at most 200000 steps' in carp.guard.last_reason
    assert slowest < 5.0, slowest  # (a replan for 45 km takes 13 s on a loaded core)
    peer.destroy_node()
