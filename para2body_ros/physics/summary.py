"""
The figures of merit of one run: altitude loss to equilibrium, peak tension, swing, class.

Classes of the approach to the vertical (the report's words, made precise here):

- ``asymptotic``: theta never passes the far edge of the equilibrium band (90 deg + 5 deg)
  before equilibrium;
- ``slight``: theta passes it, and after that never falls back below the near edge
  (90 deg - 5 deg) before equilibrium — one overshoot, "just a slight oscillation";
- ``oscillatory``: theta swings across the whole band at least once more.
"""

from dataclasses import dataclass
import math

import numpy as np

from .simulator import EventKind

CLASSES = ('asymptotic', 'slight', 'oscillatory')


@dataclass(frozen=True)
class RunSummary:
    """
    The figures of merit of a run, SI (z down from the release point).

    Equilibrium fields are NaN when the run did not reach it.
    """

    altitude_loss: float
    equilibrium_time: float
    peak_tension: float
    peak_tension_time: float
    theta_max: float
    approach: str
    initial_tension: float


def classify(theta, band):
    """
    Return the approach class of a line-angle history ``theta`` (rad) up to equilibrium.

    :param theta: theta samples from release to equilibrium.
    :param band: the half-width of the equilibrium band, in rad.
    """
    far = 0.5 * math.pi + band
    near = 0.5 * math.pi - band
    over = np.flatnonzero(theta > far)
    if over.size == 0:
        return 'asymptotic'
    if np.any(theta[over[0]:] < near):
        return 'oscillatory'
    return 'slight'


def summarize(trajectory):
    """Return the :class:`RunSummary` of a :class:`~.simulator.Trajectory`."""
    cfg = trajectory.config
    t = trajectory.t
    released = trajectory.event(EventKind.RELEASE)
    t_release = released.t if released is not None else 0.0
    z_release = released.sample.z_c if released is not None else 0.0
    after = t >= t_release
    equilibrium = trajectory.event(EventKind.EQUILIBRIUM)
    if equilibrium is not None:
        until = after & (t <= equilibrium.t)
        loss = equilibrium.sample.z_c - z_release
        t_eq = equilibrium.t - t_release
    else:
        until = after
        loss = t_eq = math.nan
    tension = trajectory.tension
    theta = trajectory.theta
    i_peak = int(np.argmax(np.where(after, tension, -np.inf)))
    theta_run = theta[until]
    return RunSummary(
        altitude_loss=loss, equilibrium_time=t_eq, peak_tension=float(tension[i_peak]),
        peak_tension_time=float(t[i_peak] - t_release), theta_max=float(theta_run.max()),
        approach=classify(theta_run, cfg.equilibrium_band),
        initial_tension=released.sample.tension if released is not None else math.nan)
