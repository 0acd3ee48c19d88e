"""
The single-case core's fixed step: Runge-Kutta-Gill (D8) on the planar equations, on floats.

:func:`planar_rk_gill` binds the constants of one configuration and returns a function that
advances the state ``[x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p]`` by one step. It is
:func:`.integrator.rk_gill_step` on :func:`.dynamics.derivatives`, unrolled: the same
floating-point operations in the same order, so the two agree bit for bit
(``test/test_physics_dynamics.py`` checks it), at about half the cost: at eight components, the
lists, zips and calls of the generic step cost more than the arithmetic. See the README section
"Physics core".

The pattern carries over to other states: a stage is one line per state component (position
rows take the stage's velocities) and one call of the body accelerations, so a spatial state
(three components per body, drag on the velocity relative to the wind) is another such function
beside this one, tested against ``rk_gill_step`` on its ``derivatives`` the same way.
"""

from .integrator import A31, A32, A42, A43, B1, B2, B3, B4


def planar_rk_gill(c):
    """
    Return ``step(y, h, p1, p2, p4) -> y1``: one Runge-Kutta-Gill step for constants ``c``.

    :param c: the :class:`~.dynamics.Constants` of the configuration, bound once here.

    The returned function takes the state ``y`` at t (a sequence of 8 floats), the step ``h``
    in s and the canopy at the three stage times t, t + h/2 and t + h, each a
    :class:`~.dynamics.CanopyState` or a tuple in its order (the same one three times while the
    canopy does not change), and returns the state at t + h as a new list.
    """
    stiffness, length, m_c, cargo_drag, gravity, canopy_weight, half_rho = c
    half_stiffness = stiffness * 0.5  # exact, and the order of dynamics.derivatives

    def accelerations(dx, dz, u_c, w_c, u_p, w_p, m_p, drag_factor, mass_rate):
        """
        Return the velocity rates (du_c, dw_c, du_p, dw_p)/dt: :func:`.dynamics.derivatives`.

        m_c a_c = -(rho/2) C_Dc S_c |v_c| v_c - T e + m_c g z^ and
        m_p a_p = -(rho/2) (C_D S)_p |v_p| v_p + T e - (dm_p/dt) v_p + m'_p g z^ (eqs 2-5 in
        Cartesian form, D4, D6), with (dx, dz) = d e the line from the parachute to the cargo
        and ``drag_factor`` = (rho/2) (C_D S)_p.
        """
        distance = (dx * dx + dz * dz) ** 0.5
        stretch = distance - length
        force = half_stiffness * (stretch + abs(stretch)) / distance  # T / d; 0 when slack
        pull_x = force * dx
        pull_z = force * dz
        drag_c = cargo_drag * (u_c * u_c + w_c * w_c) ** 0.5
        drag_p = drag_factor * (u_p * u_p + w_p * w_p) ** 0.5 + mass_rate
        return ((-drag_c * u_c - pull_x) / m_c,
                (-drag_c * w_c - pull_z) / m_c + gravity,
                (-drag_p * u_p + pull_x) / m_p,
                (-drag_p * w_p + pull_z + canopy_weight) / m_p)

    def step(y, h, p1, p2, p4):
        """Advance ``y`` by ``h`` (see :func:`planar_rk_gill`)."""
        x_c, z_c, u_c, w_c, x_p, z_p, u_p, w_p = y
        m_1, rate_1, area_1 = p1
        m_2, rate_2, area_2 = p2
        m_4, rate_4, area_4 = p4
        drag_1 = half_rho * area_1
        drag_2 = half_rho * area_2
        drag_4 = half_rho * area_4
        half = 0.5 * h
        # The rate of a position is the velocity of the stage state, so each stage k_i of
        # integrator.rk_gill_step is (velocities of stage i, accelerations of stage i).
        # k1 = f(t, y)
        au_c1, aw_c1, au_p1, aw_p1 = accelerations(
            x_c - x_p, z_c - z_p, u_c, w_c, u_p, w_p, m_1, drag_1, rate_1)
        # k2 = f(t + h/2, y + h/2 k1)
        x_c2 = x_c + half * u_c
        z_c2 = z_c + half * w_c
        u_c2 = u_c + half * au_c1
        w_c2 = w_c + half * aw_c1
        x_p2 = x_p + half * u_p
        z_p2 = z_p + half * w_p
        u_p2 = u_p + half * au_p1
        w_p2 = w_p + half * aw_p1
        au_c2, aw_c2, au_p2, aw_p2 = accelerations(
            x_c2 - x_p2, z_c2 - z_p2, u_c2, w_c2, u_p2, w_p2, m_2, drag_2, rate_2)
        # k3 = f(t + h/2, y + h (A31 k1 + A32 k2))
        x_c3 = x_c + h * (A31 * u_c + A32 * u_c2)
        z_c3 = z_c + h * (A31 * w_c + A32 * w_c2)
        u_c3 = u_c + h * (A31 * au_c1 + A32 * au_c2)
        w_c3 = w_c + h * (A31 * aw_c1 + A32 * aw_c2)
        x_p3 = x_p + h * (A31 * u_p + A32 * u_p2)
        z_p3 = z_p + h * (A31 * w_p + A32 * w_p2)
        u_p3 = u_p + h * (A31 * au_p1 + A32 * au_p2)
        w_p3 = w_p + h * (A31 * aw_p1 + A32 * aw_p2)
        au_c3, aw_c3, au_p3, aw_p3 = accelerations(
            x_c3 - x_p3, z_c3 - z_p3, u_c3, w_c3, u_p3, w_p3, m_2, drag_2, rate_2)
        # k4 = f(t + h, y + h (A42 k2 + A43 k3))
        x_c4 = x_c + h * (A42 * u_c2 + A43 * u_c3)
        z_c4 = z_c + h * (A42 * w_c2 + A43 * w_c3)
        u_c4 = u_c + h * (A42 * au_c2 + A43 * au_c3)
        w_c4 = w_c + h * (A42 * aw_c2 + A43 * aw_c3)
        x_p4 = x_p + h * (A42 * u_p2 + A43 * u_p3)
        z_p4 = z_p + h * (A42 * w_p2 + A43 * w_p3)
        u_p4 = u_p + h * (A42 * au_p2 + A43 * au_p3)
        w_p4 = w_p + h * (A42 * aw_p2 + A43 * aw_p3)
        au_c4, aw_c4, au_p4, aw_p4 = accelerations(
            x_c4 - x_p4, z_c4 - z_p4, u_c4, w_c4, u_p4, w_p4, m_4, drag_4, rate_4)
        # y1 = y + h (B1 k1 + B2 k2 + B3 k3 + B4 k4)
        return [
            x_c + h * (B1 * u_c + B2 * u_c2 + B3 * u_c3 + B4 * u_c4),
            z_c + h * (B1 * w_c + B2 * w_c2 + B3 * w_c3 + B4 * w_c4),
            u_c + h * (B1 * au_c1 + B2 * au_c2 + B3 * au_c3 + B4 * au_c4),
            w_c + h * (B1 * aw_c1 + B2 * aw_c2 + B3 * aw_c3 + B4 * aw_c4),
            x_p + h * (B1 * u_p + B2 * u_p2 + B3 * u_p3 + B4 * u_p4),
            z_p + h * (B1 * w_p + B2 * w_p2 + B3 * w_p3 + B4 * w_p4),
            u_p + h * (B1 * au_p1 + B2 * au_p2 + B3 * au_p3 + B4 * au_p4),
            w_p + h * (B1 * aw_p1 + B2 * aw_p2 + B3 * aw_p3 + B4 * aw_p4),
        ]

    return step
