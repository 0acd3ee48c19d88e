"""
Staged reefing (issue 20, item 1): N reefing stages as data for the one flight kernel.

Physics first: one stage is today's canopy bit for bit; a second stage of ratio 1 changes
nothing; a skipped stage loads the line more than the staged opening; the power law, the fill
constant and eq 1 between stages against their closed forms, and a lone canopy's speed through
three stages against the closed-form solution 1/v = 1/v0 + int rho CdS / (2 m_p) dt; the
breakpoints keep RK-Gill's fourth order; the M-drop loop flies the single-drop API's drops;
commands and cutters; bad stages in one line.
"""

import dataclasses
import math

import numpy as np
from para2body_ros.physics import (
    canopy,
    CommandRejectedError,
    EventKind,
    InvalidConfigError,
    Phase,
    Simulator,
    spatial_batch,
    SpatialSimulator,
    table1,
)
from para2body_ros.physics.reefing import from_arrays
from para2body_ros.physics.reefing import ReefingStage as Stage
from para2body_ros.physics.units import LBF
from para2body_ros.physics.wind import ConstantWind
import pytest

A, B, BASE = canopy.AREA_LAW_OFFSET, canopy.AREA_LAW_GAIN, canopy.AREA_LAW_BASE


def staged(number, *stages, **overrides):
    """Return Table I case ``number`` with the reefing stages given."""
    return table1.case(number, reefing_stages=stages, **overrides)


def flown(config, dt=5e-3, t_end=30.0, **kwargs):
    """Return ``(simulator, trajectory)`` of a planar run to ``t_end``."""
    sim = Simulator(config, **kwargs)
    return sim, sim.run(dt, t_end=t_end, stop_on=())


def events(sim, equilibrium=True):
    """Return the run's events as ``(kind, t, stage)`` (``equilibrium``: with D7's)."""
    return [(e.kind.value, e.t, e.stage) for e in sim.events
            if equilibrium or e.kind is not EventKind.EQUILIBRIUM]


def assert_same_run(a, b):
    """Two trajectories are the same bit for bit."""
    assert np.array_equal(a.t, b.t)
    assert np.array_equal(a.y, b.y)


# N = 1 is today.

@pytest.mark.parametrize('number', [1, 26, 41, 58])
@pytest.mark.parametrize('form', ['paper', 'conservative'])
def test_one_explicit_stage_is_todays_canopy_bit_for_bit(number, form):
    """A single stage with the report's values (line size, t_f, eq 1, cut at release)."""
    today = table1.case(number, momentum_form=form)
    one = staged(number, Stage(), momentum_form=form)
    assert one.reefed_area == today.reefed_area
    t_end = today.filling_time + 10.0
    sim_a, a = flown(today, t_end=t_end)
    sim_b, b = flown(one, t_end=t_end)
    assert_same_run(a, b)
    assert events(sim_a) == events(sim_b)
    kinds = [e.kind for e in sim_a.events]
    assert kinds[:2] == [EventKind.RELEASE, EventKind.REEFING_CUT]
    assert EventKind.FULL_OPEN in kinds
    assert sim_a.open_time == pytest.approx(today.opening_duration, abs=1e-9)


def test_todays_canopy_has_one_stage_cut_by_command():
    cfg = table1.case(1)
    (stage,) = cfg.stages
    assert stage.area == math.pi * cfg.reefed_radius**2
    assert stage.fill_time == cfg.filling_time and stage.law == 0.0
    assert stage.cut_delay == math.inf
    sim = Simulator(cfg)
    assert [(e.kind, e.stage) for e in sim.events] == [
        (EventKind.RELEASE, None), (EventKind.REEFING_CUT, 1)]
    assert sim.sample().stage == 2


# A second stage of ratio 1.

