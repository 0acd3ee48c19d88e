"""
Where the chunks of a study run: in this process, on forked local processes, or on Dask.

The one place of the package that splits work over processes. A study (``montecarlo``,
``sweep``, ``optimize``, ``figures``) splits its work into chunks ``[lo, hi)`` of one shared
plan, as wide as :func:`chunk_size` says, and calls ``function(plan, lo, hi)`` for each, a
module-level function whose result depends only on the plan and the bounds (so any chunking,
worker count and engine gives the same numbers). :class:`Runner` runs them; :func:`run_local`
and :func:`run_dask` yield the results in chunk order with at most a window of chunks in
flight, so a client that writes each result and drops it holds a bounded number of them
however many chunks there are. The same code runs on a LocalCluster (:func:`dask_client`
without an address) and on a remote scheduler: only the address changes. Dask is imported only
by these two functions.
"""

import collections
from concurrent.futures import CancelledError
import contextlib
import logging
import multiprocessing
import signal
import socket
import threading
import time
import uuid

from ..errors import Para2BodyError

DASK_TIMEOUT_S = 5.0
"""How long :func:`dask_client` tries to reach a scheduler, s."""

LOCAL_DASK_WORKERS = 2
"""Worker processes of the LocalCluster of ``--dask local``."""

CONNECT_GRACE_S = 0.25
"""How long past its own timeout the Dask client may take to connect before it is given up, s."""

CLOSE_TIMEOUT_S = 5.0
"""How long closing the Dask client (and the LocalCluster) may take, s."""


