"""
``sweep --to-ground``: drops from release to the ground in the wind.

The runs go through ``sweep``'s ``main`` in this process (a process of its own adds 1 s of
start-up to each and nothing to what is checked: test_sweep starts the command for real); the
fuzz campaign runs each input in a real process, under a wall-clock bound.
"""

import csv
import json
import math
import subprocess
import sys

from helpers.in_process import run_main
from para2body_ros.physics import EventKind, Simulator, table1
from para2body_ros.studies.sweep import run_case
import pytest

TIMEOUT_S = 600  # a bound on a hang, not a speed test: a kernel specialisation not yet in
# numba's cache compiles in the process (a minute or more on two loaded cores)
ALTITUDE_M = 457.2

REQUIRED = {'case', 'scan', 'status', 'error', 'L', 't_f_s', 'S_De_ft', 'V_e_fps', 'z_eq_ft',
            'z_eq_over_SDe', 't_eq_s', 'theta_max_deg', 'peak_tension_lbf',
            'peak_tension_time_s', 'class', 'state_5s', 'release_altitude_m', 'landing_east_m',
            'landing_north_m', 'time_of_fall_s', 'landing_speed_mps'}


def _sweep_process(*args, timeout=TIMEOUT_S):
    return subprocess.run([sys.executable, '-m', 'para2body_ros.studies.sweep', *args],
                          capture_output=True, text=True, timeout=timeout)


def _sweep(*args, timeout=TIMEOUT_S):
    """``sweep`` in this process (module docstring)."""
    return run_main(['sweep', *args], timeout=timeout)


def _rows(result, path):
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr
    return [json.loads(line) for line in path.read_text().splitlines()]


def _one_line_error(result, code=2):
    assert result.returncode == code, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('sweep: error: '), result.stderr
    assert 'Traceback' not in result.stderr
    return lines[0]


@pytest.fixture(scope='module')
def crosswind(tmp_path_factory):
    out = tmp_path_factory.mktemp('crosswind') / 'drops.jsonl'
    # --aircraft-track air: the drifting aircraft, whose release is the still-air one carried
    # by the wind (Galilean invariance below); test_physics_track checks the crabbing one.
    result = _sweep('--cases', '1', '--to-ground', '--release-altitude', str(ALTITUDE_M),
                    '--scan', 'wind_north=-5:5:5', '--aircraft-track', 'air', '--json', str(out))
    return result, _rows(result, out)


def _planar_landing(number, altitude):
    trajectory = Simulator(table1.case(number), initial_altitude=altitude).run(
        1e-3, stop_on=(EventKind.GROUND,))
    return trajectory.event(EventKind.GROUND)


def test_a_crosswind_from_either_side_gives_mirrored_drifts(crosswind):
    result, rows = crosswind
    assert [r['scan'] for r in rows] == [{'wind_north': v} for v in (-5.0, 0.0, 5.0)]
    assert all(REQUIRED <= set(r) and r['status'] == 'landed' for r in rows)
    assert all('miss_distance_m' not in r for r in rows)  # no target given
    left, calm, right = rows
    # Mirror: the lateral offsets are opposite, everything along the track the same.
    assert left['landing_north_m'] == pytest.approx(-right['landing_north_m'], rel=1e-12)
    assert left['landing_east_m'] == pytest.approx(right['landing_east_m'], rel=1e-12)
    assert left['time_of_fall_s'] == pytest.approx(right['time_of_fall_s'], rel=1e-12)
    assert left['landing_speed_mps'] == pytest.approx(right['landing_speed_mps'], rel=1e-12)
    # Galilean invariance: the air-relative flight is the still-air one, carried by the wind.
    assert right['landing_north_m'] == pytest.approx(5.0 * right['time_of_fall_s'], rel=1e-9)
    assert right['landing_east_m'] == pytest.approx(calm['landing_east_m'], rel=1e-9)
    assert right['time_of_fall_s'] == pytest.approx(calm['time_of_fall_s'], rel=1e-9)
    assert right['z_eq_ft'] == pytest.approx(calm['z_eq_ft'], rel=1e-9)
    assert right['state_5s']['y_c_ft'] == pytest.approx(-left['state_5s']['y_c_ft'], rel=1e-12)
    assert 'landed' in result.stdout.splitlines()[1]


