"""Configuration, Table I and the canopy model: conversions, validation, D1-D3 numbers."""

import dataclasses
import math
import random

from helpers.kernel_step import canopy_state
import numpy as np
from para2body_ros.physics import AirdropConfig, canopy, engine, FIELDS, InvalidConfigError, table1
from para2body_ros.physics.units import FT, LBF, SLUG
import pytest


def test_case_1_canopy_numbers_match_physics_md():
    cfg = table1.case(1)
    assert math.pi * cfg.reefed_radius**2 / FT**2 == pytest.approx(61.6, abs=0.05)
    assert cfg.reef_time == pytest.approx(0.795, abs=5e-4)
    assert cfg.opening_duration == pytest.approx(6.205, abs=5e-4)
    assert cfg.full_open_radius / FT == pytest.approx(31.80, abs=5e-3)
    r_i = canopy.inlet_radius(cfg.full_open_radius, cfg.nominal_radius,
                              cfg.suspension_line_length)
    assert r_i / FT == pytest.approx(29.33, abs=5e-3)
    assert cfg.full_open_included_mass / SLUG == pytest.approx(162.1, abs=0.05)
    assert cfg.terminal_speed / FT == pytest.approx(22.99, abs=5e-3)


@pytest.mark.parametrize('number', [1, 26])
def test_penetration_and_equilibrium_speed_close_to_table(number):
    # physics.md: no reading reproduces Table I's S_De and V_e to print precision; ours are
    # within 2 % and 1 % (case 1: 41.46 ft vs 42.21, 22.63 fps vs 22.8).
    cfg = table1.case(number)
    s_de, v_e = table1.reference(number)
    assert cfg.penetration / FT == pytest.approx(s_de, rel=0.02)
    assert cfg.model_equilibrium_speed / FT == pytest.approx(v_e, rel=0.01)
    assert cfg.equilibrium_test_speed / FT == v_e  # D7 uses the table's V_e


def test_table1_has_all_58_cases_as_printed():
    rows = table1.rows()
    assert sorted(rows) == list(range(1, 59))
    assert rows[1]['l_ft'] == 140 and rows[1]['t_f_s'] == 7.0 and rows[1]['W_c_lbf'] == 3250
    assert [rows[n]['l_ft'] for n in range(2, 12)] == [70, 55, 40, 35, 20, 1, 50, 65, 100, 80]
    assert [rows[n]['t_f_s'] for n in range(11, 17)] == [7.0, 3.0, 5.0, 9.0, 11.0, 13.0]
    assert rows[30]['V_a_fps'] == 110 and rows[30]['t_f_s'] == 18.0
    assert rows[44]['mu'] == 0.25 and rows[45]['l_r_ft'] == 5
    assert rows[25]['Phi_0_deg'] == -30 and rows[35]['Phi_0_deg'] == -15
    for n in (26, 27, 28, 29, 40, 58):
        r = rows[n]
        assert (r['W_c_lbf'], r['W_p_lbf'], r['D_p0_ft'], r['l_r_ft'], r['l_ft']) == \
            (32500, 2000, 283, 54, 220)
        assert (r['S_De_ft'], r['V_e_fps']) == (81.77, 25.2)
    assert rows[58]['t_f_s'] == 72.0
    # The report varies t_f inversely with the cargo speed: t_f (V_a - V_r) ~ 1260 ft.
    for n in (1, 30, 31, 32, 33, 36, 37, 38, 39):
        r = rows[n]
        assert r['t_f_s'] * (r['V_a_fps'] - r['V_r_fps']) == pytest.approx(1260, rel=0.02)


def test_short_reefing_lines_clamp_reef_time():
    for number in (41, 45):
        cfg = table1.case(number)
        assert cfg.reef_time_clamped and cfg.reef_time == 0.0
    assert not table1.case(1).reef_time_clamped


@pytest.mark.parametrize('number', [0, 59, -1, 1.0, True, '1'])
def test_unknown_case_numbers_raise(number):
    with pytest.raises(InvalidConfigError, match=r'case = .* accepted an integer in \[1, 58\]'):
        table1.case(number)


