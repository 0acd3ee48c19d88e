"""
Benchmark of ``sim_node``'s Foxglove server: what serving adds to the node's wall time.

As fast as possible (``real_time_factor: 0``), case 1 released after 1 s, to the ground, 1 ms
steps, state topics at 50 Hz and ``/clock`` at the default 1000 Hz, no recording. Baseline in
the same run: the same node with ``foxglove_port: 0`` (no server). Measured: the node with the
server on and one Foxglove client connected in another process (as the Foxglove app is),
subscribed to every channel (``/clock`` and ``/frames`` included: the worst case), reading as
fast as it can. The runs are interleaved (off, on, off, on, ...) and the medians compared.
Goal: at most 10% more wall time per sim second with the client. Run
``python bench/bench_foxglove.py`` (``--repeat N``: pairs of runs, default 3).
"""

import argparse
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
                ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                    {'id': c['id'], 'channelId': c['id']} for c in msg['channels']]}))
                subscribed = True
                print('subscribed', len(msg['channels']), flush=True)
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


def run(port):
    """Fly the drop flat out (server on ``port`` with a client, or off: 0); return figures."""
    node = SimNode(parameter_overrides=[
        Parameter('real_time_factor', value=0.0), Parameter('pause_at_landing', value=True),
        Parameter('publish_rate_hz', value=50.0), Parameter('step_size_s', value=0.001),
        Parameter('record', value=False), Parameter('foxglove_port', value=port)])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    client = None
    try:
        if port:
            client = subprocess.Popen([sys.executable, '-c', CLIENT, f'ws://127.0.0.1:{port}'],
                                      stdout=subprocess.PIPE, text=True)
            line = client.stdout.readline()
            if not line.startswith('subscribed'):
                raise RuntimeError(f'the client did not subscribe: {line!r}')
            time.sleep(0.3)  # the subscriptions reach the server
        start = time.perf_counter()
        while not node.paused:
            executor.spin_once(timeout_sec=0.1)
        wall = time.perf_counter() - start
        sim_s = node.now_ns / 1e9
        counts = None
        if client is not None:
            time.sleep(0.3)
            client.terminate()
            out, _ = client.communicate(timeout=30)
            counts = out.strip().splitlines()[-1]
        return sim_s, wall, counts
    finally:
        if client is not None and client.poll() is None:
            client.kill()
        executor.shutdown()
        node.destroy_node()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=3, help='pairs of runs (default 3)')
    args = parser.parse_args()
    rclpy.init()
    off, on = [], []
    try:
        run(0)  # warm-up: imports, first DDS participant
        for i in range(args.repeat):
            sim_s, wall, _ = run(0)
            off.append(wall / sim_s)
            sim_s, wall, counts = run(free_port())
            on.append(wall / sim_s)
            print(f'  pair {i + 1}: off {off[-1] * 1e3:6.2f} ms/sim s, on + client '
                  f'{on[-1] * 1e3:6.2f} ms/sim s ({on[-1] / off[-1]:.3f} x); client got '
                  f'{counts}')
    finally:
        rclpy.try_shutdown()
    off.sort()
    on.sort()
    base, served = off[len(off) // 2], on[len(on) // 2]
    print('As fast as possible, case 1 to the ground, 1 ms step, topics 50 Hz, /clock 1000 Hz, '
          'no recording; wall time per sim second (median):')
    print(f'  sim_node, no Foxglove server            {base * 1e3:6.2f} ms  (baseline, RTF '
          f'{1 / base:.1f})')
    print(f'  sim_node, server + 1 client (all)       {served * 1e3:6.2f} ms  = '
          f'{served / base:.3f} x baseline  (goal <= 1.10: '
          f'{"met" if served / base <= 1.10 else "NOT met"})')


if __name__ == '__main__':
    main()