@pytest.mark.parametrize('form', ['paper', 'conservative'])
def test_a_second_stage_of_ratio_1_with_no_delay_is_one_stage(form):
    """Its cutter fires with stage 1's cut: the same opening, bit for bit."""
    today = table1.case(1, momentum_form=form)
    two = staged(1, Stage(), Stage(ratio=1.0, cut_delay=0.0), momentum_form=form)
    sim_a, a = flown(today)
    sim_b, b = flown(two)
    assert_same_run(a, b)
    assert events(sim_b, False) == [
        ('release', 0.0, None), ('reefing_cut', 0.0, 1), ('reefing_cut', 0.0, 2),
        ('full_open', sim_a.open_time, 3)]


@pytest.mark.parametrize('delay', [3.0, 12.0])
@pytest.mark.parametrize('form', ['paper', 'conservative'])
def test_a_second_stage_of_ratio_1_cut_later_is_one_stage(delay, form):
    """
    Stage 1 opens to full (stage 2's size is full open); stage 2's line cut later is moot.

    After full open (12 s): the same run bit for bit. During stage 1's opening (3 s): the
    opening goes on from where it is, along the same curve, to the same full open (to 1e-9).
    """
    today = table1.case(1, momentum_form=form)
    two = staged(1, Stage(), Stage(ratio=1.0, cut_delay=delay), momentum_form=form)
    sim_a, a = flown(today)
    sim_b, b = flown(two)
    if delay > sim_a.open_time:
        assert_same_run(a, b)
    else:
        assert np.array_equal(a.t, b.t)
        scale = np.maximum(np.abs(a.y), 1.0)
        assert np.max(np.abs(a.y - b.y) / scale) < 1e-9
        assert sim_b.open_time == pytest.approx(sim_a.open_time, abs=1e-9)
    assert [(k, s) for k, _, s in events(sim_b, False)][1:] == (
        [('reefing_cut', 1), ('reefing_cut', 2), ('full_open', 3)] if delay < sim_a.open_time
        else [('reefing_cut', 1), ('full_open', 2), ('reefing_cut', 2)])


# A skipped stage.

def skip_case(law, delay2, fill_times=(2.0, 3.0), ratio=0.3):
    """Case 1 with a second stage at ``ratio``; its cutter ``delay2`` s after release."""
    return staged(1, Stage(growth=law, fill_time=fill_times[0], cut_delay=0.0),
                  Stage(ratio=ratio, growth=law, fill_time=fill_times[1], cut_delay=delay2))


SKIPS = {'solid_cloth': (2.0, 1.15), 'ribbon': (1.0, 1.50), 'report': ('report', 1.04)}
"""Growth law: (the law, the least ratio of the skipped to the staged peak tension)."""


@pytest.mark.parametrize('name', list(SKIPS))
def test_a_skipped_stage_loads_the_line_more_than_the_staged_opening(name):
    """
    Stage 2's cutter fires with stage 1's (0 s) instead of at 6 s: stage 2 is skipped.

    Case 1, stage 2 at 0.3 of full open. The power laws (fill 2 s, then 3 s): the canopy
    opens from the reefed size straight to full in 3 s at the release speed; eq 1 (t_f 7 s):
    the skipped opening is the single-stage one.
    """
    law, ratio = SKIPS[name]
    fill_times = (7.0, 7.0) if law == 'report' else (2.0, 3.0)
    flights = spatial_batch.run([skip_case(law, 6.0, fill_times), skip_case(law, 0.0,
                                                                            fill_times)],
                                1e-3, release_altitudes=1500.0)
    staged_peak, skipped_peak = flights.peak_tension
    assert skipped_peak > ratio * staged_peak, (skipped_peak / staged_peak, name)
    per_stage = flights.stage_peak_tension
    assert np.all(np.isnan(per_stage[0]))  # stage 1 is cut at release: no step of its own
    assert np.isnan(per_stage[1, 1])  # nor the skipped stage
    assert np.all(np.isfinite(per_stage[1:3, 0])) and np.isfinite(per_stage[2, 1])
    assert np.nanmax(per_stage[:, 0]) == staged_peak
    assert flights.disreef_time[:2, 0].tolist() == [0.0, 6.0]
    assert flights.disreef_time[:2, 1].tolist() == [0.0, 0.0]
    if law == 'report':  # the skipped opening is the single-stage canopy's
        today = spatial_batch.run([table1.case(1)], 1e-3, release_altitudes=1500.0)
        assert skipped_peak == today.peak_tension[0]