def chunk_size(total, parallelism, widest):
    """
    Return the items per chunk of ``total`` items run ``parallelism`` at a time: the one rule.

    As wide as it can be up to ``widest`` (a wide chunk spreads the engine's per-call cost over
    more items), with at least two chunks per worker when there are several (so that a worker
    that finishes early takes the next one instead of waiting for a slower one); one worker
    takes the items in as few chunks as that allows.
    """
    per_worker = 1 if parallelism <= 1 else 2
    return max(1, min(widest, -(-total // (per_worker * max(1, parallelism)))))


def chunk_bounds(total, size):
    """Return ``[(lo, hi)]`` of consecutive chunks of at most ``size`` of ``total`` items."""
    return [(lo, min(lo + size, total)) for lo in range(0, total, size)]


def interleaved(total, size):
    """
    Return ``(order, bounds)``: chunks of at most ``size`` items that take every k-th item.

    Chunk j of k holds items j, j + k, j + 2k ... (positions ``order[lo:hi]`` of its bounds),
    so that each chunk gets a mix of the short and long runs of a list sorted by kind.
    """
    count = -(-total // size) if total else 0
    order, bounds = [], []
    for j in range(count):
        lo = len(order)
        order.extend(range(j, total, count))
        bounds.append((lo, len(order)))
    return order, bounds


def _ordered(submit, result, tasks, window):
    """Yield ``result(submit(task))`` in task order, with at most ``window`` tasks submitted."""
    pending = collections.deque()
    for task in tasks:
        pending.append(submit(task))
        if len(pending) >= window:
            yield result(pending.popleft())
    while pending:
        yield result(pending.popleft())


_SHARED = None
"""What forked workers inherit: the plan of the run."""


def _worker_signals():
    """
    Leave the stopping to the parent: a worker ignores SIGINT and dies on SIGTERM.

    A Ctrl-C reaches the whole process group; the parent, which turns it into one line and the
    removal of its outputs, terminates the pool (SIGTERM) on its way out. Without this each
    worker would print the traceback of its own KeyboardInterrupt.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _call_shared(task):
    function, lo, hi = task
    return function(_SHARED, lo, hi)


def run_local(function, plan, bounds, workers=1):
    """
    Yield ``function(plan, lo, hi)`` of each of ``bounds`` in order, on ``workers`` processes.

    The workers are forked (they inherit ``plan``); each has at most two chunks queued.
    """
    global _SHARED
    bounds = list(bounds)
    workers = max(1, min(workers, len(bounds)))
    if workers == 1:
        for lo, hi in bounds:
            yield function(plan, lo, hi)
        return
    _SHARED = plan
    try:
        with multiprocessing.get_context('fork').Pool(workers, _worker_signals) as pool:
            yield from _ordered(
                lambda b: pool.apply_async(_call_shared, ((function, *b),)),
                lambda pending: pending.get(), bounds, 2 * workers)
    finally:
        _SHARED = None


def _dask_environ():
    """Clear the nanny's MALLOC_TRIM_THRESHOLD_ (it slows the batch engines ~1.7x)."""
    import dask
    # None unsets a variable (a config update merges dicts: a key left out stays as it was).
    dask.config.set({'distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_': None})


class DaskError(Para2BodyError, RuntimeError):
    """The Dask cluster cannot be reached or started, or was lost; the message is one line."""

    def __init__(self, message, lost=False):
        """Say what happened; ``lost``: the scheduler went away during the run."""
        super().__init__(message)
        self.lost = lost


def _first_line(error):
    return (str(error).strip().splitlines() or [type(error).__name__])[0]


def _probe(address, timeout):
    """
    Refuse, within ``timeout`` s, a TCP address that accepts connections but says nothing.

    A Dask scheduler sends its handshake as soon as it accepts a connection; Dask's client
    waits for it without a time limit, so a silent listener would hang it. A refused
    connection is left to the client (it retries until its timeout: a scheduler starting up).

    :raises DaskError: for a listener silent for ``timeout`` s, or one that hangs up at once.
    """
    scheme, _, location = address.rpartition('://')
    host, _, port = location.rpartition(':')
    if scheme not in ('', 'tcp') or not port.isdigit():
        return
    deadline = time.monotonic() + timeout
    try:
        conn = socket.create_connection((host.strip('[]'), int(port)), timeout=timeout)
    except OSError:
        return
    with conn:
        conn.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            data = conn.recv(1)
        except socket.timeout:
            raise DaskError(f'the Dask scheduler at {address!r} accepts connections but says '
                            f'nothing within {timeout:g} s: is it a Dask scheduler?') from None
        except OSError as error:
            raise DaskError(f'cannot reach the Dask scheduler at {address!r}: '
                            f'{_first_line(error)}') from None
    if not data:
        raise DaskError(f'{address!r} closed the connection without a Dask handshake: is it a '
                        'Dask scheduler?')


def dask_client(address=None, workers=LOCAL_DASK_WORKERS, timeout=DASK_TIMEOUT_S):
    """
    Return ``(client, cluster)``: a client of the scheduler at ``address``, or of a LocalCluster.

    ``address`` ``None`` starts an in-process LocalCluster of ``workers`` single-threaded worker
    processes (its caller's script needs an ``if __name__ == '__main__':`` guard); ``cluster``
    is then the LocalCluster to close after the client, else ``None``.

    :raises DaskError: for an unreachable scheduler (within ``timeout`` s).
    """
    _dask_environ()
    from dask.distributed import Client, LocalCluster
    if address is None:
        # Everything on loopback; the scheduler's HTTP server (dashboard_address=None would take
        # port 8787, which another cluster may hold) on a free loopback port. Its processes log
        # errors only: the tasks a stopped run cancels are no warning to its user.
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host='127.0.0.1', dashboard_address='127.0.0.1:0',
                               silence_logs=logging.ERROR)
        return Client(cluster), cluster
    start = time.monotonic()
    _probe(address, timeout)
    left = max(0.5, timeout - (time.monotonic() - start))
    # Dask's client reads the scheduler's handshake without a time limit: a listener that sends
    # a few bytes and then nothing would hang it. It connects in a thread of its own; past the
    # deadline the command goes on without it (the thread, a daemon, is left behind).
    outcome = []

    def connect():
        try:
            outcome.append(Client(address, timeout=left))
        except BaseException as error:  # noqa: BLE001 - handed to the waiting thread
            outcome.append(error)
    thread = threading.Thread(target=connect, name='dask-connect', daemon=True)
    thread.start()
    thread.join(left + CONNECT_GRACE_S)
    if not outcome:
        raise DaskError(f'the Dask scheduler at {address!r} did not complete its handshake '
                        f'within {timeout:g} s: is it a Dask scheduler?')
    if isinstance(outcome[0], (OSError, TimeoutError, ValueError)):
        raise DaskError(f'cannot reach the Dask scheduler at {address!r} within '
                        f'{timeout:g} s: {_first_line(outcome[0])}') from None
    if isinstance(outcome[0], BaseException):
        raise outcome[0]
    return outcome[0], None


def run_dask(function, plan, bounds, client, name='chunk'):
    """
    Yield ``function(plan, lo, hi)`` of each of ``bounds`` in order, computed on a Dask cluster.

    The plan is scattered to every worker once; one task per chunk, retried on another worker
    if its worker dies (``retries``), with twice as many chunks in flight as the cluster has
    worker threads (at least 4): the rest are submitted as results come back in order.

    :raises DaskError: (``lost``) when the scheduler goes away during the run.
    """
    where = getattr(getattr(client, 'scheduler', None), 'address', None) or 'its address'

    def lost(error):
        why = getattr(error, 'reason', None) if isinstance(error, CancelledError) else None
        why = why or _first_line(error)
        return DaskError(f'lost the Dask scheduler at {where!r} during the run ({why})',
                         lost=True)
    try:
        handle = client.scatter(plan, broadcast=True)
        threads = sum(client.nthreads().values())
    except (OSError, TimeoutError, CancelledError) as error:
        raise lost(error) from None
    run = uuid.uuid4().hex  # task keys of this run only: a cluster never hands back old results

    def submit(b):
        lo, hi = b
        return client.submit(function, handle, lo, hi, pure=False, retries=3,
                             key=f'{name}-{run}-{lo}-{hi}')

    def result(future):
        try:
            value = future.result()
        except (OSError, TimeoutError, CancelledError) as error:
            raise lost(error) from None
        future.release()
        return value
    yield from _ordered(submit, result, list(bounds), max(4, 2 * threads))


def add_options(parser, workers_help, workers_default=1):
    """
    Add ``--workers N | --dask-scheduler ADDR | --dask local`` (one of them) to ``parser``.

    :func:`Runner.from_args` reads them back.
    """
    from .. import cli
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--workers', type=cli.worker_count, default=None,
                       help=f'{workers_help} (0: one per CPU; default {workers_default})')
    where.add_argument('--dask-scheduler', metavar='ADDR',
                       help='run the chunks on the Dask scheduler at ADDR (tcp://HOST:PORT)')
    where.add_argument('--dask', choices=('local',),
                       help=f'start an in-process Dask LocalCluster ({LOCAL_DASK_WORKERS} '
                            'workers)')
    parser.set_defaults(workers_default=workers_default)


class Runner:
    """
    Where a command's chunks run: ``workers`` local processes, or a Dask cluster.

    Use as a context manager: entering connects to the scheduler (or starts the LocalCluster)
    and raises :class:`DaskError` when it cannot; leaving closes the client and the cluster.
    """

    def __init__(self, workers=1, address=None, local_dask=False):
        """
        Run on ``workers`` processes (``0``: one per CPU), or on Dask at ``address``/local.

        :raises ValueError: for a worker count that is not a whole number >= 0 (one line).
        """
        import numbers
        import os
        if isinstance(workers, bool) or not (isinstance(workers, numbers.Integral)
                                             and workers >= 0):
            raise ValueError(f'workers = {workers!r} is out of range: accepted an integer >= 0 '
                             '(0: one per CPU)')
        self.workers = (os.cpu_count() or 1) if workers == 0 else int(workers)
        self.address = address
        self.dask = bool(address) or local_dask
        self.client = self.cluster = None

    @classmethod
    def from_args(cls, args):
        """Return the Runner of the options of :func:`add_options`."""
        workers = args.workers if args.workers is not None else args.workers_default
        return cls(workers, args.dask_scheduler, args.dask == 'local')

    def __enter__(self):
        """Connect to Dask if asked; return the Runner."""
        if self.dask:
            self.client, self.cluster = dask_client(self.address)
        return self

    def __exit__(self, *exc):
        """
        Close the Dask client and the LocalCluster, within a few seconds, quietly.

        After a lost scheduler (or a signal) Dask logs its reconnection attempts and their
        cancellation as tracebacks: the command has said what happened in one line, so logging
        is off while it closes.
        """
        if self.client is None and self.cluster is None:
            return
        logging.disable(logging.CRITICAL)
        try:
            for part in (self.client, self.cluster):
                if part is not None:
                    with contextlib.suppress(Exception):
                        part.close(timeout=CLOSE_TIMEOUT_S)
        finally:
            logging.disable(logging.NOTSET)
            self.client = self.cluster = None

    @property
    def parallelism(self):
        """Return how many chunks run at once: the local workers, or the Dask worker threads."""
        if self.client is not None:
            return max(1, sum(self.client.nthreads().values()))
        return self.workers

    def chunk_size(self, total, widest, given=None):
        """
        Return the items per chunk of ``total`` items on this runner (:func:`chunk_size`).

        :param widest: the widest chunk of the default.
        :param given: the user's chunk size (``--chunk-size``), taken as it is; ``None``: the
            default.
        """
        if given:
            return int(given)
        return chunk_size(total, self.parallelism, widest)

    def bounds(self, total, widest, given=None):
        """Return the chunks ``[(lo, hi)]`` of ``total`` items (:meth:`chunk_size` each)."""
        return chunk_bounds(total, self.chunk_size(total, widest, given))

    def chunks(self, function, plan, bounds, name='chunk'):
        """Yield ``function(plan, lo, hi)`` of each of ``bounds``, in order."""
        if self.client is not None:
            return run_dask(function, plan, bounds, self.client, name)
        return run_local(function, plan, bounds, self.workers)
