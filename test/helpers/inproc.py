"""sim_node in the test's own process: nodes on a private context, what they publish, steps."""

import contextlib
import json

from para2body_ros.ros.sim_node import SimNode
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from std_srvs.srv import Trigger

LOCKSTEP = {'start_paused': True, 'auto_release_time': -1.0, 'reefing_cut_delay': -1.0,
            'step_size_s': 0.01, 'steps_per_trigger': 10, 'record': False}
"""Paused, nothing automatic, 0.1 s of sim time per ``step``, no log: the test drives the run."""


class Seen:
    """Everything a node published, as ``(topic, time_ns, payload)``; events decoded."""

    def __init__(self, node):
        self.messages = []
        node.add_publish_hook(self._hook)

    def _hook(self, topic, msg, time_ns):
        if topic == 'events':
            payload = json.loads(msg.data)
        else:
            payload = deserialize_message(serialize_message(msg), type(msg))  # a copy
        self.messages.append((topic, time_ns, payload))

    def events(self, kind=None):
        """Return the decoded ``events`` of one kind (all of them for ``None``), in order."""
        return [p for t, _, p in self.messages
                if t == 'events' and (kind is None or p['event'] == kind)]

    def of(self, topic):
        """Return the messages published on ``topic``, in order."""
        return [p for t, _, p in self.messages if t == topic]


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
