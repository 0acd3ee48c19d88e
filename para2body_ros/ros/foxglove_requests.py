"""
The requests of Foxglove clients to ``sim_node``: service calls and parameters.

Both are answered in the node's executor thread (:class:`ExecutorCalls`) by the node's own
service callbacks and parameter gate, so a call from Foxglove is applied, recorded and refused
exactly as the same ROS call. Unless ``foxglove_allow_commands`` is true, every service call
and parameter change is refused. :class:`~.foxglove_server.FoxgloveServer` hands each request
of the bridge process to :meth:`Requests.answer`, in a thread of its own. doc/foxglove.md.
"""

import collections
import inspect
import re
import threading

from para2body_ros.errors import Para2BodyError
from para2body_ros.recording import schemas
from para2body_ros.recording.errors import RecordingError
from para2body_ros.ros import foxglove_wire as wire
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter as RosParameter
from rclpy.serialization import deserialize_message, serialize_message


class CommandRefusedError(Para2BodyError):
    """A Foxglove service call or parameter change while ``foxglove_allow_commands`` is false."""


def srv_texts(name):
    """Return the ``(request, response)`` texts of service ``pkg/srv/Type`` from its ``.srv``."""
    for share in schemas.share_directories():
        path = share / f'{name}.srv'
        if path.is_file():
            # The request, a line '---', the response (either may be empty).
            request, response = _SRV_SEPARATOR.split(path.read_text(encoding='utf-8'), 1)
            return request, response
    raise RecordingError(f'no installed definition of {name}')


_SRV_SEPARATOR = re.compile(r'^---[ \t]*\n?', re.MULTILINE)


def decode_request(srv_type, payload):
    """
    Return the ROS request of a Foxglove service call's CDR payload.

    A request type without fields (``Trigger``) takes any payload, even an empty one.

    :raises RuntimeError: (rclpy's) for a payload that does not decode.
    """
    request_type = srv_type.Request
    if not request_type.get_fields_and_field_types():
        return request_type()
    return deserialize_message(bytes(payload), request_type)


class ExecutorCalls:
    """Functions handed from the server's threads to the node's executor thread."""

    def __init__(self, node):
        self._pending = collections.deque()
        self._closed = False
        self._guard = node.create_guard_condition(self._run)

    def call(self, function, timeout=wire.CALL_TIMEOUT_S):
        """
        Run ``function(finish)`` in the executor thread; return what it passes to ``finish``.

        :raises TimeoutError: if the node did not answer within ``timeout`` s.
        """
        done = threading.Event()
        box = {}

        def finish(value=None, error=None):
            box['value'], box['error'] = value, error
            done.set()

        if self._closed:
            raise RuntimeError('sim_node is shutting down')
        self._pending.append((function, finish))
        self._guard.trigger()
        if not done.wait(timeout):
            raise TimeoutError(f'sim_node did not answer within {timeout:g} s')
        if box['error'] is not None:
            raise box['error']
        return box['value']

    def _run(self):
        while self._pending:
            function, finish = self._pending.popleft()
            try:
                function(finish)
            except Exception as exc:  # noqa: BLE001 - handed back to the caller's thread
                finish(error=exc)

    def close(self):
        """Fail every pending call (the node is going away)."""
        self._closed = True
        while self._pending:
            _, finish = self._pending.popleft()
            finish(error=RuntimeError('sim_node is shutting down'))


class Requests:
    """
    The answers to one node's Foxglove clients.

    :param node: the node (its parameters, executor and logger).
    :param services: ``{name: (service type, callback)}``: the callbacks of the node's ROS
        services, called as rclpy calls them (``callback(request, response)``, possibly a
        coroutine).
    :param allow_commands: whether service calls and parameter changes are accepted.
    :param control: ``control(*item)`` sends an item to the bridge (a reply, a status, new
        parameter values) with the next message (any thread).
    :param calls: the node's :class:`ExecutorCalls`.
    """

    def __init__(self, node, services, allow_commands, control, calls):
        self._node = node
        self._logger = node.get_logger()
        self._node_name = node.get_fully_qualified_name()
        self._services = dict(services)
        self._allow_commands = allow_commands
        self._control = control
        self._calls = calls

    def answer(self, kind, request_id, *values):
        """Answer one client request (a thread of its own: the executor may take a while)."""
        try:
            if kind == 'call':
                value = self._call_service(*values)
            elif kind == 'get':
                value = self.get_parameters(*values)
            else:
                value = self.set_parameters(*values)
        except Exception as exc:  # noqa: BLE001 - the client gets the reason
            self._control('reply', request_id, None, str(exc) or type(exc).__name__)
        else:
            self._control('reply', request_id, value, None)

    def _refusal(self, what):
        """Log and return the refusal of ``what`` while Foxglove commands are off."""
        text = (f'{what} refused: Foxglove commands are off (start sim_node with '
                '-p foxglove_allow_commands:=true to allow them)')
        self._logger.warning(text)
        return text

    def _call_service(self, name, payload):
        """Apply a Foxglove call of service ``name``; return the response's CDR."""
        if not self._allow_commands:
            raise CommandRefusedError(self._refusal(f'{name} from Foxglove'))
        srv_type, callback = self._services[name]
        request = decode_request(srv_type, payload)

        def apply(finish):
            result = callback(request, srv_type.Response())
            if inspect.iscoroutine(result):
                task = self._node.executor.create_task(result)
                task.add_done_callback(lambda done: finish(
                    done.result() if done.exception() is None else None, done.exception()))
            else:
                finish(result)

        return serialize_message(self._calls.call(apply))

    def _parameter_values(self, names):
        """Return ``[(name, value)]`` of ``names`` (all: empty) for Foxglove; executor thread."""
        prefix = self._node_name + '.'
        values = {name: parameter.value for name, parameter in
                  self._node.get_parameters_by_prefix('').items()}
        wanted = [n.removeprefix(prefix) for n in names] if names else sorted(values)
        return [(prefix + name, values[name]) for name in wanted if values.get(name) is not None]

    def get_parameters(self, names):
        """Return the node's parameters as ``[(name, value)]``, named ``/node.name``."""
        return self._calls.call(lambda finish: finish(self._parameter_values(names)))

    def set_parameters(self, changes):
        """Set ``[(name, value)]`` as a ROS client would; return their values afterwards."""
        names = [name for name, _ in changes]
        if not self._allow_commands:
            self._status(self._refusal('setting ' + ', '.join(names) + ' from Foxglove'))
            return self.get_parameters(names)
        prefix = self._node_name + '.'

        def apply(finish):
            for name, value in changes:
                change = RosParameter(name.removeprefix(prefix), value=value)
                try:
                    result = self._node.set_parameters([change])[0]
                except (ParameterException, ValueError, TypeError) as exc:
                    self._status(f'{change.name} refused: {exc}')
                    continue
                if not result.successful:
                    self._status(f'{change.name} refused: {result.reason}')
            finish(self._parameter_values(names))

        return self._calls.call(apply)

    def parameters_set(self, parameters):
        """Push the new values of parameters set (by anyone) to the subscribed clients."""
        prefix = self._node_name + '.'
        self._control('parameters', [(prefix + p.name, p.value) for p in parameters
                                     if p.value is not None])

    def _status(self, text):
        self._control('status', text)
