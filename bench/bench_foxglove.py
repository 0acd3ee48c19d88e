"""
Benchmark of ``sim_node``'s Foxglove server: what serving adds to the node's wall time.

As fast as possible (``real_time_factor: 0``), case 1 released after 1 s, to the ground, 1 ms
steps, state topics at 50 Hz and ``/clock`` at the default 1000 Hz, no recording. Baseline in
the same run: the same node with ``foxglove_port: 0`` (no server). Measured: the node with the
server on and one Foxglove client connected in another process (as the Foxglove app is),
reading as fast as it can, subscribed either to the channels ``config/foxglove_layout.json``
uses (plus ``/frames``, which the 3D panel takes for its transforms) or to every channel
(``/clock`` included: the worst case). The runs are interleaved (off, layout, all, off, ...)
and the medians compared. Goal: at most 10% more wall time per sim second with the client.
Run ``python bench/bench_foxglove.py`` (``--repeat N``: rounds, default 3).
"""

import argparse
import json
import os
import socket
import subprocess
import sys
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # never leave this machine
os.environ.pop('ROS_LOCALHOST_ONLY', None)
os.environ.setdefault('ROS_DOMAIN_ID', '96')  # a domain of its own, clear of the default 0

from para2body_ros.ros.sim_node import SimNode  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

CLIENT = r"""
import json, signal, sys
from websockets.sync.client import connect
counts = {'messages': 0, 'time': 0, 'bytes': 0}
stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
wanted = json.loads(sys.argv[2])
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
                print('subscribed', len(channels), flush=True)
        elif frame[0] == 1:
            counts['messages'] += 1
            counts['bytes'] += len(frame)
        elif frame[0] == 2:
            counts['time'] += 1
print(json.dumps(counts), flush=True)
"""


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


def run(port, topics=None):
    """
    Fly the drop flat out; return (sim s, wall s, what the client got, CPU s).

    The CPU times: of the node's (executor) thread, and of this whole process (the node, the
    sender thread and the SDK's threads), both ``None`` if unknown.

    :param port: the Foxglove port (0: no server, no client).
    :param topics: the client's subscriptions (``None``: every channel).
    """
    node = SimNode(parameter_overrides=[
        Parameter('real_time_factor', value=0.0), Parameter('pause_at_landing', value=True),
        Parameter('publish_rate_hz', value=50.0), Parameter('step_size_s', value=0.001),
        Parameter('record', value=False), Parameter('foxglove_port', value=port)])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    client = None
    try:
        if port:
            client = subprocess.Popen([sys.executable, '-c', CLIENT, f'ws://127.0.0.1:{port}',
                                       json.dumps(topics)], stdout=subprocess.PIPE, text=True)
            line = client.stdout.readline()
            if not line.startswith('subscribed'):
                raise RuntimeError(f'the client did not subscribe: {line!r}')
            time.sleep(0.3)  # the subscriptions reach the server
        start, thread0, cpu0 = time.perf_counter(), time.thread_time(), os.times()
        while not node.paused:
            executor.spin_once(timeout_sec=0.1)
        wall = time.perf_counter() - start
        thread = time.thread_time() - thread0
        cpu1 = os.times()
        process = cpu1.user + cpu1.system - cpu0.user - cpu0.system
        sim_s = node.now_ns / 1e9
        counts = None
        if client is not None:
            time.sleep(0.3)
            client.terminate()
            out, _ = client.communicate(timeout=30)
            counts = out.strip().splitlines()[-1]
        return sim_s, wall, counts, thread, process
    finally:
        if client is not None and client.poll() is None:
            client.kill()
        executor.shutdown()
        node.destroy_node()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=3, help='rounds (default 3)')
    args = parser.parse_args()
    layout = layout_topics()
    rclpy.init()
    figures = {'off': [], 'layout': [], 'all': []}
    threads = {'off': [], 'layout': [], 'all': []}
    processes = {'off': [], 'layout': [], 'all': []}
    try:
        run(0)  # warm-up: imports, first DDS participant
        for i in range(args.repeat):
            line = []
            for label, port, topics in (('off', 0, None), ('layout', free_port(), layout),
                                        ('all', free_port(), None)):
                sim_s, wall, counts, thread, process = run(port, topics)
                figures[label].append(wall / sim_s)
                threads[label].append(thread / sim_s)
                processes[label].append(process / sim_s)
                line.append(f'{label} {wall / sim_s * 1e3:6.2f} ms/sim s'
                            + (f' (client got {counts})' if counts else ''))
            print(f'  round {i + 1}: ' + ', '.join(line))
    finally:
        rclpy.try_shutdown()

    def medians(table):
        return {label: sorted(values)[len(values) // 2] for label, values in table.items()}

    median = medians(figures)
    base = median['off']
    print('As fast as possible, case 1 to the ground, 1 ms step, topics 50 Hz, /clock 1000 Hz, '
          'no recording; wall time per sim second (median):')
    print(f'  sim_node, no Foxglove server                 {base * 1e3:6.2f} ms  (baseline, RTF '
          f'{1 / base:.1f})')
    for label, text in (('layout', f'layout ({len(layout)} channels)'),
                        ('all', 'every channel')):
        ratio = median[label] / base
        print(f'  sim_node, server + 1 client, {text:17s}{median[label] * 1e3:6.2f} ms  = '
              f'{ratio:.3f} x baseline  (goal <= 1.10: {"met" if ratio <= 1.10 else "NOT met"})')
    thread, process = medians(threads), medians(processes)
    print('CPU time per sim second (median; less sensitive to the other jobs of a shared machine '
          'than wall time):')
    for label in ('off', 'layout', 'all'):
        print(f'  {label:6s}  node thread {thread[label] * 1e3:6.2f} ms '
              f'({thread[label] / thread["off"]:.3f} x), whole process '
              f'{process[label] * 1e3:6.2f} ms ({process[label] / process["off"]:.3f} x)')


if __name__ == '__main__':
    main()
