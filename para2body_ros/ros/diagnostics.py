"""
``/diagnostics`` of ``sim_node``: the ``simulation`` status, the array, and the summary text.

:class:`Diagnostics` publishes them every :data:`PERIOD_S` of wall time and at the moments a
short run needs them. See doc/sim_node.md (the ``/diagnostics`` row of the
topic table).
"""

from dataclasses import dataclass
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from para2body_ros.ros import conversions, session

HARDWARE_ID = 'para2body_ros'

PERIOD_S = 1.0
"""Wall-clock period of ``/diagnostics``."""


def fmt(value, spec='.3f', unit=''):
    """Return ``value`` formatted, or ``n/a`` for ``None`` and NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return 'n/a'
    return f'{value:{spec}}{unit}'.rstrip()


def summary_line(summary):
    """Return the one-line text of a run summary (``n/a`` for what is missing)."""
    return (f'release t = {fmt(summary["release_time_s"], unit=" s")}, '
            f'cut t = {fmt(summary["cut_time_s"], unit=" s")}, '
            'altitude loss to equilibrium '
            f'{fmt(summary["altitude_loss_to_equilibrium_m"], ".2f", " m")}, '
            f'time to equilibrium {fmt(summary["time_to_equilibrium_s"], unit=" s")}, '
            f'peak tension {fmt(summary["peak_tension_n"], ".0f", " N")}, '
            f'landing speed {fmt(summary["landing_speed_m_s"], ".3f", " m/s")}'
            + _landing_text(summary))


def _landing_text(summary):
    """Return the landing point, time of fall and miss distance (``''`` before landing)."""
    if summary.get('landing_x_m') is None:
        return ''
    return (f', landing point ({summary["landing_x_m"]:.2f}, {summary["landing_y_m"]:.2f}) m '
            f'(map), time of fall {summary["time_of_fall_s"]:.3f} s, miss distance '
            f'{summary["miss_distance_m"]:.2f} m')


@dataclass(frozen=True)
class SimulationState:
    """
    What the ``simulation`` status reports.

    :ivar phase: the current :class:`~para2body_ros.physics.Phase`.
    :ivar failure: the run's failure (an exception) or ``None``.
    :ivar waiting: why the node does not step yet (``clock_mode: follow`` before the first
        ``/clock``), or ``''``.
    """

    run: int
    phase: object
    paused: bool
    lagging: bool
    failure: object
    waiting: str
    sim_time_ns: int
    run_time_s: float
    real_time_factor: float
    measured_real_time_factor: float
    lateness_ns: tuple
    summary: dict


def _value_text(value):
    if isinstance(value, float):
        return fmt(value, 'g')
    return ('n/a' if value is None else str(value)).lower()


def simulation_status(node_name, state):
    """Return the ``<node>: simulation`` ``DiagnosticStatus`` of a :class:`SimulationState`."""
    status = DiagnosticStatus(name=f'{node_name}: simulation', hardware_id=HARDWARE_ID)
    phase = state.phase.value
    if state.failure is not None:
        status.level, status.message = DiagnosticStatus.ERROR, f'failed: {state.failure}'
    elif state.lagging:
        status.level = DiagnosticStatus.WARN
        status.message = f'{phase}; cannot keep up with real_time_factor'
    else:
        status.level = DiagnosticStatus.OK
        status.message = state.waiting or (phase + (' (paused)' if state.paused else ''))
    lateness = sorted(state.lateness_ns)
    values = {
        'phase': phase,
        'run': state.run,
        'paused': state.paused,
        'sim_time_s': state.sim_time_ns / conversions.NS,
        'run_time_s': state.run_time_s,
        'real_time_factor': state.real_time_factor,
        'measured_real_time_factor': state.measured_real_time_factor,
        'step_lateness_p50_ms': lateness[len(lateness) // 2] / 1e6 if lateness else None,
        'step_lateness_p99_ms': lateness[int(0.99 * (len(lateness) - 1))] / 1e6
        if lateness else None,
    }
    values.update(state.summary)
    status.values = [KeyValue(key=key, value=_value_text(value)) for key, value in values.items()]
    return status


def array(time_ns, statuses):
    """Return a ``DiagnosticArray`` stamped ``time_ns`` (sim time) holding ``statuses``."""
    msg = DiagnosticArray(status=list(statuses))
    msg.header.stamp = conversions.stamp(time_ns)
    return msg


class RateMeter:
    """The measured real-time factor: sim time over wall time since the previous reading."""

    def __init__(self, wall_ns, sim_ns):
        self._mark = (wall_ns, sim_ns)

    def read(self, wall_ns, sim_ns):
        """Return the sim time per wall time since the last reading (0 if no wall time)."""
        wall0, sim0 = self._mark
        self._mark = (wall_ns, sim_ns)
        return (sim_ns - sim0) / (wall_ns - wall0) if wall_ns > wall0 else 0.0


class Diagnostics:
    """
    The ``/diagnostics`` of a node: its ``simulation``, ``recording`` and ``inputs`` statuses.

    :param node: the node (its name, ``settings`` and ``guard``: :class:`~.guards.InputGuard`).
    :param runs: its :class:`~.run.Runs`.
    :param stepping: its :class:`~.stepping.Stepping`.
    :param publishing: its :class:`~.publishing.Publishing` (and run log).
    """

    def __init__(self, node, runs, stepping, publishing):
        self._node = node
        self._runs = runs
        self._stepping = stepping
        self._out = publishing
        self._key = None
        self._rate = RateMeter(time.monotonic_ns(), 0)  # (the first run starts at sim time 0)

    def _state_key(self):
        runs, stepping = self._runs, self._stepping
        return (runs.number, runs.now_ns, runs.sim.phase, stepping.paused,
                stepping.scheduler.lagging)

    def publish_once(self):
        """
        Publish ``/diagnostics`` now, unless already done for this run, sim time and state.

        Called at equilibrium, at ground contact, at a failure, at pause and before a run's log
        closes, so that a short run (flat out, shorter than the 1 s wall-clock period) still
        has its final values on the topic and in its log.
        """
        if self._state_key() != self._key:
            self.publish()

    def publish(self):
        """Publish ``/diagnostics`` now (the wall-clock timer's callback)."""
        runs, stepping, log = self._runs, self._stepping, self._out.run_log
        now = runs.now_ns
        self._key = self._state_key()
        name = self._node.get_fully_qualified_name()
        state = SimulationState(
            run=runs.number, phase=runs.sim.phase, paused=stepping.paused,
            lagging=stepping.scheduler.lagging, failure=runs.failure,
            waiting='waiting for /clock (clock_mode follow)' if runs.number == 0 else '',
            sim_time_ns=now, run_time_s=runs.sim.t,
            real_time_factor=self._node.settings.real_time_factor,
            measured_real_time_factor=self._rate.read(time.monotonic_ns(), now),
            lateness_ns=tuple(stepping.lateness_ns), summary=runs.summary())
        if log is None:
            recording = session.off_status(name)
        else:
            log.check()
            recording = log.status(name)
        self._out.publish('/diagnostics', now, msg=array(
            now, [simulation_status(name, state), recording, self._node.guard.status(name)]))
