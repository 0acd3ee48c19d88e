"""``sweep`` on edge inputs: a result or a one-line error, no traceback (fuzz: real processes)."""

import json
import random
import subprocess
import sys

from helpers.in_process import run_main
import pytest

BIG = '9' * 400
TIMEOUT_S = 60


def _sweep(*args, timeout=TIMEOUT_S):
    return subprocess.run([sys.executable, '-m', 'para2body_ros.studies.sweep', *args],
                          capture_output=True, text=True, timeout=timeout)


def _sweep_here(*args, timeout=TIMEOUT_S):
    """``sweep`` in this process, for its refusals (a new process adds nothing to them)."""
    return run_main(['sweep', *args], timeout=timeout)


def _one_line_error(result, code=2):
    assert result.returncode == code, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('sweep: '), result.stderr
    assert 'Traceback' not in result.stderr
    return lines[0]


def _rows(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_gravity_off_runs_and_has_no_weight_ratio(tmp_path):
    out = tmp_path / 'g.jsonl'
    result = _sweep_here('--scan', 'gravity=0', '--dt', '0.05', '--t-end', '20', '--json',
                         str(out))
    assert result.returncode == 0 and not result.stderr, result.stderr
    row, = _rows(out)
    assert row['initial_tension_over_W_c'] is None  # W_c = m_c g = 0
    assert row['V_e_fps'] == 0.0 and row['status'] == 't_end' and row['class'] is None
    assert row['S_De_ft'] > 0 and row['peak_tension_lbf'] > 0
    # With the model's V_e (equilibrium_speed: 0) the equilibrium test cannot pass: said first.
    params = tmp_path / 'g.yaml'
    params.write_text('/**:\n  ros__parameters:\n    case: 11\n    gravity: 0.0\n'
                      '    equilibrium_speed: 0.0\n')
    result = _sweep_here('--params-file', str(params), '--dt', '0.05', '--t-end', '20', '--json',
                         str(out))
    assert result.returncode == 0, result.stderr
    assert result.stderr == ('sweep: note: 1 of 1 configurations have V_e = 0 (gravity off, no '
                             'equilibrium_speed given) and cannot reach equilibrium: they run to '
                             '--t-end 20 s\n')
    assert _rows(out)[0]['initial_tension_over_W_c'] is None


def test_canopy_drag_off_has_an_infinite_penetration(tmp_path):
    out = tmp_path / 'c.jsonl'
    result = _sweep_here('--scan', 'canopy_drag_coefficient=0,0.7', '--dt', '0.05', '--t-end',
                         '20', '--json', str(out), '--csv', str(tmp_path / 'c.csv'))
    assert result.returncode == 0, result.stderr
    off, on = _rows(out)
    assert off['S_De_ft'] is None and off['V_e_fps'] is None and off['L'] == 0.0
    assert off['z_eq_over_SDe'] in (None, 0.0)
    assert on['S_De_ft'] == pytest.approx(42.21, rel=0.02)
    assert 'Infinity' not in out.read_text() and 'NaN' not in out.read_text()


@pytest.mark.parametrize('args, message', [
    (['--scan', 'line_length=1:2:5e-324'], "line_length: range '1:2:5e-324': inf values"),
    (['--scan', f'l={BIG}'], f"l: value '{'9' * 30}'... (400 characters) is "
                             'not finite'),
    (['--cases', BIG], 'case 999999999999999999999999999999... (400 characters) is out of '
                       'range: accepted 1 to 58'),
    (['--dt', '5e-324'], '--dt 4.94066e-324 s makes inf steps to --t-end 300 s: accepted at '
                         'most 3e+06 steps per run (--dt >= 0.0001 s, or a shorter --t-end)'),
    (['--dt', '1e-7'], '--dt 1e-07 s makes 3e+09 steps'),
    (['--dt', '1e-7', '--scan', 'l=80'], '--dt 1e-07 s makes 3e+09 steps'),
    (['--dt', '400'], '--dt 400 s is longer than --t-end 300 s'),
    (['--scan', 'l=1:1e9:1'], "l: range '1:1e9:1': 1e+09 values (step 1): accepted at most "
                              '1000000'),
    (['--scan', 'l=1:1000:1', '--scan', 'V_a=1:1000:1', '--scan', 't_f=1:1000:1'],
     'the grid has 1e+09 configurations: accepted at most 1000000'),
    (['--scan', 'l=20:220:1', '--scan', 't_f=1:30:0.01'],
     '583101 configurations x 300000 steps (--t-end 300 s / --dt 0.001 s) = 1.75e+11 steps: '
     'accepted at most 1e+10'),
    (['--workers', '100000'], "'100000' is out of range: accepted 0 (one per CPU) to"),
])
def test_edge_inputs_are_refused_before_any_work(args, message):
    assert message in _one_line_error(_sweep_here(*args, timeout=30))


@pytest.mark.parametrize('content, message', [
    (b'/**:\n  ros__parameters:\n    case: 1.0\n',
     'case = 1.0 has the wrong type: expected an integer, accepted 1 to 58'),
    (b'case: 1.0\n', 'case = 1.0 has the wrong type'),
    (f'/**:\n  ros__parameters:\n    line_length: {BIG}\n'.encode(),
     'line_length = 999999999999999999999999999999... (400 characters) is out of range: '
     'accepted (0, inf) m'),
    (b'/**:\n  ros__parameters:\n    filling_time: 1e7\n',
     "filling_time = '1e7' is a string (YAML reads it as text): write 1.0e7"),
    (b'\xff\xfe/**:\n', ', line 1: not UTF-8 text (byte 0xff): accepted UTF-8 text'),
    (b'/**: [\n', ', line 2: not valid YAML ('),
    (b'[' * 100_000, 'nested deeper than 32 levels: accepted at most 32'),
    (b'/**:\n  ros__parameters: 5\n', "ros__parameters of '/**' is not a mapping"),
    (b'/**:\n  ros__parameters:\n    case: 1\nother: 3\n',
     'is not a ROS params file: YAML file is not a valid ROS parameter file for node other'),
    (b'a: &a [1, 1, 1, 1, 1, 1, 1, 1]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a]\n'
     b'/**:\n  ros__parameters:\n    c: &c [*b, *b, *b, *b, *b, *b, *b, *b]\n'
     b'    d: [*c, *c, *c, *c, *c, *c, *c, *c]\n', "'c' is a nested list"),
    (b'- 1\n', 'holds no mapping of parameters'),
    (b'a:\n  ros__parameters:\n    filling_time: 3.0\n'
     b'/ns/b:\n  ros__parameters:\n    filling_time: 4.0\n',
     "nodes 'a' and '/ns/b' both set 'filling_time', to different values"),
    (b'/**:\n  ros__parameters:\n    publish_rate_hz: 50.0\n', 'sets neither case nor any field'),
])
def test_bad_params_files_give_one_line(tmp_path, content, message):
    path = tmp_path / 'params.yaml'
    path.write_bytes(content)
    line = _one_line_error(_sweep_here('--params-file', str(path), timeout=30))
    assert line.startswith(f'sweep: error: --params-file: {str(path)!r}') and message in line


def test_missing_params_file(tmp_path):
    line = _one_line_error(_sweep_here('--params-file', str(tmp_path / 'none.yaml')))
    assert 'cannot read' in line and 'No such file or directory' in line


def test_ros_params_files_read_as_sim_node_reads_them(tmp_path):
    from para2body_ros.physics import table1
    from para2body_ros.studies import scans
    path = tmp_path / 'node.yaml'
    # /** first, a node's own entries over it; a double below 1e-4 stays a double.
    path.write_text('sim_node:\n  ros__parameters:\n    filling_time: 16.0\n'
                    '/**:\n  ros__parameters:\n    case: 26\n    filling_time: 3.0\n'
                    '    cargo_drag_area: 0.00001\n    publish_rate_hz: 50.0\n')
    case, config = scans.base_from_params(path)
    assert case == 26 and config.filling_time == 16.0 and config.cargo_drag_area == 1e-5
    assert config.line_length == table1.case(26).line_length


def test_plain_sweeps_and_help_import_no_ros(tmp_path):
    plain = tmp_path / 'plain.yaml'
    plain.write_text('case: 11\n')
    code = ('import sys\nfrom para2body_ros.studies import sweep\n'
            'for argv in (["--help"], ["--cases", "1", "--dt", "0.05"], '
            f'["--params-file", {str(plain)!r}, "--dt", "0.05", "--t-end", "10"]):\n'
            '    try:\n        sweep.main(argv)\n    except SystemExit:\n        pass\n'
            'assert "rclpy" not in sys.modules\n')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=TIMEOUT_S)
    assert result.returncode == 0, result.stderr


