"""
The report's non-dimensional equations 13-24, corrected (E1-E4), as a second implementation.

This module integrates the polar state of the report::

    Y = [V_c, alpha_c, V_p, alpha_p, theta, X_c, Z_c, X_p, Z_p]

with lengths over S_De, speeds over V_e, time tau = V_e t / S_De and masses over rho S_De^3,
eps = V_e^2 / (g S_De). It shares only the canopy model and the initial state with the Cartesian
core, and exists to cross-check it: the two must agree to integrator precision.

Corrected equations (r = the stretch of eq 24, r+ = max(r, 0): a slack line pulls nothing)::

    dV_c/dtau   = sin(phi_c)/eps - (S_De/S_Dc) V_c^2 - K_c r+ cos(alpha_c)          (13)
    dphi_c/dtau = [cos(phi_c)/eps + K_c r+ sin(alpha_c)] / V_c                      (14)
    dV_p/dtau   = [-(C_D S)_p V_p^2 / 2 + M'_p sin(phi_p)/eps + K_p r+ cos(alpha_p)
                   - (dM_p/dtau) V_p] / M_p                                          (16)
    dphi_p/dtau = [M'_p cos(phi_p)/eps - K_p r+ sin(alpha_p)] / (M_p V_p)            (17)
    dalpha/dtau = dphi/dtau - dtheta/dtau                                           (15, 18)
    dX/dtau = V cos(phi), dZ/dtau = V sin(phi)                                      (19-22)
    dtheta/dtau = [V_c sin(alpha_c) - V_p sin(alpha_p)] / (L + r)                   (23)
    r = sqrt((X_c - X_p)^2 + (Z_c - Z_p)^2) - L                                     (24)

with K_c = k S_De / (m_c g eps), K_p = k / (rho g eps S_De^2), S_Dc = 2 m_c / (rho C_Dc S_c);
the dM_p/dtau term only in the conservative momentum form (D6), and M'_p (not M_p) weighing
(D4).
"""

import math

import numpy as np
from oracles.integrator import rk_gill_step
from para2body_ros.physics import canopy, Simulator


class NondimensionalModel:
    """
    Eqs 13-24 for one configuration, released and cut at t = 0 as in the report.

    :param config: an :class:`~.config.AirdropConfig` with gravity > 0.
    :param length_scale: S_De in m; default the model's own ``config.penetration``.
    :param speed_scale: V_e in m/s; default ``config.equilibrium_test_speed``.
    """

    def __init__(self, config, *, length_scale=None, speed_scale=None):
        self.config = config
        s = self.length = length_scale or config.penetration
        v = self.speed = speed_scale or config.equilibrium_test_speed
        rho, g = config.air_density, config.gravity
        self.eps = v * v / (g * s)
        self.time = s / v
        self.mass = rho * s**3
        self.L = config.line_length / s
        self.drag_ratio = s * rho * config.cargo_drag_area / (2.0 * config.cargo_mass)
        self.k_c = config.line_stiffness * s / (config.cargo_mass * g * self.eps)
        self.k_p = config.line_stiffness / (rho * g * self.eps * s * s)
        self.canopy_weight = config.canopy_mass / self.mass
        self.conservative = config.momentum_form == 'conservative'
        self.tau_open = config.opening_duration / self.time

    def canopy(self, tau, closing=False):
        """
        Return the non-dimensional (M_p, dM_p/dtau, (C_D S)_p) at tau after the cut.

        ``closing``: the left-hand rate at full open, for a step that ends there.
        """
        cfg = self.config
        area, rate = canopy.projected_area(tau * self.time, cfg.nominal_area, cfg.filling_time,
                                           cfg.reef_time, closing)
        _, m_p, m_rate = canopy.canopy_mass(area, rate, cfg)
        drag = canopy.drag_area(area, cfg.canopy_drag_coefficient)
        return m_p / self.mass, m_rate * self.time / self.mass, drag / self.length**2

    def rhs(self, tau, y, closing=False):
        """Return dY/dtau (see the module docstring)."""
        v_c, a_c, v_p, a_p, theta, x_c, z_c, x_p, z_p = y
        m_p, m_rate, drag_p = self.canopy(tau, closing)
        phi_c = theta + a_c
        phi_p = theta + a_p
        stretch = math.hypot(x_c - x_p, z_c - z_p) - self.L
        pull = max(stretch, 0.0)
        eps = self.eps
        dv_c = math.sin(phi_c) / eps - self.drag_ratio * v_c * v_c \
            - self.k_c * pull * math.cos(a_c)
        dphi_c = (math.cos(phi_c) / eps + self.k_c * pull * math.sin(a_c)) / v_c
        m_rate = m_rate if self.conservative else 0.0
        dv_p = (-0.5 * drag_p * v_p * v_p + self.canopy_weight * math.sin(phi_p) / eps
                + self.k_p * pull * math.cos(a_p) - m_rate * v_p) / m_p
        dphi_p = (self.canopy_weight * math.cos(phi_p) / eps
                  - self.k_p * pull * math.sin(a_p)) / (m_p * v_p)
        dtheta = (v_c * math.sin(a_c) - v_p * math.sin(a_p)) / (self.L + stretch)
        return [dv_c, dphi_c - dtheta, dv_p, dphi_p - dtheta, dtheta,
                v_c * math.cos(phi_c), v_c * math.sin(phi_c),
                v_p * math.cos(phi_p), v_p * math.sin(phi_p)]

    def initial_state(self):
        """Return Y at t = 0, from the Cartesian core's release state (D5)."""
        x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p = Simulator(self.config).state
        theta = math.atan2(z_c - z_p, x_c - x_p)
        return [math.hypot(u_c, w_c) / self.speed, math.atan2(w_c, u_c) - theta,
                math.hypot(u_p, w_p) / self.speed, math.atan2(w_p, u_p) - theta, theta,
                x_c / self.length, z_c / self.length, x_p / self.length, z_p / self.length]

    def to_cartesian(self, y):
        """Return the dimensional Cartesian state ``[x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p]``."""
        v_c, a_c, v_p, a_p, theta, x_c, z_c, x_p, z_p = y
        s, v = self.length, self.speed
        return [x_c * s, z_c * s, v * v_c * math.cos(theta + a_c),
                v * v_c * math.sin(theta + a_c), x_p * s, z_p * s,
                v * v_p * math.cos(theta + a_p), v * v_p * math.sin(theta + a_p)]

    def run(self, dt, t_end):
        """
        Integrate with RK-Gill at the dimensional step ``dt`` (s) up to ``t_end`` (s).

        Splits the step at full open, as the Cartesian core does.

        :returns: ``(t, y)``: times in s, shape (N,), and Cartesian states, shape (8, N).
        """
        h = dt / self.time
        n = round(t_end / dt)
        y = self.initial_state()
        times = [0.0]
        states = [self.to_cartesian(y)]
        for i in range(n):
            tau0, tau1 = i * h, (i + 1) * h
            if tau0 < self.tau_open < tau1:
                y, _ = rk_gill_step(lambda tau, y: self.rhs(tau, y, True), tau0, y,
                                    self.tau_open - tau0)
                y, _ = rk_gill_step(self.rhs, self.tau_open, y, tau1 - self.tau_open)
            else:
                y, _ = rk_gill_step(self.rhs, tau0, y, h)
            times.append((i + 1) * dt)
            states.append(self.to_cartesian(y))
        return np.array(times), np.array(states).T
