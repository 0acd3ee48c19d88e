"""
``carp_release`` in the loop: sim_node in one subprocess, carp_release in another, on sim time.

sim_node flies the aircraft toward the target in the true wind and waits for the release
command; carp_release plans the CARP in its forecast wind and sends ``release`` when the
aircraft gets there. The result is read from sim_node's MCAP log with ``analyze --json``, as a
user would: with a correct forecast the cargo lands within 2 m of the target; with a forecast
wrong by a known amount, it lands where the physics core predicts for that error (1 m).
"""

import json
import math
import signal
import subprocess
import time

from geometry_msgs.msg import PointStamped
from helpers.env import executable, make_ros_env
from helpers.sim_node_harness import parameter_msg, SimNodeProcess
from para2body_ros.physics import table1
from para2body_ros.physics.carp import compute_carp, ground_velocity, simulate_drop
from para2body_ros.physics.wind import build_wind
from para2body_ros.recording import qos
import pytest
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String
from std_srvs.srv import SetBool
import yaml

ALTITUDE = 150.0
HEADING = 0.0
TARGET = (40.0, -25.0)
APPROACH_S = 6.0
"""Sim time from the start of the run to the aircraft's crossing of the CARP."""
RTF = 1.0
"""sim_node's real-time factor: its command latency, in sim time, scales with it."""
START_TIMEOUT_S = 60.0
RUN_TIMEOUT_S = 120.0
NAMESPACE = '/carp_hil'

VEERING_CSV = ('altitude_m,speed_mps,from_deg\n'
               '0,3,150\n'
               '60,6,200\n'
               '150,9,250\n'
               '400,12,300\n')


def _start_for(crossing_point, wind):
    """Return the aircraft start from which its ground track reaches the point at APPROACH_S."""
    vx, vy = ground_velocity(table1.case(1), wind, ALTITUDE, HEADING)
    return (crossing_point[0] - vx * APPROACH_S, crossing_point[1] - vy * APPROACH_S)


