"""
A second implementation of the Runge-Kutta-Gill step (D8) and the Hermite interpolant, a check.

78c5ff8's generic step, kept under ``test/`` as the reference the kernel's step is checked
against. A state is a list of components, any right-hand side. Gill's coefficients are those of
the classic fourth-order method that the report used (its ref. 10):

    k1 = f(t, y)
    k2 = f(t + h/2, y + h/2 k1)
    k3 = f(t + h/2, y + h ((sqrt2 - 1)/2 k1 + (2 - sqrt2)/2 k2))
    k4 = f(t + h,   y + h (-sqrt2/2 k2 + (2 + sqrt2)/2 k3))
    y1 = y + h (k1 + (2 - sqrt2) k2 + (2 + sqrt2) k3 + k4) / 6
"""

import math

_SQRT2 = math.sqrt(2.0)
A31 = (_SQRT2 - 1.0) / 2.0
A32 = (2.0 - _SQRT2) / 2.0
A42 = -_SQRT2 / 2.0
A43 = (2.0 + _SQRT2) / 2.0
B1 = 1.0 / 6.0
B2 = (2.0 - _SQRT2) / 6.0
B3 = (2.0 + _SQRT2) / 6.0
B4 = 1.0 / 6.0


def rk_gill_step(fun, t, y, h, k1=None):
    """
    Advance ``y`` from ``t`` to ``t + h`` by one Runge-Kutta-Gill step.

    :param fun: the right-hand side, ``fun(t, y) -> dy/dt`` (a list like ``y``).
    :param t: time at the start of the step, in s.
    :param y: state at ``t``, a list of components.
    :param h: the step, in s (a float, or an array broadcasting against the components).
    :param k1: ``fun(t, y)`` when the caller already has it.
    :returns: ``(y1, k1)``: the state at ``t + h`` and the derivative at the start, which
        callers keep for Hermite interpolation inside the step.
    """
    if k1 is None:
        k1 = fun(t, y)
    half = 0.5 * h
    k2 = fun(t + half, [a + half * b for a, b in zip(y, k1)])
    k3 = fun(t + half, [a + h * (A31 * b + A32 * c) for a, b, c in zip(y, k1, k2)])
    k4 = fun(t + h, [a + h * (A42 * c + A43 * d) for a, c, d in zip(y, k2, k3)])
    y1 = [a + h * (B1 * b + B2 * c + B3 * d + B4 * e)
          for a, b, c, d, e in zip(y, k1, k2, k3, k4)]
    return y1, k1


def hermite(s, h, y0, f0, y1, f1):
    """
    Interpolate a state inside a step with cubic Hermite polynomials.

    :param s: fraction of the step, in [0, 1].
    :param h: the step length, in s.
    :param y0: state at the start of the step; ``f0`` its derivative.
    :param y1: state at the end of the step; ``f1`` its derivative.
    :returns: the interpolated state (fourth-order-accurate positions and velocities match the
        step's accuracy to O(h^4)).
    """
    s2 = s * s
    s3 = s2 * s
    h00 = 2.0 * s3 - 3.0 * s2 + 1.0
    h10 = (s3 - 2.0 * s2 + s) * h
    h01 = -2.0 * s3 + 3.0 * s2
    h11 = (s3 - s2) * h
    return [h00 * a + h10 * b + h01 * c + h11 * d for a, b, c, d in zip(y0, f0, y1, f1)]
