"""The spatial batch engine against the single-case spatial simulator, and its invariances."""

import dataclasses
import math

import numpy as np
from para2body_ros.physics import atmosphere, EventKind, spatial_batch, table1, wind
from para2body_ros.physics.spatial import SpatialSimulator
from para2body_ros.physics.summary import classify
import pytest

DT = 1e-2
PROFILE = wind.ProfileWind([(0.0, 2.0, -1.0), (60.0, 4.5, 0.5), (150.0, 7.0, 3.0),
                            (300.0, 9.0, 2.0), (600.0, 12.0, -2.0)])
SHEAR = wind.BoundaryLayerWind(-6.0, 3.0, 10.0, exponent=0.2)


def _conservative(number):
    return dataclasses.replace(table1.case(number), momentum_form='conservative')


def _mixed_set():
    """Return (config, heading, release altitude, start, target, wind, atmosphere) tuples."""
    isa = atmosphere.StandardAtmosphere(1200.0)
    return [
        (table1.case(1), 0.0, 457.2, (0.0, 0.0), (150.0, 0.0), None, None),
        (table1.case(1), 2.1, 300.0, (-40.0, 25.0), (0.0, 0.0), wind.ConstantWind(0.0, 8.0),
         None),
        (table1.case(1), -1.2, 250.0, (10.0, 10.0), (60.0, -90.0), PROFILE, None),
        (_conservative(1), 0.7, 350.0, (0.0, -100.0), (100.0, 100.0), PROFILE, isa),
        (table1.case(26), 3.0, 400.0, (500.0, 0.0), (0.0, 0.0), wind.ConstantWind(-5.0, 2.0),
         atmosphere.ConstantDensity(1.1)),
        (table1.case(45), 1.6, 200.0, (0.0, 0.0), (0.0, 0.0), SHEAR, isa),
        (_conservative(53), -2.8, 220.0, (30.0, 30.0), (-50.0, 20.0), PROFILE, None),
        (table1.case(35), 0.3, 45.0, (0.0, 0.0), (20.0, 0.0), PROFILE, None),  # lands inflating
    ]


def _run_batch(cases, dt=DT, **kwargs):
    configs, headings, altitudes, starts, targets, winds, atmospheres = zip(*cases)
    return spatial_batch.run(configs, dt, headings=headings, release_altitudes=altitudes,
                             aircraft_starts=starts, targets=targets, winds=winds,
                             atmospheres=atmospheres, **kwargs)


def _run_single(case, dt=DT):
    cfg, heading, altitude, start, target, wind_model, atm = case
    sim = SpatialSimulator(cfg, heading=heading, release_altitude=altitude,
                           aircraft_start=start, target=target, wind=wind_model,
                           atmosphere=atm)
    trajectory = sim.run(dt, stop_on=(EventKind.GROUND,), t_end=spatial_batch.DEFAULT_T_END)
    return sim, trajectory


def _vector_close(actual, expected, rel=1e-9):
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    return np.linalg.norm(actual - expected) <= rel * max(np.linalg.norm(expected), 1.0)


def _heading_theta(trajectory, heading):
    y = trajectory.y
    forward = (y[0] - y[6]) * math.cos(heading) + (y[1] - y[7]) * math.sin(heading)
    return np.arctan2(y[8] - y[2], forward)


def _assert_case_equal(result, i, case, sim, trajectory):
    cfg, heading, altitude = case[0], case[1], case[2]
    touchdown = sim.touchdown
    assert result.status_name(i) == 'landed' and result.errors[i] is None
    ours = result.touchdown(i)
    assert ours.time_of_fall == pytest.approx(touchdown.time_of_fall, rel=1e-9)
    assert _vector_close(ours.point, touchdown.point)
    assert _vector_close(ours.velocity, touchdown.velocity)
    assert ours.speed == pytest.approx(touchdown.speed, rel=1e-9)
    assert ours.miss_distance == pytest.approx(touchdown.miss_distance, rel=1e-9, abs=1e-9)
    assert ours.target == touchdown.target
    assert result.miss_distance[i] == pytest.approx(touchdown.miss_distance, rel=1e-9,
                                                    abs=1e-9)
    assert result.landing_speed[i] == pytest.approx(touchdown.speed, rel=1e-9)
    assert _vector_close(result.state_final[:, i], trajectory.y[:, -1])
    assert result.t_final[i] == trajectory.t[-1]
    assert result.steps[i] == trajectory.t.size - 1
    tension = trajectory.tension
    k = int(np.argmax(tension))
    assert result.peak_tension[i] == pytest.approx(tension[k], rel=1e-9)
    assert result.peak_tension_time[i] == trajectory.t[k]
    assert result.initial_tension[i] == pytest.approx(tension[0], rel=1e-9)
    event = trajectory.event(EventKind.EQUILIBRIUM)
    theta = _heading_theta(trajectory, heading)
    if event is None:
        assert math.isnan(result.t_eq[i]) and math.isnan(result.altitude_loss[i])
        until = np.ones(trajectory.t.size, dtype=bool)
    else:
        assert result.equilibrium_time[i] == pytest.approx(event.t, rel=1e-9)
        assert _vector_close(result.state_eq[:, i], event.sample.state)
        assert result.altitude_loss[i] == pytest.approx(altitude - event.sample.position_c[2],
                                                        rel=1e-9)
        until = trajectory.t <= event.t
    assert result.theta_max[i] == pytest.approx(theta[until].max(), rel=1e-9)
    assert result.approach[i] == classify(theta[until], cfg.equilibrium_band)


