"""sim_node in the test's own process: nodes on a private context, what they publish, steps."""

import contextlib
import json

from para2body_ros.ros.sim_node import SimNode
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from std_srvs.srv import Trigger

LOCKSTEP = {'start_paused': True, 'auto_release_time': -1.0, 'reefing_cut_delay': -1.0,
            'step_size_s': 0.01, 'steps_per_trigger': 10, 'record': False}
"""Paused, nothing automatic, 0.1 s of sim time per ``step``, no log: the test drives the run."""

STAGED = {'reefing_stage_ratios': [0.0, 0.3], 'reefing_stage_cut_delays': [0.0, 3.0],
          'reefing_stage_fill_times': [2.0, 3.0], 'reefing_stage_growths': [2.0, 2.0]}
"""Case 1 in two stages: stage 1 the reefing line's size, cut at release; stage 2 at 0.3, cut 3 s
later (node parameters)."""


class Seen:
    """
    Everything a node published, as ``(topic, time_ns, payload)``; events decoded.

    Kept as the published bytes (a raw publish hook) and decoded when asked for: a flat-out
    run publishes tens of thousands of messages that most tests never read.
    """

    def __init__(self, node):
        self._node = node
        self._types = {}
        self._raw = []
        self._decoded = {}
        node.add_publish_hook(self._hook, raw=True)

    def _hook(self, topic, data, time_ns):
        if topic not in self._types:  # (a new run may have topics the last had not)
            self._types.update((t, spec[0]) for t, spec in self._node._out.outputs.items())
        self._raw.append((topic, time_ns, data))

    def _payload(self, k):
        if k not in self._decoded:
            topic, _, data = self._raw[k]
            msg = deserialize_message(data, self._types[topic])
            self._decoded[k] = json.loads(msg.data) if topic == 'events' else msg
        return self._decoded[k]

    @property
    def messages(self):
        """Return every ``(topic, time_ns, payload)`` so far, in order."""
        return [(t, ns, self._payload(k)) for k, (t, ns, _) in enumerate(self._raw)]

    def events(self, kind=None):
        """Return the decoded ``events`` of one kind (all of them for ``None``), in order."""
        return [p for p in self.of('events') if kind is None or p['event'] == kind]

    def of(self, topic):
        """Return the messages published on ``topic``, in order."""
        return [self._payload(k) for k, (t, _, _) in enumerate(self._raw) if t == topic]


@contextlib.contextmanager
def node_factory(record_dir, defaults=None):
    """
    Yield ``make(**params) -> (node, Seen)``: SimNodes on one private context, destroyed after.

    Every node gets :data:`LOCKSTEP`, then ``defaults``, then ``params``, and ``record_dir``.
    """
    context = rclpy.Context()
    rclpy.init(context=context)
    made = []

    def make(**params):
        values = {**LOCKSTEP, **(defaults or {}), 'record_dir': str(record_dir), **params}
        node = SimNode(context=context, parameter_overrides=[
            Parameter(name, value=value) for name, value in values.items()])
        made.append(node)
        return node, Seen(node)
    try:
        yield make
    finally:
        for node in made:
            node.destroy_node()
        rclpy.shutdown(context=context)


def run_service(node, coroutine):
    """Run an async service callback to its answer, ticking the stepping timer as rclpy would."""
    while True:
        try:
            coroutine.send(None)
        except StopIteration as done:
            return done.value
        node._stepping.on_timer()


def step(node):
    """Call the node's step service in-process; return ``(success, message)``."""
    response = run_service(node, node._stepping.on_step(None, Trigger.Response()))
    return response.success, response.message


def call(node, service):
    """Call one of the node's Trigger services in-process; return ``(success, message)``."""
    if service == 'step':
        return step(node)
    if service == 'reset':
        response = node._runs.on_reset(None, Trigger.Response())
        return response.success, response.message
    return node._runs.received(service, 'service')
