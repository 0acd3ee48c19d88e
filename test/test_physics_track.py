"""
The run-in over the ground (``aircraft_track``): the aircraft crabs into the mean wind.

With ``aircraft_track`` 'ground' the flight kernel's aircraft flies the horizontal air velocity
a_h (|a_h| = V_a cos(Phi_0)) for which a_h + w lies along the heading, in the mean wind w at its
altitude, and the cargo leaves with that air velocity; 'air' is the model's original flight
(airspeed along the heading, drifting). doc/physics.md, "Beyond the report: a run-in over the
ground".
"""

import dataclasses
import math

import numpy as np
from para2body_ros.physics import engine, spatial_batch, table1
from para2body_ros.physics.carp import compute_carp, ground_velocity
from para2body_ros.physics.errors import SimulationError
from para2body_ros.physics.scenario import Scenario
from para2body_ros.physics.spatial import SpatialSimulator
from para2body_ros.physics.wind import (
    BoundaryLayerWind,
    build_wind,
    ConstantWind,
    DiscreteGust,
    ProfileWind,
)
import pytest

ALTITUDE = 300.0
HEADING = 0.4


def cross_track(point, heading=HEADING, origin=(0.0, 0.0)):
    """Return the signed distance of ``point`` to the left of the track through ``origin``, m."""
    dx, dy = point[0] - origin[0], point[1] - origin[1]
    return -dx * math.sin(heading) + dy * math.cos(heading)


def winds():
    """Return named winds with a crosswind at the aircraft's altitude."""
    return {
        'constant': ConstantWind(4.0, 9.0),
        'power law': BoundaryLayerWind(4.0, 9.0, 10.0, exponent=1.0 / 7.0),
        'veering profile': ProfileWind([(0.0, 2.0, -3.0), (200.0, 6.0, 5.0),
                                        (400.0, -4.0, 14.0)]),
        'profile and turbulence': build_wind(3.0, 7.0, shear_exponent=0.14,
                                             turbulence='moderate', turbulence_seed=3),
    }


@pytest.mark.parametrize('name', list(winds()))
@pytest.mark.parametrize('flight_path_deg', [0.0, 3.0])
def test_crabbing_holds_the_ground_track(name, flight_path_deg):
    # Level (closed form where the mean wind cannot change) and descending 3 deg through
    # the shear (the aircraft's grid integration): an hour of flight stays on the track.
    config = dataclasses.replace(table1.case(1),
                                 flight_path_angle=math.radians(flight_path_deg))
    wind = winds()[name]
    altitude = 3000.0 if flight_path_deg else ALTITUDE
    sim = SpatialSimulator(config, heading=HEADING, release_altitude=altitude,
                           aircraft_start=(120.0, -80.0), wind=wind, released=False,
                           aircraft_track='ground')
    worst = 0.0
    for t in np.linspace(0.0, 3600.0 if not flight_path_deg else 800.0, 181):
        (x, y, z), velocity = sim.aircraft_state(float(t))
        worst = max(worst, abs(cross_track((x, y), origin=(120.0, -80.0))))
        mean = wind.mean_velocity(z)
        air = [v - w for v, w in zip(velocity, mean)]
        # Its airspeed is V_a, its ground velocity along the heading, forward.
        assert math.hypot(*air) == pytest.approx(config.aircraft_speed, rel=1e-12)
        assert math.hypot(air[0], air[1]) == pytest.approx(
            config.aircraft_speed * math.cos(config.flight_path_angle), rel=1e-12)
        assert cross_track(velocity[:2]) == pytest.approx(0.0, abs=1e-12)
        assert velocity[0] * math.cos(HEADING) + velocity[1] * math.sin(HEADING) > 0.0
    assert worst < 1e-6, worst
    # Flying 'air' instead, the same wind carries it off the track by kilometres.
    drifting = SpatialSimulator(config, heading=HEADING, release_altitude=altitude,
                                aircraft_start=(120.0, -80.0), wind=wind, released=False)
    (x, y, _), _ = drifting.aircraft_state(600.0)
    assert abs(cross_track((x, y), origin=(120.0, -80.0))) > 500.0


