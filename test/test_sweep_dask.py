"""``sweep --scan`` on Dask: a scheduler with two workers and ``--dask local``, bit for bit."""

import json
import time

from helpers.dask_cluster import free_port
import pytest

SCAN = ('--cases', '1,11', '--scan', 't_f=2:12:1', '--scan', 'l=40:120:40', '--dt', '0.02',
        '--progress', 'off')


def _sweep(run_exe, *args, timeout=300):
    return run_exe(['sweep', *args], timeout=timeout)


def test_a_scan_on_a_scheduler_two_workers_and_dask_local(run_exe, tmp_path, dask_cluster):
    _sweep(run_exe, *SCAN, '--json', tmp_path / 'local.jsonl', '--csv',
           tmp_path / 'local.csv').check()
    _sweep(run_exe, *SCAN, '--json', tmp_path / 'remote.jsonl', '--csv', tmp_path / 'remote.csv',
           '--dask-scheduler', dask_cluster.address, '--chunk-size', '5').check()
    _sweep(run_exe, *SCAN, '--json', tmp_path / 'dask.jsonl', '--dask', 'local',
           '--chunk-size', '13', '--progress', 'on').check()
    local = (tmp_path / 'local.jsonl').read_text()
    rows = [json.loads(line) for line in local.splitlines()]
    assert len(rows) == 2 * 11 * 3
    assert sum(r['status'] == 'equilibrium' for r in rows) > len(rows) // 2
    assert (tmp_path / 'remote.jsonl').read_text() == local
    assert (tmp_path / 'dask.jsonl').read_text() == local
    assert (tmp_path / 'remote.csv').read_text() == (tmp_path / 'local.csv').read_text()


GROUND = ('--cases', '1', '--to-ground', '--release-altitude', '50', '--progress', 'off')


@pytest.mark.parametrize('grid', [SCAN, GROUND])
def test_an_unreachable_scheduler_is_one_line_exit_2_nothing_written(run_exe, tmp_path, grid):
    port = free_port()
    start = time.monotonic()
    result = _sweep(run_exe, *grid, '--json', tmp_path / 'a.jsonl', '--csv', tmp_path / 'a.csv',
                    '--dask-scheduler', f'tcp://127.0.0.1:{port}', timeout=60)
    elapsed = time.monotonic() - start
    assert result.returncode == 2, str(result)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('sweep: error: --dask-scheduler: '), lines
    assert f'127.0.0.1:{port}' in lines[0] and 'within 5 s' in lines[0]
    assert not any(tmp_path.iterdir()), list(tmp_path.iterdir())
    # 5 s of connection timeout plus two interpreter starts on a loaded machine.
    assert elapsed < 10.0 + 20.0


def test_workers_and_dask_exclude_each_other(run_exe):
    result = _sweep(run_exe, *SCAN, '--workers', '2', '--dask', 'local', timeout=60)
    assert result.returncode == 2
    assert 'not allowed with argument' in result.stderr.strip().splitlines()[-1]