def test_skipped_stage_figures_for_the_documentation():
    """The figures doc/physics.md quotes (case 1, 1 ms)."""
    peaks = {}
    for name, (law, _) in SKIPS.items():
        fill_times = (7.0, 7.0) if law == 'report' else (2.0, 3.0)
        flights = spatial_batch.run([skip_case(law, 6.0, fill_times),
                                     skip_case(law, 0.0, fill_times)], 1e-3,
                                    release_altitudes=1500.0)
        peaks[name] = tuple(round(float(p) / LBF) for p in flights.peak_tension)
    assert peaks == {'solid_cloth': (6482, 7772), 'ribbon': (9600, 15047),
                     'report': (5002, 5241)}


# Closed forms.

def power_area(t, cut, start, end, fill_time, exponent):
    """Return the power law S_start + (S_end - S_start) ((t - t_cut) / t_f)^e, held outside."""
    x = min(max((t - cut) / fill_time, 0.0), 1.0)
    return start + (end - start) * x**exponent


@pytest.mark.parametrize('exponent', [2.0, 1.0, 0.5])
def test_the_power_law_is_its_closed_form_between_stages(exponent):
    """Three stages at off-grid cutter times: areas, event times and the included air."""
    cfg = staged(1, Stage(ratio=0.05, growth=exponent, fill_time=1.5, cut_delay=0.5003),
                 Stage(ratio=0.4, growth=exponent, fill_time=2.0, cut_delay=4.00071),
                 Stage(ratio=0.7, growth=exponent, fill_time=1.25, cut_delay=7.1))
    full = cfg.full_open_area
    sim, _ = flown(cfg, dt=1e-2, t_end=12.0)
    assert [(k, s) for k, _, s in events(sim)] == [
        ('release', None), ('reefing_cut', 1), ('stage_open', 2), ('reefing_cut', 2),
        ('stage_open', 3), ('reefing_cut', 3), ('full_open', 4)]
    times = {(k, s): t for k, t, s in events(sim)}
    assert times[('reefing_cut', 1)] == 0.5003  # inside a step: the cutter's own time
    assert times[('reefing_cut', 3)] == pytest.approx(7.1, abs=1e-12)  # at a step's end
    assert times[('stage_open', 2)] == pytest.approx(0.5003 + 1.5, abs=1e-12)
    assert times[('stage_open', 3)] == pytest.approx(4.00071 + 2.0, abs=1e-12)
    assert times[('full_open', 4)] == pytest.approx(7.1 + 1.25, abs=1e-12)
    cuts = [times[('reefing_cut', k)] for k in (1, 2, 3)]  # the last at the step's end
    pieces = ((cuts[0], 0.05, 0.4, 1.5), (cuts[1], 0.4, 0.7, 2.0), (cuts[2], 0.7, 1.0, 1.25))
    for t in np.linspace(0.0, 12.0, 241):
        expected = 0.05 * full
        for cut, lo, hi, fill_time in pieces:
            if t >= cut:
                expected = power_area(t, cut, lo * full, hi * full, fill_time, exponent)
        area, _, m_ia, m_p, _ = sim.canopy_at(t)
        assert area == pytest.approx(expected, rel=1e-12), t
        r = math.sqrt(area / math.pi)
        volume, _ = canopy.included_volume(r, cfg.nominal_radius, cfg.suspension_line_length,
                                           cfg.crown_ratio)
        assert m_ia == pytest.approx(cfg.air_density * volume, rel=1e-12)  # eq 12 follows S
    phases = {t: sim.phase_at(t) for t in (0.2, 1.0, 3.0, 5.0, 6.5, 7.5, 9.0)}
    assert phases == {0.2: Phase.REEFED, 1.0: Phase.INFLATING, 3.0: Phase.REEFED,
                      5.0: Phase.INFLATING, 6.5: Phase.REEFED, 7.5: Phase.INFLATING,
                      9.0: Phase.OPEN}
    assert [sim.stage_at(t) for t in (0.2, 1.0, 5.0, 7.5, 9.0)] == [1, 2, 3, 4, 4]


