"""
The ``carp`` command, in a subprocess as a user runs it, and in this process.

Its ``main`` runs in this process where a process of its own would add only its start-up
(about 1.5 s).
"""

import json
import math

from para2body_ros.physics import table1
from para2body_ros.physics.carp import compute_carp
from para2body_ros.physics.geodesy import LocalTangentPlane
from para2body_ros.physics.wind import build_wind, ProfileWind
import pytest

TIMEOUT_S = 120


def _json(run, *args):
    # run: run_exe (the executable, as a user runs it) or run_main (the same main in-process).
    result = run(['carp', '--json', *args], timeout=TIMEOUT_S)
    assert result.returncode == 0, str(result)
    assert 'Traceback' not in result.stderr
    return json.loads(result.stdout)


def _one_line_error(result, code=2):
    assert result.returncode == code, str(result)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('carp: error: '), result.stderr
    assert result.stdout == ''
    return lines[0]


@pytest.mark.parametrize('track', [None, 'ground', 'air'])
def test_json_is_the_library_plan(run_exe, run_main, track):
    # The command's default run-in is 'ground' (the scene's); the library's is 'air'. The
    # default in a process of its own, the tracks chosen in this one.
    chosen = () if track is None else ('--aircraft-track', track)
    run = run_exe if track is None else run_main
    record = _json(run, '--cases', '26', '--release-altitude', '400', '--heading', '0.7',
                   '--wind-east', '-4', '--wind-north', '3', '--target-x', '1200',
                   '--target-y', '-300', '--aircraft-x', '-1500', '--aircraft-y', '-900',
                   '--reefing-cut-delay', '1.5', *chosen)
    track = track or 'ground'
    assert record['aircraft_track'] == track
    plan = compute_carp(table1.case(26), build_wind(-4.0, 3.0), altitude=400.0, heading=0.7,
                        target=(1200.0, -300.0), aircraft=(-1500.0, -900.0), cut_delay=1.5,
                        aircraft_track=track)
    assert (record['carp_x_m'], record['carp_y_m']) == pytest.approx(plan.point, abs=1e-9)
    assert (record['forward_throw_east_m'], record['forward_throw_north_m']) == pytest.approx(
        plan.forward_throw, abs=1e-9)
    drift = (record['drift_east_m'], record['drift_north_m'])
    assert drift == pytest.approx(plan.drift, abs=1e-9)
    assert record['time_of_fall_s'] == pytest.approx(plan.drop.time_of_fall, rel=1e-12)
    assert record['release_time_s'] == pytest.approx(plan.release_time, rel=1e-12)
    assert record['cross_track_m'] == pytest.approx(plan.cross_track, abs=1e-9)
    assert record['miss_distance_m'] == pytest.approx(abs(plan.cross_track), abs=1e-9)
    assert record['case'] == 26 and record['reefing_cut_delay_s'] == 1.5
    # forward throw + drift = release to landing; the CARP + that = the target.
    assert record['carp_x_m'] + record['forward_throw_east_m'] + record['drift_east_m'] == (
        pytest.approx(1200.0, abs=1e-9))
    assert record['carp_y_m'] + record['forward_throw_north_m'] + record['drift_north_m'] == (
        pytest.approx(-300.0, abs=1e-9))
    lat, lon, _ = LocalTangentPlane((0.0, 0.0, 0.0)).geodetic(*plan.point)
    assert (record['carp_latitude_deg'], record['carp_longitude_deg']) == pytest.approx(
        (lat, lon), abs=1e-12)


def test_text_names_every_figure(run_exe, run_main):
    result = run_exe(['carp', '--wind-north', '5', '--target-x', '800', '--aircraft-x', '-1000',
                      '--aircraft-y', '50'], timeout=TIMEOUT_S)
    assert result.returncode == 0, str(result)
    text = result.stdout
    for label in ('target', 'release point', 'forward throw', 'wind drift', 'time of fall',
                  'release time', 'cross-track'):
        assert f'  {label} ' in text, text
    assert 'right of the track' in text or 'left of the track' in text
    no_track = run_main(['carp'], timeout=TIMEOUT_S)
    assert 'give --aircraft-x and --aircraft-y' in no_track.stdout