# A seeded fuzzer: each input is cheap to run when valid (a coarse step, a short t_end), so the
# whole test stays within about 20 s on two cores.

NUMBERS = ['0', '-0', '-1', '5e-324', '1e-310', '1e308', '-1e308', 'inf', '-inf', 'nan', BIG,
           f'-{BIG}', '0x10', '1_0', '', ' ', '1e', '.', '١', '1.5', '80', '7']
NAMES = ['l', 't_f', 'Phi_0', 'W_c', 'k', 'mu', 'gravity', 'canopy_drag_coefficient',
         'line_length', 'air_density', 'V_e', 'L', 'zeta', '', '=']


PLAUSIBLE = {'l': '20:220:50', 't_f': '1,7,30', 'Phi_0': '-80:80:40', 'W_c': '100,3250',
             'k': '10,5000', 'mu': '0:10:5', 'gravity': '0,9.8', 'canopy_drag_coefficient':
             '0,0.7,5', 'line_length': '0.01,1000', 'air_density': '0.01,9'}


def _spec(rng, name):
    pick = rng.choice
    if name in PLAUSIBLE and rng.random() < 0.3:
        return PLAUSIBLE[name]
    form = rng.randrange(4)
    if form == 0:
        return pick(NUMBERS)
    if form == 1:
        return ','.join(pick(NUMBERS) for _ in range(rng.randrange(1, 4)))
    if form == 2:
        return ':'.join(pick(NUMBERS) for _ in range(rng.choice((2, 3, 3, 3, 4))))
    return f'{pick(["1", "20", "0.5"])}:{pick(["2", "220", "30"])}:{pick(NUMBERS)}'