def test_eq1_between_stages_is_its_curve_from_size_to_size():
    """An eq 1 stage opens along eq 1's curve from its size to the next in t_f (tau1 - tau0)."""
    cfg = staged(1, Stage(ratio=0.05, fill_time=5.0, cut_delay=0.25),
                 Stage(ratio=0.5, fill_time=4.0, cut_delay=6.0))
    s0, full = cfg.nominal_area, cfg.full_open_area

    def tau(area, fill_time):
        return fill_time * math.log((area / s0 - A) / B) / math.log(BASE)

    sim, _ = flown(cfg, dt=1e-2, t_end=12.0)
    times = {(k, s): t for k, t, s in events(sim)}
    first = tau(0.5 * full, 5.0) - tau(0.05 * full, 5.0)
    second = 4.0 - tau(0.5 * full, 4.0)
    assert times[('stage_open', 2)] == pytest.approx(0.25 + first, abs=1e-12)
    assert times[('full_open', 3)] == pytest.approx(6.0 + second, abs=1e-12)
    for t in np.linspace(0.3, 11.0, 50):
        if t < 0.25 + first:
            expected = s0 * (A + B * BASE ** ((t - 0.25 + tau(0.05 * full, 5.0)) / 5.0))
        elif t < 6.0:
            expected = 0.5 * full
        else:
            expected = s0 * (A + B * BASE ** (min(t - 6.0 + tau(0.5 * full, 4.0), 4.0) / 4.0))
        assert sim.canopy_at(t)[0] == pytest.approx(expected, rel=1e-12), t


@pytest.mark.parametrize('law', [2.0, 'report'])
def test_a_fill_constant_gives_t_f_n_d0_over_the_canopys_airspeed(law):
    """t_f = n D0 / v, v the parachute's air-relative speed at the disreef, in a wind."""
    n = 8.0
    cfg = staged(1, Stage(ratio=0.05, growth=law, fill_constant=n / 2.0, cut_delay=0.3),
                 Stage(ratio=0.4, growth=law, fill_constant=n, cut_delay=5.0))
    sim = SpatialSimulator(cfg, heading=0.7, release_altitude=1500.0,
                           wind=ConstantWind(6.0, -4.0))
    sim.run(1e-2, t_end=30.0, stop_on=())
    cuts = [e for e in sim.events if e.kind is EventKind.REEFING_CUT]
    fills = sim._flight.fills()
    assert [e.t for e in cuts] == pytest.approx([0.3, 5.0], abs=1e-12) and len(fills) == 2
    s0, full, d0 = cfg.nominal_area, cfg.full_open_area, cfg.canopy_diameter
    ends = {e.stage: e.t for e in sim.events if e.kind in (EventKind.STAGE_OPEN,
                                                           EventKind.FULL_OPEN)}
    for cut, fill, (lo, hi), constant in zip(cuts, fills, ((0.05, 0.4), (0.4, 1.0)),
                                             (n / 2.0, n)):
        airspeed = cut.sample.air_speed_p
        ground = math.hypot(*cut.sample.velocity_p)
        assert abs(airspeed - ground) > 1.0  # the wind matters
        fill_time = constant * d0 / airspeed
        assert fill['filling_time'] == pytest.approx(fill_time, rel=1e-12)
        if law == 'report':
            start = fill_time * math.log((lo * full / s0 - A) / B) / math.log(BASE)
            end = fill_time if hi == 1.0 else (
                fill_time * math.log((hi * full / s0 - A) / B) / math.log(BASE))
            duration = end - start
        else:
            duration = fill_time
        assert ends[cut.stage + 1] == pytest.approx(cut.t + duration, abs=1e-12)


def lone_canopy(*stages):
    """Case 1 with the cargo stopped by its drag: the canopy flies alone, no gravity."""
    return staged(1, *stages, gravity=0.0, cargo_drag_area=2000.0, line_length=1.0e5)


