"""The ``sweep`` command line, run as a real subprocess."""

import json
import subprocess
import sys

from helpers.in_process import run_main
from para2body_ros.studies.sweep import run_case
import pytest

REQUIRED = {'case', 'L', 't_f_s', 'S_De_ft', 'V_e_fps', 'z_eq_ft', 'z_eq_over_SDe', 't_eq_s',
            'theta_max_deg', 'peak_tension_lbf', 'peak_tension_time_s', 'class', 'state_5s'}


def _sweep(*args, timeout=300):
    return subprocess.run([sys.executable, '-m', 'para2body_ros.studies.sweep', *args],
                          capture_output=True, text=True, timeout=timeout)


def _sweep_here(*args, timeout=300):
    """``sweep`` in this process, for its refusals (a new process adds nothing to them)."""
    return run_main(['sweep', *args], timeout=timeout)


def test_json_lines_for_three_cases(tmp_path):
    out = tmp_path / 'sweep.jsonl'
    result = _sweep('--cases', '1,26,52', '--dt', '0.002', '--json', str(out))
    assert result.returncode == 0, result.stderr
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r['case'] for r in rows] == [1, 26, 52]
    for row in rows:
        assert REQUIRED <= set(row)
        assert row['class'] in ('asymptotic', 'slight', 'oscillatory')
        assert row['state_5s']['t_s'] == pytest.approx(5.0)
    assert rows[0] == run_case(1, dt=0.002)  # the CLI prints what the core computes
    assert rows[0]['S_De_ft'] == pytest.approx(42.21, rel=0.02)
    assert rows[2]['class'] == 'asymptotic' and rows[0]['class'] == 'oscillatory'
    printed = result.stdout.splitlines()
    assert printed[0].split()[:3] == ['case', 'L', 't_f']
    assert [line.split()[0] for line in printed[1:]] == ['1', '26', '52']


def test_all_cases_print_58_rows():
    result = _sweep('--cases', 'all', '--dt', '0.01')
    assert result.returncode == 0, result.stderr
    rows = result.stdout.splitlines()[1:]
    assert [int(line.split()[0]) for line in rows] == list(range(1, 59))


def test_momentum_form_option_changes_the_result():
    paper = run_case(2, dt=0.005)
    conservative = run_case(2, dt=0.005, momentum_form='conservative')
    assert conservative['momentum_form'] == 'conservative'
    assert conservative['state_5s'] != paper['state_5s']


@pytest.mark.parametrize('args, message', [
    (['--cases', '59'], 'case 59 is out of range: accepted 1 to 58'),
    (['--cases', '0,1'], 'case 0 is out of range'),
    (['--cases', 'x'], "case 'x' is not a number"),
    (['--cases', '5-3'], "case range '5-3' is empty"),
    (['--dt', '0'], "argument --dt: '0' is out of range: accepted (0, inf)"),
    (['--dt', 'nan'], "argument --dt: 'nan' is out of range"),
    (['--dt', 'abc'], "argument --dt: 'abc' is not a number: accepted (0, inf)"),
    (['--t-end', '1'], '--t-end: 1 s is out of range: accepted [5, inf) s'),
    (['--momentum-form', 'newton'], "invalid choice: 'newton'"),
    (['--bogus'], 'unrecognized arguments: --bogus'),
    (['--json', '/nonexistent/dir/x.jsonl'], "--json: cannot write '/nonexistent/dir/x.jsonl'"),
])
def test_bad_options_exit_2_with_one_line(args, message):
    result = _sweep_here(*args, timeout=120)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('sweep: error: '), result.stderr
    assert message in lines[0]


def test_a_run_without_equilibrium_has_no_class():
    result = run_case(1, dt=0.01, t_end=10.0)
    assert result['t_eq_s'] is None and result['z_eq_ft'] is None
    assert result['class'] is None
