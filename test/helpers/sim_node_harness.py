"""
Test harness of ``sim_node``: the node in a subprocess, and a peer node talking to it over DDS.

:class:`SimNodeProcess` starts ``python -m para2body_ros.ros.sim_node`` with a params file and
captures its log; :class:`Peer` is the test's own node (``use_sim_time``, its own
``Context``) with subscriptions to every output, the command publishers and clients for every
service. Everything is bounded by timeouts, and both clean up in ``close()``;
:func:`node_and_peer` starts both and always closes both. The caller's
environment must already keep DDS on loopback with a per-test ``ROS_DOMAIN_ID`` (the autouse
fixture of ``conftest.py``).
"""

import array
import contextlib
import copy
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from geometry_msgs.msg import PointStamped
from helpers.env import make_ros_env
from para2body_ros.recording.qos import LATCHED_STATE
from para2body_ros.ros.sim_node import COMMAND_QOS, OUTPUTS
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import Empty
from std_srvs.srv import SetBool, Trigger
import yaml

NS = 1_000_000_000

TOPICS = OUTPUTS
"""Every output of the node: ``{name: (message type, QoS)}`` (the node's own table)."""

START_TIMEOUT_S = 60.0
READER_DEPTH = 1000


def stamp_ns(msg):
    """Return the header stamp of a message in ns."""
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def parameter_msg(name, value):
    """
    Return the message of a parameter as ``ros2 param load`` sends it (a list for an array).

    A double array read back (``get_parameters``) is an ``array.array``, whose empty form
    rclpy cannot type; a dump's YAML holds a plain list.
    """
    if isinstance(value, array.array):
        value = list(value)
    return Parameter(name, value=value).to_parameter_msg()