def closed_form_speed(cfg, v0, pieces, t_end, nodes=64):
    """
    Return 1/v0 + int_0^t_end rho C_Dp S(t) / (2 0.40456 m_p(S(t))) dt, by Gauss-Legendre.

    ``pieces``: the area law as ``(t_start, t_stop, area(t))`` pieces, smooth inside; each is
    integrated in u with t = t_start + (t_stop - t_start) u^2 (smooth for (t/t_f)^0.5 too).
    """
    x, w = np.polynomial.legendre.leggauss(nodes)
    total = 1.0 / v0
    for lo, hi, area in pieces:
        hi = min(hi, t_end)
        if hi <= lo:
            continue
        for a, b in zip(np.linspace(0.0, 1.0, 9)[:-1], np.linspace(0.0, 1.0, 9)[1:]):
            u = 0.5 * (b - a) * x + 0.5 * (a + b)
            t = lo + (hi - lo) * u * u
            jacobian = 2.0 * (hi - lo) * u * 0.5 * (b - a)
            for ti, ji, wi in zip(t, jacobian, w):
                s = area(ti)
                _, m_p, _ = canopy.canopy_mass(s, 0.0, cfg)
                drag = canopy.drag_area(s, cfg.canopy_drag_coefficient)
                total += wi * ji * 0.5 * cfg.air_density * drag / m_p
    return 1.0 / total


@pytest.mark.parametrize('exponent, rtol', [(2.0, 1e-11), (1.0, 1e-11), (0.5, 2e-6)])
def test_a_lone_canopy_slows_as_the_closed_form_through_three_stages(exponent, rtol):
    """
    A lone canopy's speed is the closed-form solution of its equation through three stages.

    m_p dv/dt = -(rho/2) (C_D S)_p(t) v^2 (the paper's form, no gravity, slack line): the
    kernel's speed at several times is 1/(1/v0 + int ...) of the stages' closed-form areas.
    At 1 ms: 6e-13 for e = 1 and 2 (RK-Gill's fourth order, the breakpoints exact); 1e-6 for
    e = 0.5, whose area grows as sqrt(t - t_cut): the first steps after a disreef sample an
    infinite dS/dt, a local error of order h^1.5 (measured: 1.0e-6, 1.7e-7, 1.6e-7, 3.7e-8,
    4.3e-9 at 1, 0.5, 0.25, 0.125, 0.0625 ms, 0.25 s after the disreef).
    """
    cfg = lone_canopy(Stage(ratio=0.05, growth=exponent, fill_time=1.5, cut_delay=0.5003),
                      Stage(ratio=0.4, growth=exponent, fill_time=2.0, cut_delay=4.00071),
                      Stage(ratio=0.7, growth=exponent, fill_time=1.25, cut_delay=7.1))
    full = cfg.full_open_area
    sim = Simulator(cfg)
    v0 = sim.sample().speed_p
    trajectory = sim.run(1e-3, t_end=10.0, stop_on=())
    assert np.all(trajectory.tension[1:] == 0.0)  # slack: the canopy alone
    cuts = [e.t for e in sim.events if e.kind is EventKind.REEFING_CUT] + [math.inf]
    pieces = [(0.0, cuts[0], lambda t: 0.05 * full)]
    for (lo, hi, fill_time), cut, after in zip(
            ((0.05, 0.4, 1.5), (0.4, 0.7, 2.0), (0.7, 1.0, 1.25)), cuts, cuts[1:]):
        pieces.append((cut, cut + fill_time, lambda t, c=cut, a=lo, b=hi, f=fill_time:
                       power_area(t, c, a * full, b * full, f, exponent)))
        pieces.append((cut + fill_time, after, lambda t, b=hi: b * full))
    speed = np.hypot(trajectory['u_p'], trajectory['w_p'])
    for t in (0.5003 + 0.25, 3.0, 5.0, 7.5, 10.0):
        i = trajectory.index(t)
        expected = closed_form_speed(cfg, v0, pieces, float(trajectory.t[i]))
        assert speed[i] == pytest.approx(expected, rel=rtol), t


# Numerics and engines.

