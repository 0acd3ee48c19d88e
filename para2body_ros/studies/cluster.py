"""
Where the chunks of a study run: in this process, on forked local processes, or on Dask.

A study (``montecarlo``, ``sweep --scan``) splits its work into wide chunks ``[lo, hi)`` of
one shared plan and calls ``function(plan, lo, hi)`` for each, a module-level function whose
result depends only on the plan and the bounds. :func:`run_local` and :func:`run_dask` yield
the results in chunk order with at most a window of chunks in flight, so a client that writes
each result and drops it holds a bounded number of them however many chunks there are. The
same code runs on a LocalCluster (:func:`dask_client` without an address) and on a remote
scheduler: only the address changes. Dask is imported only by these two functions.
"""

import collections
import multiprocessing
import uuid

DASK_TIMEOUT_S = 5.0
"""How long :func:`dask_client` tries to reach a scheduler, s."""

LOCAL_DASK_WORKERS = 2
"""Worker processes of the LocalCluster of ``--dask local``."""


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
        with multiprocessing.get_context('fork').Pool(workers) as pool:
            yield from _ordered(
                lambda b: pool.apply_async(_call_shared, ((function, *b),)),
                lambda pending: pending.get(), bounds, 2 * workers)
    finally:
        _SHARED = None


def _dask_environ():
    """Clear the nanny's MALLOC_TRIM_THRESHOLD_ (it slows the batch engines ~1.7x)."""
    import dask
    environ = dict(dask.config.get('distributed.nanny.pre-spawn-environ', default={}) or {})
    environ.pop('MALLOC_TRIM_THRESHOLD_', None)
    dask.config.set({'distributed.nanny.pre-spawn-environ': environ})


class DaskError(RuntimeError):
    """The Dask cluster cannot be reached or started; the message is one line."""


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
        # port 8787, which another cluster may hold) on a free loopback port.
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host='127.0.0.1', dashboard_address='127.0.0.1:0')
        return Client(cluster), cluster
    try:
        return Client(address, timeout=timeout), None
    except (OSError, TimeoutError, ValueError) as error:
        first = (str(error).strip().splitlines() or [type(error).__name__])[0]
        raise DaskError(f'cannot reach the Dask scheduler at {address!r} within '
                        f'{timeout:g} s: {first}') from None


def run_dask(function, plan, bounds, client, name='chunk'):
    """
    Yield ``function(plan, lo, hi)`` of each of ``bounds`` in order, computed on a Dask cluster.

    The plan is scattered to every worker once; one task per chunk, retried on another worker
    if its worker dies (``retries``), with twice as many chunks in flight as the cluster has
    worker threads (at least 4): the rest are submitted as results come back in order.
    """
    handle = client.scatter(plan, broadcast=True)
    run = uuid.uuid4().hex  # task keys of this run only: a cluster never hands back old results
    threads = sum(client.nthreads().values())

    def submit(b):
        lo, hi = b
        return client.submit(function, handle, lo, hi, pure=False, retries=3,
                             key=f'{name}-{run}-{lo}-{hi}')

    def result(future):
        value = future.result()
        future.release()
        return value
    yield from _ordered(submit, result, list(bounds), max(4, 2 * threads))
