"""
The landing ellipses of a ``montecarlo --summary`` file in ``sim_node``'s ``markers``.

The summary is read by :mod:`para2body_ros.physics.landing_ellipse` (checked, one-line
errors); the node draws its 1, 2, 3-sigma ellipses about the release point once one is known
(a CARP received on ``carp``, then the run's own release). Seen over DDS, in the recorded MCAP
(read back with the ``mcap`` reader) and over the Foxglove WebSocket; in-process for the
run-time changes (a set, a file changed on disk, a bad file refused).
"""

import json
import math
from pathlib import Path
import time

from geometry_msgs.msg import PointStamped
from helpers.foxglove_client import FoxgloveClient, free_port
from helpers.sim_node_harness import node_and_peer
from mcap.reader import make_reader
import numpy as np
from para2body_ros.physics import table1
from para2body_ros.physics.landing_ellipse import DispersionFileError, read_summary
from para2body_ros.physics.spatial import SpatialSimulator
from para2body_ros.ros import conversions
from para2body_ros.ros.sim_node import SimNode
from para2body_ros.studies import montecarlo as mc
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

TIMEOUT_S = 60.0
ELLIPSE_IDS = [conversions.ELLIPSE_ID + k for k in range(3)]


def _summary_file(path, centre=(40.0, -15.0), spread=(30.0, 10.0), angle=0.5, seed=3):
    """Write the summary of normal points (the study's own :func:`summarize`); return it."""
    rng = np.random.default_rng(seed)
    u, v = rng.normal(0.0, spread[0], 400), rng.normal(0.0, spread[1], 400)
    c, s = math.cos(angle), math.sin(angle)
    points = np.array([centre[0] + c * u - s * v, centre[1] + s * u + c * v])
    summary = mc.summarize(points, target=(0.0, 0.0))
    path.write_text(json.dumps(summary))
    return summary


def _ellipses(array):
    """Return the ellipse markers of a MarkerArray, by id."""
    return {m.id: m for m in array.markers if m.id in ELLIPSE_IDS}


def _check_drawn(markers, summary, anchor):
    """Check the ellipses of ``summary`` drawn on the ground about ``anchor`` + its mean."""
    mean = summary['mean_point_of_impact_m']
    x0, y0 = anchor[0] + mean['east'], anchor[1] + mean['north']
    assert sorted(markers) == ELLIPSE_IDS
    for k, e in enumerate(summary['ellipses']):
        marker = markers[conversions.ELLIPSE_ID + k]
        assert marker.type == marker.LINE_STRIP and marker.header.frame_id == 'map'
        points = marker.points
        assert len(points) == conversions.ELLIPSE_POINTS + 1
        assert (points[0].x, points[0].y) == pytest.approx((points[-1].x, points[-1].y))
        assert all(p.z == pytest.approx(0.3) for p in points)
        r = [math.hypot(p.x - x0, p.y - y0) for p in points]
        assert max(r) == pytest.approx(e['semi_major_m'], rel=1e-3)
        assert min(r) == pytest.approx(e['semi_minor_m'], rel=2e-2)
        far = points[int(np.argmax(r))]
        yaw = math.degrees(math.atan2(far.y - y0, far.x - x0)) % 180.0
        assert yaw == pytest.approx(e['orientation_deg_from_east'], abs=5.0)


# The file.

def test_a_montecarlo_summary_reads_back_as_its_ellipses(run_exe, tmp_path):
    path = tmp_path / 'summary.json'
    run_exe(['montecarlo', '--cases', '1', '--release-altitude', '120', '--seed', '7',
             '--dt', '0.05', '--n', '24', '--disperse', 'wind_east=uniform:-3:3',
             '--disperse', 'release_delay_s=normal:0.5', '--progress', 'off',
             '--summary', path], timeout=300).check()
    summary = json.loads(path.read_text())
    ellipses = read_summary(path)
    assert [e.sigma for e in ellipses] == [1, 2, 3]
    mean = summary['mean_point_of_impact_m']
    for e, written in zip(ellipses, summary['ellipses']):
        assert (e.east, e.north) == (mean['east'], mean['north'])
        assert (e.semi_major, e.semi_minor) == (written['semi_major_m'], written['semi_minor_m'])
        assert e.yaw == math.radians(written['orientation_deg_from_east'])
        assert e.probability == written['probability']


