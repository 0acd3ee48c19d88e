"""
The figures of merit of one run: altitude loss to equilibrium, peak tension, swing, class.

:func:`summarize` works on a finished :class:`~.simulator.Trajectory`; :class:`RunTracker` keeps
the figures of a run as it goes, fed with the events each step returns (what ``sim_node``
reports).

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

from . import kernel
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

    The kernel's classification (:func:`.kernel.approach_update`), sample by sample.

    :param theta: theta samples from release to equilibrium.
    :param band: the half-width of the equilibrium band, in rad.
    """
    history = np.ascontiguousarray(theta, dtype=float).reshape(-1)
    return CLASSES[kernel.classify_history(history, float(band))]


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


class RunTracker:
    """
    The figures of merit of a run as it goes, fed step by step (what a live node reports).

    Feed it every step's end (:meth:`step`, with the events :meth:`Simulator.step` returned)
    and every event a command made (:meth:`add`); :meth:`summary` gives the figures so far.
    The peak tension is the largest step-end or event tension (ground contact excluded: the
    line goes slack there by definition), with the run time where it occurred. Per reefing
    stage (stage j = 1 .. N + 1: the canopy held by line j or opening towards its size, N + 1:
    no line left) the peak over the step ends in it and the release's tension, in the stage
    the canopy is in just after the release, as the kernel's M-drop loop counts them.

    :param stages: the canopy's reefing stages N.
    """

    def __init__(self, stages=1):
        self.peak_tension = 0.0
        self.peak_tension_time = None
        self.events = {}
        self.stage = 1
        self.stage_peaks = [None] * (stages + 1)
        self.cut_times = [None] * stages
        self._release = None  # the release's tension, until the stage after it is known

    @property
    def threshold(self):
        """Return the tension a step's end must pass to change a figure (-inf: any)."""
        peak = self.stage_peaks[self.stage - 1]
        if EventKind.RELEASE not in self.events:
            return self.peak_tension
        if self._release is not None or peak is None:
            return -math.inf
        return min(peak, self.peak_tension)

    def step(self, t, tension, events=()):
        """Take the end of a step at run time ``t`` with line tension ``tension`` (N)."""
        self._settle()
        if tension > self.peak_tension:
            self.peak_tension = tension
            self.peak_tension_time = t
        for event in events:
            self.add(event)
        if EventKind.RELEASE in self.events:  # (carried: no stage flies yet)
            self._stage_sample(tension)

    def _stage_sample(self, tension):
        peaks, j = self.stage_peaks, self.stage - 1
        if peaks[j] is None or tension > peaks[j]:
            peaks[j] = tension

    def _settle(self):
        """Count the release's tension in the stage after it (its disreefs at release taken)."""
        if self._release is not None:
            self._stage_sample(self._release)
            self._release = None

    def add(self, event):
        """Take one :class:`~.simulator.Event` (the first of each kind counts)."""
        if event.kind is not EventKind.GROUND and event.sample.tension > self.peak_tension:
            self.peak_tension = event.sample.tension
            self.peak_tension_time = event.t
        if event.kind is EventKind.RELEASE:
            self._release = event.sample.tension
        if event.kind is EventKind.REEFING_CUT and event.stage is not None:
            self.cut_times[event.stage - 1] = event.t
            self.stage = event.stage + 1
        self.events.setdefault(event.kind, event)

    def event(self, kind):
        """Return the event of ``kind`` so far, or ``None``."""
        return self.events.get(kind)

    def summary(self, to_time=float):
        """
        Return the run's summary so far (``None`` for what has not happened).

        Keys: ``release_time_s`` and ``cut_time_s``, ``altitude_loss_to_equilibrium_m`` (cargo
        altitude at release minus at equilibrium), ``time_to_equilibrium_s`` (from release),
        ``peak_tension_n``, ``peak_tension_time_s`` and ``landing_speed_m_s`` (cargo speed at
        ground contact); ``reefing_stage`` (the stage now, 1 .. N + 1),
        ``stage_cut_times_s`` (each stage's disreef) and ``stage_peak_tension_n`` (each stage's
        peak, N + 1 of them; ``None``: not flown).

        :param to_time: turns a run time (s) into the time reported (a node's sim time).
        """
        self._settle()
        release = self.events.get(EventKind.RELEASE)
        cut = self.events.get(EventKind.REEFING_CUT)
        equilibrium = self.events.get(EventKind.EQUILIBRIUM)
        ground = self.events.get(EventKind.GROUND)

        def at(run_time):
            return None if run_time is None else to_time(run_time)

        loss = to_eq = None
        if release is not None and equilibrium is not None:
            loss = release.sample.altitude_c - equilibrium.sample.altitude_c
            to_eq = equilibrium.t - release.t
        return {
            'release_time_s': at(None if release is None else release.t),
            'cut_time_s': at(None if cut is None else cut.t),
            'altitude_loss_to_equilibrium_m': loss,
            'time_to_equilibrium_s': to_eq,
            'peak_tension_n': self.peak_tension,
            'peak_tension_time_s': at(self.peak_tension_time),
            'landing_speed_m_s': None if ground is None else ground.sample.speed_c,
            'reefing_stage': self.stage,
            'stage_cut_times_s': [at(t) for t in self.cut_times],
            'stage_peak_tension_n': list(self.stage_peaks),
        }
