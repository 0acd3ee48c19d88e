"""
``analyze`` on case-1 runs recorded by ``sim_node``, against the physics core's own numbers.

Tolerances: the events topic carries the located event times, so release, cut, equilibrium and
landing times agree to 1e-9 s, and so do the peak tension the node tracks every physics step
and the opening-shock factor. What analyze reads from the 50 Hz state topics is good to what
that sampling allows: the peak-tension time to 1/50 s, altitudes interpolated at an event time
to 5 cm, the line angle maximum to 0.05 deg, the landing speed to 1 cm/s. Without events,
times come from the phase topic, exact to one physics step (1 ms).
"""

import csv
import dataclasses
import json
import math
import time

from helpers.run_log_samples import (
    merge_logs,
    message_counts,
    physics_truth,
    record_node_run,
    RecordedRun,
    rewrite_log,
)
from mcap.reader import make_reader
from para2body_ros.analysis import analyze
from para2body_ros.physics import EventKind, reefing, Simulator, table1
from para2body_ros.recording import CONFIG_METADATA_NAME
import pytest

PUBLISH_PERIOD_S = 1.0 / 50.0
STEP_S = 0.001
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def truth():
    """Return the physics core's numbers for the node's default drop (case 1, release 1 s)."""
    return physics_truth()


@pytest.fixture(scope='module')
def case1(tmp_path_factory, truth):
    """Record a full case-1 run of sim_node (carried 1 s, release and cut at 1 s, to ground)."""
    return record_node_run(tmp_path_factory.mktemp('runs')), truth


@pytest.fixture(scope='module')
def case1_bare(tmp_path_factory, truth):
    """sim_node's case-1 log up to 30 s without its events and configuration (the fallbacks)."""
    rec = record_node_run(tmp_path_factory.mktemp('runs'), t_end=30.0)
    bare = tmp_path_factory.mktemp('bare')
    mcap_path = rewrite_log(rec.mcap_path, bare / 'bare_0.mcap', drop_topics=('/events',),
                            drop_metadata=(CONFIG_METADATA_NAME,))
    return RecordedRun(bare, mcap_path), truth


def _summary(rec, *args, run_main):
    # analyze in this process (run_main): test_text_summary_names_every_figure starts it for real.
    result = run_main(['analyze', rec.bag_dir, '--json', *args]).check()
    return json.loads(result.stdout)


def test_summary_agrees_with_the_physics_core(case1, run_main):
    rec, truth = case1
    s = _summary(rec, run_main=run_main)
    ev = truth.events
    release, equilibrium = ev[EventKind.RELEASE], ev[EventKind.EQUILIBRIUM]
    ground = ev[EventKind.GROUND]
    assert s['release_time_s'] == pytest.approx(release.t, abs=1e-9)
    assert s['cut_time_s'] == pytest.approx(ev[EventKind.REEFING_CUT].t, abs=1e-9)
    assert s['equilibrium_time_s'] == pytest.approx(equilibrium.t, abs=1e-9)
    assert s['landing_time_s'] == pytest.approx(ground.t, abs=1e-9)
    assert s['time_to_equilibrium_s'] == pytest.approx(equilibrium.t - release.t, abs=1e-9)
    loss = release.sample.altitude_c - equilibrium.sample.altitude_c
    assert s['altitude_loss_to_equilibrium_m'] == pytest.approx(loss, abs=0.05)
    assert s['peak_tension_n'] == pytest.approx(truth.peak_tension, rel=1e-9)
    # The node's peak comes with the sim time of its step (not a 50 Hz sample's time).
    assert s['peak_tension_time_s'] == pytest.approx(truth.peak_tension_time, abs=1e-9)
    assert abs(s['peak_tension_sample_time_s'] - truth.peak_tension_time) \
        <= PUBLISH_PERIOD_S + 1e-9
    assert s['cargo_weight_n'] == pytest.approx(truth.cargo_weight, rel=1e-12)
    assert s['opening_shock_factor'] == pytest.approx(truth.peak_tension / truth.cargo_weight,
                                                      rel=1e-9)
    assert s['landing_speed_m_s'] == pytest.approx(ground.sample.speed_c, abs=0.01)
    assert s['theta_max_deg'] == pytest.approx(math.degrees(truth.theta_max), abs=0.05)
    assert 0.0 < s['max_swing_deg'] <= s['theta_max_deg'] - 90.0 + 1e-9
    # What the node itself reported (events) agrees with analyze's own reading of the log.
    node = s['node_reported']
    assert node['altitude_loss_to_equilibrium_m'] == pytest.approx(
        s['altitude_loss_to_equilibrium_m'], abs=0.05)
    assert node['landing_speed_m_s'] == pytest.approx(s['landing_speed_m_s'], abs=0.01)


