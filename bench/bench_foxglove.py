"""
Benchmark of ``sim_node``'s Foxglove server: what serving adds to the node's wall time.

As fast as possible (``real_time_factor: 0``), 1 ms steps, state topics at 50 Hz and ``/clock``
at the default 1000 Hz, no recording. Baseline in the same run: the same node with
``foxglove_port: 0`` (no server). Measured: the node with the server on and one Foxglove client
connected in another process (as the Foxglove app is), reading as fast as it can, subscribed
either to the channels ``config/foxglove_layout.json`` uses (plus ``/frames``, which the 3D
panel takes for its transforms) or to every channel (``/clock`` included: the worst case).
Goal: at most 10 % more wall time per sim second with the client.

``--mode slices`` (the default, :func:`sliced`): the three nodes (off, layout, all) live side
by side in this process, in namespaces of their own, each served one with its client; each round
flies each node a slice of sim time (``--slice``, 10 s) in one of the six orders in turn. A
served slice's baseline is then a fraction of a second away, so the machine's slower swings
fall on both alike; the figures are the medians of the per-round ratios, with their quartiles
and extremes, beside the CPU of the node's thread, of the server process and of the client.

``--mode runs`` (:func:`run`): whole drops (case 1 from 457 m to the ground), the three in one
of the six orders per round, each with its client started and stopped around it; beside the
wall time, the CPU of the node's executor thread, of the node's process, of the server process,
of the client, and what the machine's other processes used meanwhile (in cores), so a loaded
run is seen as such. Also measured alone (:func:`per_publish_cost`), far less sensitive to the
load: the node thread's CPU time per state publish handed to the server.

The client (``--client raw``, the default) speaks the Foxglove WebSocket protocol over a plain
socket, parsing each frame's header only, so that it costs a small fraction of the node (about
0.9 ms of CPU per sim s); the ``websockets`` client of the tests (``--client websockets``)
spends four times as much. Run ``python bench/bench_foxglove.py`` (``--rounds N``: default 60
slices, 11 runs).
"""

import argparse
import itertools
import json
import math
import os
import socket
import subprocess
import sys
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # never leave this machine
os.environ.pop('ROS_LOCALHOST_ONLY', None)
os.environ.setdefault('ROS_DOMAIN_ID', '96')  # a domain of its own, clear of the default 0

from para2body_ros.physics import Phase  # noqa: E402
from para2body_ros.ros import cdr  # noqa: E402
from para2body_ros.ros.sim_node import SimNode  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

RAW_CLIENT = r"""
import base64, json, os, signal, socket, struct, sys, time
stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
host, port = sys.argv[1].removeprefix('ws://').split(':')
wanted = json.loads(sys.argv[2])
sock = socket.create_connection((host, int(port)), timeout=30)
key = base64.b64encode(os.urandom(16)).decode()
sock.sendall((f'GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n'
              f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
              'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n'
              ).encode())
buffer = b''
while b'\r\n\r\n' not in buffer:
    buffer += sock.recv(65536)
head, buffer = buffer.split(b'\r\n\r\n', 1)
if not head.startswith(b'HTTP/1.1 101'):
    sys.exit(f'handshake refused: {head[:80]!r}')


def send(opcode, payload):
    mask = os.urandom(4)
    n = len(payload)
    header = bytes([0x80 | opcode]) + (bytes([0x80 | n]) if n < 126 else
                                       bytes([0x80 | 126]) + struct.pack('>H', n))
    masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    sock.sendall(header + mask + masked)


counts = {'messages': 0, 'time': 0, 'bytes': 0}
subscribed = False
cpu0 = None
sock.settimeout(0.2)
position = 0
while not stop:
    if len(buffer) - position < 10:
        try:
            chunk = sock.recv(1 << 20)
        except TimeoutError:
            continue
        if not chunk:
            break
        buffer = buffer[position:] + chunk
        position = 0
    first, second = buffer[position], buffer[position + 1]
    n = second & 0x7f
    start = position + 2
    if n == 126:
        n, = struct.unpack_from('>H', buffer, start)
        start += 2
    elif n == 127:
        n, = struct.unpack_from('>Q', buffer, start)
        start += 8
    while len(buffer) < start + n:
        chunk = sock.recv(1 << 20)
        if not chunk:
            stop.append(1)
            break
        buffer += chunk
    opcode = first & 0x0f
    if opcode == 2:
        kind = buffer[start]
        if kind == 1:
            counts['messages'] += 1
            counts['bytes'] += n
        elif kind == 2:
            counts['time'] += 1
    elif opcode == 1:
        msg = json.loads(buffer[start:start + n])
        if msg.get('op') == 'advertise' and not subscribed:
            channels = [c for c in msg['channels'] if wanted is None or c['topic'] in wanted]
            send(1, json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': c['id'], 'channelId': c['id']} for c in channels]}).encode())
            subscribed = True
            cpu0 = time.process_time()
            print('subscribed', len(channels), flush=True)
    elif opcode == 9:
        send(10, buffer[start:start + n])
    elif opcode == 8:
        break
    position = start + n
counts['cpu_s'] = time.process_time() - (cpu0 or 0.0)
print(json.dumps(counts), flush=True)
"""