class _Listener:
    """The test's node in NAMESPACE: carp_release's outputs, and sim_node's pause service."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('carp_hil_listener', namespace=NAMESPACE,
                                      context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.events, self.carps, self.sim_events = [], [], []
        self.node.create_subscription(String, 'carp/events',
                                      lambda msg: self.events.append(json.loads(msg.data)), 100)
        self.node.create_subscription(
            String, 'events', lambda msg: self.sim_events.append(json.loads(msg.data)['event']),
            qos.EVENTS.to_rclpy())
        self.node.create_subscription(PointStamped, 'carp', self.carps.append,
                                      qos.LATCHED_STATE.to_rclpy())
        self.pause = self.node.create_client(SetBool, 'pause')
        self.set_parameters = self.node.create_client(SetParameters, 'sim_node/set_parameters')

    def spin_for(self, duration):
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)

    def resume(self):
        assert self.pause.wait_for_service(timeout_sec=START_TIMEOUT_S)
        future = self.pause.call_async(SetBool.Request(data=False))
        self.executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done() and future.result().success, future.result()

    def flat_out(self):
        """Let sim_node fly as fast as it can (real_time_factor 0) from now on."""
        request = SetParameters.Request(parameters=[parameter_msg('real_time_factor', 0.0)])
        future = self.set_parameters.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done() and future.result().results[0].successful, future.result()

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _fly(tmp_path, true_wind_params, forecast_params, start, sim_extra=None, track='air'):
    """
    Run sim_node (true wind) and carp_release (forecast) until the cargo lands.

    Both fly (and plan for) ``aircraft_track`` ``track``: 'air' for the tests of the drifting
    aircraft (the model's original flight, whose start is computed from its drift); ``None``:
    not given, both nodes at their default ('ground').

    Both run in NAMESPACE, so that no other graph's commands reach them.

    :returns: ``(analysis, carp_events, carp, carp_log)``: ``analyze --json`` of the recorded
        run, the JSON objects carp_release published on ``carp/events``, its last ``carp``
        message and its log.
    """
    shared = {'release_altitude_m': ALTITUDE, 'heading': HEADING, 'target_x': TARGET[0],
              'target_y': TARGET[1]}
    if track is not None:
        shared['aircraft_track'] = track
    sim_params = dict(shared, **true_wind_params, auto_release_time=-1.0,
                      real_time_factor=RTF, aircraft_start_x=start[0],
                      aircraft_start_y=start[1], start_paused=True, exit_on_landing=True,
                      record_dir=str(tmp_path / 'runs'), **(sim_extra or {}))
    carp_params = dict(shared, **forecast_params)
    carp_file = tmp_path / 'carp_release.yaml'
    carp_file.write_text(yaml.safe_dump({'/**': {'ros__parameters': carp_params}}))
    ns = ['-r', f'__ns:={NAMESPACE}']
    sim = SimNodeProcess(tmp_path, sim_params, ros_args=ns)
    carp_log = tmp_path / 'carp_release.log'
    with open(carp_log, 'w') as log:
        carp = subprocess.Popen(
            [str(executable('carp_release')), '--ros-args', '--params-file', str(carp_file),
             *ns], stdout=log, stderr=subprocess.STDOUT, cwd=str(tmp_path),
            env=make_ros_env(PYTHONUNBUFFERED='1', RCUTILS_LOGGING_BUFFERED_STREAM='0'))
    listener = None
    try:
        listener = _Listener()
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            listener.spin_for(0.2)
            names = {info.node_name for info in
                     listener.node.get_subscriptions_info_by_topic(f'{NAMESPACE}/release')}
            publishers = {info.node_name for info in
                          listener.node.get_publishers_info_by_topic(f'{NAMESPACE}/release')}
            if 'sim_node' in names and 'carp_release' in publishers and listener.carps:
                break
            assert carp.poll() is None, carp_log.read_text()
            assert sim.process.poll() is None, sim.log()
        else:
            pytest.fail(f'carp_release or sim_node did not start; logs:\n'
                        f'{carp_log.read_text()}\n{sim.log()}')
        listener.resume()
        deadline = time.monotonic() + RUN_TIMEOUT_S
        # Real time while carp_release has a command to send (the release, and the cut if it
        # sends one); after that, nothing of the loop is timed: sim_node flies flat out to the
        # ground (the fall, 10-20 s of each test's wall time otherwise).
        waits = {'release', 'reefing_cut'} if forecast_params.get('send_reefing_cut') else {
            'release'}
        while sim.process.poll() is None and time.monotonic() < deadline:
            listener.spin_for(0.05)
            if waits is not None and waits <= set(listener.sim_events):
                listener.flat_out()
                waits = None
        assert sim.process.poll() == 0, sim.log()
        listener.spin_for(0.5)
    finally:
        if listener is not None:
            listener.close()
        sim.close()
        carp.send_signal(signal.SIGINT)
        try:
            carp.wait(timeout=20)
        except subprocess.TimeoutExpired:
            carp.kill()
            carp.wait(timeout=10)
    assert carp.returncode == 0, carp_log.read_text()
    logs = sorted((tmp_path / 'runs').iterdir())
    assert len(logs) == 1, logs
    done = subprocess.run([str(executable('analyze')), '--json', str(logs[0])],
                          capture_output=True, text=True, timeout=120, env=make_ros_env())
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout), listener.events, listener.carps[-1], carp_log.read_text()


def _check_release(analysis, events, log):
    assert 'release sent at t = ' in log, log
    kinds = [e['event'] for e in events]
    assert 'armed' in kinds and 'release_sent' in kinds, kinds
    applied = [e for e in events if e['event'] == 'release_applied']
    assert len(applied) == 1, events
    assert applied[0]['release_t'] == pytest.approx(analysis['release_time_s'], abs=1e-9)
    # The aircraft reached the CARP APPROACH_S into the run; the release came within 20 ms.
    assert applied[0]['late_s'] == pytest.approx(0.0, abs=0.02), applied
    (landed,) = [e for e in events if e['event'] == 'landed']
    assert (landed['landing_x_m'], landed['landing_y_m']) == pytest.approx(
        (analysis['landing_x_m'], analysis['landing_y_m']), abs=1e-6)
    assert landed['miss_distance_m'] == pytest.approx(analysis['miss_distance_m'], abs=1e-6)
    assert landed['released_by_carp_release'] is True


@pytest.mark.parametrize('wind', ['constant', 'profile', 'cut sent 2 s after release'])
def test_a_correct_forecast_lands_on_the_target(tmp_path, wind):
    sim_extra, cut_delay = {}, 0.0
    if wind == 'profile':
        profile = tmp_path / 'veering.csv'
        profile.write_text(VEERING_CSV)
        params = {'wind_profile_file': str(profile)}
        model = build_wind(profile_file=str(profile))
    else:
        params = {'wind_east': -5.0, 'wind_north': 3.0}
        model = build_wind(-5.0, 3.0)
    forecast = dict(params)
    if wind.startswith('cut sent'):
        # sim_node waits for the cut; carp_release plans for it and sends it.
        cut_delay = 2.0
        sim_extra = {'reefing_cut_delay': -1.0}
        forecast.update(reefing_cut_delay=cut_delay, send_reefing_cut=True)
    plan = compute_carp(table1.case(1), model, altitude=ALTITUDE, heading=HEADING,
                        target=TARGET, cut_delay=cut_delay)
    analysis, events, carp, log = _fly(tmp_path, params, forecast,
                                       _start_for(plan.point, model), sim_extra)
    _check_release(analysis, events, log)
    assert (carp.point.x, carp.point.y, carp.point.z) == pytest.approx(
        plan.point + (ALTITUDE,), abs=1e-6)
    assert carp.header.frame_id == 'map'
    assert analysis['cut_time_s'] - analysis['release_time_s'] == pytest.approx(
        cut_delay, abs=0.02)
    assert ('reefing_cut_sent' in [e['event'] for e in events]) == (cut_delay > 0.0)
    landing = (analysis['landing_x_m'], analysis['landing_y_m'])
    assert analysis['miss_distance_m'] == pytest.approx(math.dist(landing, TARGET), abs=1e-6)
    assert analysis['miss_distance_m'] < 2.0, (analysis, events)


def test_a_wrong_forecast_misses_by_what_the_core_predicts(tmp_path):
    # The true wind blows 4 m/s more to the north than the forecast: the cargo drifts about
    # 4 m/s x 14 s north of the target.
    true = {'wind_east': -5.0, 'wind_north': 3.0}
    forecast = {'wind_east': -5.0, 'wind_north': -1.0}
    config = table1.case(1)
    true_wind, forecast_wind = build_wind(-5.0, 3.0), build_wind(-5.0, -1.0)
    planned = compute_carp(config, forecast_wind, altitude=ALTITUDE, heading=HEADING,
                           target=TARGET)
    start = _start_for(planned.point, true_wind)
    # The core's prediction: the controller releases where the true track comes abeam its
    # CARP; from there the true wind's drop lands.
    on_track = compute_carp(config, forecast_wind, altitude=ALTITUDE, heading=HEADING,
                            target=TARGET, aircraft=start,
                            ground_velocity_mps=ground_velocity(config, true_wind, ALTITUDE,
                                                                HEADING))
    true_drop = simulate_drop(config, true_wind, altitude=ALTITUDE, heading=HEADING)
    predicted = (on_track.release_point[0] + true_drop.offset[0],
                 on_track.release_point[1] + true_drop.offset[1])
    predicted_miss = math.dist(predicted, TARGET)
    assert predicted_miss > 40.0

    analysis, events, carp, log = _fly(tmp_path, true, forecast, start)
    assert (carp.point.x, carp.point.y) == pytest.approx(planned.point, abs=1e-6)
    _check_release(analysis, events, log)
    landing = (analysis['landing_x_m'], analysis['landing_y_m'])
    assert analysis['miss_distance_m'] == pytest.approx(predicted_miss, abs=1.0), analysis
    assert math.dist(landing, predicted) < 1.0, (landing, predicted)


def test_a_ground_track_through_the_carp_lands_on_the_target_in_a_crosswind(tmp_path):
    # Both nodes at their default aircraft_track (ground): the aircraft crabs into an 8 m/s
    # crosswind and holds its track along the heading, so the run-in is simply laid through the
    # CARP (a start 400 m before it along the heading; no drift, crab or ground speed computed
    # by hand), and carp_release plans the CARP for the crabbed release.
    wind = {'wind_east': 2.0, 'wind_north': 8.0}
    model = build_wind(2.0, 8.0)
    plan = compute_carp(table1.case(1), model, altitude=ALTITUDE, heading=HEADING,
                        target=TARGET, aircraft_track='ground')
    start = (plan.point[0] - 400.0 * math.cos(HEADING), plan.point[1] - 400.0 * math.sin(HEADING))
    analysis, events, carp, log = _fly(tmp_path, wind, wind, start, track='ground')
    _check_release(analysis, events, log)
    assert (carp.point.x, carp.point.y) == pytest.approx(plan.point, abs=1e-6)
    (armed,) = [e for e in events if e['event'] == 'armed']
    assert armed['cross_track_m'] == pytest.approx(0.0, abs=0.01), armed
    assert analysis['miss_distance_m'] < 2.0, (analysis, events)
    print(f"ground track in a crosswind: miss {analysis['miss_distance_m']:.3f} m")
    # The same start flown 'air' drifts 8 m/s north for the ~6 s run-in: ~50 m off the track.
    drifting = compute_carp(table1.case(1), model, altitude=ALTITUDE, heading=HEADING,
                            target=TARGET, aircraft=start, aircraft_track='air')
    assert abs(drifting.cross_track) > 40.0


def test_a_stick_of_two_stage_bundles_in_a_crosswind_is_centred_on_the_target(tmp_path):
    """
    K = 4 two-stage bundles 1 s apart in a crosswind: carp_release gives the green light.

    The aircraft (``aircraft_track: air``, today's: it drifts) starts on its ground track
    through the green-light point, as the single-drop tests place it; the stick's centre lands
    within 5 m of the target.
    """
    from para2body_ros.physics import reefing, stick

    staged = {'reefing_stage_ratios': [0.0, 0.3], 'reefing_stage_cut_delays': [0.0, 3.0],
              'reefing_stage_fill_times': [2.0, 3.0], 'reefing_stage_growths': [2.0, 2.0]}
    wind = {'wind_east': 1.0, 'wind_north': 5.0}
    model = build_wind(1.0, 5.0)
    config = table1.case(1, reefing_stages=reefing.from_named_arrays(staged))
    plan, _ = stick.compute_stick_carp(config, model, altitude=ALTITUDE, heading=HEADING,
                                       target=TARGET, exit_intervals=(1.0, 1.0, 1.0))
    the_stick = {'bundles': 4, 'exit_interval_s': [1.0]}
    analysis, events, carp, log = _fly(tmp_path, wind, {**wind, **staged, **the_stick},
                                       _start_for(plan.point, model), {**staged, **the_stick})
    assert 'release sent at t = ' in log, log
    assert (carp.point.x, carp.point.y) == pytest.approx(plan.point, abs=1e-6)
    assert [b['bundle'] for b in analysis['bundles']] == [1, 2, 3, 4]
    exits = [b['release_time_s'] - analysis['release_time_s'] for b in analysis['bundles']]
    assert exits == pytest.approx([0.0, 1.0, 2.0, 3.0], abs=1e-6)
    centre = (analysis['stick_centre_x_m'], analysis['stick_centre_y_m'])
    assert math.dist(centre, TARGET) < 5.0, (centre, analysis['bundles'])
    (landed,) = [e for e in events if e['event'] == 'landed']
    assert (landed['landing_x_m'], landed['landing_y_m']) == pytest.approx(centre, abs=1e-6)


def test_a_ground_track_stick_laid_through_the_green_light_is_centred_on_the_target(tmp_path):
    """
    K = 4 two-stage bundles 1 s apart in a crosswind, both nodes at ``aircraft_track: ground``.

    The nodes' default: the aircraft crabs into a 7 m/s crosswind and holds its track along the
    heading, so its run-in is simply laid through the green-light point (400 m before it along
    the heading: no drift, crab or ground speed computed by hand); carp_release plans the
    stick's green light on that track and the stick's centre lands within 5 m of the target.
    """
    from para2body_ros.physics import reefing, stick

    staged = {'reefing_stage_ratios': [0.0, 0.3], 'reefing_stage_cut_delays': [0.0, 3.0],
              'reefing_stage_fill_times': [2.0, 3.0], 'reefing_stage_growths': [2.0, 2.0]}
    wind = {'wind_east': 1.5, 'wind_north': 7.0}
    model = build_wind(1.5, 7.0)
    config = table1.case(1, reefing_stages=reefing.from_named_arrays(staged))
    plan, planned = stick.compute_stick_carp(config, model, altitude=ALTITUDE, heading=HEADING,
                                             target=TARGET, exit_intervals=(1.0, 1.0, 1.0),
                                             aircraft_track='ground')
    start = (plan.point[0] - 400.0 * math.cos(HEADING), plan.point[1] - 400.0 * math.sin(HEADING))
    the_stick = {'bundles': 4, 'exit_interval_s': [1.0]}
    analysis, events, carp, log = _fly(tmp_path, wind, {**wind, **staged, **the_stick}, start,
                                       {**staged, **the_stick}, track=None)
    assert 'release sent at t = ' in log, log
    assert (carp.point.x, carp.point.y) == pytest.approx(plan.point, abs=1e-6)
    (armed,) = [e for e in events if e['event'] == 'armed']
    assert armed['cross_track_m'] == pytest.approx(0.0, abs=0.01), armed
    assert [b['bundle'] for b in analysis['bundles']] == [1, 2, 3, 4]
    exits = [b['release_time_s'] - analysis['release_time_s'] for b in analysis['bundles']]
    assert exits == pytest.approx([0.0, 1.0, 2.0, 3.0], abs=1e-6)
    # The exits on the track along the heading (analyze's track: first exit to last).
    assert analysis['stick_track'] == pytest.approx([math.cos(HEADING), math.sin(HEADING)],
                                                    abs=1e-6)
    centre = (analysis['stick_centre_x_m'], analysis['stick_centre_y_m'])
    miss = math.dist(centre, TARGET)
    print(f'ground-track stick of 4 two-stage bundles in a crosswind: centre miss {miss:.3f} m, '
          f"length {analysis['stick_length_m']:.1f} m (planned {planned.footprint[0]:.1f})")
    assert miss < 5.0, (centre, analysis['bundles'])
    assert analysis['stick_length_m'] == pytest.approx(planned.footprint[0], abs=2.0)
    (landed,) = [e for e in events if e['event'] == 'landed']
    assert (landed['landing_x_m'], landed['landing_y_m']) == pytest.approx(centre, abs=1e-6)
    # Planned for the drifting aircraft instead, the green light is tens of metres away.
    drifting, _ = stick.compute_stick_carp(config, model, altitude=ALTITUDE, heading=HEADING,
                                           target=TARGET, exit_intervals=(1.0, 1.0, 1.0))
    assert math.dist(drifting.point, plan.point) > 5.0
