"""
``sim_node`` hands the kernel its steps in batches: the same run as one step at a time.

The node (in this process) flies a two-stage canopy in a wind profile to the
ground; a loop over the physics core that steps once per call and tracks the figures as the
node did before its batches gives the same peak tension, its time and each stage's peak, bit
for bit, and the node publishes one ``/clock`` per step, each one step after the last.
"""

import dataclasses

from helpers.inproc import node_factory
import numpy as np
from para2body_ros.physics import reefing, table1
from para2body_ros.physics.spatial import SpatialSimulator
from para2body_ros.physics.state import STATE_SIZE
from para2body_ros.physics.summary import RunTracker
from para2body_ros.physics.wind import ProfileWind
import pytest

ARRAYS = {'reefing_stage_ratios': [0.0, 0.3], 'reefing_stage_cut_delays': [1.0, 2.5],
          'reefing_stage_fill_times': [1.0, 2.0], 'reefing_stage_growths': [2.0, 2.0]}
PROFILE = 'altitude_m,east_mps,north_mps\n0,2,-1\n60,5,1\n150,7,3\n'
DT = 0.001
ALTITUDE_M = 90.0


def _one_step_at_a_time(profile, release_s):
    """Return the ground summary of the core stepped once per call, tracked step by step."""
    config = dataclasses.replace(table1.case(1),
                                 reefing_stages=reefing.from_named_arrays(ARRAYS))
    sim = SpatialSimulator(config, release_altitude=ALTITUDE_M, target=(0.0, 0.0),
                           wind=ProfileWind.from_file(profile), released=False,
                           aircraft_track='ground')  # the node's default
    tracker = RunTracker(len(config.stages))
    steps = 0
    while sim.landing is None:
        if sim.release_time is None and sim.t + 0.5 * DT >= release_s:
            before = len(sim.events)
            sim.release()
            for event in sim.events[before:]:
                tracker.add(event)
        events = sim.step(DT)
        steps += 1
        tension = sim.tension
        if events or tension > tracker.threshold:
            tracker.step(sim.t, tension, events)
    # The node reports sim time: the run time on its ns grid (run 1 starts at 0).
    return tracker.summary(lambda t: round(t * 1e9) / 1e9), steps


@pytest.mark.parametrize('release_s', [0.5, 0.503, 0.517])
def test_batches_give_the_figures_and_clocks_of_single_steps(tmp_path, release_s):
    # Three release times: the batches fall differently on the run's steps.
    profile = tmp_path / 'profile.csv'
    profile.write_text(PROFILE)
    with node_factory(tmp_path / 'runs') as make:
        node, seen = make(start_paused=False, real_time_factor=0.0, step_size_s=DT,
                          auto_release_time=release_s, reefing_cut_delay=-1.0,
                          release_altitude_m=ALTITUDE_M, wind_profile_file=str(profile),
                          clock_rate_hz=1000.0, publish_rate_hz=50.0, **ARRAYS)
        while node.simulator.landing is None:
            node._stepping.on_timer()
        clocks = [msg.clock.sec * 10**9 + msg.clock.nanosec for msg in seen.of('/clock')]
        (ground,) = seen.events('ground')
    want, steps = _one_step_at_a_time(profile, release_s)
    for key in ('peak_tension_n', 'peak_tension_time_s', 'stage_peak_tension_n',
                'stage_cut_times_s'):
        assert ground[key] == want[key], key
    assert len(set(ground['stage_peak_tension_n'])) == 3  # three stages flown
    # One /clock per step, each 1 ms after the last, up to the step of ground contact.
    assert clocks[0] == 10**6
    assert all(b - a == 10**6 for a, b in zip(clocks, clocks[1:])), clocks[:5]
    assert len(clocks) >= steps
    assert clocks[steps - 1] == steps * 10**6  # the landing step


def test_the_cores_batches_are_its_single_steps(tmp_path):
    """Simulator.advance and its tensions: the states and tensions of step() calls, bit for bit."""
    profile = tmp_path / 'profile.csv'
    profile.write_text(PROFILE)
    config = dataclasses.replace(table1.case(1),
                                 reefing_stages=reefing.from_named_arrays(ARRAYS))
    sims = [SpatialSimulator(config, release_altitude=ALTITUDE_M,
                             wind=ProfileWind.from_file(profile)) for _ in range(2)]
    single, batched = sims
    record = np.empty((37, STATE_SIZE))
    rows = []
    while batched.landing is None:
        times = batched.advance(DT, 37, record)
        tensions = batched.tensions(record, len(times))
        for t, tension in zip(times, tensions):
            single.step(DT)
            rows.append((t, tension, single.t, single.tension))
        assert batched.state.tolist() == single.state.tolist()
    assert all(a == c and b == d for a, b, c, d in rows)
    assert single.landing == batched.landing and len(rows) > 3000, len(rows)
    assert [e.kind for e in single.events] == [e.kind for e in batched.events]