def test_target_by_latitude_and_longitude(run_main):
    origin = ('--drop-zone-latitude', '47.25', '--drop-zone-longitude', '8.75',
              '--drop-zone-elevation', '420')
    plane = LocalTangentPlane((47.25, 8.75, 420.0))
    lat, lon, _ = plane.geodetic(640.0, -210.0)
    by_geo = _json(run_main, *origin, '--target-lat', repr(lat), '--target-lon', repr(lon),
                   '--wind-east', '3')
    by_map = _json(run_main, *origin, '--target-x', '640', '--target-y', '-210',
                   '--wind-east', '3')
    assert by_geo['carp_x_m'] == pytest.approx(by_map['carp_x_m'], abs=1e-6)
    assert by_geo['carp_y_m'] == pytest.approx(by_map['carp_y_m'], abs=1e-6)
    assert by_geo['target_latitude_deg'] == pytest.approx(lat, abs=1e-12)
    assert (by_map['carp_latitude_deg'], by_map['carp_longitude_deg']) == pytest.approx(
        plane.geodetic(by_map['carp_x_m'], by_map['carp_y_m'])[:2], abs=1e-12)


def test_profile_file_params_file_and_fields(run_main, tmp_path):
    profile = tmp_path / 'veer.csv'
    profile.write_text('altitude_m,speed_mps,from_deg\n0,3,180\n200,8,250\n600,12,300\n')
    params = tmp_path / 'drop.yaml'
    params.write_text('/**:\n  ros__parameters:\n    case: 26\n    filling_time: 5.0\n')
    record = _json(run_main, '--params-file', str(params), '--set', 'l=90',
                   '--wind-profile', str(profile), '--heading', '-1.2')
    config = table1.case(26, filling_time=5.0, line_length=90 * 0.3048)
    plan = compute_carp(config, ProfileWind.from_file(profile), altitude=457.2, heading=-1.2,
                        aircraft_track='ground')  # the command's default
    assert (record['carp_x_m'], record['carp_y_m']) == pytest.approx(plan.point, abs=1e-9)
    assert record['case'] == 26
    # Turbulence is planned in the mean: the same CARP.
    gusty = _json(run_main, '--params-file', str(params), '--set', 'l=90', '--wind-profile',
                  str(profile), '--heading', '-1.2', '--turbulence', 'severe')
    assert gusty['carp_x_m'] == record['carp_x_m'] and gusty['turbulence'] == 'severe'


def test_airspeed_changes_the_forward_throw(run_main):
    slow = _json(run_main, '--airspeed', '50')
    fast = _json(run_main, '--airspeed', '80')
    assert slow['airspeed_mps'] == 50.0
    assert fast['forward_throw_along_m'] > slow['forward_throw_along_m'] + 5.0
    assert math.isclose(fast['drift_m'], 0.0, abs_tol=1e-9)


@pytest.mark.parametrize('args, words', [
    (['--release-altitude', '0'], "--release-altitude: '0' is out of range: accepted (0, "),
    (['--heading', 'north'], "--heading: 'north' is not a number"),
    (['--wind-east', '150'], "'150' is out of range: accepted [-100, 100] m/s"),
    (['--cases', '59'], '--cases: case 59 is out of range: accepted 1 to 58'),
    (['--set', 'l=abc'], "--set: l: value 'abc' is not a number"),
    (['--set', 'bogus=1'], "--set: unknown field 'bogus'"),
    (['--set', 'wind_east=3'], '--set: wind_east is not a configuration field: give it as '
                               '--wind-east'),
    (['--airspeed', '5'], 'release_speed = 12.192 m/s is out of range'),
    (['--target-lat', '95', '--target-lon', '0'], "--target-lat: '95' is out of range"),
    (['--target-lat', '1'], '--target-lat and --target-lon go together'),
    (['--target-lat', '1', '--target-lon', '1', '--target-x', '3'], 'exclude each other'),
    (['--aircraft-x', '1'], '--aircraft-x and --aircraft-y go together'),
    (['--cases', '2', '--params-file', 'x.yaml'], '--cases and --params-file exclude each other'),
    (['--params-file', 'missing.yaml'],
     "--params-file: 'missing.yaml': cannot read it (No such file"),
    (['--wind-profile', 'missing.csv'], '--wind-profile: wind profile missing.csv'),
    (['--reefing-cut-delay', '-1'], "--reefing-cut-delay: '-1' is out of range"),
    (['--dt', '0'], "--dt: '0' is out of range: accepted (0, 1] s"),
    (['--aircraft-track', 'crab'],
     "--aircraft-track: invalid choice: 'crab' (choose from 'ground', 'air')"),
    (['--wind-north', '70'], "aircraft_track = 'ground' cannot be flown in the mean wind (0, 70) "
                             'm/s at 457.2 m, heading 0 rad: crosswind 70 m/s, headwind 0 m/s: '
                             'accepted |crosswind| < the horizontal airspeed 67.056 m/s'),
])
def test_bad_input_is_one_line(run_main, args, words):
    line = _one_line_error(run_main(['carp', *args], timeout=TIMEOUT_S))  # (in-process)
    assert words in line, line