def test_still_air_lands_on_the_track_where_the_planar_run_lands(crosswind):
    _, rows = crosswind
    calm = rows[1]
    ground = _planar_landing(1, ALTITUDE_M)
    assert abs(calm['landing_north_m']) < 1e-9
    assert calm['landing_east_m'] == pytest.approx(ground.sample.x_c, rel=1e-9)
    assert calm['time_of_fall_s'] == pytest.approx(ground.t, rel=1e-9)
    assert calm['landing_speed_mps'] == pytest.approx(ground.sample.speed_c, rel=1e-9)
    assert calm['release_altitude_m'] == ALTITUDE_M
    # The keys of the run to equilibrium keep their meaning: the planar core's numbers.
    planar = run_case(1)
    for key in ('L', 'S_De_ft', 'V_e_fps', 'initial_tension_over_W_c', 'z_eq_ft', 't_eq_s',
                'theta_max_deg', 'peak_tension_lbf', 'peak_tension_time_s'):
        assert calm[key] == pytest.approx(planar[key], rel=1e-9), key
    assert calm['class'] == planar['class']
    for key, value in planar['state_5s'].items():
        assert calm['state_5s'][key] == pytest.approx(value, rel=1e-9, abs=1e-9), key
    assert calm['state_5s']['y_c_ft'] == 0.0


def test_heading_turns_the_landing_point_and_a_target_gives_the_miss(tmp_path):
    out = tmp_path / 'heading.jsonl'
    rows = _rows(_sweep('--cases', '1', '--to-ground', '--scan', f'heading=0,{math.pi / 2!r}',
                        '--target-x', '100', '--target-y', '-20', '--dt', '0.01',
                        '--json', str(out)), out)
    east, north = rows
    distance = east['landing_east_m']
    assert distance > 50.0 and abs(east['landing_north_m']) < 1e-9
    assert north['landing_east_m'] == pytest.approx(0.0, abs=1e-9)
    assert north['landing_north_m'] == pytest.approx(distance, rel=1e-9)
    assert east['miss_distance_m'] == pytest.approx(math.hypot(distance - 100.0, 20.0))
    assert north['miss_distance_m'] == pytest.approx(math.hypot(100.0, distance + 20.0))


def test_a_profile_file_in_each_form_is_the_wind_it_tabulates(tmp_path):
    components = tmp_path / 'components.csv'
    components.write_text('# a steady 3 m/s wind from the west\naltitude_m,east_mps,north_mps\n'
                          '0,3,0\n2000,3,0\n')
    polar = tmp_path / 'polar.csv'
    polar.write_text('altitude_m,speed_mps,from_deg\n0,3,270\n2000,3,270\n')
    listed = tmp_path / 'profile.yaml'
    listed.write_text('- {altitude_m: 0, east_mps: 3, north_mps: 0}\n'
                      '- {altitude_m: 2000, east_mps: 3, north_mps: 0}\n')
    sheared = tmp_path / 'sheared.csv'
    sheared.write_text('altitude_m,east_mps,north_mps\n0,0,0\n500,0,6\n')
    common = ('--cases', '26', '--to-ground', '--release-altitude', '300', '--dt', '0.01')
    landings = {}
    for name, extra in (('constant', ('--scan', 'wind_east=3')),
                        ('components', ('--wind-profile', str(components))),
                        ('polar', ('--wind-profile', str(polar))),
                        ('yaml', ('--wind-profile', str(listed))),
                        ('cancelled', ('--wind-profile', str(components), '--scan',
                                       'wind_east=-3')),
                        ('still', ()),
                        ('sheared', ('--wind-profile', str(sheared)))):
        out = tmp_path / f'{name}.jsonl'
        (row,) = _rows(_sweep(*common, *extra, '--json', str(out)), out)
        landings[name] = (row['landing_east_m'], row['landing_north_m'], row['time_of_fall_s'])
    for name in ('components', 'polar', 'yaml'):
        assert landings[name] == pytest.approx(landings['constant'], rel=1e-9), name
    # A profile adds to the constant wind, as the node composes them.
    assert landings['cancelled'] == pytest.approx(landings['still'], rel=1e-9, abs=1e-9)
    still_east, _, fall = landings['still']
    # The sheared profile drifts the cargo north, by less than its top wind for the whole fall;
    # the shear couples into the along-track motion a little (the air-relative velocity changes).
    east, north, _ = landings['sheared']
    assert 0.0 < north < 6.0 * fall and abs(east - still_east) < 1.0