GOOD = {'mean_point_of_impact_m': {'east': 10.0, 'north': 2.0},
        'ellipses': [{'sigma': 1, 'semi_major_m': 20.0, 'semi_minor_m': 5.0,
                      'orientation_deg_from_east': 30.0, 'probability': 0.39}]}


def _with(**changes):
    summary = json.loads(json.dumps(GOOD))
    for key, value in changes.items():
        if key in summary['ellipses'][0] or key == 'semi_minor_m':
            summary['ellipses'][0][key] = value
        else:
            summary[key] = value
    return json.dumps(summary)


@pytest.mark.parametrize('text, words', [
    (None, ': cannot read it (No such file or directory)'),
    ('{"mean_point', ', line 1 column 2: not valid JSON ('),
    ('[1, 2]', 'holds a list, not an object'),
    (json.dumps({'ellipses': GOOD['ellipses']}), "has no 'mean_point_of_impact_m'"),
    (_with(ellipses=[]), "has no 'ellipses' (a non-empty list)"),
    (_with(mean_point_of_impact_m={'east': 'x', 'north': 0}),
     "mean_point_of_impact_m.east is 'x', not a number"),
    (_with(semi_minor_m=25.0), 'ellipses[0].semi_minor_m = 25.0 is out of range: accepted '
     '[0, 20]'),
    (_with(sigma=0), 'ellipses[0].sigma = 0 is out of range: accepted (0, 10]'),
    (_with(semi_major_m=float('nan')), 'ellipses[0].semi_major_m = nan is out of range'),
])
def test_a_bad_summary_is_refused_in_one_line_naming_the_file(tmp_path, text, words):
    path = tmp_path / 'summary.json'
    if text is not None:
        path.write_text(text)
    with pytest.raises(DispersionFileError) as raised:
        read_summary(path)
    message = str(raised.value)
    assert message.startswith(f'dispersion summary {path}') and words in message, message
    assert '\n' not in message


def test_sim_node_refuses_a_bad_summary_at_start_up_in_one_line(run_main, tmp_path):
    path = tmp_path / 'summary.json'
    path.write_text(_with(ellipses=[]))
    result = run_main(['sim_node', '--ros-args', '-p', f'dispersion_summary_file:={path}',
                       '-p', 'record:=false'])
    assert result.returncode == 2, str(result)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, str(result)
    assert f"dispersion summary {path}: has no 'ellipses'" in lines[0], str(result)


# The node, in-process: run-time changes.

@pytest.fixture
def lockstep_node(tmp_path):
    context = rclpy.Context()
    rclpy.init(context=context)
    made = []

    def make(**params):
        values = {'start_paused': True, 'auto_release_time': -1.0, 'reefing_cut_delay': -1.0,
                  'step_size_s': 0.01, 'steps_per_trigger': 10, 'record': False,
                  'publish_rate_hz': 10.0, 'release_altitude_m': 150.0, **params}
        node = SimNode(context=context, parameter_overrides=[
            Parameter(name, value=value) for name, value in values.items()])
        made.append(node)
        seen = []
        node.add_publish_hook(lambda topic, msg, _t: seen.append(
            deserialize_message(serialize_message(msg), MarkerArray)) if topic == 'markers'
            else None)
        return node, seen
    yield make
    for node in made:
        node.destroy_node()
    rclpy.shutdown(context=context)


def _step(node):
    coroutine = node._stepping.on_step(None, Trigger.Response())
    while True:
        try:
            coroutine.send(None)
        except StopIteration as done:
            assert done.value.success, done.value.message
            return
        node._stepping.on_timer()


def _carp(node, x, y, z=150.0):
    msg = PointStamped()
    msg.header.frame_id = 'map'
    msg.point.x, msg.point.y, msg.point.z = x, y, z
    node._scene.on_carp(msg)