WEBSOCKETS_CLIENT = r"""
import json, signal, sys, time
from websockets.sync.client import connect
counts = {'messages': 0, 'time': 0, 'bytes': 0}
stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
wanted = json.loads(sys.argv[2])
cpu0 = None
with connect(sys.argv[1], subprotocols=['foxglove.sdk.v1'], max_size=None,
             compression=None, open_timeout=30) as ws:
    subscribed = False
    while not stop:
        try:
            frame = ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg['op'] == 'advertise' and not subscribed:
                channels = [c for c in msg['channels'] if wanted is None or c['topic'] in wanted]
                ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                    {'id': c['id'], 'channelId': c['id']} for c in channels]}))
                subscribed = True
                cpu0 = time.process_time()
                print('subscribed', len(channels), flush=True)
        elif frame[0] == 1:
            counts['messages'] += 1
            counts['bytes'] += len(frame)
        elif frame[0] == 2:
            counts['time'] += 1
counts['cpu_s'] = time.process_time() - (cpu0 or 0.0)
print(json.dumps(counts), flush=True)
"""

IDLE_CLIENT = r"""
import json, signal, sys, time
stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
print('subscribed 0', flush=True)
cpu0 = time.process_time()
while not stop:
    time.sleep(0.2)
print(json.dumps({'messages': 0, 'time': 0, 'bytes': 0, 'cpu_s': time.process_time() - cpu0}))
"""
"""The baseline's stand-in for the client: started and stopped the same way, it connects to
nothing, so that each run begins after the same pause (a run right after another's end ran
measurably slower than one after a client's start on this shared machine)."""

CLIENTS = {'raw': RAW_CLIENT, 'websockets': WEBSOCKETS_CLIENT}