def test_from_imperial_equals_si_construction():
    cfg = table1.case(1)
    si = AirdropConfig(
        cargo_mass=3250 * LBF / (32.174 * FT), cargo_drag_area=72 * FT**2,
        canopy_mass=250 * LBF / (32.174 * FT), canopy_diameter=100 * FT,
        aircraft_speed=220 * FT, release_speed=40 * FT, reefing_line_length=19 * FT,
        line_stiffness=1110 * LBF / FT, line_length=140 * FT, filling_time=7.0,
        suspension_line_length=95 * FT, equilibrium_speed=22.8 * FT)
    for field in dataclasses.fields(AirdropConfig):
        a, b = getattr(cfg, field.name), getattr(si, field.name)
        assert a == (pytest.approx(b, rel=1e-12) if isinstance(b, float) else b), field.name


def test_dict_round_trip_and_unknown_keys():
    cfg = table1.case(26, momentum_form='conservative')
    assert AirdropConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(InvalidConfigError, match='bogus'):
        AirdropConfig.from_dict({**cfg.to_dict(), 'bogus': 1.0})


POSITIVE = ['cargo_mass', 'canopy_mass', 'canopy_diameter', 'aircraft_speed',
            'reefing_line_length', 'line_stiffness', 'line_length', 'filling_time',
            'suspension_line_length', 'air_density', 'equilibrium_speed']


@pytest.mark.parametrize('field', POSITIVE)
@pytest.mark.parametrize('value', [0.0, -1.0, math.nan, math.inf, -math.inf])
def test_non_positive_and_non_finite_values_are_refused(field, value):
    with pytest.raises(InvalidConfigError) as caught:
        dataclasses.replace(table1.case(1), **{field: value})
    message = str(caught.value)
    assert message.startswith(f'{field} = {value!r}')
    assert 'accepted' in message
    assert caught.value.field == field


@pytest.mark.parametrize('field', sorted(FIELDS))
def test_every_field_rejects_nan_with_its_range(field):
    with pytest.raises(InvalidConfigError, match=rf'^{field} = nan .*accepted .*'):
        dataclasses.replace(table1.case(1), **{field: math.nan})


@pytest.mark.parametrize('field, value, accepted', [
    ('added_mass_factor', -0.1, r'\[0, 10\]'),
    ('canopy_drag_coefficient', 6.0, r'\[0, 5\]'),
    ('flight_path_angle', math.pi / 2, r'\(-1.5708, 1.5708\) rad'),
    ('crown_ratio', 1.5, r'\(0, 1\]'),
    ('release_speed', 67.06, r'aircraft_speed = 67.056'),
    ('reefing_line_length', 60.0, r'in \(0, 56.16\d*\) m'),
    ('suspension_line_length', 2.0, r'accepted > 7.2487\d* m \(= 2.32 r - R fully open'),
    ('momentum_form', 'newton', r"'paper' or 'conservative'"),
    ('cargo_mass', '3', r'a finite number'),
    ('line_length', True, r'a finite number'),
])
def test_range_and_geometry_errors_name_value_and_range(field, value, accepted):
    with pytest.raises(InvalidConfigError, match=accepted) as caught:
        dataclasses.replace(table1.case(1), **{field: value})
    assert str(caught.value).startswith(f'{field} = {value!r}')


def test_suspension_lines_must_outreach_the_inlet_radius():
    # f > 2.32 r - R fully open (r_i < f): 7.2487 m for the 100-ft canopy of case 1.
    cfg = table1.case(1)
    bound = 2.32 * cfg.full_open_radius - cfg.nominal_radius
    dataclasses.replace(cfg, suspension_line_length=bound * 1.001)
    with pytest.raises(InvalidConfigError, match='^suspension_line_length = '):
        dataclasses.replace(cfg, suspension_line_length=bound * 0.999)
    # r_i < r always holds (r <= 0.636 R < R / 1.32), so no diameter is refused for it.
    for diameter in (1.0, 10.0, 100.0):
        dataclasses.replace(cfg, canopy_diameter=diameter, reefing_line_length=0.1)