def test_the_crab_formula():
    # a_h = sqrt(|a_h|^2 - (w.n)^2) h - (w.n) n, by hand for a north crosswind, heading east.
    config = table1.case(1)
    a = engine.crab(config, -5.0, 12.0, 0.0)
    along = math.sqrt(config.aircraft_speed ** 2 - 144.0)
    assert a == pytest.approx((along, -12.0), abs=1e-12)
    sim = SpatialSimulator(config, heading=0.0, release_altitude=ALTITUDE,
                           wind=ConstantWind(-5.0, 12.0), released=False,
                           aircraft_track='ground')
    _, velocity = sim.aircraft_state(10.0)
    assert velocity == pytest.approx((along - 5.0, 0.0, 0.0), abs=1e-12)
    assert ground_velocity(config, ConstantWind(-5.0, 12.0), ALTITUDE, 0.0, 'ground') == \
        pytest.approx((along - 5.0, 0.0), abs=1e-12)
    assert engine.air_heading(config, ConstantWind(-5.0, 12.0), 0.0, ALTITUDE, 'ground') == \
        pytest.approx(math.atan2(-12.0, along), abs=1e-15)
    assert engine.air_heading(config, ConstantWind(-5.0, 12.0), 0.0, ALTITUDE, 'air') == 0.0


def _fly(config, track, wind=None, heading=HEADING, carried_s=1.5, dt=0.01):
    sim = SpatialSimulator(config, heading=heading, release_altitude=ALTITUDE,
                           aircraft_start=(30.0, -20.0), target=(500.0, 200.0), wind=wind,
                           released=False, aircraft_track=track)
    sim.run(dt, t_end=carried_s, stop_on=())
    sim.release()
    sim.reefing_cut()
    trajectory = sim.run(dt, t_end=200.0, stop_on=())
    return sim, trajectory


@pytest.mark.parametrize('case', sorted(table1.CASES))
def test_still_air_ground_is_air_bit_for_bit(case):
    config = table1.case(case)
    air, air_run = _fly(config, 'air')
    ground, ground_run = _fly(config, 'ground')
    assert air.touchdown is not None
    assert ground.touchdown == air.touchdown
    assert np.array_equal(ground_run.t, air_run.t)
    assert np.array_equal(ground_run.y, air_run.y)
    assert [(e.kind, e.t) for e in ground.events] == [(e.kind, e.t) for e in air.events]
    assert ground.aircraft_state(77.7) == air.aircraft_state(77.7)


def test_still_air_and_a_headwind_batch_ground_is_air_bit_for_bit():
    # Every Table I case, the M-drop loop; in a steady wind along the track there is no crab
    # either, so 'ground' is 'air' bit for bit there too.
    configs = [table1.case(c) for c in sorted(table1.CASES)]
    for wind in (None, ConstantWind(-6.0 * math.cos(HEADING), -6.0 * math.sin(HEADING))):
        a = spatial_batch.run(configs, 0.01, headings=HEADING, release_altitudes=ALTITUDE,
                              winds=wind, aircraft_tracks='air')
        g = spatial_batch.run(configs, 0.01, headings=HEADING, release_altitudes=ALTITUDE,
                              winds=wind, aircraft_tracks='ground')
        for name in ('landing_time', 'landing_state', 'peak_tension', 't_eq', 'theta_max'):
            assert np.array_equal(getattr(a, name), getattr(g, name), equal_nan=True), name


@pytest.mark.parametrize('form', ['paper', 'conservative'])
def test_the_cargo_leaves_with_the_crabbed_air_velocity(form):
    # In a constant wind W (Galilean invariance) a drop from the crabbing aircraft is the
    # still-air drop at the crab's heading, carried by W: the cargo left with the air velocity
    # V_a - V_r along the aircraft's nose, not along the track.
    config = table1.case(1, momentum_form=form)
    wind = ConstantWind(3.0, 11.0)
    ground, _ = _fly(config, 'ground', wind, carried_s=0.0)
    nose = engine.air_heading(config, wind, HEADING, ALTITUDE, 'ground')
    still, _ = _fly(config, 'air', None, heading=nose, carried_s=0.0)
    t = ground.touchdown
    s = still.touchdown
    assert t.t == pytest.approx(s.t, abs=1e-9)
    expected = (s.point[0] + 3.0 * s.t, s.point[1] + 11.0 * s.t)
    assert t.point == pytest.approx(expected, abs=1e-7)
    air, _ = _fly(config, 'air', wind, carried_s=0.0)
    assert math.dist(air.touchdown.point, t.point) > 5.0  # the crab moves the landing point


