"""``sweep --scan``: parsing, bad ranges (exit 2, in-process), outputs and params files."""

import csv
import json
import subprocess
import sys

from helpers.in_process import run_main
from para2body_ros.physics import table1
from para2body_ros.physics.units import FT
from para2body_ros.studies import scans
from para2body_ros.studies.sweep import run_case
import pytest

REQUIRED = {'case', 'scan', 'status', 'error', 'L', 't_f_s', 'S_De_ft', 'V_e_fps', 'z_eq_ft',
            'z_eq_over_SDe', 't_eq_s', 'theta_max_deg', 'peak_tension_lbf',
            'peak_tension_time_s', 'class', 'state_5s'}


def _sweep(*args, timeout=120):
    return subprocess.run([sys.executable, '-m', 'para2body_ros.studies.sweep', *args],
                          capture_output=True, text=True, timeout=timeout)


def _sweep_here(*args, timeout=120):
    """``sweep`` in this process, for its refusals (a new process adds nothing to them)."""
    return run_main(['sweep', *args], timeout=timeout)


def test_ranges_lists_symbols_and_si_names():
    assert scans.parse_scan('l=20:220:5').values[-1] == 220.0
    assert len(scans.parse_scan('t_f=1:30:0.25').values) == 117
    assert scans.parse_scan('t_f=0.3:0.9:0.3').values == (0.3, 0.6, 0.9)
    assert scans.parse_scan('t_f=1:2:0.3').values == (1.0, 1.3, 1.6, 1.9)
    assert scans.parse_scan('l=40,80, 140').values == (40.0, 80.0, 140.0)
    by_symbol = scans.parse_scan('l=80')
    by_name = scans.parse_scan(f'line_length={80 * FT!r}')
    assert by_symbol.imperial and not by_name.imperial
    assert by_symbol.si(80.0) == pytest.approx(by_name.si(by_name.values[0]), rel=1e-15)
    base = [(11, table1.case(11))]
    a = scans.grid(base, [scans.parse_scan('Phi_0=30'), scans.parse_scan('t_f=3,5')])
    assert [p.values for p in a] == [(30.0, 3.0), (30.0, 5.0)]
    assert a[1].config.flight_path_angle == pytest.approx(0.5235987755982988)
    assert a[1].config.filling_time == 5.0


@pytest.mark.parametrize('args, message', [
    (['--scan', 'l=20:220:0'], "--scan: l: range '20:220:0': step 0 is out of range: "
                               'accepted > 0'),
    (['--scan', 'l=20:220:-5'], 'step -5 is out of range: accepted > 0'),
    (['--scan', 'l=220:20:5'], 'stop 20 is below start 220: accepted start <= stop'),
    (['--scan', 'zeta=1:2:1'], "--scan: unknown field 'zeta': accepted report symbols"),
    (['--scan', 'L=1:3:1'], "unknown field 'L': L = l / S_De is a result, not an input"),
    (['--scan', 'T_F=3'], "--scan: unknown field 'T_F'"),
    (['--scan', 't_f=0:3:1'], '--scan: t_f = 0 s is out of range: accepted (0, inf) s'),
    (['--scan', 'Phi_0=-90,0'], 'Phi_0 = -90 deg is out of range: accepted (-90, 90) deg'),
    (['--scan', 'filling_time=-1'], 'filling_time = -1 s is out of range: accepted (0, inf) s'),
    (['--scan', 'l=a:b:c'], "--scan: l: start 'a' is not a number"),
    (['--scan', 'l'], "--scan: 'l' is not NAME=SPEC"),
    (['--scan', 'V_r=300'], 'case 1, V_r = 300 fps: release_speed = 91.44 m/s is out of range'),
    (['--cases', '1', '--params-file', 'x.yaml'], '--cases and --params-file exclude each'),
    (['--params-file', '/nonexistent.yaml'],
     "--params-file: '/nonexistent.yaml': cannot read it (No such file"),
    (['--workers', '-1', '--scan', 'l=80'], "argument --workers: '-1' is out of range"),
    (['--engine', 'single', '--scan', 'l=80'], '--engine single runs plain --cases only'),
])
def test_bad_scans_exit_2_with_one_line(args, message):
    result = _sweep_here(*args)
    assert result.returncode == 2, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('sweep: error: '), result.stderr
    assert message in lines[0]


def test_scan_writes_json_lines_csv_and_a_progress_bar(tmp_path):
    out, table = tmp_path / 'scan.jsonl', tmp_path / 'scan.csv'
    result = _sweep('--cases', '1,11', '--scan', 't_f=5:8:1', '--dt', '0.01', '--json',
                    str(out), '--csv', str(table), '--progress', 'on', '--workers', '2')
    assert result.returncode == 0, result.stderr
    assert '100%' in result.stderr and '8/8' in result.stderr
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [(r['case'], r['scan']['t_f']) for r in rows] == [
        (c, t) for c in (1, 11) for t in (5.0, 6.0, 7.0, 8.0)]
    assert all(REQUIRED <= set(r) and r['status'] == 'equilibrium' for r in rows)
    # The batch engine's numbers are the single-case core's (case 11 is t_f = 7 s).
    single = run_case(11, dt=0.01)
    batch_row = rows[6]
    for key in ('z_eq_ft', 't_eq_s', 'theta_max_deg', 'peak_tension_lbf', 'L', 'S_De_ft'):
        assert batch_row[key] == pytest.approx(single[key], rel=1e-9, abs=1e-9), key
    assert batch_row['class'] == single['class']
    for key, value in single['state_5s'].items():
        assert batch_row['state_5s'][key] == pytest.approx(value, rel=1e-9, abs=1e-9), key
    with open(table, newline='') as stream:
        cells = list(csv.reader(stream))
    assert cells[0][:3] == ['t_f [s]', 'case', 'status'] and len(cells) == 9
    assert float(cells[7][cells[0].index('z_eq_ft')]) == pytest.approx(single['z_eq_ft'])
    printed = result.stdout.splitlines()
    assert printed[0].split()[:2] == ['case', 't_f'] and len(printed) == 9


def test_params_files_ros_and_plain(tmp_path):
    ros = tmp_path / 'node.yaml'
    ros.write_text('/**:\n  ros__parameters:\n    case: 26\n    release_altitude_m: 914.4\n'
                   '    filling_time: 16.0\n    publish_rate_hz: 50.0\n')
    case, config = scans.base_from_params(ros)
    assert case == 26 and config == table1.case(29)  # case 29 is case 26 with t_f = 16 s
    plain = tmp_path / 'plain.yaml'
    plain.write_text('line_length: 24.384\nmomentum_form: conservative\n')
    case, config = scans.base_from_params(plain)
    assert case is None and config == table1.case(11, momentum_form='conservative')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('line_lenght: 24.384\n')
    with pytest.raises(scans.ScanError, match="unknown key 'line_lenght'"):
        scans.base_from_params(bad)
    result = _sweep('--params-file', str(ros), '--scan', 'l=100,220', '--dt', '0.05')
    assert result.returncode == 0, result.stderr
    assert [line.split()[:2] for line in result.stdout.splitlines()[1:]] == [
        ['26', '100'], ['26', '220']]
    result = _sweep('--params-file', str(bad))
    assert result.returncode == 2 and "unknown key 'line_lenght'" in result.stderr
