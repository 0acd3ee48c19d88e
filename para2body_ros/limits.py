"""
The step budget: the most work one run, and one command, may ask for.

One definition for every tool that flies a drop: ``sweep``, ``figures``, ``optimize``,
``montecarlo`` (through :mod:`para2body_ros.cli`), the planning drop of ``carp`` and of the
``carp_release`` node (:func:`para2body_ros.physics.carp.simulate_drop`). A run over the budget
is refused before any step, naming the step, the step count and the budget. Standard library
only: no ROS, no numpy.
"""

import math

MAX_STEPS = 3_000_000
"""The most steps one run may take (``t_end / dt``): a 0.1 ms step for 300 s. The batch engine
spends about 0.25 ms per step on a lone configuration (12 minutes at this bound, unless
equilibrium ends the run first) and the single-case core keeps every step in memory."""

MAX_WORK = 10_000_000_000
"""The most steps a batch may take over all its configurations (each ``t_end / dt``), about
1 us each per core: a few hours on one core at worst."""


def format_count(value):
    """Return a count for a message: exact up to a million, then ``1.2e+09``."""
    return f'{value:d}' if value <= 1_000_000 else f'{float(value):.3g}'


def steps_of(dt, t_end):
    """Return the step count of a run to ``t_end`` at step ``dt`` (``inf`` past floats)."""
    try:
        return t_end / dt
    except (OverflowError, ZeroDivisionError):
        return math.inf


def shown_steps(steps):
    """Return a step count for a message (``inf`` when it is none)."""
    return format_count(math.ceil(steps)) if math.isfinite(steps) else 'inf'


MAX_REPLAN_STEPS = 200_000
"""Fewest steps (to the step budget) a replan of the ``carp_release`` node for a pose's
predicted altitude may take, whatever the current plan; at most twice the current plan's
otherwise. A plan runs inside the pose's callback (about 10 us a step: 2 s here), so a pose
predicting 45 km under a plan for 300 m would hold the node deaf for a quarter of a minute, and
one at 99,999 m would fail the plan."""


def replan_refusal(dt, t_end, current_t_end):
    """
    Return why a replan to ``t_end`` at step ``dt`` is refused (``None`` if it is not).

    :param current_t_end: the fall bound (s) of the current plan, at the same step.
    """
    steps, current = steps_of(dt, t_end), math.ceil(steps_of(dt, current_t_end))
    allowed = min(MAX_STEPS, max(MAX_REPLAN_STEPS, 2 * current))
    if steps <= allowed:
        return None
    return (f'needs a planning drop of {shown_steps(steps)} steps (planning_step_s {dt:g} s): '
            f'accepted a replan of at most {format_count(allowed)} steps (twice the '
            f'{format_count(current)} of the current plan, at least '
            f'{format_count(MAX_REPLAN_STEPS)}, at most the budget)')
