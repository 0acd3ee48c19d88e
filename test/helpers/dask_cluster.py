"""A real Dask cluster for the tests: ``dask scheduler`` and ``dask worker`` subprocesses."""

import socket
import subprocess
import time

from .env import make_ros_env, TOOLS_BIN


def free_port():
    """Return a TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


class SubprocessCluster:
    """A ``dask scheduler`` and a ``dask worker`` of two processes on 127.0.0.1 (subprocesses)."""

    def __init__(self, tmp_path):
        """Start both, connect a client and wait for the two workers (logs in ``tmp_path``)."""
        self.port = free_port()
        self.address = f'tcp://127.0.0.1:{self.port}'
        env = make_ros_env()
        self.logs = tmp_path
        self.procs = [subprocess.Popen(
            [str(TOOLS_BIN / 'dask'), 'scheduler', '--host', '127.0.0.1', '--port',
             str(self.port), '--dashboard-address', '127.0.0.1:0'], env=env, cwd=tmp_path,
            stdout=subprocess.DEVNULL, stderr=open(tmp_path / 'scheduler.log', 'w'))]
        self.procs.append(subprocess.Popen(
            [str(TOOLS_BIN / 'dask'), 'worker', self.address, '--nworkers', '2', '--nthreads',
             '1', '--host', '127.0.0.1', '--dashboard-address', '127.0.0.1:0'], env=env,
            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=open(tmp_path / 'worker.log', 'w')))
        from dask.distributed import Client
        deadline = time.monotonic() + 90.0
        self.client = None
        while self.client is None and time.monotonic() < deadline:
            try:
                self.client = Client(self.address, timeout=2)
            except OSError:
                time.sleep(0.5)
        assert self.client is not None, (tmp_path / 'scheduler.log').read_text()
        self.client.wait_for_workers(2, timeout=90)

    def close(self):
        """Close the client, then stop the workers and the scheduler."""
        if self.client is not None:
            self.client.close()
        for proc in reversed(self.procs):
            proc.terminate()
        for proc in reversed(self.procs):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