def test_a_bad_profile_row_is_named(run_main, tmp_path):
    profile = tmp_path / 'bad.csv'
    profile.write_text('altitude_m,east_mps,north_mps\n0,1,1\n100,x,2\n')
    line = _one_line_error(run_main(['carp', '--wind-profile', str(profile)], timeout=TIMEOUT_S))
    assert 'line 3' in line, line


def test_the_command_imports_no_ros(run_exe):
    code = ('import sys\n'
            'from para2body_ros.studies import carp\n'
            'assert carp.main(["--wind-east", "2", "--json"]) == 0\n'
            'assert "rclpy" not in sys.modules, "rclpy imported"\n')
    result = run_exe(['python', '-c', code], timeout=TIMEOUT_S)
    assert result.returncode == 0, str(result)


def test_the_params_file_of_the_nodes_gives_the_scene(run_main, tmp_path):
    # One params file describes the drop to sim_node, carp_release and carp.
    params = tmp_path / 'drop.yaml'
    params.write_text('/**:\n  ros__parameters:\n    case: 7\n    release_altitude_m: 320.0\n'
                      '    heading: 1.2\n    wind_east: -3.5\n    wind_north: 2\n'
                      '    target_x: 150.0\n    target_y: 75.0\n    reefing_cut_delay: 1.5\n'
                      '    drop_zone_latitude: 51.5\n    auto_release_time: -1.0\n')
    record = _json(run_main, '--params-file', str(params))
    plan = compute_carp(table1.case(7), build_wind(-3.5, 2.0), altitude=320.0, heading=1.2,
                        target=(150.0, 75.0), cut_delay=1.5, aircraft_track='ground')
    assert (record['carp_x_m'], record['carp_y_m']) == pytest.approx(plan.point, abs=1e-9)
    assert record['release_altitude_m'] == 320.0 and record['reefing_cut_delay_s'] == 1.5
    # The nodes' aircraft_track too.
    params.write_text(params.read_text() + '    aircraft_track: air\n')
    drifting = _json(run_main, '--params-file', str(params))
    assert drifting['aircraft_track'] == 'air'
    plan_air = compute_carp(table1.case(7), build_wind(-3.5, 2.0), altitude=320.0, heading=1.2,
                            target=(150.0, 75.0), cut_delay=1.5)
    assert (drifting['carp_x_m'], drifting['carp_y_m']) == pytest.approx(plan_air.point,
                                                                         abs=1e-9)
    lat, _, _ = LocalTangentPlane((51.5, 0.0, 0.0)).geodetic(*plan.point)
    assert record['carp_latitude_deg'] == pytest.approx(lat, abs=1e-12)
    # An option on the command line wins over the file.
    calm = _json(run_main, '--params-file', str(params), '--wind-east', '0', '--wind-north', '0')
    assert math.isclose(calm['drift_m'], 0.0, abs_tol=1e-9)
    # sim_node's "wait for the cut command" plans no delay.
    params.write_text(params.read_text().replace('reefing_cut_delay: 1.5',
                                                 'reefing_cut_delay: -1.0'))
    assert _json(run_main, '--params-file', str(params))['reefing_cut_delay_s'] == 0.0
    params.write_text(params.read_text().replace('heading: 1.2', 'heading: 9.0'))
    line = _one_line_error(run_main(['carp', '--params-file', str(params)], timeout=TIMEOUT_S))
    assert "--params-file: heading: '9.0' is out of range" in line, line


