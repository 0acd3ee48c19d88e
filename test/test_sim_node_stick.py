"""
``sim_node`` with a stick of bundles (``bundles`` K > 1), in this process.

One ``release`` is the green light; each bundle leaves at its exit time, publishes under
``bundle_<k>/`` (poses, twists, tension, fixes, phase, events) and lands where the physics
core's stick puts it; the run ends when the last bundle lands; the log has every bundle and
``analyze`` reads the stick off it; bad stick parameters are one line and change nothing.
"""

import math

from helpers.inproc import call, STAGED
from helpers.run_log_samples import message_counts, record_node_run
import numpy as np
from para2body_ros.analysis import analyze
from para2body_ros.physics import stick, table1
from para2body_ros.recording.reader import RunLog
import pytest
from rclpy.parameter import Parameter


def fly(node):
    """Step the node flat out until it has finished (the last bundle landed)."""
    runs = node._runs
    while not (runs.stick.landed if runs.stick else node.simulator.landing is not None):
        node._stepping.on_timer()


@pytest.mark.parametrize('track', [None, 'air', 'ground'], ids=['default', 'air', 'ground'])
def test_a_stick_flies_its_bundles_from_one_release(make_node, track):
    extra = {} if track is None else {'aircraft_track': track}
    node, seen = make_node(start_paused=False, real_time_factor=0.0, release_altitude_m=300.0,
                           bundles=3, exit_interval_s=[1.0, 2.0], wind_north=4.0,
                           target_x=200.0, **STAGED, **extra)
    # The node's default run-in is the ground track, and every bundle flies the node's track.
    assert node.settings.aircraft_track == (track or 'ground')
    assert {s.aircraft_track for s in node._runs.stick.sims} == {track or 'ground'}
    assert call(node, 'release')[0]
    fly(node)
    topics = ('bundle_1/events', 'bundle_2/events', 'bundle_3/events')
    exits = [(e['bundle'], e['t']) for topic in topics
             for e in map(_json, seen.of(topic)) if e['event'] == 'release']
    assert exits == [(1, pytest.approx(0.0)), (2, pytest.approx(1.0)), (3, pytest.approx(3.0))]
    # Each bundle's cutters from its own exit: stage 2 cut 3 s after it.
    cuts = [(e['bundle'], e['stage'], e['t']) for topic in ('bundle_2/events', 'bundle_3/events')
            for e in map(_json, seen.of(topic)) if e['event'] == 'reefing_cut']
    assert cuts == [(2, 1, pytest.approx(1.0)), (2, 2, pytest.approx(4.0)),
                    (3, 1, pytest.approx(3.0)), (3, 2, pytest.approx(6.0))]
    grounds = [_json(m) for k in (1, 2, 3) for m in seen.of(f'bundle_{k}/events')
               if _json(m)['event'] == 'ground']
    assert [g['bundle'] for g in grounds] == [1, 2, 3]
    # The physics core's stick on the node's track: the same landings (exits on the step
    # grid), and not the other track's (a 4 m/s crosswind).
    config = node.config
    start = node._runs.stick.sims[0].aircraft_state(0.0)[0]
    kwargs = {'exit_intervals': (1.0, 2.0), 'release_altitude': start[2],
              'aircraft_start': start[:2], 'wind': node.wind, 'target': (200.0, 0.0)}
    batch = stick.run(config, node.settings.step_size_s,
                      aircraft_track=node.settings.aircraft_track, **kwargs)
    points = np.array([(g['landing_x_m'], g['landing_y_m']) for g in grounds]).T
    assert np.allclose(points, batch.landing_points, rtol=0.0, atol=1e-6)
    assert grounds[-1]['stick_length_m'] == pytest.approx(batch.footprint[0], abs=1e-6)
    assert grounds[-1]['stick_width_m'] == pytest.approx(batch.footprint[1], abs=1e-6)
    other = stick.run(config, node.settings.step_size_s, aircraft_track=(
        'air' if node.settings.aircraft_track == 'ground' else 'ground'), **kwargs)
    assert not np.allclose(points, other.landing_points, rtol=0.0, atol=1.0)
    if node.settings.aircraft_track == 'ground':  # the exits on the track line y = 0
        exits = [s.aircraft_state(s.release_time)[0] for s in node._runs.stick.sims]
        assert max(abs(p[1]) for p in exits) < 1e-6, exits
    # Carried, every bundle's bodies trail along the one aircraft's nose (crabbed by
    # asin(4 / 67) = 0.06 rad on 'ground'): the orientation of the node's own cargo/pose (bundle
    # 1's, released at the first stamp: it has turned by 1e-5 since).
    first = seen.of('cargo/pose')[0]
    q = first.pose.orientation
    for k in (1, 2, 3):
        carried = seen.of(f'bundle_{k}/cargo/pose')[0]
        assert carried.header.stamp == first.header.stamp
        o = carried.pose.orientation
        assert (o.x, o.y, o.z, o.w) == pytest.approx((q.x, q.y, q.z, q.w), abs=1e-4), k
    # Every bundle's state topics, and the node's own topics (bundle 1's).
    for k in (1, 2, 3):
        for topic in ('cargo/pose', 'parachute/pose', 'cargo/twist', 'line/tension',
                      'cargo/fix', 'phase'):
            assert seen.of(f'bundle_{k}/{topic}'), (k, topic)
    assert seen.of('cargo/pose') and seen.events('ground')
    assert [p.data for p in seen.of('bundle_3/phase')][-1] == 'landed'