def test_area_law_ends_and_rate():
    cfg = table1.case(1)
    s0 = cfg.nominal_area
    area, rate = canopy.projected_area(0.0, s0, cfg.filling_time, cfg.reef_time)
    assert area == pytest.approx(math.pi * cfg.reefed_radius**2, rel=1e-12)
    assert rate > 0.0  # the right-hand derivative at the cut
    assert canopy.projected_area(-1.0, s0, cfg.filling_time, cfg.reef_time) == (area, 0.0)
    area, rate = canopy.projected_area(cfg.opening_duration, s0, cfg.filling_time,
                                       cfg.reef_time)
    assert area == pytest.approx(0.40456 * s0, rel=1e-12) and rate == 0.0
    assert canopy.drag_area(area, 0.7) == pytest.approx(0.7 * s0, rel=1e-12)
    t, h = 3.0, 1e-6
    plus, _ = canopy.projected_area(t + h, s0, cfg.filling_time, cfg.reef_time)
    minus, _ = canopy.projected_area(t - h, s0, cfg.filling_time, cfg.reef_time)
    _, rate = canopy.projected_area(t, s0, cfg.filling_time, cfg.reef_time)
    assert rate == pytest.approx((plus - minus) / (2 * h), rel=1e-7)


def test_included_volume_derivative():
    cfg = table1.case(1)
    args = (cfg.nominal_radius, cfg.suspension_line_length, cfg.crown_ratio)
    for r in np.linspace(cfg.reefed_radius, cfg.full_open_radius, 7):
        _, dv = canopy.included_volume(r, *args)
        h = 1e-6 * r
        numeric = (canopy.included_volume(r + h, *args)[0]
                   - canopy.included_volume(r - h, *args)[0]) / (2 * h)
        assert dv == pytest.approx(numeric, rel=1e-6)


@pytest.mark.parametrize('number', [1, 26, 41, 58])
@pytest.mark.parametrize('form', ['paper', 'conservative'])
def test_the_kernels_canopy_is_the_formulas_bit_for_bit(number, form):
    """The compiled canopy of the kernel is projected_area, included_mass and drag_area."""
    cfg = table1.case(number, momentum_form=form)
    P = engine.parameters(cfg)
    rng = random.Random(number)
    opening = cfg.opening_duration
    times = [rng.uniform(-1.0, opening + 1.0) for _ in range(500)]
    times += [-1.0, 0.0, opening, math.nextafter(opening, 0.0), math.nextafter(opening, 9.0)]
    for since in times:
        for closed in (False, True):
            area, rate = canopy.projected_area(since, cfg.nominal_area, cfg.filling_time,
                                               cfg.reef_time, closed)
            m_ia, m_p, m_rate = canopy.canopy_mass(area, rate, cfg)
            expected = (area, rate, m_ia, m_p, m_rate if form == 'conservative' else 0.0,
                        canopy.drag_area(area, cfg.canopy_drag_coefficient))
            assert canopy_state(since, closed, P) == expected, (since, closed)


def test_imperial_inputs_are_named_in_errors():
    row = {'W_c': 3250, 'CDS_c': 72, 'W_p': 250, 'D_p0': 100, 'V_a': 220, 'V_r': 40,
           'l_r': 19, 'k': 1110, 'l': 140, 't_f': 7.0, 'f': 95}
    with pytest.raises(InvalidConfigError,
                       match=r'^cargo_mass = -45.35\d* kg \(W_c = -100 lbf\) is out of range: '
                             r'accepted \(0, inf\) kg'):
        AirdropConfig.from_imperial(**{**row, 'W_c': -100})
    with pytest.raises(InvalidConfigError, match=r"^W_c = 'x' lbf .* a finite number in \(0"):
        AirdropConfig.from_imperial(**{**row, 'W_c': 'x'})
    with pytest.raises(InvalidConfigError, match=r'\(V_r = 300 fps\)'):
        AirdropConfig.from_imperial(**{**row, 'V_r': 300})