def test_text_summary_names_every_figure(case1, run_exe):
    rec, _ = case1
    out = run_exe(['analyze', rec.mcap_path]).check().stdout  # the bare .mcap works too
    for words in ('release:', 'reefing cut:', 'equilibrium:', 'time to equilibrium:',
                  'altitude loss', 'peak tension:', 'opening-shock factor:', 'landing:',
                  'theta max', 'max swing'):
        assert words in out, out
    assert 'unknown' not in out


def test_fallbacks_without_events_or_configuration(case1_bare, run_main):
    rec, truth = case1_bare
    s = _summary(rec, run_main=run_main)
    ev = truth.events
    assert s['time_sources']['release'] == 'phase'
    for key, kind in (('release_time_s', EventKind.RELEASE),
                      ('cut_time_s', EventKind.REEFING_CUT),
                      ('equilibrium_time_s', EventKind.EQUILIBRIUM)):
        assert abs(s[key] - ev[kind].t) <= STEP_S + 1e-9, key
    assert s['landing_time_s'] is None and s['landing_speed_m_s'] is None
    loss = ev[EventKind.RELEASE].sample.altitude_c - ev[EventKind.EQUILIBRIUM].sample.altitude_c
    # One step of time error at ~7.3 m/s of descent, plus interpolation.
    assert s['altitude_loss_to_equilibrium_m'] == pytest.approx(loss, abs=0.05)
    # Only the 50 Hz samples: the peak is the largest sample, not above the true peak.
    assert s['peak_tension_source'] == 'line/tension samples'
    assert truth.peak_tension * 0.99 <= s['peak_tension_n'] <= truth.peak_tension
    assert abs(s['peak_tension_time_s'] - truth.peak_tension_time) <= PUBLISH_PERIOD_S + 1e-9
    assert s['opening_shock_factor'] is None and s['cargo_weight_n'] is None
    text = run_main(['analyze', rec.bag_dir]).check().stdout
    assert 'opening-shock factor:     unknown' in text and '--cargo-weight' in text
    s = _summary(rec, '--cargo-weight', '14456.7', run_main=run_main)
    assert s['opening_shock_factor'] == pytest.approx(s['peak_tension_n'] / 14456.7)


