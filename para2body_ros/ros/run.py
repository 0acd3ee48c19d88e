"""
The runs of ``sim_node``: each drop's simulator, its steps, its events and the commands.

Everything the node asks of the physics core is here: :class:`Runs` makes each run's
:class:`~para2body_ros.physics.spatial.SpatialSimulator` (at start-up, at a reset, after a
change of the drop's parameters), steps it and publishes on the rate grids
(:meth:`Runs.advance`, called by :mod:`.stepping`), applies ``release`` and ``reefing_cut``
(topic, service, Foxglove, automatic), turns the core's events into ``events`` and log lines,
and ends a run at a failure or at landing. doc/sim_node.md ("Phases", "Time").
"""

import dataclasses
import json
import math
import time

import numpy as np
from para2body_ros.physics import (
    CommandRejectedError,
    engine,
    EventKind,
    InvalidConfigError,
    Phase,
    SimulationError,
)
from para2body_ros.physics.atmosphere import StandardAtmosphere
from para2body_ros.physics.spatial import SpatialSimulator
from para2body_ros.physics.state import STATE_SIZE
from para2body_ros.physics.summary import RunTracker
from para2body_ros.ros import cdr, conversions, pacing, session
from para2body_ros.ros.bundles import Bundles
from para2body_ros.ros.conversions import NS
from para2body_ros.ros.diagnostics import summary_line
from para2body_ros.ros.landing import landing_fields
from rclpy.serialization import serialize_message
from std_msgs.msg import Empty, String

COMMANDS = ('release', 'reefing_cut')
"""The command topics (``std_msgs/Empty``) and Trigger services of the same names."""

MAX_BATCH = 64
"""Most steps :meth:`Runs.advance` hands the kernel per call (well under 1 ms of wall time)."""

PATH_MAX_POSES = 10_000
"""Longest ``cargo/path``; older poses are dropped."""

_EMPTY_CDR = serialize_message(Empty())


