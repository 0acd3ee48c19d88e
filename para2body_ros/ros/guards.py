"""
Guards at the subscription and service boundaries of the nodes (``carp_release``, ``sim_node``).

Every message a node receives comes from another program and is hostile until checked: a NaN
or infinite pose, a point 1e12 m away, a stamp below zero or going back, JSON nested ten
thousand deep, valid JSON that is not an object. A guard checks it before the node uses it:

- validators (:func:`finite`, :func:`point`, :func:`quaternion`, :func:`stamp_ns`,
  :func:`json_object`) return the checked value or raise :class:`InputError` with a phrase that
  names the field, its value and what is accepted;
- :class:`InputGuard` wraps each callback (:meth:`InputGuard.callback`): a :class:`InputError`
  input is counted and warned about (:class:`RateLimitedWarner`: the first at once, then one
  line per topic and reason every :data:`WARN_PERIOD_S` saying how many more), any other
  exception is logged the same way and counted as a failure: no callback ends the node;
- :meth:`InputGuard.status` is the ``<node>: inputs`` status of ``/diagnostics``: the counts
  per topic, and the last reason;
- :func:`guard_clock` puts the same checks in front of rclpy's own ``/clock`` subscription
  (``use_sim_time``): a ``/clock`` below zero is dropped (rclpy would raise), one that goes back
  is passed on and reported to the node, which restarts what it timed;
- :func:`spin` runs an executor until shutdown, and reports (rather than dies of) an exception
  raised by a callback that is not the node's own.

No physics here; ``rclpy`` and ``diagnostic_msgs`` only.
"""

import inspect
import math
import re
import time

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from para2body_ros import user_files
from para2body_ros.errors import Para2BodyError

NS = 1_000_000_000

WARN_PERIOD_S = 5.0
"""Wall time between two warnings of one topic and reason; those in between are counted."""

MAX_JSON_BYTES = 64 * 1024
"""Largest JSON message taken (``events``: a few hundred bytes)."""

MAX_JSON_DEPTH = 8
"""Deepest nesting of a JSON message taken (``events`` is flat, with one mapping inside)."""

HARDWARE_ID = 'para2body_ros'


class InputError(Para2BodyError):
    """An input that a node does not take; ``str()`` says what and why, as a phrase."""


def shown(value):
    """Return a value for a warning: a float as ``repr`` (``nan``, ``1e+300``), short text."""
    return user_files.shown(value)


def finite(value, what, low=-math.inf, high=math.inf, unit=''):
    """
    Return ``value`` as a float if finite and in ``[low, high]``; else raise :class:`InputError`.

    :param what: the field's name, for the reason (``'aircraft/pose position.x'``).
    """
    if isinstance(value, (bool, str, bytes)):
        raise InputError(f'{what} = {shown(value)} is not a number')
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f'{what} = {shown(value)} is not a number') from None
    if not (math.isfinite(number) and low <= number <= high):
        unit_text = f' {unit}' if unit else ''
        raise InputError(f'{what} = {number!r}{unit_text} is out of range: accepted a finite '
                         f'number in [{low:g}, {high:g}]{unit_text}')
    return number


def point(p, what, extent, unit='m', z_range=None):
    """
    Return ``(x, y, z)`` of a ``Point``/``Vector3``, each finite and within ``extent``.

    :param extent: the largest accepted ``|x|``, ``|y|`` (and ``|z|`` unless ``z_range``).
    :param z_range: ``(low, high)`` of ``z``, when it differs.
    """
    low, high = z_range if z_range is not None else (-extent, extent)
    return (finite(p.x, f'{what}.x', -extent, extent, unit),
            finite(p.y, f'{what}.y', -extent, extent, unit),
            finite(p.z, f'{what}.z', low, high, unit))


def quaternion(q, what):
    """Return ``(x, y, z, w)`` of a quaternion: finite, of norm within 1 % of 1 (or all 0)."""
    values = tuple(finite(getattr(q, axis), f'{what}.{axis}', -2.0, 2.0) for axis in 'xyzw')
    norm = math.sqrt(sum(v * v for v in values))
    if norm != 0.0 and abs(norm - 1.0) > 0.01:
        raise InputError(f'{what} has norm {norm:.6g}: accepted a unit quaternion')
    return values


def stamp_ns(stamp, what='header.stamp'):
    """Return a ``builtin_interfaces/Time`` in ns; refuse one below zero or a bad ``nanosec``."""
    if stamp.sec < 0:
        raise InputError(f'{what} = {stamp.sec} s {stamp.nanosec} ns is below zero: accepted a '
                         'time >= 0')
    if stamp.nanosec >= NS:
        raise InputError(f'{what}.nanosec = {stamp.nanosec} is out of range: accepted [0, '
                         '999999999]')
    return stamp.sec * NS + stamp.nanosec