def test_csv_and_plots(case1, tmp_path):
    rec, truth = case1
    plots, table = tmp_path / 'plots', tmp_path / 'run.csv'
    assert analyze.main([str(rec.bag_dir), '--plots', str(plots), '--csv', str(table)]) == 0
    with open(table, newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert tuple(rows[0]) == analyze.CSV_COLUMNS
    assert len(rows) == message_counts(rec.mcap_path)['/cargo/pose']
    assert rows[0]['phase'] == 'carried' and rows[-1]['phase'] == 'landed'
    assert float(rows[0]['cargo_altitude_m']) == pytest.approx(457.2)
    assert max(float(r['tension_n']) for r in rows) <= truth.peak_tension
    times = [float(r['t_s']) for r in rows]
    assert times == sorted(times)
    for name in ('trajectory.png', 'time_series.png'):
        data = (plots / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 20_000, name


def _corrupt_inputs(rec, tmp_path):
    data = rec.mcap_path.read_bytes()
    inputs = {}
    inputs['not mcap'] = tmp_path / 'notes.mcap'
    inputs['not mcap'].write_text('this is not an MCAP file\n')
    inputs['empty'] = tmp_path / 'empty.mcap'
    inputs['empty'].write_bytes(b'')
    inputs['truncated'] = tmp_path / 'truncated.mcap'
    inputs['truncated'].write_bytes(data[:len(data) // 2])
    flipped = bytearray(data)
    with open(rec.mcap_path, 'rb') as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    chunk = chunks[len(chunks) // 3]
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    for i in range(middle, middle + 64):
        flipped[i] ^= 0xA5  # inside a compressed chunk
    inputs['corrupt'] = tmp_path / 'corrupt.mcap'
    inputs['corrupt'].write_bytes(bytes(flipped))
    inputs['missing'] = tmp_path / 'missing.mcap'
    return inputs


@pytest.mark.parametrize('tool', ['analyze', 'replay'])
def test_bad_inputs_fail_with_one_line(tool, case1, tmp_path, run_main):
    rec, _ = case1
    for kind, path in _corrupt_inputs(rec, tmp_path).items():
        result = run_main([tool, path])
        assert result.returncode == 1, f'{kind}\n{result}'
        assert 'Traceback' not in result.stderr, f'{kind}\n{result}'
        errors = [line for line in result.stderr.splitlines() if f'{tool}: error:' in line]
        assert len(errors) == 1, f'{kind}\n{result}'
        assert str(path) in errors[0], f'{kind}\n{result}'


def test_on_a_log_of_the_real_node(tmp_path, run_main):
    """Record sim_node through its publish hook; analyze agrees with the node's summary."""
    from para2body_ros.recording import QosProfile, RunRecorder
    from para2body_ros.ros.sim_node import OUTPUTS, SimNode
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message

    context = rclpy.Context()
    rclpy.init(context=context)
    rec = RunRecorder(tmp_path, 'node')
    for topic, (msg_type, qos) in OUTPUTS.items():
        package = msg_type.__module__.split('.')[0]
        rec.add_topic('/' + topic.lstrip('/'), f'{package}/msg/{msg_type.__name__}',
                      QosProfile.from_rclpy(qos))
    node = SimNode(context=context, parameter_overrides=[
        Parameter('real_time_factor', value=0.0), Parameter('pause_at_landing', value=True)])
    config = node.config
    rec.add_metadata('para2body_ros/config', {'cargo_mass': repr(config.cargo_mass),
                                              'gravity': repr(config.gravity)})
    node.add_publish_hook(
        lambda topic, msg, t: rec.write('/' + topic.lstrip('/'), serialize_message(msg), t))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 60.0
        while node.simulator.landing is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert node.simulator.landing is not None, 'the node did not land in 60 s'
        reported = node.summary()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        assert rec.close()
    s = _summary(rec, run_main=run_main)
    for key in ('release_time_s', 'cut_time_s', 'time_to_equilibrium_s'):
        assert s[key] == pytest.approx(reported[key], abs=1e-9), key
    assert s['altitude_loss_to_equilibrium_m'] == pytest.approx(
        reported['altitude_loss_to_equilibrium_m'], abs=0.05)
    assert s['peak_tension_n'] == pytest.approx(reported['peak_tension_n'], rel=1e-9)
    assert s['landing_speed_m_s'] == pytest.approx(reported['landing_speed_m_s'], abs=0.01)
    assert s['opening_shock_factor'] == pytest.approx(
        reported['peak_tension_n'] / (config.cargo_mass * config.gravity), rel=1e-9)


def test_peak_time_falls_back_to_the_sample_without_the_node_time(case1):
    """A log whose events have the node's peak but not its time keeps the sample's time."""
    rec, truth = case1
    run = analyze.read_run(rec.bag_dir)
    for fields in run.events:
        fields.pop('peak_tension_time_s', None)
    s = analyze.summarize(run)
    assert s['peak_tension_n'] == pytest.approx(truth.peak_tension, rel=1e-9)
    assert s['peak_tension_time_s'] == s['peak_tension_sample_time_s']
    assert abs(s['peak_tension_time_s'] - truth.peak_tension_time) <= PUBLISH_PERIOD_S + 1e-9


def _landed_pose(mcap_path):
    """Return the last cargo pose position of a log, read with the ``mcap`` package."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message

    last = None
    with open(mcap_path, 'rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages(topics=['/cargo/pose']):
            last = message
    p = deserialize_message(last.data, PoseStamped).pose.position
    return p.x, p.y, p.z


def _config(rec):
    return dict(analyze.read_run(rec.bag_dir).metadata[CONFIG_METADATA_NAME])


def _variant(rec, directory, **changes):
    """Return a copy of the log ``rec`` rewritten with :func:`rewrite_log` ``changes``."""
    directory.mkdir()
    return RecordedRun(directory, rewrite_log(rec.mcap_path, directory / 'variant_0.mcap',
                                              **changes))


def _event(fields):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    return serialize_message(String(data=json.dumps(fields)))


def test_landing_point_and_time_of_fall_of_a_planar_log(case1, run_main):
    """Today's logs: landing point from the pose at contact, no target, so no miss distance."""
    rec, truth = case1
    s = _summary(rec, run_main=run_main)
    ev = truth.events
    release, ground = ev[EventKind.RELEASE], ev[EventKind.GROUND]
    assert s['time_of_fall_s'] == pytest.approx(ground.t - release.t, abs=1e-9)
    x, y, z = _landed_pose(rec.mcap_path)
    assert z == pytest.approx(0.0, abs=1e-6)
    if s['landing_point_source'] != 'events':
        assert s['landing_point_source'] == 'cargo/pose at ground contact'
        assert (s['landing_x_m'], s['landing_y_m']) == (x, y)
    assert (s['landing_x_m'], s['landing_y_m']) == pytest.approx((x, y), abs=1e-6)
    # The cargo's ground distance from release is the core's downrange distance.
    drift = math.hypot(s['landing_x_m'] - s['release_x_m'], s['landing_y_m'] - s['release_y_m'])
    assert drift == pytest.approx(ground.sample.x_c - release.sample.x_c, abs=0.05)
    assert s['landing_vz_m_s'] < 0.0
    assert math.sqrt(s['landing_vx_m_s'] ** 2 + s['landing_vy_m_s'] ** 2
                     + s['landing_vz_m_s'] ** 2) == pytest.approx(s['landing_speed_m_s'],
                                                                  abs=0.01)
    if 'target_x' not in _config(rec):
        assert s['target_x_m'] is None and s['target_y_m'] is None
        assert s['miss_distance_m'] is None
        assert s['target_source'] == 'the log has no target'
        text = run_main(['analyze', rec.bag_dir]).check().stdout
        assert 'miss distance:            n/a (the log has no target)' in text, text
        assert 'target:                   n/a' in text, text
        assert 'landing point:            x = ' in text and 'time of fall:' in text, text


def test_miss_distance_to_the_recorded_target(case1, tmp_path, run_main):
    rec, _ = case1
    config = {**_config(rec), 'target_x': '250.0', 'target_y': '-40.5'}
    variant = _variant(rec, tmp_path / 'target', metadata={CONFIG_METADATA_NAME: config})
    s = _summary(variant, run_main=run_main)
    assert (s['target_x_m'], s['target_y_m']) == (250.0, -40.5)
    assert s['target_source'] == f'{CONFIG_METADATA_NAME} target_x, target_y'
    expected = math.hypot(s['landing_x_m'] - 250.0, s['landing_y_m'] + 40.5)
    assert expected > 1.0
    assert s['miss_distance_m'] == pytest.approx(expected, rel=1e-12)
    text = run_main(['analyze', variant.bag_dir]).check().stdout
    assert f'miss distance:            {expected:.2f} m' in text, text
    assert 'target:                   x = 250.00 m east, y = -40.50 m north' in text, text
    # A target that is not a number is no target: the node's latched /target (the same
    # target_x, target_y as it ran with, 0 and 0) is taken instead; without it, none.
    config['target_x'] = 'nan'
    bad = _variant(rec, tmp_path / 'nan', metadata={CONFIG_METADATA_NAME: config})
    s = _summary(bad, run_main=run_main)
    assert s['target_source'] == '/target' and (s['target_x_m'], s['target_y_m']) == (0.0, 0.0)
    bad = _variant(rec, tmp_path / 'nan_only', metadata={CONFIG_METADATA_NAME: config},
                   drop_topics=('/target',))
    s = _summary(bad, run_main=run_main)
    assert s['target_x_m'] is None
    # (then the miss distance is the node's own, from its ground event: to its target 0, 0)
    assert s['miss_distance_source'] == 'events'
    assert s['miss_distance_m'] == pytest.approx(math.hypot(s['landing_x_m'], s['landing_y_m']),
                                                 rel=1e-9)


def test_target_topic_and_ground_event_landing_point(case1, tmp_path, run_main):
    """The ``target`` topic gives the target; a ground event's landing point wins."""
    from geometry_msgs.msg import PointStamped
    from rclpy.serialization import serialize_message

    rec, truth = case1
    config = {k: v for k, v in _config(rec).items() if k not in ('target_x', 'target_y')}
    target = PointStamped()
    target.header.frame_id = 'map'
    target.point.x, target.point.y = -12.0, 30.0
    t_ground = truth.events[EventKind.GROUND].t
    late = round((t_ground + 0.01) * 1e9)  # after the node's own ground event (step end)
    ground = {'event': 'ground', 'run': 1, 't': t_ground, 'landing_x_m': 321.5,
              'landing_y_m': -7.25, 'miss_distance_m': 999.0}
    variant = _variant(
        rec, tmp_path / 'topic', metadata={CONFIG_METADATA_NAME: config},
        drop_topics=('/target',),  # (the node's own, at 0, 0)
        new_topics={'/target': 'geometry_msgs/msg/PointStamped'},
        add=[('/target', 0, serialize_message(target)),
             ('/events', late, _event(ground))])
    s = _summary(variant, run_main=run_main)
    assert s['log']['topics']['target'] == '/target' and s['target_source'] == '/target'
    assert (s['target_x_m'], s['target_y_m']) == (-12.0, 30.0)
    assert (s['landing_x_m'], s['landing_y_m']) == (321.5, -7.25)
    assert s['landing_point_source'] == 'events'
    # analyze's own miss distance from the landing point and the target, not the event's.
    assert s['miss_distance_m'] == pytest.approx(math.hypot(333.5, -37.25), rel=1e-12)
    assert s['node_reported']['miss_distance_m'] == 999.0
    # Without a target in the log, the node's miss distance is reported as the node's.
    variant = _variant(rec, tmp_path / 'event', metadata={CONFIG_METADATA_NAME: config},
                       drop_topics=('/target',), add=[('/events', late, _event(ground))])
    s = _summary(variant, run_main=run_main)
    assert s['target_x_m'] is None
    assert s['miss_distance_m'] == 999.0 and s['miss_distance_source'] == 'events'
    assert 'miss distance:            999.00 m (from the events)' in \
        run_main(['analyze', variant.bag_dir]).check().stdout


def test_landing_point_from_the_last_pose_or_none(case1, case1_bare, tmp_path, run_main):
    rec, _ = case1
    # Neither events nor phases: a last pose on the ground is the landing point.
    variant = _variant(rec, tmp_path / 'poses', drop_topics=('/events', '/phase'))
    s = _summary(variant, run_main=run_main)
    x, y, _ = _landed_pose(rec.mcap_path)
    assert s['landing_time_s'] is None and s['time_of_fall_s'] is None
    assert (s['landing_x_m'], s['landing_y_m']) == pytest.approx((x, y), abs=1e-9)
    assert s['landing_point_source'] == 'last cargo/pose (on the ground)'
    # A run cut off in the air has no landing point, and no miss distance even with a target.
    bare, _ = case1_bare
    config = {'target_x': '100', 'target_y': '0'}
    variant = _variant(bare, tmp_path / 'air', metadata={CONFIG_METADATA_NAME: config})
    s = _summary(variant, run_main=run_main)
    assert s['landing_x_m'] is None and s['landing_y_m'] is None
    assert s['target_x_m'] == 100.0 and s['miss_distance_m'] is None
    text = run_main(['analyze', variant.bag_dir]).check().stdout
    assert 'landing point:            n/a' in text
    assert 'miss distance:            n/a (no landing point)' in text


def test_constant_wind_and_ground_track_plot(case1, tmp_path):
    rec, _ = case1
    config = _config(rec)
    assert analyze.constant_wind({}) is None
    wind = {**config, 'wind_east': '4.5', 'wind_north': '-2', 'wind_profile_file': '',
            'wind_shear_exponent': '0', 'turbulence': 'none', 'target_x': '300',
            'target_y': '10', 'heading': '0.5'}
    assert analyze.track_heading({}) == 0.0
    assert analyze.track_heading({CONFIG_METADATA_NAME: wind}) == 0.5
    assert analyze.constant_wind({CONFIG_METADATA_NAME: wind}) == (4.5, -2.0)
    for key, value in (('wind_profile_file', '/tmp/profile.csv'), ('turbulence', 'light'),
                       ('wind_shear_exponent', '0.14')):
        assert analyze.constant_wind({CONFIG_METADATA_NAME: {**wind, key: value}}) is None, key
    variant = _variant(rec, tmp_path / 'wind', metadata={CONFIG_METADATA_NAME: wind})
    plots, table = tmp_path / 'plots', tmp_path / 'run.csv'
    assert analyze.main([str(variant.bag_dir), '--plots', str(plots), '--csv', str(table)]) == 0
    run = analyze.read_run(variant.bag_dir)
    s = analyze.summarize(run)
    assert (s['wind_east_m_s'], s['wind_north_m_s']) == (4.5, -2.0)
    for name in ('ground_track.png', 'trajectory.png'):
        data = (plots / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 20_000, name
    with open(table, newline='') as stream:
        rows = list(csv.DictReader(stream))
    for row in rows:
        t = float(row['t_s'])
        assert float(row['cargo_y_m']) == run.cargo[t][1]
        assert float(row['cargo_vy_m_s']) == run.cargo_velocity[t][1]


def test_a_staged_canopys_peak_tension_per_stage(tmp_path, run_main):
    """Each stage's peak from the node's events; the core's tensions split at the disreefs."""
    arrays = {'reefing_stage_ratios': [0.0, 0.3], 'reefing_stage_cut_delays': [1.0, 3.0],
              'reefing_stage_fill_times': [1.0, 2.0], 'reefing_stage_growths': [2.0, 2.0]}
    rec = record_node_run(tmp_path / 'runs', auto_release_time=0.5, reefing_cut_delay=-1.0,
                          release_altitude_m=120.0, **arrays)
    s = _summary(rec, run_main=run_main)
    assert s['stage_cut_times_s'] == pytest.approx([1.5, 3.5], abs=1e-9)
    # The core, flown apart: the largest step-end tension between release and the first
    # disreef, between the disreefs, and after the last (to ground contact).
    config = dataclasses.replace(table1.case(1),
                                 reefing_stages=reefing.from_named_arrays(arrays))
    sim = Simulator(config, released=False, initial_altitude=120.0)
    while sim.t < 0.5 - 1e-9:
        sim.step(0.001)
    sim.release()
    peaks = [0.0, 0.0, 0.0]
    while sim.landing is None:
        sim.step(0.001)
        if sim.landing is None:
            stage = sum(sim.t > t + 1e-9 for t in (1.5, 3.5))
            peaks[stage] = max(peaks[stage], sim.tension)
    # Stage 1's peak is its last step, still loading when its cutter fires: the node's cut at
    # 1.5 s of integer-ns sim time and the core's at a sum of 1 ms steps differ in the last
    # bits, 1e-8 of the peak; the later stages peak inside their stage.
    assert s['stage_peak_tension_n'][0] == pytest.approx(peaks[0], rel=1e-6)
    assert s['stage_peak_tension_n'][1:] == pytest.approx(peaks[1:], rel=1e-9)
    assert max(s['stage_peak_tension_n']) == pytest.approx(s['peak_tension_n'], rel=1e-12)
    text = run_main(['analyze', rec.bag_dir]).check().stdout
    assert 'peak tension per stage:   1 ' in text and '(the last: full open)' in text, text
    assert 'stage disreefs:           1 t = 1.500 s, 2 t = 3.500 s' in text, text


@pytest.fixture(scope='module')
def stick2(tmp_path_factory, case1):
    """Return a stick of two bundles: case 1 released at 1 s and at 2.5 s, under bundle_k/."""
    later = record_node_run(tmp_path_factory.mktemp('runs'), auto_release_time=2.5)
    directory = tmp_path_factory.mktemp('stick')
    mcap_path = merge_logs([(case1[0].mcap_path, '/bundle_1'), (later.mcap_path, '/bundle_2')],
                           directory / 'stick_0.mcap')
    return RecordedRun(directory, mcap_path), case1[0], later


def test_one_bundle_is_a_stick_of_one(case1, run_main):
    rec, truth = case1
    s = _summary(rec, run_main=run_main)
    (bundle,) = s['bundles']
    assert bundle['bundle'] == 1
    for key in ('landing_x_m', 'landing_y_m', 'time_of_fall_s', 'miss_distance_m'):
        assert bundle[key] == s[key], key
    assert (s['stick_length_m'], s['stick_width_m']) == (0.0, 0.0)
    assert (s['stick_centre_x_m'], s['stick_centre_y_m']) == (s['landing_x_m'], s['landing_y_m'])
    text = run_main(['analyze', rec.bag_dir]).check().stdout
    assert 'stick:' not in text  # a single drop's text summary is today's


def test_a_stick_log_reports_every_bundle_and_the_footprint(stick2, run_main):
    rec, first, later = stick2
    s = _summary(rec, run_main=run_main)
    one, two = (_summary(r, run_main=run_main) for r in (first, later))
    assert [b['bundle'] for b in s['bundles']] == [1, 2]
    for bundle, alone in zip(s['bundles'], (one, two)):
        for key in ('landing_x_m', 'landing_y_m', 'time_of_fall_s', 'miss_distance_m',
                    'release_time_s'):
            assert bundle[key] == alone[key], key
    assert s['release_time_s'] == one['release_time_s']  # the green light: bundle 1's exit
    # Still air, level: bundle 2 is bundle 1's drop 1.5 s later, 1.5 s x 67.056 m/s on.
    assert s['stick_length_m'] == pytest.approx(1.5 * 67.056, abs=1e-6)
    assert abs(s['stick_width_m']) < 1e-9
    assert s['stick_centre_x_m'] == pytest.approx(0.5 * (one['landing_x_m'] + two['landing_x_m']),
                                                  abs=1e-9)
    assert s['stick_track'] == pytest.approx([1.0, 0.0])
    text = run_main(['analyze', rec.bag_dir]).check().stdout
    assert 'stick:                    2 bundles, length 100.58 m along the track' in text
    assert text.count('  bundle ') == 2
    alone = _summary(rec, '--namespace', '/bundle_2', run_main=run_main)
    assert alone['landing_x_m'] == two['landing_x_m'] and len(alone['bundles']) == 1


def test_stick_footprint_in_plain_python_is_the_cores():
    import numpy as np
    from para2body_ros.physics import stick

    points = [(0.0, 0.0), (10.0, 4.0), (30.0, -2.0), (12.0, 7.5)]
    for track in ((1.0, 0.0), (0.0, 1.0), (math.cos(0.7), math.sin(0.7))):
        core = stick.footprint(np.array(points).T, track)
        assert analyze.footprint(points, track) == pytest.approx(core, abs=1e-12)
    assert analyze.footprint([(0.0, 0.0), None], (1.0, 0.0)) == (None,) * 4
    assert analyze.bundle_namespaces(['/cargo/pose']) == []
    assert analyze.bundle_namespaces(['/a/bundle_2/cargo/pose', '/a/bundle_10/cargo/pose']) \
        == [(2, '/a/bundle_2'), (10, '/a/bundle_10')]
    with pytest.raises(analyze.AnalysisError, match='bundles of 2 simulators'):
        analyze.bundle_namespaces(['/a/bundle_1/cargo/pose', '/b/bundle_1/cargo/pose'])
    assert analyze.bundle_namespaces(['/a/bundle_1/cargo/pose', '/b/bundle_1/cargo/pose'],
                                     '/b') == [(1, '/b/bundle_1')]