class Runs:
    """
    The node's current run, from its start to its end, and the next ones.

    :param node: the node (its ``settings``, ``config`` and ``wind``, its logger and name).
    :param publishing: the node's :class:`~.publishing.Publishing`.
    :param scene: the node's :class:`~.scene.Scene`.

    The node connects :attr:`stepping` (:class:`~.stepping.Stepping`) and :attr:`diagnostics`
    (:class:`~.diagnostics.Diagnostics`) before the first run starts.

    Attributes: ``number``, the run's number (0 while a follower waits for ``/clock``);
    ``sim``, ``tracker`` (:class:`~para2body_ros.physics.summary.RunTracker`), ``packer``
    (:class:`~.cdr.StatePacker`); ``failure``, the exception that ended it, or ``None``;
    ``finished``, whether the node is done (``exit_on_landing``); ``stop_batch``, set to end
    the current batch of steps (a pause, a landing, a failure, a stop request).
    """

    def __init__(self, node, publishing, scene):
        self._node = node
        self._logger = node.get_logger()
        self._out = publishing
        self._scene = scene
        self._follow = node.settings.clock_mode == 'follow'
        self.stepping = self.diagnostics = None
        self.number = 0
        self.offset_ns = 0
        self.sim = self.tracker = self.failure = None
        self.stick = None
        self.finished = False
        self.stop_batch = False
        self._exit_pending = False
        self.update_rates()

    @property
    def now_ns(self):
        """Return the sim time of the current step boundary, in ns (what ``/clock`` shows)."""
        return self.offset_ns + round(self.sim.t * NS)

    def update_rates(self):
        """Take the step and the publish grids of the parameters (``step_size_s``, rates)."""
        settings = self._node.settings
        self.dt = settings.step_size_s
        self.dt_ns = round(self.dt * NS)
        self._publish_every = pacing.steps_per_period(settings.publish_rate_hz, self.dt)
        self._clock_every = pacing.steps_per_period(settings.clock_rate_hz, self.dt)

    def summary(self):
        """Return the run's summary so far (``SimNode.summary``)."""
        summary = self.tracker.summary(self._sim_time)
        summary.update(landing_fields(self.sim.touchdown))
        return summary

    def _sim_time(self, run_time):
        """Return the sim time (s) of a run time (s) of the current run."""
        return (self.offset_ns + round(run_time * NS)) / NS

    # The run's life.

    def make(self):
        """Make the simulator and the per-run state of a new run (nothing is published)."""
        node = self._node
        settings = node.settings
        atmosphere = None
        if settings.atmosphere == 'isa':
            atmosphere = StandardAtmosphere(settings.drop_zone_elevation)
        scene = {'heading': settings.heading, 'release_altitude': settings.release_altitude_m,
                 'aircraft_start': (settings.aircraft_start_x, settings.aircraft_start_y),
                 'target': (settings.target_x, settings.target_y), 'wind': node.wind,
                 'atmosphere': atmosphere, 'aircraft_track': settings.aircraft_track}
        origin = (settings.drop_zone_latitude, settings.drop_zone_longitude,
                  settings.drop_zone_elevation)
        self.stick = self.bundles = None
        if settings.bundles > 1:  # bundle 1 is the run's simulator, its topics the node's own
            self.bundles = Bundles(self, node.config, settings, scene, origin, landing_fields)
            self.stick, self.sim = self.bundles.stick, self.bundles.stick.sims[0]
        else:
            self.sim = SpatialSimulator(node.config, released=False, **scene)
        self.tracker = RunTracker(len(node.config.stages))
        self._record = np.empty((MAX_BATCH, STATE_SIZE))
        self._steps, self.failure, self._final_published, self._state_ns = 0, None, False, None
        self._path, self._next_path_time, self._phase = cdr.PathPacker(PATH_MAX_POSES), 0.0, None
        # The aircraft's nose along its air velocity: crabbed into the start's mean wind.
        nose = engine.air_heading(node.config, node.wind, settings.heading,
                                  settings.release_altitude_m, settings.aircraft_track)
        self.packer = cdr.StatePacker(node.config, nose, origin)
        self._scene.new_run(self.packer, (settings.target_x, settings.target_y))
        self.auto_at = self._next_auto_time()

    def start(self, reason, start_ns=None):
        """Start a new run (``carried``) at the current sim time (or ``start_ns``)."""
        if self._follow and self.number == 0 and start_ns is None:
            self.make()  # still waiting for the first /clock
            return
        self.stepping.end_call()
        if self.number > 0:
            self.diagnostics.publish_once()  # the last values of the run, into its log
            start_ns = self.now_ns
        elif start_ns is None:
            start_ns = 0
        self.number += 1
        self.offset_ns = start_ns
        self.make()
        node, run = self._node, self.number
        config, values = node.config, dataclasses.asdict(node.settings)
        self._out.start_run(run, lambda name: session.config_metadata(
            config, values, name, run=run, node=node.get_fully_qualified_name(),
            start_time_ns=start_ns))
        settings = node.settings
        self.emit({'event': 'run', 'run': run, 't': start_ns / NS,
                   'phase': self.sim.phase.value, 'reason': reason, 'case': settings.case})
        if run > 1:
            self._logger.info(f'run {run} started at t = {start_ns / NS:.3f} s ({reason})')
        self._publish_phase()
        self.publish_clock()
        self._out.publish('target', start_ns, msg=conversions.point_stamped(
            start_ns, settings.target_x, settings.target_y))
        self.publish_state()

    def log_start(self, paused):
        """Log the drop, the pacing and the commands awaited (the node's first lines)."""
        settings = self._node.settings
        if paused:
            pacing_text = 'paused (lockstep: call step)'
        elif self._follow:
            pacing_text = 'clock_mode follow: stepping with /clock (waiting for it)'
        else:
            pacing_text = f'real_time_factor {settings.real_time_factor:g}'
        self._logger.info(
            f'case {settings.case}, release altitude {settings.release_altitude_m:.1f} m, '
            f'step {settings.step_size_s:g} s, {pacing_text}')
        waits = [kind for kind, value in (('release', settings.auto_release_time),
                                          ('reefing_cut', settings.reefing_cut_delay))
                 if value < 0.0]
        if waits:
            self._logger.info(
                'waiting for ' + ' and '.join(f'the {kind} command' for kind in waits)
                + ' (topic or Trigger service '
                + ', '.join(self._node.resolve_topic_name(kind) for kind in waits) + ')')

    def on_reset(self, _request, response):
        """Answer the ``reset`` service: a new run at the current sim time."""
        if self.number == 0:
            response.message = 'reset refused: clock_mode follow and no /clock received yet'
            return response
        self.start('reset')
        self.stepping.reschedule()
        response.success = True
        response.message = f'run {self.number} started at t = {self.now_ns / NS:.6f} s ' \
                           '(phase carried)'
        return response

    def fly_new_wind(self, changes, reason='parameters changed'):
        """Fly the run in the node's wind from the next step on; record a ``wind`` event."""
        if self.number == 0:
            return  # (clock_mode follow, no /clock yet: the first run starts in it)
        wind = self._node.wind
        try:
            (self.stick or self.sim).set_wind(wind)
        except ValueError as exc:  # a reloaded profile whose mean wind the track cannot hold
            self._fail(exc)
            return
        self.emit({'event': 'wind', 'run': self.number, 't': self.now_ns / NS,
                   'run_time': self.sim.t, 'phase': self.sim.phase.value,
                   'wind': repr(wind), 'changes': changes, 'reason': reason})

    def parameters_changed(self, changes):
        """Record a batch of accepted parameter changes as a ``parameters`` event."""
        if self.number > 0:
            self.emit({'event': 'parameters', 'run': self.number, 't': self.now_ns / NS,
                       'phase': self.sim.phase.value, 'changes': changes})
        self.auto_at = self._next_auto_time()

    def _fail(self, exc):
        self.failure = exc
        self._logger.error(f'run {self.number}: simulation failed: {exc}; call reset')
        self.emit({'event': 'failed', 'run': self.number, 't': self.now_ns / NS,
                   'phase': self.sim.phase.value, 'reason': str(exc)})
        self.diagnostics.publish_once()
        self.stop_batch = True

    def _finish(self):
        """End the session at landing (``exit_on_landing``): last state, then stop stepping."""
        self._exit_pending = False
        self.publish_clock()
        if self._state_ns != self.now_ns:
            self.publish_state()
            self._final_published = True
        self.finished = True
        self._logger.info(f'landed at t = {self.now_ns / NS:.3f} s: exit_on_landing, '
                          'shutting down')

    # Steps.

    def advance(self, count, deadline_ns=None):
        """
        Step up to ``count`` times, publishing on the rate grids; return the steps done.

        Stops at ``deadline_ns`` of wall time (:func:`time.monotonic_ns`) if given, and early
        at a failure, at landing, at a pause or at a stop request (:attr:`stop_batch`). The
        kernel takes the steps in batches (:meth:`.Simulator.advance`) up to the next state
        publish, automatic command, step with events or :data:`MAX_BATCH` steps; each step's
        ``/clock`` and tension are then taken in order, as one step at a time would.
        """
        sim, dt, record, publish_every = self.sim, self.dt, self._record, self._publish_every
        half_dt, monotonic_ns = 0.5 * dt, time.monotonic_ns
        self.stop_batch = False
        done = 0
        while done < count:
            if sim.t + half_dt >= self.auto_at:
                self._check_automatic()
            n = self._steps
            batch = min(count - done, publish_every - n % publish_every, MAX_BATCH)
            if self.auto_at < math.inf:
                batch = min(batch, max(1, math.floor((self.auto_at - half_dt - sim.t) / dt)))
            before = len(sim.events)
            try:
                if self.stick is None:
                    times = sim.advance(dt, batch, record)
                    events = sim.events[before:]
                    tensions = sim.tensions(record, len(times))
                else:  # a stick steps its bundles together, one step at a time
                    events = self.bundles.events(self.stick.step(dt), stepped=True)
                    times, tensions = [sim.t], [sim.tension]
            except (SimulationError, ArithmeticError, InvalidConfigError) as exc:
                # InvalidConfigError: the air left the atmosphere's table (a diverging state).
                good = getattr(exc, 'steps_done', 0)  # the steps before the failed one count
                done += good
                self._take_steps(n, sim.step_times(good), (), sim.tensions(record, good))
                self._fail(exc)
                break
            done += len(times)
            self._take_steps(n, times, events, tensions)
            if self.stop_batch or (deadline_ns is not None and monotonic_ns() >= deadline_ns):
                break
        if self._exit_pending:
            self._finish()
        return done

    def _take_steps(self, n, times, events, tensions):
        """Take a batch's steps after step ``n`` (ends ``times``; ``events`` of the last)."""
        sim, tracker, publish_clock = self.sim, self.tracker, self._out.publish_clock
        clock_every, publish_every = self._clock_every, self._publish_every
        steps = len(times)
        self._steps = n + steps
        threshold = tracker.threshold  # it only rises between events: a first filter
        last = steps - 1
        for k in range(steps):
            tension = tensions[k]
            if k == last and events:
                tracker.step(times[k], tension, events)
                self._on_events(events)
            elif tension > threshold and tension > tracker.threshold:
                tracker.step(times[k], tension)
            step = n + k + 1
            # After landing the state holds: published once more, then only /clock (unlogged).
            state = k == last and step % publish_every == 0 and not self._final_published
            if step % clock_every == 0:
                publish_clock(self.offset_ns + round(times[k] * NS), state)
            if state:
                self.publish_state()
                self._final_published = (sim.landing is not None if self.stick is None
                                         else self.stick.landed)

    def _next_auto_time(self):
        """Return the run time at which an automatic command is next due (``inf``: none)."""
        sim, settings = self.sim, self._node.settings
        released = sim.release_time is not None
        if sim.cut_time is not None or sim.landing is not None or (
                released and (self.stick is not None or not self._automatic_cut())):
            return float('inf')  # (a stick cuts each bundle from its own exit)
        if not released:
            at = settings.auto_release_time
        else:
            at = sim.release_time + settings.reefing_cut_delay
            if settings.reefing_cut_delay < 0.0:
                return float('inf')
        return at if at >= 0.0 else float('inf')

    def _check_automatic(self):
        """Apply the automatic release and reefing cut that are due at this step boundary."""
        sim, settings = self.sim, self._node.settings
        due = sim.t + 0.5 * self.dt
        if sim.release_time is None:
            release_at = settings.auto_release_time
            if 0.0 <= release_at <= due:
                self.command('release', 'auto')  # which checks the cut in turn
        elif sim.cut_time is None and sim.landing is None and self._automatic_cut():
            delay = settings.reefing_cut_delay
            if 0.0 <= delay and sim.release_time + delay <= due:
                self.command('reefing_cut', 'auto')
        self.auto_at = self._next_auto_time()

    def _automatic_cut(self):
        """
        Return whether ``reefing_cut_delay`` applies: the canopy's stage 1 has no cutter.

        A staged canopy whose first stage has a cutter is disreefed by its cutters (and the
        ``reefing_cut`` command); the automatic cut would cut its stage 1 early.
        """
        return not math.isfinite(self.sim.config.stages[0].cut_delay)

    # Commands.

    def command_service(self, kind, source):
        """Return the callback of a Trigger service that applies ``kind`` from ``source``."""
        def call(_request, response):
            response.success, response.message = self.received(kind, source)
            return response
        return call

    def received(self, kind, source):
        """Record a received command (topic or service) at this step boundary, then apply it."""
        self._out.record(kind, _EMPTY_CDR, self.now_ns)
        return self.command(kind, source)

    def command(self, kind, source):
        """
        Apply ``release`` or ``reefing_cut`` now, at the current step boundary.

        :returns: ``(success, message)``.
        """
        sim = self.sim
        t = self.now_ns / NS
        reason = None
        before = len(sim.events)
        if self.number == 0:
            reason = (f'{kind} refused: clock_mode follow and no /clock received yet (the run '
                      'starts with the first /clock message)')
        elif self.failure is not None:
            reason = (f'{kind} refused at t = {t:.3f} s: the simulation failed '
                      f'({self.failure}); call reset')
        elif sim.phase is Phase.LANDED:
            reason = f'{kind} refused at t = {t:.3f} s: the cargo has landed (phase landed)'
        else:
            try:
                done = getattr(self.stick or sim, kind)()  # a stick's: [(bundle, event)]
            except CommandRejectedError as exc:
                reason = str(exc)
            except (SimulationError, ArithmeticError, InvalidConfigError) as exc:
                return self._fail(exc) or (False, f'{kind} at t = {t:.3f} s failed: {exc}')
            else:
                events = self.bundles.events(done) if self.stick is not None else None
        if reason is not None:
            self._logger.warning(f'{reason} ({kind} from {source})')
            self.emit({'event': 'refused', 'command': kind, 'source': source,
                       'run': self.number, 't': t, 'phase': sim.phase.value, 'reason': reason})
            return False, reason
        events = sim.events[before:] if events is None else events  # (a skipped stage: more)
        for event in events:
            self.tracker.add(event)
        self._on_events(events, source, kind)
        self._check_automatic()
        return True, (f'{kind} applied at t = {t:.6f} s (run {self.number}, run time '
                      f'{sim.t:.6f} s); phase {sim.phase.value}')

    # Events and outputs.

    def _on_events(self, events, source=None, command=None):
        """Emit the events of a step (``source`` None) or of a ``command`` from ``source``."""
        for event in events:
            # A disreef is the command's when a reefing_cut made it, else its stage's cutter.
            by = source if command == event.kind.value or event.kind is EventKind.RELEASE \
                else 'cutter'
            self._on_event(event, by)
        self._publish_phase()

    def _on_event(self, event, source):
        kind, sim = event.kind, self.sim
        t = self._sim_time(event.t)
        # The phase after the event, as for every event (the sample's own phase is the one
        # before a full open or an equilibrium, the one after a release).
        fields = {'event': kind.value, 'run': self.number, 't': t, 'run_time': event.t,
                  'phase': sim.phase_at(event.t).value}
        if kind in (EventKind.RELEASE, EventKind.REEFING_CUT):
            fields['source'] = source or 'auto'
        if event.stage is not None:  # a disreef, a stage's size reached, full open
            fields['stage'] = event.stage
        if kind is EventKind.RELEASE:
            fields['altitude_m'] = event.sample.altitude_c
            self._scene.released(tuple(event.sample.position_c[:2]))
        summary = None
        if kind is EventKind.EQUILIBRIUM or kind is EventKind.GROUND:
            summary = self.summary()
            fields.update(summary)
        if kind is EventKind.GROUND and sim.touchdown is not None:
            self._scene.landed(sim.touchdown.point[:2])
        self.emit(fields)
        if summary is None:
            staged = event.stage is not None and len(sim.config.stages) > 1
            stage = f' (stage {event.stage})' if staged else ''
            self._logger.info(f'{kind.value}{stage} at t = {t:.3f} s (run {self.number})')
            return
        label = 'equilibrium' if kind is EventKind.EQUILIBRIUM else 'landed'
        self._logger.info(f'{label} (run {self.number}): ' + summary_line(summary))
        self.diagnostics.publish_once()
        if kind is not EventKind.GROUND:
            return
        self._landed()

    def _landed(self):
        """End the run at the (last bundle's) landing: pause or exit as the parameters say."""
        settings = self._node.settings
        if self.stick is not None and not self.stick.landed:
            return  # the stick's run ends when its last bundle lands
        if settings.pause_at_landing and not self.stepping.paused:
            self.stepping.set_paused(True)
        if settings.exit_on_landing:
            self._exit_pending = True
        self.stop_batch = True

    def emit(self, fields):
        """Publish one ``events`` message (a JSON object)."""
        self._out.publish('events', self.now_ns, msg=String(data=json.dumps(fields)))

    def _publish_phase(self):
        phase = self.sim.phase
        if phase is not self._phase:
            self._phase = phase
            self._out.publish('phase', self.now_ns, msg=String(data=phase.value))

    def publish_clock(self, record=True):
        """Publish ``/clock`` at the current sim time (``clock_mode: own``), once per time."""
        self._out.publish_clock(self.now_ns, record)

    def publish_state(self):
        """Publish the state topics and, on its own grid, ``cargo/path``."""
        now = self.now_ns
        self._state_ns = now
        sim = self.sim
        t = sim.t
        try:
            y = sim.state.tolist()
            wind_c = sim.wind.velocity(y[2], t)
            aircraft = sim.aircraft_state()
        except (InvalidConfigError, SimulationError) as exc:
            # The state left the atmosphere's table (-5 km to 86 km): the run has diverged.
            if self.failure is None:
                self._fail(exc)
            return
        carried = sim.release_time is None
        radius = math.sqrt(sim.canopy_at(t)[0] / math.pi)
        packed, rotation = self.packer.pack(now, y, sim.tension, radius, wind_c, carried,
                                            aircraft)
        self._out.publish_state(now, packed)
        if self.bundles is not None:
            self.bundles.publish_state(now)
        if t + 0.5 * self.dt >= self._next_path_time or sim.landing is not None:
            self._path.append(now, y[0:3], rotation)
            self._next_path_time = t + self._node.settings.path_interval_s
            self._out.publish('cargo/path', now, data=self._path.pack(now))