def _params(rng, path):
    value = rng.choice(NUMBERS[:12] + ['1.0', 'true', '"7"', '[1, 2]', '[[1]]', 'null', '{}',
                                       '1e7', '.inf', '.nan', '0.00001'])
    key = rng.choice(['case', 'filling_time', 'line_length', 'gravity', 'momentum_form',
                      'canopy_drag_coefficient', 'publish_rate_hz', 'bogus'])
    if rng.random() < 0.5:
        text = f'/**:\n  ros__parameters:\n    {key}: {value}\n'
    else:
        text = f'{key}: {value}\n'
    data = text.encode()
    if rng.random() < 0.15:
        data = data[:rng.randrange(len(data))] + bytes([rng.randrange(256)]) \
            + data[rng.randrange(len(data)):]
    path.write_bytes(data)


def _fuzz_args(rng, tmp_path, k):
    args = []
    for _ in range(rng.randrange(3)):
        name = rng.choice(NAMES)
        args += ['--scan', f'{name}={_spec(rng, name)}']
    args += ['--dt', rng.choice(NUMBERS + ['0.5', '0.2']) if rng.random() < 0.4 else '0.2']
    args += ['--t-end', rng.choice(['4', '6', 'nan', BIG]) if rng.random() < 0.2 else '6']
    if rng.random() < 0.3:
        path = tmp_path / f'fuzz{k}.yaml'
        _params(rng, path)
        args += ['--params-file', str(path)]
    elif rng.random() < 0.3:
        args += ['--cases', rng.choice(['1-3', '0', '59', BIG, '1,,2', '3-1', '-', 'all'])]
    return args


def test_fuzzed_inputs_end_in_a_result_or_one_line(tmp_path):
    rng = random.Random(20261214)
    for k in range(30):
        args = _fuzz_args(rng, tmp_path, k)
        if '--cases' in args and 'all' in args:
            args[args.index('--dt') + 1] = '0.5'
        try:
            result = _sweep(*args, timeout=30)
        except subprocess.TimeoutExpired:
            pytest.fail(f'sweep hangs on {args}')
        assert 'Traceback' not in result.stderr, (args, result.stderr)
        assert result.returncode in (0, 1, 2), (args, result)
        if result.returncode:
            lines = result.stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith('sweep: '), (args, result.stderr)
