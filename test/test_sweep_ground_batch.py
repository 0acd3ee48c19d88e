"""``sweep --to-ground`` on the spatial batch engine: the single-case core's numbers, any split."""

import json

import pytest

PROFILE = 'altitude_m,speed_mps,from_deg\n0,2,250\n80,6,270\n200,9,300\n'

GRID = ('--cases', '1,11', '--to-ground', '--release-altitude', '150', '--dt', '0.02',
        '--turbulence', 'light', '--target-x', '120', '--target-y', '-10',
        '--scan', 'wind_north=-3,2', '--scan', 'heading=0,0.7', '--scan', 'turbulence_seed=0,4',
        '--progress', 'off')


def _rows(run_main, tmp_path, name, *args):
    # sweep's main in this process: test_sweep starts the command for real.
    out = tmp_path / f'{name}.jsonl'
    result = run_main(['sweep', *args, '--json', out], timeout=600)
    result.check()
    return out.read_text()


def _close(a, b, where):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _close(a[key], b[key], f'{where}.{key}')
    elif isinstance(a, float) and isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-9), where
    else:
        assert a == b, where


@pytest.fixture
def profile(tmp_path):
    path = tmp_path / 'profile.csv'
    path.write_text(PROFILE)
    return path


def test_the_batch_engine_gives_the_single_case_cores_drops(run_main, tmp_path, profile):
    args = (*GRID, '--wind-profile', profile, '--engine', 'batch')
    batch = _rows(run_main, tmp_path, 'batch', *args)
    single = _rows(run_main, tmp_path, 'single', *GRID, '--wind-profile', profile, '--engine',
                   'single', '--workers', '2')
    batch_rows = [json.loads(line) for line in batch.splitlines()]
    single_rows = [json.loads(line) for line in single.splitlines()]
    assert len(batch_rows) == 2 * 8
    assert all(r['status'] == 'landed' for r in batch_rows)
    assert sum(r['state_5s'] is not None for r in batch_rows) == len(batch_rows)
    assert any(r['class'] is not None for r in batch_rows)  # some reach equilibrium
    for k, (a, b) in enumerate(zip(batch_rows, single_rows)):
        _close(a, b, f'row {k}')
    # (Chunking, workers and Dask change nothing: test_montecarlo and test_sweep_dask.)


def test_drops_of_different_bounds_in_one_chunk(run_main, tmp_path):
    # Cargo masses give each drop its own bound (twice the fall time + 60 s): the chunk flies
    # one batch per bound.
    args = ('--cases', '1', '--to-ground', '--release-altitude', '100', '--dt', '0.02',
            '--scan', 'cargo_mass=500,2000,6000', '--scan', 'wind_east=0,4', '--progress', 'off')
    batch = [json.loads(line) for line in _rows(run_main, tmp_path, 'b', *args, '--engine',
                                                'batch').splitlines()]
    single = [json.loads(line) for line in _rows(run_main, tmp_path, 's', *args, '--engine',
                                                 'single').splitlines()]
    assert len({round(r['time_of_fall_s'], 6) for r in batch}) == 3
    assert all(r['status'] == 'landed' for r in batch)
    for k, (a, b) in enumerate(zip(batch, single)):
        _close(a, b, f'row {k}')


def test_auto_flies_large_groups_on_the_batch_engine(run_main, tmp_path):
    # Two bounds (cargo masses) of 41 drops each: auto flies both groups as batches, so its
    # output is --engine batch's to the byte, and the single-case core's to 1e-9.
    args = ('--cases', '1', '--to-ground', '--release-altitude', '60', '--dt', '0.05',
            '--scan', 'cargo_mass=2000,2100', '--scan', 'wind_east=-5:5:0.25', '--progress',
            'off', '--workers', '2')
    auto = _rows(run_main, tmp_path, 'auto', *args)
    assert auto == _rows(run_main, tmp_path, 'batch', *args, '--engine', 'batch',
                         '--chunk-size', '7')
    single = _rows(run_main, tmp_path, 'single', *args, '--engine', 'single')
    rows = [json.loads(line) for line in auto.splitlines()]
    assert len(rows) == 82 and all(r['status'] == 'landed' for r in rows)
    for k, (a, b) in enumerate(zip(rows, (json.loads(line) for line in single.splitlines()))):
        _close(a, b, f'row {k}')


STAGED = """\
/**:
  ros__parameters:
    case: 1
    reefing_stage_ratios: [0.0, 0.3]
    reefing_stage_cut_delays: [1.5, 4.0]
    reefing_stage_fill_times: [2.0, 3.0]
    reefing_stage_growths: [2.0, 2.0]
"""


def test_a_staged_canopy_reports_each_stages_peak_on_either_engine(run_main, tmp_path):
    params = tmp_path / 'staged.yaml'
    params.write_text(STAGED)
    args = ('--params-file', params, '--to-ground', '--release-altitude', '300', '--dt', '0.01',
            '--scan', 'wind_east=0,3', '--progress', 'off')
    rows = {}
    for engine in ('batch', 'single'):
        csv_path = tmp_path / f'{engine}.csv'
        rows[engine] = [json.loads(line) for line in _rows(
            run_main, tmp_path, engine, *args, '--engine', engine, '--csv', csv_path).splitlines()]
        header = csv_path.read_text().splitlines()[0].split(',')
        assert header[-5:] == ['stage_1_cut_time_s', 'stage_2_cut_time_s',
                               'stage_1_peak_tension_lbf', 'stage_2_peak_tension_lbf',
                               'stage_3_peak_tension_lbf'], header
    for k, (a, b) in enumerate(zip(rows['batch'], rows['single'])):
        _close(a, b, f'row {k}')
    for row in rows['batch']:
        assert (row['stage_1_cut_time_s'], row['stage_2_cut_time_s']) == pytest.approx(
            (1.5, 4.0), abs=0.011)
        peaks = [row[f'stage_{j}_peak_tension_lbf'] for j in (1, 2, 3)]
        assert all(p > 0.0 for p in peaks), peaks
        assert max(peaks) == row['peak_tension_lbf']
        assert len(set(peaks)) == 3, peaks


def test_the_reports_single_stage_adds_no_stage_keys(run_main, tmp_path):
    (row,) = [json.loads(line) for line in _rows(
        run_main, tmp_path, 'one', '--cases', '1', '--to-ground', '--release-altitude', '150',
        '--dt', '0.02', '--progress', 'off').splitlines()]
    assert row['status'] == 'landed'
    assert not [key for key in row if key.startswith('stage_')], row
