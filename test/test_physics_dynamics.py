"""The kernel's equations of motion and step: equivalences, closed forms, order of accuracy."""

import dataclasses
import math
import random
import subprocess
import sys

from helpers.kernel_step import Drop, map_to_planar, planar_to_map
import numpy as np
from oracles.dynamics import CanopyState, constants, derivatives, polar_rates
from oracles.integrator import rk_gill_step
from oracles.nondim import NondimensionalModel
from para2body_ros.physics import canopy, EventKind, Simulator, table1
import pytest


@pytest.mark.parametrize('form', ['paper', 'conservative'])
def test_cartesian_accelerations_project_onto_eqs_2_to_6(form):
    """At random states, the Cartesian forces give exactly the report's polar equations."""
    rng = random.Random(69_80)
    cfg = table1.case(1, momentum_form=form)
    c = constants(cfg)
    drop = Drop(cfg)
    for _ in range(200):
        area = rng.uniform(math.pi * cfg.reefed_radius**2, cfg.full_open_area)
        rate = rng.uniform(0.0, 500.0)
        _, m_p, m_rate = canopy.canopy_mass(area, rate, cfg)
        p = CanopyState(m_p, m_rate if form == 'conservative' else 0.0,
                        canopy.drag_area(area, cfg.canopy_drag_coefficient))
        speed_c, speed_p = rng.uniform(1, 80), rng.uniform(1, 80)
        phi_c, phi_p = rng.uniform(-1.5, 3.0), rng.uniform(-1.5, 3.0)
        theta = rng.uniform(-1.0, 2.5)
        distance = cfg.line_length + rng.uniform(-3.0, 6.0)  # slack and taut
        x_p, z_p = rng.uniform(-100, 100), rng.uniform(-100, 100)
        y = [x_p + distance * math.cos(theta), z_p + distance * math.sin(theta),
             speed_c * math.cos(phi_c), speed_c * math.sin(phi_c), x_p, z_p,
             speed_p * math.cos(phi_p), speed_p * math.sin(phi_p)]
        dy = map_to_planar(drop.rates(planar_to_map(y), 0.0, p))  # the kernel's
        assert dy == derivatives(y, c, p)  # the reference's, bit for bit
        dv_c, dphi_c, dv_p, dphi_p, dtheta = polar_rates(
            speed_c, phi_c, speed_p, phi_p, theta, distance, c, p)
        # Tangential and normal projections of each body's acceleration.
        for (ax, az), phi, speed, dv, dphi in (
                ((dy[2], dy[3]), phi_c, speed_c, dv_c, dphi_c),
                ((dy[6], dy[7]), phi_p, speed_p, dv_p, dphi_p)):
            tangential = ax * math.cos(phi) + az * math.sin(phi)
            normal = -ax * math.sin(phi) + az * math.cos(phi)
            assert tangential == pytest.approx(dv, rel=1e-12, abs=1e-9)
            assert normal == pytest.approx(speed * dphi, rel=1e-12, abs=1e-9)
        # Eq 6: the rate of theta = atan2(z_c - z_p, x_c - x_p).
        dx, dz = y[0] - y[4], y[1] - y[5]
        rate_theta = (dx * (dy[1] - dy[5]) - dz * (dy[0] - dy[4])) / (dx * dx + dz * dz)
        assert rate_theta == pytest.approx(dtheta, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize('number', [1, 26, 52])
def test_nondimensional_equations_agree_with_cartesian_core(number):
    """Eqs 13-24 (corrected, polar, non-dimensional) reproduce the Cartesian core over 20 s."""
    cfg = table1.case(number)
    dt = 2e-3
    trajectory = Simulator(cfg).run(dt, t_end=20.0, stop_on=())
    t, y = NondimensionalModel(cfg).run(dt, 20.0)
    assert np.array_equal(t, trajectory.t)
    positions = np.abs(y - trajectory.y)[[0, 1, 4, 5]].max() / cfg.penetration
    speeds = np.abs(y - trajectory.y)[[2, 3, 6, 7]].max() / cfg.equilibrium_test_speed
    assert positions < 1e-9 and speeds < 1e-9, (positions, speeds)


def test_nondimensional_conservative_form_agrees_too():
    cfg = table1.case(1, momentum_form='conservative')
    trajectory = Simulator(cfg).run(2e-3, t_end=8.0, stop_on=())
    _, y = NondimensionalModel(cfg).run(2e-3, 8.0)
    assert np.abs(y - trajectory.y)[[0, 1, 4, 5]].max() / cfg.penetration < 1e-9


@pytest.mark.parametrize('number', [1, 26, 41, 58])
def test_the_kernels_step_equals_the_reference_step_bit_for_bit(number):
    """
    The compiled RK-Gill step is the pure-Python reference step bit for bit.

    And its own source run by Python: no fused multiply-add, no reassociation, the same square
    roots.
    """
    rng = random.Random(number)
    cfg = table1.case(number)
    c = constants(cfg)
    drop = Drop(cfg)
    reefed = math.pi * cfg.reefed_radius**2
    for _ in range(300):
        # A different canopy at each stage time, as while the canopy inflates: the step must
        # use the one of t for k1, of t + h/2 for k2 and k3, of t + h for k4.
        stages = []
        for _ in range(3):
            area = rng.uniform(reefed, cfg.full_open_area)
            _, m_p, m_rate = canopy.canopy_mass(area, rng.uniform(0.0, 500.0), cfg)
            stages.append(CanopyState(m_p, rng.choice([0.0, m_rate]),
                                      canopy.drag_area(area, cfg.canopy_drag_coefficient)))
        t, h = rng.uniform(0.0, 100.0), rng.choice([1e-3, 1e-2, rng.uniform(1e-5, 0.2)])
        at = {t: stages[0], t + 0.5 * h: stages[1], t + h: stages[2]}
        distance = cfg.line_length + rng.uniform(-3.0, 6.0)  # slack and taut
        theta, x_p, z_p = rng.uniform(-1.0, 2.5), rng.uniform(-1e3, 1e3), rng.uniform(-1e3, 1e3)
        y = [x_p + distance * math.cos(theta), z_p + distance * math.sin(theta),
             rng.uniform(-80, 80), rng.uniform(-80, 80), x_p, z_p,
             rng.uniform(-80, 80), rng.uniform(-80, 80)]
        expected, _ = rk_gill_step(lambda s, y: derivatives(y, c, at[s]), t, y, h)
        compiled = drop.step(planar_to_map(y), t, h, *stages)
        assert map_to_planar(compiled) == expected
        assert list(drop.python_step(planar_to_map(y), t, h, *stages)) == list(compiled)


def test_rk_gill_is_fourth_order_on_a_linear_system():
    # y'' = -y as a first-order system; exact solution cos, -sin.
    def fun(t, y):
        return [y[1], -y[0]]
    errors = []
    for n in (10, 20, 40, 80):
        h = 2.0 / n
        y = [1.0, 0.0]
        for i in range(n):
            y, _ = rk_gill_step(fun, i * h, y, h)
        errors.append(abs(y[0] - math.cos(2.0)) + abs(y[1] + math.sin(2.0)))
    ratios = [a / b for a, b in zip(errors, errors[1:])]
    assert all(15.0 < r < 17.0 for r in ratios), ratios


def test_simulator_converges_at_fourth_order_through_full_open():
    """Error ratio ~16 per halving of dt, over 0-8 s of case 1 (full open at 6.2 s)."""
    cfg = table1.case(1)

    def final(dt):
        return Simulator(cfg).run(dt, t_end=8.0, stop_on=()).y[:, -1]

    reference = final(0.04 / 32)
    errors = [np.abs(final(dt) - reference)[[0, 1, 4, 5]].max() for dt in (0.04, 0.02, 0.01)]
    ratios = [a / b for a, b in zip(errors, errors[1:])]
    assert all(13.0 < r < 19.0 for r in ratios), (errors, ratios)


def _inert(cfg, **changes):
    return dataclasses.replace(cfg, cargo_drag_area=0.0, canopy_drag_coefficient=0.0,
                               gravity=0.0, **changes)


def test_lone_bodies_reach_their_terminal_speeds():
    """A slack line: each body falls on its own drag to sqrt(2 W / (rho C_D S)) (kernel step)."""
    cfg = dataclasses.replace(table1.case(1), line_length=1e7)
    drop = Drop(cfg)
    _, m_p, _ = canopy.canopy_mass(cfg.full_open_area, 0.0, cfg)
    p = CanopyState(m_p, 0.0, cfg.canopy_drag_coefficient * cfg.nominal_area)
    y = planar_to_map([10.0, 0.0, 60.0, 0.0, 0.0, 0.0, 60.0, 0.0])
    h = 0.01
    for i in range(12000):
        y = drop.step(y, i * h, h, p, p, p)
    y = map_to_planar(y)
    cargo = math.sqrt(2 * cfg.cargo_mass * cfg.gravity / (cfg.air_density * cfg.cargo_drag_area))
    canopy_ = math.sqrt(2 * cfg.canopy_mass * cfg.gravity / (cfg.air_density * p.drag_area))
    assert math.hypot(y[2], y[3]) == pytest.approx(cargo, rel=1e-9)
    assert math.hypot(y[6], y[7]) == pytest.approx(canopy_, rel=1e-9)
    assert y[3] > 0 and y[7] > 0  # falling, z down


def test_momentum_and_energy_conserved_without_drag_and_gravity():
    """Constant masses (after full open): momentum exactly, energy to integrator precision."""
    cfg = _inert(table1.case(1), filling_time=0.5)
    sim = Simulator(cfg)
    # Start with a stretched line so that the spring does work; use the open canopy mass.
    sim.run(1e-3, t_end=1.0, stop_on=())
    m_c = cfg.cargo_mass
    _, m_p, _ = canopy.canopy_mass(cfg.full_open_area, 0.0, cfg)
    trajectory = sim.run(1e-3, t_end=21.0, stop_on=())
    y = trajectory.y
    momentum = m_c * y[2:4] + m_p * y[6:8]
    stretch = np.maximum(trajectory.distance - cfg.line_length, 0.0)
    energy = 0.5 * m_c * (y[2]**2 + y[3]**2) + 0.5 * m_p * (y[6]**2 + y[7]**2) \
        + 0.5 * cfg.line_stiffness * stretch**2
    assert np.abs(momentum - momentum[:, :1]).max() / np.abs(momentum[:, 0]).max() < 1e-12
    assert np.ptp(energy) / energy[0] < 1e-8


def test_conservative_form_conserves_momentum_while_the_canopy_fills():
    cfg = _inert(table1.case(1), momentum_form='conservative')
    sim = Simulator(cfg)
    trajectory = sim.run(1e-3, t_end=8.0, stop_on=())
    assert trajectory.event(EventKind.FULL_OPEN) is not None
    masses = [sim.canopy_at(t)[3] for t in trajectory.t]  # m_p(t) with the included air
    momentum = cfg.cargo_mass * trajectory.y[2] + np.array(masses) * trajectory.y[6]
    assert np.ptp(momentum) / abs(momentum[0]) < 1e-9


def test_line_oscillates_at_the_spring_mass_period():
    """Taut, drag- and gravity-free: stretch s0 falls to 0 in a quarter period (kernel step)."""
    cfg = _inert(table1.case(1))
    drop = Drop(cfg)
    m_p = 40.0
    p = CanopyState(m_p, 0.0, 0.0)
    s0 = 2.0
    y = planar_to_map([cfg.line_length + s0, 0.0, 5.0, 0.0, 0.0, 0.0, 5.0, 0.0])
    reduced = cfg.cargo_mass * m_p / (cfg.cargo_mass + m_p)
    omega = math.sqrt(cfg.line_stiffness / reduced)
    h = 1e-4
    t = 0.0
    while True:
        previous = y
        y = drop.step(y, t, h, p, p, p)
        t += h
        if y[0] - y[6] - cfg.line_length <= 0.0:
            break
    s_prev = previous[0] - previous[6] - cfg.line_length
    s_now = y[0] - y[6] - cfg.line_length
    t_zero = t - h * s_now / (s_now - s_prev)
    assert t_zero == pytest.approx(0.5 * math.pi / omega, rel=1e-6)
    closing = (y[9] - y[3]) - (previous[9] - previous[3])
    assert abs(closing) < 1.0  # finite relative-velocity change over one step
    assert (y[3] - y[9]) == pytest.approx(-s0 * omega, rel=1e-4)


def test_physics_core_imports_no_ros():
    code = ('import sys; import para2body_ros.physics, para2body_ros.physics.kernel, '
            'para2body_ros.physics.summary, para2body_ros.studies.sweep; '
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'rosidl_runtime_py', 'std_msgs', 'geometry_msgs')]; "
            'print(bad); sys.exit(1 if bad else 0)')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
