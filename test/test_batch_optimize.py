"""``optimize``: an interior optimum opening time for case 11's line, honestly bracketed."""

import subprocess
import sys

from para2body_ros.physics import table1
from para2body_ros.physics.units import FT
from para2body_ros.studies import optimize
import pytest


def test_case_11_group_has_an_interior_optimum():
    report = optimize.optimize(table1.case(11), (1.0, 30.0), 0.5, dt=0.02, workers=2,
                               refinements=2, fine_points=11)
    assert report['t_f_interior']
    assert 5.0 < report['t_f_s'] < 6.5
    # Better than every Table I case of the group (cases 11-16, best 356 ft at t_f = 7 s).
    assert report['z_eq_ft'] < 350.0
    # The neighbours show the step: just shorter t_f costs one more oscillation.
    shorter = [z for t, z, _ in report['fine_neighbours'] if t < report['t_f_s']]
    assert shorter and max(shorter) - report['z_eq_ft'] > 40.0
    assert report['coarse_neighbours'][0][0] < report['t_f_s']


def test_short_line_has_its_optimum_at_the_bounds():
    report = optimize.optimize(table1.case(46), (2.0, 8.0), 1.0, l_range=(30 * FT, 60 * FT),
                               l_step=15 * FT, dt=0.04, refinements=1, fine_points=5)
    assert not report['t_f_interior'] and report['t_f_s'] == 2.0
    assert report['l_interior'] is False and abs(report['l_ft'] - 30.0) < 1e-9


def test_cli_prints_the_optimum_and_rejects_bad_bounds():
    run = subprocess.run([sys.executable, '-m', 'para2body_ros.studies.optimize', '--cases', '11',
                          '--t-f', '4:8', '--step', '0.5', '--dt', '0.02'],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert 't_f optimum is interior' in run.stdout and '<- best' in run.stdout
    bad = subprocess.run([sys.executable, '-m', 'para2body_ros.studies.optimize', '--t-f', '8:4'],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2
    assert "argument --t-f: '8:4': accepted 0 < LOW < HIGH" in bad.stderr
    steps = subprocess.run([sys.executable, '-m', 'para2body_ros.studies.optimize',
                            '--t-f', '1:5:1'],
                           capture_output=True, text=True, timeout=60)
    assert steps.returncode == 2
    assert steps.stderr.strip() == "optimize: error: argument --t-f: '1:5:1' is not LOW:HIGH"


@pytest.mark.parametrize('args, message', [
    (['--cases', '0'], 'argument --cases: case 0 is out of range: accepted 1 to 58'),
    (['--step', '1e-300'], '--t-f 1:30 with --step 1e-300: 2.9e+301 values (step 1e-300): '
                           'accepted at most 100000'),
    (['--line-length', '1:1e9:0.001'], '--line-length: 1e+12 values (step 0.001): accepted at '
                                       'most 100000'),
    (['--dt', '5e-324'], '--dt 4.94066e-324 s makes inf steps to t_end 300 s'),
    (['--workers', 'x'], "argument --workers: 'x' is not an integer"),
    (['--json', '/nonexistent/dir/o.json'], "--json: cannot write '/nonexistent/dir/o.json'"),
    (['--aircraft-track', 'sideways'], "argument --aircraft-track: invalid choice: 'sideways' "
                                       "(choose from 'ground', 'air')"),
])
def test_cli_refuses_bad_options_before_any_work(run_main, args, message):
    result = run_main(['optimize', *args], timeout=60)  # (in-process)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('optimize: error: ') and message in lines[0]
