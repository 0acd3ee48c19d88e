"""
The one fan-out (studies/cluster.py): its chunk rule, and results that do not depend on it.

Scans (``sweep``, ``figures``, ``optimize``) and robust optimisations run their chunks through
:class:`~para2body_ros.studies.cluster.Runner`; every way of splitting them gives the numbers
of one batch over everything, bit for bit. (Monte Carlo, whose chunks are drops to the ground:
the same property in test_montecarlo.py, on forked workers and Dask too; each command's Dask
options: test_montecarlo.py and test_sweep_dask.py.)
"""

import dataclasses

import numpy as np
from para2body_ros.physics import batch, table1
from para2body_ros.studies import cluster, optimize, scans
from para2body_ros.studies import dispersions as disp
import pytest

FIELDS = ('status', 't_eq', 't_final', 'steps', 'peak_tension', 'peak_tension_time',
          'theta_max', 'initial_tension', 'state_eq', 'state_final', 'probe_state', 'probe_t')


@pytest.mark.parametrize('total, parallelism, widest, size', [
    (10_000, 2, 5000, 2500), (1_000_000, 2, 5000, 5000), (600, 1, 5000, 600),
    (9_000, 1, 5000, 5000), (3, 4, 5000, 1), (0, 2, 10, 1), (58, 2, 2000, 15)])
def test_the_chunk_rule(total, parallelism, widest, size):
    assert cluster.chunk_size(total, parallelism, widest) == size
    runner = cluster.Runner(parallelism)
    assert runner.chunk_size(total, widest) == size
    assert runner.chunk_size(total, widest, given=7) == 7
    bounds = runner.bounds(total, widest)
    assert [lo for lo, _ in bounds] == list(range(0, total, size))
    assert sum(hi - lo for lo, hi in bounds) == total


@pytest.mark.parametrize('total, size', [(1, 1), (10, 3), (58, 15), (7, 7), (100, 9)])
def test_interleaved_chunks_take_every_item_once(total, size):
    order, bounds = cluster.interleaved(total, size)
    assert sorted(order) == list(range(total))
    assert all(0 < hi - lo <= size for lo, hi in bounds)
    k = len(bounds)
    for j, (lo, hi) in enumerate(bounds):
        assert order[lo:hi] == list(range(j, total, k))


def _configs():
    base = table1.case(1)
    return [dataclasses.replace(base, filling_time=t_f, line_length=l_m)
            for t_f in np.linspace(1.0, 20.0, 7) for l_m in np.linspace(10.0, 60.0, 3)]


def test_a_scan_is_the_same_for_any_chunking_and_worker_count():
    configs = _configs()
    plan = scans.ScanPlan(configs, 0.04, 90.0, 5.0, 5.0)
    whole = batch.run(configs, plan.dt, t_end=plan.t_end, t_min=plan.t_min,
                      probe_time=plan.probe_time)
    seen = []
    for workers, given in ((1, None), (1, 4), (2, None), (2, 5), (3, 1)):
        with cluster.Runner(workers) as runner:
            result = scans.run_scan(runner, plan, given, lambda d, n: seen.append((d, n)))
        for name in FIELDS:
            assert np.array_equal(getattr(whole, name), getattr(result, name),
                                  equal_nan=True), (workers, given, name)
        assert result.approach == whole.approach and result.errors == whole.errors
        assert seen[-1] == (len(configs), len(configs))


@pytest.mark.system  # forks workers for some 20 s
def test_a_robust_optimisation_is_the_same_on_any_worker_count():
    # 5 candidates x 3 drops on 2 workers: chunks of 4 drops, so candidates straddle chunks.
    kwargs = {'dispersions': [disp.parse('release_speed=normal:1')], 'samples': 3, 'seed': 5,
              'release_altitude': 300.0, 'dt': 0.05, 'refinements': 1, 'fine_points': 3}
    one = optimize.robust(table1.case(1), (3.0, 7.0), 1.0, workers=1, **kwargs)
    two = optimize.robust(table1.case(1), (3.0, 7.0), 1.0, workers=2, **kwargs)
    assert one == two
    assert len(one['scans'][0]['candidates']) == 5