class SimNodeProcess:
    """
    ``sim_node`` in a subprocess, with ``params`` in a params file (after ``params_files``).

    :param tmp_path: the test's temporary directory (params file and log go there).
    :param params: ``{name: value}`` for ``/**: ros__parameters``.
    :param params_files: further params files given before the test's own.
    :param ros_args: further ROS arguments (``['-r', '__ns:=/drop1']``).
    """

    def __init__(self, tmp_path, params, params_files=(), ros_args=()):
        self.tmp_path = Path(tmp_path)
        self.tmp_path.mkdir(parents=True, exist_ok=True)
        index = len(list(self.tmp_path.glob('sim_node_*.log')))
        self.params_path = self.tmp_path / f'sim_node_{index}.yaml'
        self.log_path = self.tmp_path / f'sim_node_{index}.log'
        self.params_path.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
        args = []
        for path in list(params_files) + [self.params_path]:
            args += ['--params-file', str(path)]
        self.command = [sys.executable, '-m', 'para2body_ros.ros.sim_node', '--ros-args'] + args
        self.command += list(ros_args)
        self._log = open(self.log_path, 'w')
        env = make_ros_env(PYTHONUNBUFFERED='1', RCUTILS_LOGGING_BUFFERED_STREAM='0')
        self.process = subprocess.Popen(self.command, stdout=self._log, stderr=subprocess.STDOUT,
                                        env=env, cwd=str(self.tmp_path))

    def log(self):
        """Return what the node logged so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def wait_for_log(self, text, timeout):
        """Wait until ``text`` appears in the log; return the log."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            log = self.log()
            if text in log:
                return log
            if self.process.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'{text!r} not logged within {timeout} s; log:\n{self.log()}')

    def close(self):
        """Stop the node (SIGINT, then SIGKILL) and return its exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=10)
        self._log.close()
        return self.process.returncode


class Peer:
    """
    The test's node: subscribes to every output, publishes commands, calls every service.

    :param node_name: name of the node under test (for its parameter services).
    :param use_sim_time: follow ``/clock`` (HIL peers do).
    """

    def __init__(self, node_name='sim_node', use_sim_time=True):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(
            'hil_peer', context=self.context,
            parameter_overrides=[Parameter('use_sim_time', value=use_sim_time)])
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received = {topic: [] for topic in TOPICS}
        for topic, (msg_type, qos) in TOPICS.items():
            if topic != '/clock':
                # A deep reader history, so that a slow test never loses a message.
                qos = copy.copy(qos)
                qos.depth = READER_DEPTH
            self.node.create_subscription(
                msg_type, topic, lambda msg, topic=topic: self.received[topic].append(msg), qos)
        self.commands = {kind: self.node.create_publisher(Empty, kind, COMMAND_QOS)
                         for kind in ('release', 'reefing_cut')}
        self.clients = {name: self.node.create_client(Trigger, name)
                        for name in ('release', 'reefing_cut', 'reset', 'step')}
        self.clients['pause'] = self.node.create_client(SetBool, 'pause')
        self.clients['set_parameters'] = self.node.create_client(
            SetParameters, f'{node_name}/set_parameters')
        self.clients['set_parameters_atomically'] = self.node.create_client(
            SetParametersAtomically, f'{node_name}/set_parameters_atomically')
        self.clients['get_parameters'] = self.node.create_client(
            GetParameters, f'{node_name}/get_parameters')

    def now_ns(self):
        """Return the peer's ROS time (sim time from ``/clock``) in ns."""
        return self.node.get_clock().now().nanoseconds

    def spin_until(self, predicate, timeout, what='condition'):
        """Spin until ``predicate()`` holds; fail after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f'{what} not met within {timeout} s')
            self.executor.spin_once(timeout_sec=0.005)

    def spin_for(self, duration):
        """Spin for ``duration`` s of wall time."""
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)

    def wait_for_node(self, process, timeout=START_TIMEOUT_S):
        """Wait until the node's services are up and its latched phase has arrived."""
        deadline = time.monotonic() + timeout
        for name, client in self.clients.items():
            while not client.wait_for_service(timeout_sec=0.2):
                if process.process.poll() is not None or time.monotonic() > deadline:
                    raise AssertionError(f'service {name} not up; log:\n{process.log()}')
        self.spin_until(lambda: self.received['phase'], max(1.0, deadline - time.monotonic()),
                        'latched phase')

    def call(self, name, request=None, timeout=10.0):
        """Call a service and return the response."""
        client = self.clients[name]
        if request is None:
            request = client.srv_type.Request()
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), f'service {name} did not answer within {timeout} s'
        return future.result()

    def pause(self, paused):
        """Call the pause service."""
        return self.call('pause', SetBool.Request(data=paused))

    def set_parameters(self, **values):
        """Set parameters of the node, one request; return the list of results."""
        request = SetParameters.Request(
            parameters=[parameter_msg(name, value) for name, value in values.items()])
        return self.call('set_parameters', request).results

    def set_parameters_atomically(self, **values):
        """Set parameters of the node atomically, one request; return the result."""
        request = SetParametersAtomically.Request(
            parameters=[parameter_msg(name, value) for name, value in values.items()])
        return self.call('set_parameters_atomically', request).result

    def get_parameters(self, *names):
        """Return ``{name: value}`` of parameters of the node."""
        response = self.call('get_parameters', GetParameters.Request(names=list(names)))
        return {name: Parameter.from_parameter_msg(
            _named(name, value)).value for name, value in zip(names, response.values)}

    def events(self, kind=None):
        """Return the decoded ``events`` received so far (of ``kind`` only, if given)."""
        decoded = [json.loads(msg.data) for msg in self.received['events']]
        return [e for e in decoded if kind is None or e['event'] == kind]

    def wait_event(self, kind, timeout=10.0, count=1):
        """Wait until ``count`` events of ``kind`` have arrived; return the last one."""
        self.spin_until(lambda: len(self.events(kind)) >= count, timeout, f'event {kind}')
        return self.events(kind)[count - 1]

    def publish_carp(self, x, y, z):
        """Publish a CARP in ``map`` on the latched ``carp`` topic, as carp_release does."""
        self._carp = self.node.create_publisher(PointStamped, 'carp',
                                                LATCHED_STATE.to_rclpy())
        msg = PointStamped()
        msg.header.frame_id = 'map'
        msg.point.x, msg.point.y, msg.point.z = x, y, z
        self._carp.publish(msg)

    def close(self):
        """Destroy the node, the executor and the context (idempotent)."""
        if self.context is None:
            return
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        self.context = None


@contextlib.contextmanager
def node_and_peer(tmp_path, params, params_files=(), **peer_options):
    """
    Start a :class:`SimNodeProcess` and a :class:`Peer`; always close both, node last.

    The node is stopped even when the peer cannot be created. ``node.close()`` is idempotent,
    so the body may call it for the exit code.
    """
    node = SimNodeProcess(tmp_path, params, params_files)
    try:
        peer = Peer(**peer_options)
        try:
            yield node, peer
        finally:
            peer.close()
    finally:
        node.close()


def _named(name, value):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    return ParameterMsg(name=name, value=value)


def sim_node_env_ok():
    """Return whether the environment keeps DDS on loopback (a guard for the tests)."""
    return os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'