def test_the_breakpoints_keep_rk_gills_fourth_order():
    """Three stages, cutters off the step grid, conservative form: error ratio ~16 per halving."""
    cfg = staged(1, Stage(ratio=0.03, growth=1.0, fill_time=1.3, cut_delay=0.4137),
                 Stage(ratio=0.35, growth=2.0, fill_time=1.7, cut_delay=2.2911),
                 Stage(ratio=0.7, fill_time=6.0, cut_delay=4.1709),
                 momentum_form='conservative')

    def state_at(dt, t=8.0):
        _, trajectory = flown(cfg, dt=dt, t_end=t)
        return trajectory.y[:, -1]

    reference = state_at(0.04 / 32)
    errors = [np.max(np.abs(state_at(dt) - reference)) for dt in (0.04, 0.02, 0.01)]
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    assert all(13.0 < r < 19.0 for r in ratios), (errors, ratios)


def test_the_m_drop_loop_flies_the_single_drop_apis_staged_drops():
    """spatial_batch equals SpatialSimulator: landing, per-stage peaks over the step ends."""
    configs = [staged(1, Stage(ratio=0.05, growth=2.0, fill_time=1.5, cut_delay=0.5003),
                      Stage(ratio=0.4, fill_constant=10.0, cut_delay=3.25)),
               staged(26, Stage(), Stage(ratio=0.3, growth=0.5, fill_time=2.0,
                                         cut_delay=5.0))]
    wind = ConstantWind(4.0, 2.0)
    dt = 1e-2
    batch = spatial_batch.run(configs, dt, release_altitudes=600.0, winds=wind)
    for i, cfg in enumerate(configs):
        sim = SpatialSimulator(cfg, release_altitude=600.0, wind=wind)
        trajectory = sim.run(dt, stop_on=(EventKind.GROUND,))
        assert batch.touchdown(i) == sim.touchdown
        tension = trajectory.tension  # its last: at the contact point, as the batch counts it
        stage = np.array([sim.stage_at(t) for t in trajectory.t])  # the release's too
        for j in range(1, len(cfg.stages) + 2):
            peak = tension[stage == j].max() if np.any(stage == j) else math.nan
            got = batch.stage_peak_tension[j - 1, i]
            assert got == peak or (math.isnan(got) and math.isnan(peak)), (i, j, got, peak)
        cuts = [e.t for e in sim.events if e.kind is EventKind.REEFING_CUT]
        assert batch.disreef_time[:len(cuts), i].tolist() == cuts


# Commands and cutters.

def test_each_command_cuts_the_next_stage_and_events_name_it():
    cfg = staged(1, Stage(), Stage(ratio=0.3), Stage(ratio=0.6))
    sim = Simulator(cfg, released=False)
    sim.step(0.01)
    sim.release()
    for n, stage in ((50, 1), (700, 2), (300, 3)):
        sim.run(0.01, t_end=sim.t + n * 0.01, stop_on=())
        sim.reefing_cut()
        assert sim.events[-1].kind is EventKind.REEFING_CUT and sim.events[-1].stage == stage
        assert sim.sample().stage == stage + 1
    with pytest.raises(CommandRejectedError, match=r'every reefing stage \(3\) was already cut'):
        sim.reefing_cut()


def test_a_command_before_a_cutter_cuts_that_stage_and_the_cutter_then_cuts_nothing():
    cfg = staged(1, Stage(cut_delay=0.0), Stage(ratio=0.3, cut_delay=6.0))
    sim, _ = flown(cfg, dt=1e-2, t_end=3.0)
    sim.reefing_cut()
    sim.run(1e-2, t_end=10.0, stop_on=())
    cuts = [(k, s) for k, _, s in events(sim) if k == 'reefing_cut']
    assert cuts == [('reefing_cut', 1), ('reefing_cut', 2)]
    assert sim.cut_times == pytest.approx([0.0, 3.0], abs=1e-12)


