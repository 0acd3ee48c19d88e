"""
The report's qualitative findings, reproduced by the model.

Altitude loss to equilibrium is discontinuous in every parameter (physics.md, fragility): the
assertions below are on orderings and bands that hold with margin, at dt = 2 ms (case 1's
altitude loss there is within 0.1 ft of its dt -> 0 limit: the last test).
"""

import math

from para2body_ros.physics import EventKind, Simulator, table1
from para2body_ros.physics.summary import summarize
from para2body_ros.physics.units import FT
import pytest

DT = 2e-3


def _summary(number):
    return summarize(Simulator(table1.case(number)).run(DT, t_end=300.0))


@pytest.fixture(scope='module')
def results():
    numbers = [2, 3, 4, 5, 6, 7, 8, 9, 10, 1, 11, 12, 13, 14, 15, 16, 21, 22, 23,
               46, 47, 48, 52, 53, 55]
    return {n: _summary(n) for n in numbers}


def test_every_case_reaches_equilibrium(results):
    for number, summary in results.items():
        assert math.isfinite(summary.altitude_loss), number


def test_altitude_loss_grows_with_line_length(results):
    # Cases at t_f = 7 s that differ only in l (Fig 5).
    by_l = sorted((table1.case(n).line_length, results[n].altitude_loss)
                  for n in (1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 21, 22, 23))
    losses = [loss for _, loss in by_l]
    assert losses == sorted(losses), [round(v / FT) for v in losses]
    assert losses[-1] / losses[0] > 3.0


def test_short_lines_approach_the_vertical_without_passing_95_degrees(results):
    for number, summary in results.items():
        L = table1.case(number).dimensionless_line_length
        if L < 1.5:
            assert summary.theta_max < math.radians(95.0), (number, L)
            assert summary.approach == 'asymptotic'
        elif L > 2.0:
            assert summary.theta_max > math.radians(95.0), (number, L)


def test_oscillation_grows_with_line_length(results):
    swing = [results[n].theta_max for n in (8, 9, 11, 10, 22, 1, 23)]  # L 1.2 .. 5.3
    assert swing == sorted(swing)


def test_interior_optimum_filling_time_for_l_1_9(results):
    group = sorted((table1.case(n).filling_time, results[n].altitude_loss)
                   for n in (11, 12, 13, 14, 15, 16))
    losses = [loss for _, loss in group]
    best = losses.index(min(losses))
    assert 0 < best < len(losses) - 1, [round(v / FT) for v in losses]
    assert group[best][0] == 7.0
    assert results[11].approach == 'slight'  # "just a slight oscillation" at the optimum


def test_l_1_0_group_has_no_interior_optimum_in_the_table(results):
    # Our reading: for L = 1.0 the shortest printed t_f is best (see doc/).
    group = sorted((table1.case(n).filling_time, results[n].altitude_loss)
                   for n in (46, 47, 48, 52, 53, 55))
    losses = [loss for _, loss in group]
    assert losses == sorted(losses)


def test_flight_path_angle_has_no_marked_effect():
    # Fig 9: +-15 and +-30 deg change the altitude loss by much less than line length does.
    base = _summary(1).altitude_loss
    for number in (24, 25, 34, 35):
        assert abs(_summary(number).altitude_loss - base) < 0.25 * base, number


def test_dt_2ms_is_converged_to_a_tenth_of_a_foot():
    cfg = table1.case(1)
    fine = Simulator(cfg).run(5e-4, t_end=100.0).event(EventKind.EQUILIBRIUM)
    coarse = Simulator(cfg).run(DT, t_end=100.0).event(EventKind.EQUILIBRIUM)
    assert abs(fine.sample.z_c - coarse.sample.z_c) < 0.1 * FT