@pytest.mark.parametrize('track', [None, 'ground', 'air'])
def test_a_sticks_green_light_puts_its_centre_on_the_target(run_main, track):
    """
    Fly the stick from the green-light point of carp --bundles K: centred on the target.

    On the command's ``--aircraft-track`` (default 'ground', as for one drop): flown back on
    that track by the physics core, in still air and in a crosswind.
    """
    from para2body_ros.physics import stick
    from para2body_ros.physics import wind as winds

    config = table1.case(1)
    chosen = () if track is None else ('--aircraft-track', track)
    track = track or 'ground'
    for wind_args, model in (((), None), (('--wind-north', '5', '--wind-east', '-3'),
                                          winds.ConstantWind(-3.0, 5.0))):
        record = _json(run_main, '--bundles', '4', '--exit-interval', '1.5', '--target-x', '900',
                       '--target-y', '-40', '--heading', '0.3', *wind_args, *chosen)
        assert record['bundles'] == 4 and record['exit_intervals_s'] == [1.5] * 3
        assert record['aircraft_track'] == track
        flown = stick.run(config, 0.005, exit_intervals=(1.5,) * 3, heading=0.3,
                          release_altitude=457.2,
                          aircraft_start=(record['carp_x_m'], record['carp_y_m']), wind=model,
                          aircraft_track=track)
        length, width, cx, cy = flown.footprint
        assert math.dist((cx, cy), (900.0, -40.0)) < 1e-6
        assert record['stick_length_m'] == pytest.approx(length, abs=1e-6)
        assert record['stick_width_m'] == pytest.approx(width, abs=1e-6)
        landings = [c for b in record['stick_bundles'] for c in (b['landing_x_m'],
                                                                 b['landing_y_m'])]
        assert landings == pytest.approx(flown.landing_points.T.ravel().tolist(), abs=1e-6)
    # One bundle is today's plan, key for key.
    one = _json(run_main, '--bundles', '1', '--target-x', '900', *chosen)
    assert one == _json(run_main, '--target-x', '900', *chosen)
    assert 'bundles' not in one
    text = run_main(['carp', '--bundles', '3', '--exit-interval', '1,2', *chosen]).check().stdout
    assert 'green light' in text and 'stick          3 bundles' in text


def test_a_ground_track_stick_in_a_crosswind_flown_back_is_centred_on_the_target(run_main):
    """
    The stick of ``carp --bundles 4 --aircraft-track ground`` in a crosswind, flown back.

    The green light and every exit lie on the track through it along the heading, an aircraft
    on that line has no cross-track offset, and the stick flown back from the green light on
    its ground track lands its centre on the target; the drifting plan is another point.
    """
    from para2body_ros.physics import stick
    from para2body_ros.physics import wind as winds

    config, heading, target = table1.case(1), 0.3, (900.0, -40.0)
    crosswind = ('--wind-east', '2', '--wind-north', '9', '--heading', str(heading),
                 '--target-x', str(target[0]), '--target-y', str(target[1]))
    record = _json(run_main, '--bundles', '4', '--exit-interval', '1.5',
                   '--aircraft-track', 'ground', *crosswind)
    gx, gy = record['carp_x_m'], record['carp_y_m']
    for b in record['stick_bundles']:  # every exit on the track through the green light
        assert abs(-(b['exit_x_m'] - gx) * math.sin(heading)
                   + (b['exit_y_m'] - gy) * math.cos(heading)) < 1e-6, b
    start = (gx - 2000.0 * math.cos(heading), gy - 2000.0 * math.sin(heading))
    timed = _json(run_main, '--bundles', '4', '--exit-interval', '1.5', '--aircraft-track',
                  'ground', '--aircraft-x', repr(start[0]), '--aircraft-y', repr(start[1]),
                  *crosswind)
    assert timed['cross_track_m'] == pytest.approx(0.0, abs=1e-6)
    assert (timed['carp_x_m'], timed['carp_y_m']) == pytest.approx((gx, gy), abs=1e-9)
    assert timed['release_time_s'] > 0.0
    flown = stick.run(config, 0.005, exit_intervals=(1.5,) * 3, heading=heading,
                      release_altitude=457.2, aircraft_start=(gx, gy),
                      wind=winds.ConstantWind(2.0, 9.0), aircraft_track='ground')
    _, _, cx, cy = flown.footprint
    assert math.dist((cx, cy), target) < 1e-6
    drifting = _json(run_main, '--bundles', '4', '--exit-interval', '1.5',
                     '--aircraft-track', 'air', *crosswind)
    assert math.dist((drifting['carp_x_m'], drifting['carp_y_m']), (gx, gy)) > 1.0
    # A crosswind it cannot crab into: one line, as for one drop.
    gale = ('--wind-north', '80', '--aircraft-track', 'ground')
    single = _one_line_error(run_main(['carp', *gale]))
    assert single == _one_line_error(run_main(['carp', '--bundles', '4', *gale]))
    assert 'crosswind' in single


@pytest.mark.parametrize('args, words', [
    (('--bundles', '0'), "argument --bundles: '0' is out of range: accepted 1 to 64"),
    (('--bundles', '3', '--exit-interval', '-1'), "argument --exit-interval: '-1' is out of "
                                                  'range: accepted [0, 600] s'),
    (('--bundles', '4', '--exit-interval', '1,2'), '--exit-interval: exit_interval_s = [1.0, '
                                                   '2.0] s is out of range: accepted one '
                                                   'interval or 3'),
])
def test_a_bad_stick_is_one_line(run_main, args, words):
    assert words in _one_line_error(run_main(['carp', *args]))