def test_bad_tracks_and_winds_are_refused_in_one_line():
    config = table1.case(1)
    for call in (lambda: SpatialSimulator(config, aircraft_track='crab'),
                 lambda: engine.parameters(config, track='Ground'),
                 lambda: spatial_batch.run([config], 0.01, aircraft_tracks='sideways'),
                 lambda: compute_carp(config, altitude=ALTITUDE, aircraft_track='')):
        with pytest.raises(ValueError) as error:
            call()
        message = str(error.value)
        assert '\n' not in message and "accepted 'ground' or 'air'" in message, message
    with pytest.raises(Exception) as error:
        Scenario(aircraft_track='over')
    assert "aircraft_track = 'over'" in str(error.value) and "'ground', 'air'" in str(
        error.value)
    v = config.aircraft_speed
    for east, north, what in ((0.0, v, 'crosswind 67.056'), (0.0, -v - 1.0, 'crosswind -68'),
                              (-v, 0.0, 'headwind 67.056'), (-40.0, 55.0, 'headwind 40')):
        with pytest.raises(ValueError) as error:
            SpatialSimulator(config, heading=0.0, release_altitude=ALTITUDE,
                             wind=ConstantWind(east, north), aircraft_track='ground')
        message = str(error.value)
        assert '\n' not in message and what in message and '67.056 m/s' in message, message
        assert "aircraft_track 'air'" in message
        SpatialSimulator(config, heading=0.0, release_altitude=ALTITUDE,
                         wind=ConstantWind(east, north), aircraft_track='air')  # drifts


def test_a_wind_change_it_cannot_fly_leaves_the_run_as_it_was():
    config = table1.case(1)
    sim = SpatialSimulator(config, heading=0.0, release_altitude=ALTITUDE,
                           wind=ConstantWind(0.0, 5.0), released=False, aircraft_track='ground')
    sim.run(0.01, t_end=2.0, stop_on=())
    before = (sim.t, sim.state.tolist(), sim.aircraft_state(5.0), list(sim.wind_changes))
    with pytest.raises(ValueError, match='crosswind 70 m/s'):
        sim.set_wind(ConstantWind(0.0, 70.0))
    assert (sim.t, sim.state.tolist(), sim.aircraft_state(5.0), list(sim.wind_changes)) == \
        before
    sim.set_wind(ConstantWind(0.0, 20.0))
    (x, y, _), _ = sim.aircraft_state(30.0)
    assert abs(y) < 1e-9


def test_climbing_into_a_crosswind_it_cannot_hold_fails_the_run():
    # Climbing 10 deg through a crosswind that grows to 80 m/s at 1000 m: the aircraft can
    # hold its track up to where the crosswind reaches its horizontal airspeed, then the run
    # fails with that reason (a clear one, not a non-finite state).
    config = dataclasses.replace(table1.case(1), flight_path_angle=math.radians(-10.0))
    wind = ProfileWind([(0.0, 0.0, 0.0), (1000.0, 0.0, 80.0)])
    sim = SpatialSimulator(config, heading=0.0, release_altitude=ALTITUDE, wind=wind,
                           released=False, aircraft_track='ground')
    level = config.aircraft_speed * math.cos(config.flight_path_angle)
    z_limit = 1000.0 * level / 80.0
    with pytest.raises(SimulationError) as error:
        sim.run(0.01, t_end=120.0, stop_on=())
    assert 'cannot hold its ground track' in str(error.value)
    reached = error.value.state[2]
    assert reached == pytest.approx(z_limit, abs=0.2)