def json_object(text, what, max_bytes=MAX_JSON_BYTES, max_depth=MAX_JSON_DEPTH):
    """
    Return the JSON object (a ``dict``) of a message's text, within size and depth limits.

    Refused: text over ``max_bytes`` (UTF-8), text that is not JSON, nested deeper than
    ``max_depth`` (checked without recursion), and JSON that is not an object.
    """
    if len(text) > max_bytes or len(text.encode('utf-8', 'surrogatepass')) > max_bytes:
        raise InputError(f'{what}: {len(text)} characters: accepted at most {max_bytes} bytes')
    try:
        value = user_files.loads_json(what, text, max_depth=max_depth)
    except user_files.UserFileError as error:
        raise InputError(str(error)) from None
    if not isinstance(value, dict):
        raise InputError(f'{what}: {user_files.kind_of(value)} ({shown(value)}): accepted a JSON '
                         'object')
    return value


def field(fields, key, what, kind, *, required=False, **limits):
    """
    Return ``fields[key]`` checked as ``kind`` (``'number'``, ``'int'``, ``'text'``), or ``None``.

    :param required: refuse a missing (or null) field instead of returning ``None``.
    :param limits: ``low``, ``high`` for a number.
    """
    value = fields.get(key)
    if value is None:
        if required:
            raise InputError(f'{what}: no {key!r}: accepted an object with {key!r}')
        return None
    name = f'{what} {key}'
    if kind == 'number':
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f'{name} = {shown(value)} is {user_files.kind_of(value)}: accepted a '
                             'number')
        return finite(value, name, **limits)
    if kind == 'int':
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f'{name} = {shown(value)} is {user_files.kind_of(value)}: '
                             'accepted an integer')
        low, high = limits.get('low', 0), limits.get('high', 2 ** 63 - 1)
        if not low <= value <= high:
            raise InputError(f'{name} = {shown(value)} is out of range: accepted {low} to {high}')
        return value
    if not isinstance(value, str):
        raise InputError(f'{name} = {shown(value)} is {user_files.kind_of(value)}: accepted text')
    return value


class RateLimitedWarner:
    """
    Warnings that cannot flood a log: one line per key every ``period_s`` of wall time.

    The first warning of a key is logged at once; later ones within the period are counted,
    and the next one logged after it says how many were left out.
    """

    def __init__(self, logger, period_s=WARN_PERIOD_S, clock=time.monotonic):
        self._logger = logger
        self._period_s = period_s
        self._clock = clock
        self._keys = {}  # key -> [time of the last line logged, count left out since]

    def warn(self, key, text, level='warning'):
        """Log ``text`` for ``key`` unless one was logged less than a period ago."""
        now = self._clock()
        entry = self._keys.get(key)
        if entry is not None and now - entry[0] < self._period_s:
            entry[1] += 1
            return False
        left_out = entry[1] if entry is not None else 0
        self._keys[key] = [now, 0]
        if left_out:
            text += (f' ({left_out} more like it in the last '
                     f'{now - entry[0]:.0f} s not shown)')
        getattr(self._logger, level)(text)
        return True