def test_shear_and_turbulence_are_seeded_and_the_same_on_any_worker_count(tmp_path):
    def run(workers):
        out = tmp_path / f'turbulent{workers}.jsonl'
        return _rows(_sweep('--cases', '1', '--to-ground', '--release-altitude', '200',
                            '--dt', '0.01', '--turbulence', 'moderate', '--scan', 'wind_east=5',
                            '--scan', 'wind_shear_exponent=0,0.143', '--scan',
                            'turbulence_seed=1,1,2', '--workers', str(workers), '--json',
                            str(out)), out)
    rows = run(1)
    assert rows == run(2)
    points = [(r['landing_east_m'], r['landing_north_m']) for r in rows]
    calm, sheared = points[:3], points[3:]
    for group in (calm, sheared):
        assert group[0] == group[1] and group[0] != group[2]  # one seed, one gust history
    # Above its 10 m reference height (most of the fall) the sheared wind is the stronger.
    assert sheared[0][0] > calm[0][0]


def test_csv_has_the_landing_columns(tmp_path):
    table = tmp_path / 'drops.csv'
    result = _sweep('--cases', '1,11', '--to-ground', '--dt', '0.01', '--target-y', '0',
                    '--csv', str(table))
    assert result.returncode == 0, result.stderr
    with table.open() as stream:
        rows = list(csv.DictReader(stream))
    assert [r['case'] for r in rows] == ['1', '11']
    for row in rows:
        assert float(row['landing_east_m']) > 0.0 and float(row['time_of_fall_s']) > 20.0
        assert float(row['miss_distance_m']) == pytest.approx(
            math.hypot(float(row['landing_east_m']), float(row['landing_north_m'])))
        assert float(row['release_altitude_m']) == 457.2
    assert 'miss m' in result.stdout.splitlines()[0]


def test_a_drop_given_up_before_the_ground_has_null_landing_keys(tmp_path):
    out = tmp_path / 'short.jsonl'
    result = _sweep('--cases', '1', '--to-ground', '--t-end', '10', '--dt', '0.01',
                    '--json', str(out))
    (row,) = _rows(result, out)
    assert row['status'] == 't_end'
    assert all(row[k] is None for k in ('landing_east_m', 'landing_north_m', 'time_of_fall_s',
                                        'landing_speed_mps', 'z_eq_ft', 'class'))
    assert row['state_5s']['t_s'] == pytest.approx(5.0)
    assert 'did not reach the ground' in result.stderr
    assert 'not landed by 10 s' in result.stdout


def test_a_release_below_equilibrium_lands_without_one(tmp_path):
    out = tmp_path / 'low.jsonl'
    (row,) = _rows(_sweep('--cases', '1', '--to-ground', '--release-altitude', '30',
                          '--dt', '0.01', '--json', str(out)), out)
    ground = _planar_landing(1, 30.0)
    assert row['status'] == 'landed' and row['z_eq_ft'] is None and row['t_eq_s'] is None
    assert row['time_of_fall_s'] == pytest.approx(ground.t, rel=1e-3)
    assert row['state_5s'] is None or row['state_5s']['t_s'] == pytest.approx(5.0)


@pytest.fixture
def bad_profiles(tmp_path):
    bad_row = tmp_path / 'bad_row.csv'
    bad_row.write_text('altitude_m,east_mps,north_mps\n0,1,0\n100,x,0\n')
    unsorted = tmp_path / 'unsorted.csv'
    unsorted.write_text('altitude_m,east_mps,north_mps\n0,1,0\n100,2,0\n50,1,1\n')
    header = tmp_path / 'header.csv'
    header.write_text('height,u,v\n0,1,0\n')
    yaml_row = tmp_path / 'bad.yaml'
    yaml_row.write_text('- {altitude_m: 0, speed_mps: -2, from_deg: 90}\n')
    gale = tmp_path / 'gale.csv'
    gale.write_text('altitude_m,east_mps,north_mps\n0,1,0\n100,1e5,0\n')
    space = tmp_path / 'space.yaml'
    space.write_text('- {altitude_m: 0, speed_mps: 2, from_deg: 90}\n'
                     '- {altitude_m: 1e6, speed_mps: 2, from_deg: 90}\n')
    return {'bad_row': bad_row, 'unsorted': unsorted, 'header': header, 'yaml_row': yaml_row,
            'gale': gale, 'space': space}


