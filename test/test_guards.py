"""
The guards of the nodes' inputs (``ros/guards.py``), in-process, on generated values.

Validators take every finite value in range and refuse every other (NaN, infinities, out of
range, wrong type) with a phrase naming the field; JSON messages are refused when too long, too
deep (checked without recursion), not JSON or not an object; a guarded callback never raises;
warnings are rate-limited per topic and kind; the diagnostics status counts what was dropped.
"""

import json
import math
import random

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Quaternion
from para2body_ros.ros import guards
import pytest
import rclpy
from std_srvs.srv import Trigger

SEED = 17_2026


class Lines:
    """A logger that keeps its lines (the warner's output, to count)."""

    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(('warning', text))

    def error(self, text):
        self.lines.append(('error', text))


@pytest.fixture
def node():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('guarded', context=context)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=context)


def test_finite_takes_every_value_in_range_and_refuses_the_rest():
    rng = random.Random(SEED)
    for _ in range(2000):
        low = rng.uniform(-1e6, 1e6)
        high = low + 10 ** rng.uniform(-3, 7)
        value = rng.choice([rng.uniform(low, high), low, high, rng.uniform(-1e9, 1e9),
                            math.nan, math.inf, -math.inf, 1e300, -1e300, 10 ** 400, True,
                            '1.5', None, [1.0]])
        accepted = (not isinstance(value, (str, bool, type(None), list))
                    and not (isinstance(value, int) and value > 1e308)
                    and math.isfinite(float(value)) and low <= float(value) <= high)
        if accepted:
            assert guards.finite(value, 'x', low, high) == float(value)
        else:
            with pytest.raises(guards.InputError) as raised:
                guards.finite(value, 'pose.x', low, high, 'm')
            assert str(raised.value).startswith('pose.x = '), raised.value
            assert '\n' not in str(raised.value)


def test_points_quaternions_and_stamps():
    rng = random.Random(SEED)
    for _ in range(500):
        values = [rng.choice([rng.uniform(-1e3, 1e3), math.nan, math.inf, 1e12])
                  for _ in range(3)]
        point = Point(x=values[0], y=values[1], z=values[2])
        if all(math.isfinite(v) and abs(v) <= 1e6 for v in values):
            assert guards.point(point, 'p', 1e6) == tuple(values)
        else:
            with pytest.raises(guards.InputError):
                guards.point(point, 'p', 1e6)
    assert guards.quaternion(Quaternion(w=1.0), 'q') == (0.0, 0.0, 0.0, 1.0)
    for bad in (Quaternion(x=math.nan), Quaternion(w=1.5), Quaternion(x=0.7, w=0.8)):
        with pytest.raises(guards.InputError, match='q'):
            guards.quaternion(bad, 'q')
    assert guards.stamp_ns(Time(sec=3, nanosec=5)) == 3_000_000_005
    for sec, nanosec in ((-1, 0), (0, 1_000_000_000), (-2 ** 31, 4_294_967_295)):
        with pytest.raises(guards.InputError, match='header.stamp'):
            guards.stamp_ns(Time(sec=sec, nanosec=nanosec))


def test_json_messages_are_refused_too_long_too_deep_or_not_objects():
    rng = random.Random(SEED)
    for _ in range(300):
        depth = rng.choice([1, 2, 8, 9, 100, 10_000, 200_000])
        opening, closing = rng.choice([('[', ']'), ('{"a": ', '}')])
        text = '{"event": ' + opening * (depth - 1) + '1' + closing * (depth - 1) + '}'
        if depth <= guards.MAX_JSON_DEPTH and len(text) <= guards.MAX_JSON_BYTES:
            assert guards.json_object(text, 'data')['event'] is not None
        else:
            with pytest.raises(guards.InputError):
                guards.json_object(text, 'data')
    for text in ('[]', '3', '"x"', 'null', 'NaN', '', '{', 'x' * 70_000,
                 json.dumps({'a': 'x' * 70_000})):
        with pytest.raises(guards.InputError) as raised:
            guards.json_object(text, 'data')
        assert len(str(raised.value)) < 300 and '\n' not in str(raised.value)
    fields = guards.json_object('{"event": "run", "run": 3, "t": 1.5}', 'data')
    assert guards.field(fields, 'run', 'data', 'int') == 3
    assert guards.field(fields, 'missing', 'data', 'number') is None
    for key, kind, bad in (('run', 'int', '3'), ('run', 'int', True), ('t', 'number', '1'),
                           ('t', 'number', [1]), ('event', 'text', 5)):
        with pytest.raises(guards.InputError, match=key):
            guards.field({key: bad}, key, 'data', kind)
    with pytest.raises(guards.InputError, match='out of range'):
        guards.field({'t': -1.0}, 't', 'data', 'number', low=0.0)


def test_warnings_are_rate_limited_per_topic_and_kind():
    now = [0.0]
    lines = Lines()
    warner = guards.RateLimitedWarner(lines, period_s=5.0, clock=lambda: now[0])
    for i in range(101):
        now[0] = i / 10  # 10 s of warnings, ten a second
        warner.warn('a', f'a {i}')
        warner.warn('b', f'b {i}')
    texts = [text for _, text in lines.lines]
    assert texts[:2] == ['a 0', 'b 0']
    assert len(texts) == 6, texts  # at 0, 5 and 10 s... of each key
    assert texts[2].startswith('a 50 (49 more like it in the last 5 s not shown)'), texts


def test_a_guarded_callback_never_raises_and_counts(node):
    guard = guards.InputGuard(node, guards.RateLimitedWarner(Lines()))
    rng = random.Random(SEED)
    taken = []

    def handler(value):
        if value == 'drop':
            raise guards.InputError('value = drop is out of range')
        if value == 'fail':
            raise ZeroDivisionError('boom')
        if value == 'deep':
            raise RecursionError('maximum recursion depth exceeded')
        taken.append(value)
    callback = guard.callback('topic', handler)
    sent = [rng.choice(['ok', 'drop', 'fail', 'deep']) for _ in range(400)]
    for value in sent:
        callback(value)
    counts = guard.counts['topic']
    assert counts == {'received': 400, 'dropped': sent.count('drop'),
                      'failed': sent.count('fail') + sent.count('deep')}
    assert len(taken) == sent.count('ok')
    status = guard.status()
    values = {kv.key: kv.value for kv in status.values}
    assert status.name == '/guarded: inputs' and status.level == status.WARN
    assert values['topic dropped'] == str(sent.count('drop'))
    assert values['dropped'] == str(sent.count('drop'))


def test_a_guarded_service_answers_a_refusal(node):
    guard = guards.InputGuard(node, guards.RateLimitedWarner(Lines()))

    def handler(request, response):
        raise guards.InputError('data = 7 is out of range')
    answer = guard.service('svc', handler)(Trigger.Request(), Trigger.Response())
    assert not answer.success and 'data = 7 is out of range' in answer.message

    async def failing(request, response):
        raise KeyError('x')
    coroutine = guard.service('svc', failing)(Trigger.Request(), Trigger.Response())
    with pytest.raises(StopIteration) as done:
        coroutine.send(None)
    assert not done.value.value.success and 'KeyError' in done.value.value.message
    assert guard.counts['svc'] == {'received': 2, 'dropped': 1, 'failed': 1}