def test_a_batch_drop_that_cannot_crab_fails_alone():
    config = table1.case(1)
    winds_ = [ConstantWind(0.0, 5.0), ConstantWind(0.0, 90.0), ConstantWind(0.0, -5.0)]
    result = spatial_batch.run([config] * 3, 0.01, headings=0.0, release_altitudes=ALTITUDE,
                               winds=winds_, aircraft_tracks='ground')
    assert [result.status_name(i) for i in range(3)] == ['landed', 'failed', 'landed']
    assert "aircraft_track 'ground' cannot be flown" in result.errors[1]
    # The others are their single-drop runs.
    for i in (0, 2):
        sim = SpatialSimulator(config, heading=0.0, release_altitude=ALTITUDE,
                               wind=winds_[i], aircraft_track='ground')
        sim.run(0.01, t_end=200.0, stop_on=())
        assert tuple(result.landing_point[:, i]) == pytest.approx(sim.touchdown.point,
                                                                  abs=1e-9)


def test_the_gusts_do_not_move_the_aircraft_but_blow_on_the_cargo():
    # The crab follows the mean wind (crews hold the track against it): a gust leaves the
    # aircraft's path as it was, and the cargo released in it drifts.
    config = table1.case(1)
    mean = ConstantWind(2.0, 6.0)
    gust = DiscreteGust(0.0, 8.0, 0.0, start_s=3.0, rise_s=2.0)
    calm_run = SpatialSimulator(config, heading=0.0, release_altitude=ALTITUDE, wind=mean,
                                released=False, aircraft_track='ground')
    gusty_run = SpatialSimulator(config, heading=0.0, release_altitude=ALTITUDE,
                                 wind=mean + gust, released=False, aircraft_track='ground')
    for t in (0.0, 4.0, 6.0, 30.0):
        a, b = calm_run.aircraft_state(t), gusty_run.aircraft_state(t)
        assert a[0] == pytest.approx(b[0], abs=1e-9) and a[1] == pytest.approx(b[1], abs=1e-12)
    for sim in (calm_run, gusty_run):
        sim.run(0.01, t_end=4.0, stop_on=())
        sim.release()
        sim.reefing_cut()
        sim.run(0.01, t_end=200.0, stop_on=())
    assert gusty_run.touchdown.point[1] - calm_run.touchdown.point[1] > 10.0


def test_a_drop_released_at_the_ground_track_carp_lands_on_the_target():
    # The plan flies the track model the aircraft flies: the aircraft starts anywhere on the
    # line through the CARP along the heading (no crab or drift computed by hand), and the
    # cargo leaves it where the plan's release time says: on the target.
    config = table1.case(1)
    target = (250.0, -140.0)
    for wind in (ConstantWind(-4.0, 9.0), ProfileWind([(0.0, 1.0, 3.0), (150.0, -3.0, 8.0),
                                                       (600.0, -6.0, 14.0)])):
        plan = compute_carp(config, wind, altitude=ALTITUDE, heading=HEADING, target=target,
                            aircraft_track='ground')
        start = (plan.point[0] - 800.0 * math.cos(HEADING),
                 plan.point[1] - 800.0 * math.sin(HEADING))
        on_track = compute_carp(config, wind, altitude=ALTITUDE, heading=HEADING,
                                target=target, aircraft=start, drop=plan.drop,
                                still_air=plan.still_air, aircraft_track='ground')
        assert on_track.cross_track == pytest.approx(0.0, abs=1e-9)
        dt = 1e-3
        steps = round(on_track.release_time / dt)
        sim = SpatialSimulator(config, heading=HEADING, release_altitude=ALTITUDE,
                               aircraft_start=start, target=target, wind=wind, released=False,
                               aircraft_track='ground')
        sim.run(dt, t_end=steps * dt, stop_on=())
        sim.release()
        sim.reefing_cut()
        sim.run(dt, t_end=sim.t + 200.0, stop_on=())
        # The release falls on the 1 ms grid: at most half a step (~3.5 cm) along the track.
        assert sim.touchdown.miss_distance < 0.1, sim.touchdown
        print(f'ground-track CARP, {wind!r}: miss {sim.touchdown.miss_distance:.4f} m')
        # The same plan flown 'air' (the drifting aircraft from the same start) misses by the
        # aircraft's drift over the run-in.
        drifting = compute_carp(config, wind, altitude=ALTITUDE, heading=HEADING,
                                target=target, aircraft=start, aircraft_track='air')
        assert abs(drifting.cross_track) > 50.0
