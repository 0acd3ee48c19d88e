"""The batch engine equals the single-case core, case by case, alone or together."""

import math

import numpy as np
from para2body_ros.physics import batch, Simulator, table1
from para2body_ros.physics.summary import summarize
import pytest

DT = 0.01
T_END = 300.0
TOL = 1e-9


def _single(config, dt, **kwargs):
    trajectory = Simulator(config).run(dt, t_end=T_END, **kwargs)
    return trajectory, summarize(trajectory)


@pytest.fixture(scope='module')
def table_batch():
    configs = [table1.case(n) for n in table1.CASES]
    return configs, batch.run(configs, DT, t_end=T_END)


def test_all_58_cases_equal_the_single_case_core(table_batch):
    configs, result = table_batch
    for i, config in enumerate(configs):
        _, s = _single(config, DT)
        case = i + 1
        assert result.status_name(i) == 'equilibrium', case
        assert result.altitude_loss[i] == pytest.approx(s.altitude_loss, abs=TOL, rel=0), case
        assert result.t_eq[i] == pytest.approx(s.equilibrium_time, abs=TOL, rel=0), case
        assert result.peak_tension[i] == pytest.approx(s.peak_tension, rel=TOL), case
        assert result.peak_tension_time[i] == s.peak_tension_time, case
        assert result.theta_max[i] == pytest.approx(s.theta_max, abs=TOL, rel=0), case
        assert result.approach[i] == s.approach, case
        assert result.initial_tension[i] == pytest.approx(s.initial_tension, rel=TOL), case


def test_a_case_alone_shuffled_or_on_two_workers_gives_identical_numbers(table_batch):
    configs, full = table_batch
    fields = ('t_eq', 'peak_tension', 'peak_tension_time', 'theta_max', 't_final')
    for number in (1, 26, 41, 52, 58):
        alone = batch.run([configs[number - 1]], DT, t_end=T_END)
        for name in fields:
            assert getattr(alone, name)[0] == getattr(full, name)[number - 1], (number, name)
        assert np.array_equal(alone.state_eq[:, 0], full.state_eq[:, number - 1])
    order = np.random.default_rng(3).permutation(len(configs))
    shuffled = batch.run([configs[k] for k in order], DT, t_end=T_END)
    assert np.array_equal(shuffled.state_eq, full.state_eq[:, order])
    assert np.array_equal(shuffled.theta_max, full.theta_max[order])
    assert shuffled.approach == [full.approach[k] for k in order]
    two = batch.run(configs, DT, t_end=T_END, workers=2)
    for name in fields:
        assert np.array_equal(getattr(two, name), getattr(full, name)), name
    assert np.array_equal(two.state_eq, full.state_eq)


def test_conservative_form_t_min_and_probe_match_the_core():
    numbers = (1, 11, 41, 46, 52, 55, 58)
    configs = [table1.case(n, momentum_form='conservative') for n in numbers]
    result = batch.run(configs, 0.02, t_end=T_END, t_min=5.0, probe_time=5.0)
    for i, config in enumerate(configs):
        trajectory, s = _single(config, 0.02, t_min=5.0)
        k = trajectory.index(5.0)
        assert result.steps[i] == len(trajectory.t) - 1
        assert result.altitude_loss[i] == pytest.approx(s.altitude_loss, abs=TOL, rel=0)
        assert result.peak_tension[i] == pytest.approx(s.peak_tension, rel=TOL)
        assert result.theta_max[i] == pytest.approx(s.theta_max, abs=TOL, rel=0)
        assert result.probe_t[i] == trajectory.t[k]
        assert np.allclose(result.probe_state[:, i], trajectory.y[:, k], rtol=0, atol=TOL)


def test_t_end_without_equilibrium_reports_the_final_state():
    config = table1.case(26)
    result = batch.run([config], 0.05, t_end=10.0)
    trajectory, s = _single(config, 0.05)
    assert result.status_name(0) == 't_end' and result.steps[0] == 200
    assert math.isnan(result.t_eq[0]) and math.isnan(result.altitude_loss[0])
    single = Simulator(config).run(0.05, t_end=10.0)
    assert np.allclose(result.state_final[:, 0], single.y[:, -1], rtol=0, atol=TOL)
    assert result.t_final[0] == single.t[-1]


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match='dt = 0'):
        batch.run([table1.case(1)], 0.0)
    with pytest.raises(ValueError, match='t_end = inf'):
        batch.run([table1.case(1)], 0.1, t_end=math.inf)
    with pytest.raises(ValueError, match='no configurations'):
        batch.run([], 0.1)
