"""
Generated hostile messages for the nodes' subscriptions, and reading their ``/diagnostics``.

Each generator takes a seeded :class:`random.Random` and returns a message that a guard must
drop: non-finite or huge numbers, stamps below zero or with ``nanosec`` out of range, JSON that
is not an object, nested too deep, too long, or an object with fields of the wrong type. The
tests publish them over real DDS and then read the node's ``<node>: inputs`` status.
"""

import json
import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

NS = 1_000_000_000

BAD_NUMBERS = [math.nan, -math.nan, math.inf, -math.inf, 1e300, -1e300, 1e12, -1e12,
               1.7976931348623157e308, 1e20]
"""Values no pose, velocity or point takes."""

BAD_STAMPS = [(-1, 0), (-2 ** 31, 0), (-1, 999_999_999), (0, 1_000_000_000),
              (5, 4_294_967_295), (-7, 4_294_967_295)]
"""(sec, nanosec) of a time below zero or with nanosec out of range."""


def bad_number(rng):
    """Return a hostile float."""
    return rng.choice(BAD_NUMBERS) * (rng.choice([1.0, -1.0]) if rng.random() < 0.3 else 1.0)


def stamp(t_ns):
    """Return a ``builtin_interfaces/Time`` of ``t_ns``."""
    return Time(sec=t_ns // NS, nanosec=t_ns % NS)


def stamp_ns_of(msg):
    """Return a stamped message's header stamp in ns."""
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def bad_stamp(rng):
    """Return a ``Time`` below zero or with ``nanosec`` out of range."""
    sec, nanosec = rng.choice(BAD_STAMPS)
    return Time(sec=sec, nanosec=nanosec)


def _fill_vector(rng, vector, good):
    """Set x, y, z of ``vector`` to ``good``, one to three of them hostile."""
    values = list(good)
    for i in rng.sample(range(3), rng.randint(1, 3)):
        values[i] = bad_number(rng)
    vector.x, vector.y, vector.z = (float(v) for v in values)


def bad_pose(rng, t_ns, good_position):
    """Return a ``PoseStamped`` with a hostile position, orientation or stamp."""
    msg = PoseStamped()
    msg.header.frame_id = 'map'
    msg.header.stamp = stamp(t_ns)
    p = msg.pose.position
    p.x, p.y, p.z = good_position
    msg.pose.orientation.w = 1.0
    roll = rng.random()
    if roll < 0.45:
        _fill_vector(rng, p, good_position)
    elif roll < 0.6:
        q = msg.pose.orientation
        q.x, q.y, q.z, q.w = rng.choice([(math.nan, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, math.inf),
                                         (3.0, 0.0, 0.0, 0.0), (0.5, 0.5, 0.5, 0.9),
                                         (1e300, 0.0, 0.0, 1.0)])
    elif roll < 0.8:
        msg.header.stamp = bad_stamp(rng)
    else:
        p.z = rng.choice([-1.0, 0.0, 1.5e5, 9e6, -9e6])  # no release altitude in (0, 1e5] m
    return msg


def bad_twist(rng, t_ns, good_velocity):
    """Return a ``TwistStamped`` with a hostile linear velocity or stamp."""
    msg = TwistStamped()
    msg.header.frame_id = 'map'
    msg.header.stamp = stamp(t_ns)
    v = msg.twist.linear
    v.x, v.y, v.z = good_velocity
    if rng.random() < 0.8:
        _fill_vector(rng, v, good_velocity)
        if rng.random() < 0.3:
            setattr(v, rng.choice('xyz'), rng.choice([1001.0, -5000.0, 3e8]))
    else:
        msg.header.stamp = bad_stamp(rng)
    return msg


def bad_point(rng, t_ns, good_point):
    """Return a ``PointStamped`` with a hostile point or stamp."""
    msg = PointStamped()
    msg.header.frame_id = 'map'
    msg.header.stamp = stamp(t_ns)
    if rng.random() < 0.8:
        _fill_vector(rng, msg.point, good_point)
    else:
        msg.point.x, msg.point.y, msg.point.z = good_point
        msg.header.stamp = bad_stamp(rng)
    return msg


def bad_clock(rng):
    """Return a ``Clock`` below zero or with ``nanosec`` out of range."""
    return Clock(clock=bad_stamp(rng))


def _deep_json(rng, depth):
    opening, closing = rng.choice([('[', ']'), ('{"a": ', '}')])
    return opening * depth + '1' + closing * depth


def bad_event(rng):
    """
    Return a ``String`` that no events consumer takes.

    Not JSON, not an object, too deep or too long, or an object whose fields have the wrong
    types.
    """
    roll = rng.random()
    if roll < 0.15:
        text = rng.choice(['', 'not json', '{', '{"event": ', '\u0000', '[1, 2', 'NaN x'])
    elif roll < 0.35:
        text = rng.choice(['[]', '[{"event": "run", "run": 2}]', '3', '-1e400', '"run"',
                           'null', 'true', 'NaN', 'Infinity', '"' + 'x' * 1000 + '"'])
    elif roll < 0.5:
        text = _deep_json(rng, rng.choice([9, 50, 1000, 5000, 100_000]))
    elif roll < 0.6:
        filler = 'x' * rng.choice([70_000, 300_000])
        text = json.dumps({'event': 'run', 'run': 5, 'note': filler})
    else:
        kind = rng.choice(['run', 'release', 'ground'])
        fields = {'event': kind, 'run': 1, 't': 10.0}
        if kind == 'ground':
            fields.update(landing_x_m=1.0, landing_y_m=2.0)
        if kind == 'release':
            fields['source'] = 'topic'
        keys = ['event', 'run', 't']
        keys += {'ground': ['landing_x_m', 'landing_y_m'], 'release': ['source']}.get(kind, [])
        key = rng.choice(keys)
        bad = {'event': [1, {}, 3, True, 2.5],
               'run': ['1', 1.5, True, -1, [1], {'a': 1}, 2 ** 70],
               't': ['10', -1.0, True, [], {}, 1e300, 'NaN'],
               'landing_x_m': ['1', True, [], 1e300, -1e300, {}],
               'landing_y_m': ['2', False, [], 1e300],
               'source': [1, [], {}, True]}[key]
        fields[key] = rng.choice(bad)
        text = json.dumps(fields)
        if key == 't' and fields[key] == 'NaN':
            text = text.replace('"NaN"', 'NaN')
    return String(data=text)


def inputs_status(array, node_name):
    """Return ``{key: value}`` of the ``<node_name>: inputs`` status in a DiagnosticArray."""
    for status in array.status:
        if status.name == f'{node_name}: inputs':
            values = {kv.key: kv.value for kv in status.values}
            values['_level'] = status.level
            values['_message'] = status.message
            return values
    return None


def count(values, topic, kind):
    """Return the count of ``kind`` ('received', 'dropped', 'failed') of ``topic``."""
    return int(values.get(f'{topic} {kind}', 0))