def test_a_cutter_fired_before_its_stage_skips_it_at_the_disreef():
    """Stage 2's cutter at 1 s, stage 1 cut by command at 3 s: both go at 3 s (skipped)."""
    cfg = staged(1, Stage(), Stage(ratio=0.3, cut_delay=1.0))
    sim = Simulator(cfg, released=False)
    sim.release()
    sim.run(1e-2, t_end=3.0, stop_on=())
    assert sim.cut_times == [None, None]
    sim.reefing_cut()
    assert sim.cut_times == pytest.approx([3.0, 3.0], abs=1e-12)
    assert sim._flight.fills()[0]['target'] == 3  # straight to full open


def test_a_released_staged_canopy_waits_for_its_cutters():
    """Simulator(config) cuts at release (the report) only when stage 1 has no cutter."""
    sim = Simulator(staged(1, Stage(cut_delay=2.0), Stage(ratio=0.3, cut_delay=4.0)))
    assert sim.cut_time is None and sim.phase is Phase.REEFED
    sim.run(1e-2, t_end=5.0, stop_on=())
    assert sim.cut_times == pytest.approx([2.0, 4.0], abs=1e-12)


# Configuration.

def test_stages_from_parallel_arrays():
    stages = from_arrays(ratios=[0.0, 0.3, 1.0], fill_times=[7.0, 0.0, 2.0],
                         cut_delays=[-1.0, 4.0, 8.0])
    assert stages == (Stage(None, 7.0, None, 'report', None), Stage(0.3, None, None, 'report',
                                                                    4.0),
                      Stage(1.0, 2.0, None, 'report', 8.0))
    assert from_arrays() == ()
    cfg = staged(1, *stages)
    assert [s.fill_time for s in cfg.stages] == [7.0, cfg.filling_time, 2.0]
    assert dataclasses.replace(cfg).stages == cfg.stages
    assert type(cfg).from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize('stages, match', [
    ((Stage(ratio=0.3), Stage(ratio=0.2)),
     r'^reefing_stages\[2\]\.ratio = 0\.2 is out of range: accepted in \(0\.3, 1\]'),
    ((Stage(ratio=1.5),), r'^reefing_stages\[1\]\.ratio = 1\.5 is out of range: accepted '
                          r'in \(0, 1\]'),
    ((Stage(), Stage()), r'^reefing_stages\[2\]\.ratio = None .* only stage 1'),
    ((Stage(), Stage(ratio=0.01)),
     r'^reefing_stages\[2\]\.ratio = 0\.01 .*\(0\.0193983, 1\]: .*increase to full open'),
    ((Stage(cut_delay=-1.0),), r'^reefing_stages\[1\]\.cut_delay = -1\.0 s is out of range: '
                               r'accepted in \[0, inf\) s'),
    ((Stage(fill_time=0.0),), r'^reefing_stages\[1\]\.fill_time = 0\.0 s'),
    ((Stage(fill_time=2.0, fill_constant=8.0),), r'fill_constant = 8\.0 .* one of the two'),
    ((Stage(growth='silk'),), r"^reefing_stages\[1\]\.growth = 'silk' .* 'solid_cloth' \(2\)"),
    ((Stage(growth=0.0),), r'^reefing_stages\[1\]\.growth = 0\.0 .*exponent in \(0, 10\]'),
    ((Stage(),) * 9, r'at most 8 stages'),
])
def test_bad_stages_are_one_line_naming_the_value_and_range(stages, match):
    with pytest.raises(InvalidConfigError, match=match):
        staged(1, *stages)


def test_an_exponent_below_1_needs_the_papers_momentum_form():
    with pytest.raises(InvalidConfigError, match=r"growth = 'extended_skirt' .*'paper'"):
        staged(1, Stage(growth='extended_skirt'), momentum_form='conservative')
    staged(1, Stage(growth='extended_skirt'))


@pytest.mark.parametrize('arrays, match', [
    ({'ratios': [0.1, 0.3], 'fill_times': [1.0]},
     r'^reefing_stage_fill_times = \[1\.0\] is out of range: accepted 2 entries'),
    ({'cut_delays': [1.0] * 9}, r'at most 8 stages'),
])
def test_bad_arrays_are_one_line(arrays, match):
    with pytest.raises(InvalidConfigError, match=match):
        from_arrays(**arrays)