class InputGuard:
    """
    The input boundary of one node: checked callbacks, counts, warnings, a diagnostics status.

    :param node: the node (its logger and fully qualified name).
    """

    def __init__(self, node, warner=None):
        self._node = node
        self._warner = warner or RateLimitedWarner(node.get_logger())
        self.counts = {}  # topic -> {'received': n, 'dropped': n, 'failed': n}
        self.last_reason = ''
        self.clock_jumps = 0

    def _count(self, topic, kind):
        counts = self.counts.setdefault(topic, {'received': 0, 'dropped': 0, 'failed': 0})
        counts[kind] += 1

    @property
    def dropped(self):
        """Return the inputs dropped so far, over every topic."""
        return sum(c['dropped'] for c in self.counts.values())

    @property
    def failed(self):
        """Return the callbacks that raised so far, over every topic."""
        return sum(c['failed'] for c in self.counts.values())

    def drop(self, topic, reason):
        """Count a dropped input of ``topic`` and warn (rate-limited), naming it."""
        self._count(topic, 'dropped')
        self.last_reason = f'{topic}: {reason}'
        # One key per topic and kind of reason: the reason up to its first value.
        kind = re.split(r"[=\d'(]", reason, maxsplit=1)[0][:60]
        self._warner.warn(('dropped', topic, kind), f'{topic}: dropped: {reason}')

    def fail(self, topic, error):
        """Count and log (rate-limited) an exception a callback of ``topic`` raised."""
        self._count(topic, 'failed')
        text = ' '.join(str(error).split())[:200] or type(error).__name__
        self.last_reason = f'{topic}: {type(error).__name__}: {text}'
        self._warner.warn(('failed', topic, type(error).__name__),
                          f'{topic}: the input was not taken: {type(error).__name__}: {text}',
                          level='error')

    def callback(self, topic, handler):
        """
        Return a subscription callback: ``handler`` of the message, under this guard.

        ``handler`` raises :class:`InputError` for an input it does not take; any other exception
        is caught too, counted and logged: the node goes on.
        """
        def guarded(msg):
            self._count(topic, 'received')
            try:
                handler(msg)
            except InputError as reason:
                self.drop(topic, str(reason))
            except Exception as error:  # noqa: BLE001 - no input may end the node
                self.fail(topic, error)
        return guarded

    def service(self, name, handler):
        """
        Return a service callback ``(request, response)`` running ``handler`` guarded.

        A :class:`InputError` request or an exception answers ``success = False`` with the reason
        as ``message`` (for responses that have them: ``std_srvs`` Trigger and SetBool). An
        ``async`` handler gets an ``async`` callback.
        """
        def refuse(response, text):
            if hasattr(response, 'success'):
                response.success = False
            if hasattr(response, 'message'):
                response.message = text
            return response

        def settle(response, error):
            if isinstance(error, InputError):
                self.drop(name, str(error))
                return refuse(response, f'refused: {error}')
            self.fail(name, error)
            return refuse(response, f'failed: {type(error).__name__}: {error}')

        if inspect.iscoroutinefunction(handler):
            async def guarded_async(request, response):
                self._count(name, 'received')
                try:
                    return await handler(request, response)
                except Exception as error:  # noqa: BLE001 - no request may end the node
                    return settle(response, error)
            return guarded_async

        def guarded(request, response):
            self._count(name, 'received')
            try:
                return handler(request, response)
            except Exception as error:  # noqa: BLE001 - no request may end the node
                return settle(response, error)
        return guarded

    def status(self, name=None):
        """Return the ``<node>: inputs`` ``DiagnosticStatus``: counts per topic, last reason."""
        name = name or self._node.get_fully_qualified_name()
        status = DiagnosticStatus(name=f'{name}: inputs', hardware_id=HARDWARE_ID)
        dropped, failed = self.dropped, self.failed
        if failed:
            status.level = DiagnosticStatus.WARN
            status.message = f'{dropped} dropped, {failed} failed: {self.last_reason}'
        elif dropped:
            status.level = DiagnosticStatus.WARN
            status.message = f'{dropped} dropped: {self.last_reason}'
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'every input taken'
        values = [KeyValue(key='dropped', value=str(dropped)),
                  KeyValue(key='failed', value=str(failed)),
                  KeyValue(key='clock_jumps_back', value=str(self.clock_jumps))]
        for topic in sorted(self.counts):
            for kind, count in self.counts[topic].items():
                values.append(KeyValue(key=f'{topic} {kind}', value=str(count)))
        values.append(KeyValue(key='last_reason', value=self.last_reason[:400]))
        status.values = values
        return status


def guard_clock(node, guard, on_jump_back=None, topic='/clock', quiet=False):
    """
    Check every ``/clock`` message rclpy's time source takes for the node (``use_sim_time``).

    A time below zero or with ``nanosec`` out of range is dropped (rclpy would raise in the
    executor); a time before the previous one is passed on (the clock source restarted: ROS
    time follows it) and counted, and ``on_jump_back(previous_ns, now_ns)`` is called after.
    Installed on the node's :class:`rclpy.time_source.TimeSource` (its subscription is made
    again if it exists already). ``quiet``: neither count nor warn (a node whose own ``/clock``
    subscription, guarded, does both for the same messages).
    """
    source = node._time_source  # rclpy's: Node has no public accessor for it
    take = type(source).clock_callback.__get__(source)
    last = [None]

    def checked(msg):
        if not quiet:
            guard._count(topic, 'received')
        try:
            now_ns = stamp_ns(msg.clock, 'clock')
        except InputError as reason:
            if not quiet:
                guard.drop(topic, str(reason))
            return
        previous = last[0]
        last[0] = now_ns
        try:
            take(msg)
            if previous is not None and now_ns < previous and not quiet:
                guard.clock_jumps += 1
                guard._warner.warn(('jump', topic), (
                    f'{topic} went back from {previous / NS:.3f} s to {now_ns / NS:.3f} s: '
                    'the clock source restarted; timing starts again'))
                if on_jump_back is not None:
                    on_jump_back(previous, now_ns)
        except Exception as error:  # noqa: BLE001 - no input may end the node
            guard.fail(topic, error)

    source.clock_callback = checked
    if source.ros_time_is_active:
        source.ros_time_is_active = False  # make the subscription again, with the check
        source.ros_time_is_active = True


def spin(executor, guard, until=lambda: False, timeout_sec=0.1):
    """
    Spin ``executor`` until the context shuts down or ``until()``; survive callback errors.

    An exception that escapes a callback (one not wrapped by the guard: rclpy's own) is logged
    and counted (topic ``'executor'``) and spinning goes on. KeyboardInterrupt and rclpy's
    shutdown end it.
    """
    from rclpy.executors import ExternalShutdownException
    context = executor.context
    while context.ok() and not until():
        try:
            executor.spin_once(timeout_sec=timeout_sec)
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as error:  # noqa: BLE001 - no callback may end the node
            if not context.ok():
                return
            guard.fail('executor', error)