@pytest.mark.parametrize('profile, message', [
    ('bad_row', "line 3: east_mps = 'x' is not a number: accepted a finite number"),
    ('unsorted', 'line 4: altitude_m = 50.0 is not above the previous row (100.0): accepted '
                 'rows sorted by strictly increasing altitude'),
    ('header', "line 1: columns 'height,u,v': accepted columns altitude_m,east_mps,north_mps "
               'or altitude_m,speed_mps,from_deg'),
    ('yaml_row', 'row 1: speed_mps = -2.0 is out of range: accepted [0, 100] m/s'),
    ('gale', 'line 3: east_mps = 100000.0 is out of range: accepted [-100, 100] m/s'),
    ('space', 'row 2: altitude_m = 1000000.0 is out of range: accepted [-100000, 100000] m'),
])
def test_bad_profile_files_give_one_line_naming_file_and_row(bad_profiles, profile, message):
    path = bad_profiles[profile]
    line = _one_line_error(_sweep('--to-ground', '--wind-profile', str(path)))
    assert line.startswith(f'sweep: error: --wind-profile: wind profile {path}, ')
    assert message in line


@pytest.mark.parametrize('args, message', [
    (['--to-ground', '--turbulence', 'violent'],
     "argument --turbulence: invalid choice: 'violent' (choose from 'none', 'light', "
     "'moderate', 'severe')"),
    (['--to-ground', '--release-altitude', '-10'],
     "argument --release-altitude: '-10' is out of range: accepted (0, 100000] m"),
    (['--to-ground', '--release-altitude', '0'], "'0' is out of range: accepted (0, 100000] m"),
    (['--to-ground', '--release-altitude', '1e6'], "'1e6' is out of range"),
    (['--to-ground', '--release-altitude', 'nan'], "'nan' is out of range"),
    (['--to-ground', '--release-altitude', 'high'], "'high' is not a number"),
    (['--to-ground', '--wind-profile', '/nonexistent.csv'],
     'wind profile /nonexistent.csv: cannot read it (No such file or directory)'),
    (['--to-ground', '--wind-profile', '/etc/hostname'],
     'unknown file type: accepted a .csv, .yaml or .yml file'),
    (['--to-ground', '--scan', 'wind_east=200'],
     '--scan: wind_east = 200 m/s is out of range: accepted [-100, 100] m/s'),
    (['--to-ground', '--scan', 'wind_north=-1e9:0:1e8'], 'wind_north = -1e+09 m/s is out of'),
    (['--to-ground', '--scan', 'heading=7'],
     'heading = 7 rad is out of range: accepted [-6.28319, 6.28319] rad'),
    (['--to-ground', '--scan', 'wind_shear_exponent=2'],
     'wind_shear_exponent = 2 is out of range: accepted [0, 1]'),
    (['--to-ground', '--scan', 'wind_reference_height=0'],
     'wind_reference_height = 0 m is out of range: accepted (0, 10000] m'),
    (['--to-ground', '--scan', 'turbulence_seed=1.5'],
     'turbulence_seed = 1.5 is not an integer: accepted the integers 0 to 4294967295'),
    (['--to-ground', '--scan', 'turbulence_seed=-1'],
     'turbulence_seed = -1 is out of range: accepted the integers 0 to 4294967295'),
    (['--to-ground', '--scan', 'turbulence_seed=4294967296'],
     'turbulence_seed = 4294967296 is out of range: accepted the integers 0 to 4294967295'),
    (['--to-ground', '--target-x', 'inf'],
     "argument --target-x: 'inf' is out of range: accepted [-1e+06, 1e+06] m"),
    (['--scan', 'wind_east=5'], '--scan: wind_east is a flight field, which needs --to-ground'),
    (['--scan', 'heading=1', '--cases', '2'], 'heading is a flight field'),
    (['--wind-profile', 'wind.csv'], '--wind-profile needs --to-ground'),
    (['--turbulence', 'light'], '--turbulence needs --to-ground'),
    (['--release-altitude', '100'], '--release-altitude needs --to-ground'),
    (['--target-y', '5'], '--target-y needs --to-ground'),
    (['--to-ground', '--workers', '2', '--dask', 'local'],
     'argument --dask: not allowed with argument --workers'),
    (['--to-ground', '--t-end', '3'], '--t-end: 3 s is out of range: accepted [5, inf) s'),
    (['--to-ground', '--dt', '1e-5', '--release-altitude', '10000'],
     '--dt 1e-05 s makes 2.91e+08 steps to the ground bound 2914 s (2 x --release-altitude '
     '10000 m / V_t 7.01 m/s + 60 s): accepted at most 3e+06 steps per run (--dt >= '
     '0.000971 s, a lower --release-altitude or a --t-end)'),
    (['--to-ground', '--dt', '1e-5', '--t-end', '100'],
     '--dt 1e-05 s makes 1e+07 steps to --t-end 100 s: accepted at most 3e+06 steps'),
    (['--to-ground', '--cases', 'all', '--scan', 'wind_east=-100:100:0.1', '--dt', '0.0001'],
     '116058 drops to the ground, up to the ground bound 190.5 s (2 x --release-altitude '
     '457.2 m / V_t 7.01 m/s + 60 s), at --dt 0.0001 s = up to 2.19e+11 steps: accepted at '
     'most 1e+10'),
])
def test_bad_inputs_exit_2_with_one_line(args, message):
    assert message in _one_line_error(_sweep(*args, timeout=30))