def free_port():
    """Return a TCP port of 127.0.0.1 that is free now."""
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def layout_topics():
    """Return the topics ``config/foxglove_layout.json`` names, and ``/frames``."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                        'foxglove_layout.json')
    with open(path) as stream:
        text = stream.read()
    names = {'/frames'}
    for topic in ('/clock', '/cargo/pose', '/parachute/pose', '/cargo/twist', '/parachute/twist',
                  '/line/tension', '/line/wrench', '/aircraft/pose', '/aircraft/twist', '/wind',
                  '/cargo/fix', '/parachute/fix', '/aircraft/fix', '/target', '/markers',
                  '/cargo/path', '/phase', '/events', '/diagnostics'):
        if f'"{topic}' in text:
            names.add(topic)
    return sorted(names)


def machine_busy_s():
    """Return the CPU seconds every process of the machine has used so far (``/proc/stat``)."""
    with open('/proc/stat') as stream:
        fields = stream.readline().split()[1:]
    user, nice, system, _idle, _iowait, irq, softirq, steal = (int(f) for f in fields[:8])
    return (user + nice + system + irq + softirq + steal) / os.sysconf('SC_CLK_TCK')


def run(port, topics=None, client_code=RAW_CLIENT):
    """
    Fly the drop flat out; return its figures per sim second and what the client got.

    :param port: the Foxglove port (0: no server, and the idle stand-in of a client).
    :param topics: the client's subscriptions (``None``: every channel).
    :returns: ``({'wall', 'thread', 'process', 'client', 'others'}, counts)``: wall time, CPU
        time of the node's executor thread, of the node's process, of the client, all in s
        per sim s, and the other processes' use of the machine in cores; ``counts`` is the
        client's tally (``None`` without a client).
    """
    node = SimNode(parameter_overrides=[
        Parameter('real_time_factor', value=0.0), Parameter('pause_at_landing', value=True),
        Parameter('publish_rate_hz', value=50.0), Parameter('step_size_s', value=0.001),
        Parameter('record', value=False), Parameter('foxglove_port', value=port)])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    client = None
    try:
        client = subprocess.Popen([sys.executable, '-c', client_code if port else IDLE_CLIENT,
                                   f'ws://127.0.0.1:{port}', json.dumps(topics)],
                                  stdout=subprocess.PIPE, text=True)
        line = client.stdout.readline()
        if not line.startswith('subscribed'):
            raise RuntimeError(f'the client did not subscribe: {line!r}')
        time.sleep(0.3)  # the subscriptions reach the server
        bridge = None if node._out.foxglove is None else node._out.foxglove.pid
        bridge0 = 0.0 if bridge is None else process_cpu_s(bridge)
        busy0 = machine_busy_s()
        start, thread0, cpu0 = time.perf_counter(), time.thread_time(), os.times()
        while not node.paused:
            executor.spin_once(timeout_sec=0.1)
        wall = time.perf_counter() - start
        thread = time.thread_time() - thread0
        cpu1 = os.times()
        busy = machine_busy_s() - busy0
        bridge_s = 0.0 if bridge is None else process_cpu_s(bridge) - bridge0
        process = cpu1.user + cpu1.system - cpu0.user - cpu0.system
        sim_s = node.now_ns / 1e9
        time.sleep(0.3)
        client.terminate()
        out, _ = client.communicate(timeout=30)
        counts = json.loads(out.strip().splitlines()[-1])
        # The client's CPU from its subscription to its end: its share of the drop (the 0.3 s
        # after the drop cost it next to nothing, the stream having stopped).
        client_s = counts.pop('cpu_s')
        if not port:
            counts = None
        others = max(0.0, busy - process - bridge_s - client_s) / wall
        return {'wall': wall / sim_s, 'thread': thread / sim_s, 'process': process / sim_s,
                'bridge': bridge_s / sim_s, 'client': client_s / sim_s,
                'others': others}, counts
    finally:
        if client is not None and client.poll() is None:
            client.kill()
        executor.shutdown()
        node.destroy_node()


def per_publish_cost(client_code=RAW_CLIENT, publishes=20_000, repeat=5):
    """
    Return the node thread's CPU time per state publish handed to the server, s (the best).

    A paused node with its server and a client subscribed to every channel; the state's
    packed messages served ``publishes`` times in bursts of 15 (one send period flat out),
    the sender thread and the SDK's running meanwhile as in a run. Much less sensitive to the
    machine's other jobs than a whole run: the best of ``repeat``.
    """
    port = free_port()
    node = SimNode(parameter_overrides=[
        Parameter('record', value=False), Parameter('foxglove_port', value=port),
        Parameter('start_paused', value=True)])
    client = subprocess.Popen([sys.executable, '-c', client_code, f'ws://127.0.0.1:{port}',
                               'null'], stdout=subprocess.PIPE, text=True)
    try:
        if not client.stdout.readline().startswith('subscribed'):
            raise RuntimeError('the client did not subscribe')
        time.sleep(0.5)
        sim = node.simulator
        packed, _ = node._runs.packer.pack(0, sim.state.tolist(), sim.tension, 1.0,
                                           (0.0, 0.0, 0.0), True, sim.aircraft_state())
        serve, keys = node._out.foxglove.write_all, cdr.StatePacker.TOPICS
        best = math.inf
        for _ in range(repeat):
            start = time.thread_time()
            for i in range(publishes):
                serve(keys, packed, i)
                if i % 15 == 14:
                    time.sleep(0.004)
            best = min(best, (time.thread_time() - start) / publishes)
        return best
    finally:
        client.terminate()
        client.communicate(timeout=30)
        node.destroy_node()


SLICE_ALTITUDE_M = 9000.0
"""Release altitude of the slices' drops (in the troposphere): some 950 s of fall, more than
the default slices take (61 of 10 s)."""

LABELS = ('off', 'layout', 'all')

ORDERS = list(itertools.permutations(LABELS))
"""Every order in turn: each label follows each of the others as often."""


def process_cpu_s(pid):
    """Return the CPU seconds process ``pid`` has used so far (``/proc/<pid>/stat``)."""
    with open(f'/proc/{pid}/stat') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _fly(node, executor, sim_s):
    """Fly ``node`` flat out for ``sim_s`` of sim time; return wall and thread CPU per sim s."""
    start_ns = node.now_ns
    end_ns = start_ns + round(sim_s * 1e9)
    wall0, thread0 = time.perf_counter(), time.thread_time()
    while node.now_ns < end_ns:
        executor.spin_once(timeout_sec=0.1)
    wall, thread = time.perf_counter() - wall0, time.thread_time() - thread0
    if node.simulator.phase is Phase.LANDED:
        raise RuntimeError('the drop landed before the last slice: fewer rounds or shorter '
                           'slices')
    flown_s = (node.now_ns - start_ns) / 1e9
    return {'wall': wall / flown_s, 'thread': thread / flown_s}


def sliced(rounds, slice_sim_s, client_code, settle_s=0.05):
    """
    Fly the three (off, layout, all) side by side, in turn, a slice of sim time each.

    Three nodes in namespaces of their own live in this process at once, the two served ones
    each with its client connected and subscribed; a round flies each one ``slice_sim_s`` of
    sim time flat out, in one of the six orders, after a pause of ``settle_s`` in which the
    last slice's messages reach its client. So each served slice has its baseline a fraction
    of a second away, and the machine's slower swings (seconds long) fall on both alike.

    :returns: ``(rounds, totals)``: per round ``{label: {'wall', 'thread'}}`` (s per sim s),
        and per served label its client's tally and the CPU of its client and server process
        (s per sim s, over all its slices).
    """
    layout = layout_topics()
    nodes, clients = {}, {}
    try:
        for label in LABELS:
            port = 0 if label == 'off' else free_port()
            node = SimNode(namespace='/' + label, parameter_overrides=[
                Parameter('real_time_factor', value=0.0),
                Parameter('release_altitude_m', value=SLICE_ALTITUDE_M),
                Parameter('publish_rate_hz', value=50.0), Parameter('step_size_s', value=0.001),
                Parameter('record', value=False), Parameter('foxglove_port', value=port)])
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            nodes[label] = (node, executor)
            if port:
                topics = None if label == 'all' else [f'/{label}{t}' for t in layout]
                client = subprocess.Popen(
                    [sys.executable, '-c', client_code, f'ws://127.0.0.1:{port}',
                     json.dumps(topics)], stdout=subprocess.PIPE, text=True)
                clients[label] = client
                line = client.stdout.readline()
                if not line.startswith('subscribed'):
                    raise RuntimeError(f'the client did not subscribe: {line!r}')
        time.sleep(0.3)  # the subscriptions reach the servers
        for label in LABELS:  # warm-up: the first publishes of each
            _fly(*nodes[label], slice_sim_s)
        served = [label for label in LABELS if label in clients]
        bridge0 = {label: process_cpu_s(nodes[label][0]._out.foxglove.pid) for label in served}
        sim0 = {label: nodes[label][0].now_ns for label in served}
        figures = []
        for i in range(rounds):
            figures.append({})
            for label in ORDERS[i % len(ORDERS)]:
                time.sleep(settle_s)
                figures[-1][label] = _fly(*nodes[label], slice_sim_s)
        time.sleep(settle_s)
        totals = {}
        for label in served:
            node = nodes[label][0]
            sim_s = (node.now_ns - sim0[label]) / 1e9
            totals[label] = {'bridge': (process_cpu_s(node._out.foxglove.pid) - bridge0[label])
                             / sim_s}
        for label, client in clients.items():
            client.terminate()
            out, _ = client.communicate(timeout=30)
            counts = json.loads(out.strip().splitlines()[-1])
            # The client's CPU from its subscription on, the warm-up and pauses included.
            totals[label]['client'] = counts.pop('cpu_s') / (
                nodes[label][0].now_ns / 1e9)
            totals[label]['counts'] = counts
        return figures, totals
    finally:
        for client in clients.values():
            if client.poll() is None:
                client.kill()
        for node, executor in nodes.values():
            executor.shutdown()
            node.destroy_node()


def quantiles(values):
    """Return the (minimum, lower quartile, median, upper quartile, maximum) of ``values``."""
    ordered = sorted(values)
    n = len(ordered)

    def at(q):
        index = q * (n - 1)
        low = int(index)
        high = min(low + 1, n - 1)
        return ordered[low] + (ordered[high] - ordered[low]) * (index - low)

    return tuple(at(q) for q in (0.0, 0.25, 0.5, 0.75, 1.0))


def _spread(values, scale=1.0, digits=3):
    low, q1, median, q3, high = (v * scale for v in quantiles(values))
    return (f'{median:.{digits}f}  (quartiles {q1:.{digits}f}-{q3:.{digits}f}, '
            f'range {low:.{digits}f}-{high:.{digits}f})')


def _report_ratios(rounds, figures):
    print("Per-round ratios to the same round's baseline (off):")
    for label in ('layout', 'all'):
        for figure, name in figures:
            ratios = [r[label][figure] / r['off'][figure] for r in rounds]
            goal = ''
            if figure == 'wall':
                goal = ('  goal <= 1.10: ' + ('met' if quantiles(ratios)[2] <= 1.10
                                              else 'NOT met'))
            print(f'  {label:6s} {name:16s} {_spread(ratios)}{goal}')


def main_slices(args):
    """Run :func:`sliced` and print its figures."""
    client = CLIENTS[args.client]
    run(0)  # warm-up: imports, first DDS participant
    rounds, totals = sliced(args.rounds, args.slice, client)
    print(f'load average after: {os.getloadavg()[0]:.2f} (1 min)')
    print(f'Side by side, in turn: slices of {args.slice:g} sim s flat out (case 1 released '
          f'at {SLICE_ALTITUDE_M:.0f} m, 1 ms step, topics 50 Hz, /clock 1000 Hz, no '
          f'recording); {len(rounds)} rounds, medians:')
    for label in LABELS:
        column = [r[label] for r in rounds]
        print(f'  {label:6s} wall {_spread([c["wall"] for c in column], 1e3, 2)} ms/sim s')
        text = f'node thread CPU {_spread([c["thread"] for c in column], 1e3, 2)} ms/sim s'
        if label in totals:
            total = totals[label]
            text += (f'; server process CPU {total["bridge"] * 1e3:.2f}, client CPU '
                     f'{total["client"] * 1e3:.2f} ms/sim s, client got '
                     f'{total["counts"]["messages"]} messages')
        print(f'         {text}')
    _report_ratios(rounds, (('wall', 'wall time'), ('thread', 'node thread CPU')))


def main_runs(args):
    """Run whole drops, :func:`run`, in rounds; print their figures."""
    layout = layout_topics()
    configs = {'off': (False, None), 'layout': (True, layout), 'all': (True, None)}
    rounds = []
    run(0)  # warm-up: imports, first DDS participant
    per_publish = per_publish_cost(CLIENTS[args.client])
    for i in range(args.rounds):
        order = ORDERS[i % len(ORDERS)]
        figures, text = {}, []
        for label in order:
            serve, topics = configs[label]
            figures[label], counts = run(free_port() if serve else 0, topics,
                                         CLIENTS[args.client])
            text.append(f'{label} {figures[label]["wall"] * 1e3:6.2f} ms/sim s '
                        f'(others {figures[label]["others"]:.1f} cores'
                        + (f', client got {counts["messages"]} messages' if counts else '')
                        + ')')
        rounds.append(figures)
        print(f'  round {i + 1:2d}: ' + ', '.join(text), flush=True)
    print(f'load average after: {os.getloadavg()[0]:.2f} (1 min)')
    print('Whole drops: case 1 to the ground, as fast as possible, 1 ms step, topics 50 Hz, '
          f'/clock 1000 Hz, no recording; {len(rounds)} rounds, medians:')
    for label in LABELS:
        column = [r[label] for r in rounds]
        print(f'  {label:6s} wall {_spread([c["wall"] for c in column], 1e3, 2)} ms/sim s')
        text = (f'node thread CPU {_spread([c["thread"] for c in column], 1e3, 2)}, '
                f'process CPU {_spread([c["process"] for c in column], 1e3, 2)}, ')
        if label != 'off':
            text += f'server process CPU {_spread([c["bridge"] for c in column], 1e3, 2)}, '
        print(f'         {text}client CPU {_spread([c["client"] for c in column], 1e3, 2)} '
              f'ms/sim s; others {_spread([c["others"] for c in column], 1.0, 2)} cores')
    off_thread = quantiles([r['off']['thread'] for r in rounds])[2]
    print(f'Node thread per state publish served (best of 5): {per_publish * 1e6:.2f} us, i.e. '
          f'{per_publish * 50 * 1e3:.3f} ms per sim s at 50 Hz = '
          f'{per_publish * 50 / off_thread * 100:.1f} % of the baseline node thread')
    _report_ratios(rounds, (('wall', 'wall time'), ('thread', 'node thread CPU'),
                            ('process', 'process CPU')))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--mode', choices=('slices', 'runs'), default='slices',
                        help='slices of the three side by side (default), or whole drops')
    parser.add_argument('--rounds', '--repeat', type=int, default=None,
                        help='rounds of (off, layout, all): default 60 slices, 11 runs')
    parser.add_argument('--slice', type=float, default=10.0,
                        help='sim seconds per slice (slices mode), default 10')
    parser.add_argument('--client', choices=sorted(CLIENTS), default='raw',
                        help='the Foxglove client: raw socket (default) or websockets')
    args = parser.parse_args()
    if args.rounds is None:
        args.rounds = 60 if args.mode == 'slices' else 11
    rclpy.init()
    print(f'load average before: {os.getloadavg()[0]:.2f} (1 min), '
          f'{os.cpu_count()} cores; client {args.client}', flush=True)
    try:
        (main_slices if args.mode == 'slices' else main_runs)(args)
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
