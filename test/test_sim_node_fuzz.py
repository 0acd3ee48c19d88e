"""
Fuzzed parameter sets against an in-process ``sim_node``: it never raises and keeps running.

A seeded generator makes sets of every parameter with values of every type, NaN, inf, huge,
tiny (subnormal), negative, boundary and in-range; between sets the node steps (its timer, or
the step service while paused). Every refusal names the parameter, the value and what is
accepted; every accepted value is one the node can run.
"""

import math
import random
import time

from para2body_ros.ros import parameters
from para2body_ros.ros.sim_node import SimNode
import pytest
import rclpy
from rclpy.parameter import Parameter
from std_srvs.srv import SetBool, Trigger

SEED = 20261214
SETS = 400
NAMES = sorted(parameters.SPECS) + ['use_sim_time', 'start_type_description_service']
SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-310, -1e-310, 5e-324, 0.0, -0.0,
           -1.0, 1e-13, 1e-7, 10 ** 18, -(10 ** 18), 0, 1, -1, True, False, '', 'nan', '1e7',
           'paper', 'follow', 'heavy', [1.0, 2.0]]


def random_value(rng, name):
    spec = parameters.SPECS.get(name)
    roll = rng.random()
    if roll < 0.35 or spec is None:
        return rng.choice(SPECIAL)
    if spec.choices:
        return rng.choice(spec.choices + ('bogus',))
    if spec.low is None:
        return rng.choice([True, False, 'x', 1])
    low, high = spec.low, spec.high
    if roll < 0.55:
        value = rng.choice([low, high, math.nextafter(low, math.inf),
                            math.nextafter(high, -math.inf), math.nextafter(low, -math.inf)])
    elif math.isinf(high) or math.isinf(low):
        value = rng.choice([1.0, 10.0, 1e3, 1e6]) * rng.random()
    else:
        value = rng.uniform(low, high)
    if isinstance(spec.default, int) and not isinstance(spec.default, bool):
        return int(value) if math.isfinite(value) else value
    return value


def shown(value):
    return repr(float(value) if isinstance(value, int) and not isinstance(value, bool)
                else value)


def drive(node):
    """Step the node a little the way its executor would; return the sim time after."""
    if node.paused:
        # A step call of up to 1e6 steps runs in slices; leave it running after 10 of them
        # (further calls are then refused, and the next drives go on with its slices).
        coroutine = node._stepping.on_step(None, Trigger.Response())
        for _ in range(10):
            try:
                coroutine.send(None)
            except StopIteration:
                break
            node._stepping.on_timer()
    else:
        deadline = time.monotonic() + 0.003
        while time.monotonic() < deadline:
            node._stepping.on_timer()
    return node.now_ns


@pytest.fixture
def context():
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.shutdown(context=context)


def test_fuzzed_parameter_sets_never_break_the_node(context):
    rng = random.Random(SEED)
    node = SimNode(context=context, parameter_overrides=[
        Parameter('record', value=False), Parameter('real_time_factor', value=0.0),
        Parameter('release_altitude_m', value=80.0)])
    refused = accepted = 0
    try:
        now = node.now_ns
        for index in range(SETS):
            names = rng.sample(NAMES, rng.choice([1, 1, 1, 2, 3]))
            values = {name: random_value(rng, name) for name in names}
            what = f'set {index}: {values!r}'
            params = [Parameter(name, value=value) for name, value in values.items()]
            if len(params) == 1 or rng.random() < 0.5:
                results = node.set_parameters(params)
            else:
                results = [node.set_parameters_atomically(params)]
            for result in results:
                if result.successful:
                    accepted += 1
                    continue
                refused += 1
                reason = result.reason
                assert any(name in reason for name in names), (what, reason)
                assert any(shown(value) in reason or repr(value) in reason
                           for value in values.values()), (what, reason)
                assert ('accepted' in reason or 'read-only' in reason
                        or 'clock_mode' in reason), (what, reason)
            if node.simulator.phase.value == 'landed' or rng.random() < 0.05:
                node._runs.on_reset(None, Trigger.Response())
            if rng.random() < 0.1:
                node._stepping.on_pause(SetBool.Request(data=not node.paused), SetBool.Response())
            after = drive(node)
            assert after >= now, what  # sim time never goes back
            now = after
    finally:
        node.destroy_node()
    assert refused > 100 and accepted > 50, (refused, accepted)


@pytest.mark.parametrize('overrides', [
    {'real_time_factor': 1e-13}, {'real_time_factor': 5e-324},
    {'publish_rate_hz': 1e-310}, {'clock_rate_hz': 1e-310},
    {'step_size_s': 1e-6, 'publish_rate_hz': 1e6, 'clock_rate_hz': 1e6},
    {'step_size_s': 1.0, 'real_time_factor': 1000.0},
])
def test_start_up_values_inside_the_ranges_run(context, overrides):
    node = SimNode(context=context, parameter_overrides=[
        Parameter('record', value=False),
        *[Parameter(k, value=v) for k, v in overrides.items()]])
    try:
        for _ in range(3):
            drive(node)
        assert keeps_running(node)
    finally:
        node.destroy_node()


def keeps_running(node):
    """Return whether sim time advances flat out (after a reset, if the run failed)."""
    node.set_parameters([Parameter('real_time_factor', value=0.0)])
    before = node.now_ns
    if drive(node) > before:
        return True
    node._runs.on_reset(None, Trigger.Response())  # e.g. a 1 s step diverged: the node says so
    before = node.now_ns
    return drive(node) > before


@pytest.mark.parametrize('name, value', [
    ('step_size_s', 1e-310), ('publish_rate_hz', 1e-310), ('clock_rate_hz', 1e-310),
    ('real_time_factor', 1e-13), ('real_time_factor', 5e-324), ('step_size_s', 1e-7),
])
def test_run_time_examples(context, name, value):
    """The sets that crashed the node: now run, or refused with value and range."""
    node = SimNode(context=context, parameter_overrides=[Parameter('record', value=False)])
    try:
        result, = node.set_parameters([Parameter(name, value=value)])
        if not result.successful:
            assert f'{name} = {value!r}' in result.reason and 'accepted' in result.reason
        drive(node)
        assert keeps_running(node)
    finally:
        node.destroy_node()