def test_the_ellipses_follow_the_carp_then_the_release_and_the_file(lockstep_node, tmp_path):
    path = tmp_path / 'summary.json'
    summary = _summary_file(path)
    node, seen = lockstep_node(dispersion_summary_file=str(path))
    _step(node)
    assert _ellipses(seen[-1]) == {}  # no release point known yet: nothing drawn
    _carp(node, -80.0, 12.0)
    _step(node)
    _check_drawn(_ellipses(seen[-1]), summary, (-80.0, 12.0))
    # Released: about the run's own release point, the aircraft's then (the model alone here).
    _step(node)
    assert node._runs.received('release', 'service')[0]
    _step(node)
    sim = SpatialSimulator(table1.case(1), release_altitude=150.0, released=False)
    for _ in range(30):
        sim.step(0.01)
    sim.release()
    anchor = tuple(sim.sample().position_c[:2])
    assert anchor[0] > 0.0
    drawn = _ellipses(seen[-1])
    _check_drawn(drawn, summary, anchor)
    # A set to another file: drawn from the next publish on; a bad file is refused, and stays.
    other = tmp_path / 'other.json'
    wider = _summary_file(other, spread=(60.0, 20.0), seed=4)
    result, = node.set_parameters([Parameter('dispersion_summary_file', value=str(other))])
    assert result.successful, result.reason
    _step(node)
    _check_drawn(_ellipses(seen[-1]), wider, anchor)
    bad = tmp_path / 'bad.json'
    bad.write_text('{')
    result, = node.set_parameters([Parameter('dispersion_summary_file', value=str(bad))])
    assert not result.successful
    assert result.reason.startswith(
        f"dispersion_summary_file = '{bad}' is refused: dispersion summary {bad}, line 1 "
        'column 2: not valid JSON'), result.reason
    assert node.get_parameter('dispersion_summary_file').value == str(other)
    _step(node)
    _check_drawn(_ellipses(seen[-1]), wider, anchor)
    # The file in use changes on disk: drawn again; then broken: the last good ones stay.
    time.sleep(0.01)
    narrower = _summary_file(other, spread=(15.0, 5.0), seed=5)
    node._files.dispersion.check()
    _step(node)
    _check_drawn(_ellipses(seen[-1]), narrower, anchor)
    other.write_text('[]')
    node._files.dispersion.check()
    _step(node)
    _check_drawn(_ellipses(seen[-1]), narrower, anchor)
    # '' draws none.
    result, = node.set_parameters([Parameter('dispersion_summary_file', value='')])
    assert result.successful, result.reason
    _step(node)
    assert _ellipses(seen[-1]) == {}


# The node over DDS, in its log and over Foxglove.

def test_the_ellipses_reach_dds_the_log_and_foxglove(tmp_path):
    path = tmp_path / 'summary.json'
    summary = _summary_file(path)
    port = free_port()
    params = {'dispersion_summary_file': str(path), 'foxglove_port': port,
              'record_dir': str(tmp_path / 'runs'), 'auto_release_time': -1.0,
              'real_time_factor': 1.0}
    with node_and_peer(tmp_path, params) as (node, peer):
        peer.publish_carp(-80.0, 12.0, 457.2)
        peer.wait_for_node(node)
        client = FoxgloveClient(f'ws://127.0.0.1:{port}', timeout=TIMEOUT_S)
        try:
            client.wait_for_channels({'/markers'}, TIMEOUT_S)
            client.subscribe('/markers')

            def drawn_over_dds():
                return any(_ellipses(a) for a in peer.received['markers'][-5:])

            peer.spin_until(drawn_over_dds, TIMEOUT_S, 'the ellipses over DDS')
            array = [a for a in peer.received['markers'] if _ellipses(a)][-1]
            _check_drawn(_ellipses(array), summary, (-80.0, 12.0))
            client.wait_for(lambda: any(
                _ellipses(deserialize_message(data, MarkerArray))
                for _, data in client.messages['/markers']), TIMEOUT_S, 'ellipses over Foxglove')
            served = {t: data for t, data in client.messages['/markers']
                      if _ellipses(deserialize_message(data, MarkerArray))}
        finally:
            client.close()
        assert node.close() == 0
    (log,) = sorted(Path(tmp_path / 'runs').glob('*/*_0.mcap'))
    with open(log, 'rb') as stream:
        recorded = {m.log_time: m.data for _, _, m in
                    make_reader(stream).iter_messages(topics=['/markers'])}
    with_ellipses = [data for data in recorded.values()
                     if _ellipses(deserialize_message(data, MarkerArray))]
    assert with_ellipses, 'no ellipse in the log'
    _check_drawn(_ellipses(deserialize_message(with_ellipses[-1], MarkerArray)), summary,
                 (-80.0, 12.0))
    # Foxglove got the very bytes the node recorded.
    common = set(served) & set(recorded)
    assert common, 'no served message of a recorded time'
    assert all(served[t] == recorded[t] for t in common)