def test_batch_equals_the_single_case_core_on_a_mixed_set():
    """Table I cases, headings, constant, profile and shear winds, both forms, ISA: to 1e-9."""
    cases = _mixed_set()
    result = _run_batch(cases)
    assert len(result) == len(cases)
    assert all(a is case[0] for a, case in zip(result.configs, cases))
    reached = 0
    for i, case in enumerate(cases):
        sim, trajectory = _run_single(case)
        _assert_case_equal(result, i, case, sim, trajectory)
        reached += sim.equilibrium is not None
    # The set exercises both outcomes of D7 and a landing before full open.
    assert 0 < reached < len(cases)
    assert result.landing_time[-1] < cases[-1][0].opening_duration


def test_results_do_not_depend_on_grouping_chunks_or_order():
    """Bit for bit: one run, chunks of 1 and 4, 2 workers, equal wind objects, reversed."""
    cases = _mixed_set()[:6]
    whole = _run_batch(cases)
    copies = [case[:5] + (None if case[5] is None else _copy_wind(case[5]),) + case[6:]
              for case in cases]
    reversed_run = _run_batch(cases[::-1])
    for other, order in ((_run_batch(cases, chunk_size=1), slice(None)),
                         (_run_batch(cases, chunk_size=4), slice(None)),
                         (_run_batch(cases, workers=2), slice(None)),
                         (_run_batch(copies), slice(None)),
                         (reversed_run, slice(None, None, -1))):
        for name in ('status', 'landing_time', 'landing_state', 't_eq', 'state_eq', 't_final',
                     'state_final', 'steps', 'peak_tension', 'peak_tension_time',
                     'theta_max', 'initial_tension'):
            ours = getattr(whole, name)
            theirs = getattr(other, name)[..., order]
            assert np.array_equal(ours, theirs, equal_nan=True), name
        assert whole.approach == other.approach[order]


def _copy_wind(model):
    if isinstance(model, wind.ProfileWind):
        return wind.ProfileWind(model.rows)
    if isinstance(model, wind.ConstantWind):
        return wind.ConstantWind(model.east, model.north, model.up)
    return wind.BoundaryLayerWind(model.east_ref, model.north_ref, model.reference_height_m,
                                  exponent=model.exponent)


def test_one_model_for_all_equals_a_list_of_it():
    configs = [table1.case(n) for n in (1, 2, 3)]
    one = spatial_batch.run(configs, DT, release_altitudes=150.0, winds=PROFILE,
                            headings=[0.0, 1.0, 2.0])
    listed = spatial_batch.run(configs, DT, release_altitudes=[150.0] * 3,
                               winds=[PROFILE] * 3, headings=[0.0, 1.0, 2.0])
    assert np.array_equal(one.landing_state, listed.landing_state)
    assert np.array_equal(one.peak_tension, listed.peak_tension)


def test_turbulence_per_configuration_with_seeds():
    """Each drop in its own seeded Dryden field (plus the profile): equal to single-case runs."""
    def field(seed):
        return PROFILE + wind.DrydenTurbulence('moderate', seed)
    cases = [(table1.case(1), 0.5, 150.0, (0.0, 0.0), (0.0, 0.0), field(seed), None)
             for seed in (1, 2, 3)]
    result = _run_batch(cases)
    for i, case in enumerate(cases):
        # The same seed, a new object: its gusts are a function of the seed and time only.
        single = case[:5] + (field(i + 1),) + case[6:]
        sim, trajectory = _run_single(single)
        _assert_case_equal(result, i, single, sim, trajectory)
    points = result.landing_point
    assert np.linalg.norm(points[:, 0] - points[:, 1]) > 0.1
    assert np.linalg.norm(points[:, 1] - points[:, 2]) > 0.1


def test_a_drop_still_in_the_air_at_t_end():
    result = spatial_batch.run([table1.case(1)] * 2, DT, release_altitudes=[457.2, 20.0],
                               t_end=10.0)
    assert result.status_name(0) == 't_end' and result.status_name(1) == 'landed'
    assert math.isnan(result.landing_time[0]) and result.touchdown(0) is None
    assert result.t_final[0] == pytest.approx(10.0)
    assert result.state_final[2, 0] > 0.0
    assert result.touchdown(1).time_of_fall < 10.0


@pytest.mark.parametrize('kwargs, message', [
    ({'headings': [0.0, 1.0, 2.0]}, 'headings has 3 entries: accepted one value for all or '
                                    'one per configuration (2)'),
    ({'winds': [None]}, 'winds has 1 entries'),
    ({'targets': [(0.0, 0.0)] * 3}, 'targets has 3 entries'),
    ({'chunk_size': 0}, 'chunk_size = 0 is out of range'),
    ({'workers': -1}, 'workers = -1 is out of range'),
    ({'dt': -1.0}, 'dt = -1.0 s is out of range'),
])
def test_bad_arguments_give_one_line(kwargs, message):
    kwargs = {'dt': DT, **kwargs}
    with pytest.raises(ValueError) as error:
        spatial_batch.run([table1.case(1)] * 2, kwargs.pop('dt'), **kwargs)
    assert message in str(error.value) and '\n' not in str(error.value)
