"""``figures`` from a small scan: the PNG files, and the data behind them."""

import subprocess
import sys

from para2body_ros.studies import figures
import pytest

PNG = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp('figures')
    settings = figures.Settings.quick(workers=2)
    settings.fill_step_s = 0.25  # fine enough in t_f to resolve the L = 1.9 optimum
    return out, figures.make_figures(str(out), settings)


def test_every_figure_is_a_non_empty_png(made):
    out, data = made
    for name in figures.FIGURES:
        path = out / f'{name}.png'
        assert path.stat().st_size > 10_000, name
        assert path.read_bytes()[:8] == PNG, name
    assert set(figures.FIGURES) <= set(data)


def test_fig7_optimum_opening_time(made):
    _, data = made
    groups = {round(g['L'], 1): g for g in data['fig7']['groups']}
    assert sorted(groups) == [1.0, 1.9, 2.7, 3.4, 5.3]
    # L = 1.9: an interior optimum, below every Table I point of the group.
    short = groups[1.9]
    assert short['minimum']['interior']
    assert 4.0 < short['minimum']['x'] < 8.0
    assert short['minimum']['z'] < min(short['points']['z_eq_ft'])
    # L = 1.0: altitude loss only grows with t_f (the scan's minimum is its shortest t_f).
    assert groups[1.0]['minimum']['index'] == 0
    # The optimum moves to longer t_f as L grows (same parachute and cargo).
    assert short['minimum']['x'] < groups[3.4]['minimum']['x'] < groups[5.3]['minimum']['x']


def test_fig5_loss_grows_with_line_length_and_asymptotic_below_1_5(made):
    _, data = made
    scan = data['fig5']['scan']
    pairs = sorted(zip(scan['L'], scan['z_eq_ft'], scan['class']))
    assert pairs[-1][1] > 3 * pairs[0][1]
    assert all(c == 'asymptotic' for L, _, c in pairs if L < 1.4)
    assert all(c == 'oscillatory' for L, _, c in pairs if L > 2.6)
    points = data['fig5']['points']
    assert points['case'][points['z_eq_ft'].index(max(points['z_eq_ft']))] == 23


def test_trajectory_figures_show_the_report_cases(made):
    _, data = made
    assert [t['case'] for t in data['fig8']['trajectories']] == [12, 11, 16]
    losses = [t['z_eq_ft'] for t in data['fig8']['trajectories']]
    assert losses[1] < losses[0] and losses[1] < losses[2]  # t_f = 7 s beats 3 s and 13 s
    assert data['fig10']['trajectories'][1]['Phi_0_deg'] == pytest.approx(-30.0)
    climbing = data['fig10']['trajectories'][1]
    assert min(climbing['z_ft']) < -50.0  # the climbing release first gains altitude


def test_cli_rejects_an_unknown_figure(tmp_path):
    result = subprocess.run([sys.executable, '-m', 'para2body_ros.studies.figures',
                             '--only', 'fig3', '--out', str(tmp_path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "figures: error: --only: 'fig3' is not a figure" in result.stderr


@pytest.mark.parametrize('args, message', [
    (['--dt', '0'], "argument --dt: '0' is out of range: accepted (0, inf) s"),
    (['--dt', '1e-7'], '--dt 1e-07 s makes 3e+09 steps to t_end 300 s: accepted at most'),
    (['--workers', '-1'], "argument --workers: '-1' is out of range: accepted 0 (one per CPU)"),
    (['--json', '/nonexistent/dir/f.json'], "--json: cannot write '/nonexistent/dir/f.json'"),
    (['--out', __file__], 'is a file: accepted a folder'),
])
def test_cli_refuses_bad_options_before_any_work(run_main, args, message):
    result = run_main(['figures', *args], timeout=60)  # (in-process)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('figures: error: ') and message in lines[0]