def test_the_fall_bound_follows_the_terminal_speed():
    from para2body_ros.studies import drops
    config = table1.case(1)
    assert drops.fall_bound(config, 1000.0) == pytest.approx(
        2.0 * 1000.0 / config.terminal_speed + 60.0)
    import dataclasses
    weightless = dataclasses.replace(config, gravity=0.0)
    assert drops.fall_bound(weightless, 1000.0) == drops.NO_ESTIMATE_T_END


# A seeded fuzzer of the drop options: each valid input is a short drop (a coarse step, a low
# release), so the whole test stays within about 20 s on two cores.

VALUES = ['0', '-0', '-1', '5', '1.5', '100', '101', '-100', '1e308', 'inf', 'nan', '', 'x',
          '6.3', '4294967296', '9' * 60]
FLIGHT = ['wind_east', 'wind_north', 'heading', 'wind_reference_height', 'wind_shear_exponent',
          'turbulence_seed']


def _fuzz_args(rng, tmp_path, k):
    args = ['--to-ground'] if rng.random() < 0.85 else []
    for _ in range(rng.randrange(3)):
        name = rng.choice(FLIGHT)
        spec = rng.choice(VALUES) if rng.random() < 0.6 else ','.join(
            rng.choice(VALUES) for _ in range(2))
        args += ['--scan', f'{name}={spec}']
    args += ['--release-altitude', rng.choice(VALUES) if rng.random() < 0.3 else '40']
    if rng.random() < 0.3:
        args += ['--turbulence', rng.choice(['none', 'light', 'severe', 'gusty', ''])]
    if rng.random() < 0.3:
        args += [rng.choice(['--target-x', '--target-y']), rng.choice(VALUES)]
    if rng.random() < 0.3:
        path = tmp_path / f'fuzz{k}.{rng.choice(["csv", "yaml", "txt"])}'
        rows = ['altitude_m,east_mps,north_mps', f'0,{rng.choice(VALUES)},0',
                f'{rng.choice(VALUES)},1,{rng.choice(VALUES)}']
        data = '\n'.join(rows).encode()
        if rng.random() < 0.3:
            cut = rng.randrange(len(data))
            data = data[:cut] + bytes([rng.randrange(256)]) + data[cut + 1:]
        path.write_bytes(data)
        args += ['--wind-profile', str(path)]
    return args + ['--dt', '0.05']


def test_fuzzed_drop_inputs_end_in_a_result_or_one_line(tmp_path):
    import random
    rng = random.Random(20261215)
    outcomes = set()
    for k in range(24):
        args = _fuzz_args(rng, tmp_path, k)
        try:
            result = _sweep_process(*args, timeout=30)
        except subprocess.TimeoutExpired:
            pytest.fail(f'sweep hangs on {args}')
        assert 'Traceback' not in result.stderr, (args, result.stderr)
        assert result.returncode in (0, 2), (args, result)
        outcomes.add(result.returncode)
        if result.returncode:
            lines = result.stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith('sweep: error: '), (args, result)
        else:
            assert 'landed' in result.stdout, (args, result.stdout)
    assert outcomes == {0, 2}  # the generator makes both good and bad inputs


def test_the_aircraft_track_changes_only_windy_drops(tmp_path):
    # Still air: the two run-ins are one flight (the same JSON); in a crosswind the crabbing
    # aircraft (the default) releases the cargo along its nose, into the wind: less drift.
    def rows(track, name):
        out = tmp_path / f'{name}.jsonl'
        return _rows(_sweep('--cases', '1', '--to-ground', '--release-altitude', '200',
                            '--dt', '0.01', '--scan', 'wind_north=0,8', *track, '--json',
                            str(out)), out)
    default, ground, air = rows((), 'default'), rows(('--aircraft-track', 'ground'), 'g'), rows(
        ('--aircraft-track', 'air'), 'a')
    assert default == ground
    assert ground[0] == air[0]
    assert ground[1]['landing_north_m'] < air[1]['landing_north_m'] - 1.0
