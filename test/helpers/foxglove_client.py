"""
A small Foxglove WebSocket client for the tests, over the ``websockets`` library.

It speaks the Foxglove WebSocket protocol as the Foxglove app does (subprotocol
``foxglove.sdk.v1``, the one the SDK's server accepts): JSON ``serverInfo``, ``advertise``,
``advertiseServices``, ``status`` and ``parameterValues`` from the server; binary message data
(opcode 1), time (2) and service call responses (3); ``subscribe``, ``getParameters`` and
``setParameters`` (JSON) and service call requests (binary opcode 2) to it. Every wait is
bounded.
"""

import collections
import itertools
import json
import socket
import struct
import time

from websockets.exceptions import ConnectionClosed, InvalidHandshake
from websockets.sync.client import connect

SUBPROTOCOL = 'foxglove.sdk.v1'

OP_MESSAGE_DATA = 1
OP_TIME = 2
OP_SERVICE_RESPONSE = 3
OP_FETCH_ASSET_RESPONSE = 4
OP_SERVICE_REQUEST = 2
OP_PLAYBACK_CONTROL = 3
PLAYBACK_STATUS = ('playing', 'paused', 'buffering', 'ended')


def free_port():
    """Return a TCP port of 127.0.0.1 that is free now."""
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


class FoxgloveClient:
    """
    One connection to a Foxglove WebSocket server.

    :param url: e.g. ``ws://127.0.0.1:8765``.
    :param timeout: how long to retry the connection (the server may still be starting).
    """

    def __init__(self, url, timeout=30.0):
        deadline = time.monotonic() + timeout
        while True:
            try:
                # close_timeout: sim_node's server (the SDK's) did not answer the closing
                # handshake within websockets' default 10 s, seen every time; the client then
                # drops the TCP connection, all that a closing client needs.
                self._connection = connect(url, subprotocols=[SUBPROTOCOL], max_size=None,
                                           open_timeout=5.0, close_timeout=0.5,
                                           compression=None)
                break
            except (OSError, InvalidHandshake, TimeoutError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        self.ws = self._connection.__enter__()
        self.server_info = None
        self.channels = {}
        """``{topic: advertised channel (dict)}``."""
        self.services = {}
        """``{name: advertised service (dict)}``."""
        self.messages = collections.defaultdict(list)
        """``{topic: [(log time ns, payload bytes)]}`` of the subscribed channels."""
        self.times = []
        """The time messages received, ns."""
        self.statuses = []
        self.responses = {}
        """``{call id: ('response', encoding, payload) or ('failure', message)}``."""
        self.parameter_values = {}
        """``{request id: [parameter dicts]}``."""
        self.playback_states = []
        """Playback states (dicts: status, current_time, speed, did_seek, request_id)."""
        self._subscriptions = {}
        self._ids = itertools.count(1)

    def close(self):
        """Close the connection."""
        self._connection.__exit__(None, None, None)

    # Receiving.

    def poll(self, timeout):
        """Receive and handle one message; return ``False`` if none came within ``timeout``."""
        try:
            frame = self.ws.recv(timeout=timeout)
        except TimeoutError:
            return False
        if isinstance(frame, str):
            self._handle_json(json.loads(frame))
        else:
            self._handle_binary(frame)
        return True

    def _handle_json(self, msg):
        op = msg['op']
        if op == 'serverInfo':
            self.server_info = msg
        elif op == 'advertise':
            for channel in msg['channels']:
                self.channels[channel['topic']] = channel
        elif op == 'advertiseServices':
            for service in msg['services']:
                self.services[service['name']] = service
        elif op == 'status':
            self.statuses.append(msg)
        elif op == 'parameterValues':
            self.parameter_values[msg.get('id')] = msg['parameters']
        elif op == 'serviceCallFailure':
            self.responses[msg['callId']] = ('failure', msg['message'])

    def _handle_binary(self, frame):
        op = frame[0]
        if op == OP_MESSAGE_DATA:
            subscription, log_time = struct.unpack_from('<IQ', frame, 1)
            self.messages[self._subscriptions[subscription]].append((log_time, frame[13:]))
        elif op == OP_TIME:
            self.times.append(struct.unpack_from('<Q', frame, 1)[0])
        elif op == OP_SERVICE_RESPONSE:
            _, call_id, length = struct.unpack_from('<III', frame, 1)
            encoding = frame[13:13 + length].decode()
            self.responses[call_id] = ('response', encoding, frame[13 + length:])
        elif op != OP_FETCH_ASSET_RESPONSE:
            # Playback state: status u8, current time u64, speed f32, did seek u8, request id.
            status, current, speed, did_seek, length = struct.unpack_from('<BQfBI', frame, 1)
            self.playback_states.append({
                'status': PLAYBACK_STATUS[status], 'current_time': current, 'speed': speed,
                'did_seek': bool(did_seek), 'request_id': frame[19:19 + length].decode()})

    def wait_for(self, predicate, timeout, what='condition'):
        """Handle messages until ``predicate()`` holds; fail after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0.0:
                raise AssertionError(f'{what}: not within {timeout} s')
            try:
                self.poll(min(left, 0.5))
            except ConnectionClosed as exc:
                raise AssertionError(f'{what}: the server closed the connection ({exc})')

    def drain(self, duration):
        """Handle whatever arrives for ``duration`` s."""
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            self.poll(max(deadline - time.monotonic(), 0.0))

    # Requests.

    def wait_for_channels(self, topics, timeout=30.0):
        """Wait until every topic of ``topics`` is advertised."""
        self.wait_for(lambda: set(topics) <= set(self.channels), timeout,
                      f'advertise of {sorted(set(topics) - set(self.channels))}')

    def subscribe(self, *topics):
        """Subscribe to advertised channels."""
        subscriptions = []
        for topic in topics:
            sub_id = next(self._ids)
            self._subscriptions[sub_id] = topic
            subscriptions.append({'id': sub_id, 'channelId': self.channels[topic]['id']})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subscriptions}))

    def call_service(self, name, payload=b'', encoding='cdr', timeout=30.0):
        """
        Call an advertised service; return its answer.

        :returns: ``('response', encoding, payload)`` or ``('failure', message)``.
        """
        self.wait_for(lambda: name in self.services, timeout, f'advertised service {name}')
        call_id = next(self._ids)
        header = struct.pack('<BIII', OP_SERVICE_REQUEST, self.services[name]['id'], call_id,
                             len(encoding))
        self.ws.send(header + encoding.encode() + payload)
        self.wait_for(lambda: call_id in self.responses, timeout, f'answer of {name}')
        return self.responses.pop(call_id)

    def playback_control(self, play=True, speed=1.0, seek_ns=None, request_id='r'):
        """Send a playback control request (play or pause, speed, optional seek)."""
        self.ws.send(struct.pack('<BBfBQI', OP_PLAYBACK_CONTROL, 0 if play else 1, speed,
                                 seek_ns is not None, seek_ns or 0, len(request_id))
                     + request_id.encode())

    def get_parameters(self, names=(), timeout=30.0):
        """Return ``{name: value}`` of the server's parameters (all when ``names`` is empty)."""
        request_id = f'get-{next(self._ids)}'
        self.ws.send(json.dumps({'op': 'getParameters', 'parameterNames': list(names),
                                 'id': request_id}))
        self.wait_for(lambda: request_id in self.parameter_values, timeout, 'parameterValues')
        return {p['name']: p.get('value') for p in self.parameter_values.pop(request_id)}

    def subscribe_parameters(self, names):
        """Subscribe to updates of parameters (they arrive as ``parameter_values[None]``)."""
        self.ws.send(json.dumps({'op': 'subscribeParameterUpdates',
                                 'parameterNames': list(names)}))

    def set_parameters(self, values, timeout=30.0):
        """Set parameters (``{name: value}``); return the values the server answers with."""
        request_id = f'set-{next(self._ids)}'
        parameters = []
        for name, value in values.items():
            parameter = {'name': name, 'value': value}
            if isinstance(value, float):
                parameter['type'] = 'float64'
            parameters.append(parameter)
        self.ws.send(json.dumps({'op': 'setParameters', 'parameters': parameters,
                                 'id': request_id}))
        self.wait_for(lambda: request_id in self.parameter_values, timeout, 'parameterValues')
        return {p['name']: p.get('value') for p in self.parameter_values.pop(request_id)}