def _json(msg):
    import json
    return json.loads(msg.data)


def test_a_recorded_stick_is_analyzed_bundle_by_bundle(tmp_path):
    rec = record_node_run(tmp_path / 'runs', bundles=3, exit_interval_s=[1.5], trigger_s=2.0,
                          t_end=40.0, stop_on_landing=False, release_altitude_m=150.0)
    counts = message_counts(rec.mcap_path)
    for k in (1, 2, 3):
        assert counts[f'/bundle_{k}/cargo/pose'] > 500
        assert counts[f'/bundle_{k}/events'] >= 4
    _, s = analyze.summarize_log(rec.bag_dir)
    assert [b['bundle'] for b in s['bundles']] == [1, 2, 3]
    assert [b['release_time_s'] for b in s['bundles']] == pytest.approx([1.0, 2.5, 4.0])
    # Still air, level: the stick is V_a x 1.5 s x 2 long, along the track.
    speed = table1.case(1).aircraft_speed
    assert s['stick_length_m'] == pytest.approx(speed * 3.0, abs=1e-6)
    assert abs(s['stick_width_m']) < 1e-9
    assert all(math.isfinite(b['time_of_fall_s']) for b in s['bundles'])
    # The run ended when the last bundle landed (exit_on_landing): the state topics end there
    # (bundle 1's too, on the ground 4 s before the last), not at bundle 1's landing.
    last = 4.0 + s['bundles'][2]['time_of_fall_s']
    with RunLog(rec.bag_dir) as log:
        ends = {}
        for message in log.messages(topics=['/cargo/pose', '/bundle_3/cargo/pose']):
            ends[message.topic] = message.log_time_ns / 1e9
    assert ends['/cargo/pose'] == pytest.approx(last, abs=0.03)
    assert ends['/bundle_3/cargo/pose'] == pytest.approx(last, abs=0.03)


def test_one_bundle_keeps_todays_topics(make_node):
    node, seen = make_node(start_paused=False, real_time_factor=0.0, release_altitude_m=100.0,
                           auto_release_time=0.5, reefing_cut_delay=0.0)
    fly(node)
    assert not any(topic.startswith('bundle_') for topic, _, _ in seen.messages)
    assert not any(name.startswith('bundle_') for name in node._out.outputs)


def test_bad_stick_parameters_are_one_line_and_change_nothing(make_node):
    node, seen = make_node(bundles=4)
    before = node.run
    for params, words in (
            ([Parameter('exit_interval_s', value=[-1.0])],
             'exit_interval_s = [-1.0] s is out of range: -1.0 s; accepted a list of 1 or '
             'bundles - 1 intervals in [0, 600] s'),
            ([Parameter('exit_interval_s', value=[1.0, 2.0])],
             'exit_interval_s = [1.0, 2.0] s is refused with bundles = 4: accepted 1 interval '
             'or 3 (one per pair of bundles)'),
            ([Parameter('bundle_cases', value=[1, 2])],
             'bundle_cases = [1.0, 2.0] is refused with bundles = 4: accepted [] or 4 cases'),
            ([Parameter('bundle_cases', value=[1, 2, 3, 59])],
             'bundle_cases = [1.0, 2.0, 3.0, 59.0] is out of range: 59.0; accepted []'),
            ([Parameter('bundle_cases', value=[1, 1, 30, 1])],
             'bundle_cases = [1.0, 1.0, 30.0, 1.0] is refused: bundle 3 aircraft_speed'),
            ([Parameter('bundles', value=2)], 'bundles = 2 is refused: bundles is read-only')):
        result = node.set_parameters_atomically(params)
        assert not result.successful
        assert words in result.reason and '\n' not in result.reason, result.reason
    assert node.run == before and node._runs.stick.bundles == 4
    assert list(node.settings.exit_interval_s) == [1.0]
    result = node.set_parameters_atomically([Parameter('exit_interval_s', value=[0.5, 1.0, 2.0]),
                                             Parameter('bundle_cases', value=[1, 2, 3, 1])])
    assert result.successful, result.reason
    assert node.run == before + 1 and node._runs.stick.exit_offsets == [0.0, 0.5, 1.5, 3.5]
    assert [s.config.filling_time for s in node._runs.stick.sims] == [
        table1.case(n).filling_time for n in (1, 2, 3, 1)]
    assert call(node, 'release')[0]
    result, = node.set_parameters([Parameter('exit_interval_s', value=[2.0])])
    assert not result.successful and 'phase' in result.reason
    assert not call(node, 'release')[0]  # one green light per run


def test_a_bad_stick_at_start_up_is_one_line(make_node):
    from para2body_ros.ros.parameters import ParameterConfigError
    with pytest.raises(ParameterConfigError, match=r'^exit_interval_s = \[1.0, 2.0\] s is '
                                                   'refused with bundles = 2'):
        make_node(bundles=2, exit_interval_s=[1.0, 2.0])
