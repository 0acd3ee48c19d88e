"""
A stick's bundles in ``sim_node`` (``bundles`` K > 1): each bundle's topics, events and summary.

:class:`Bundles` holds the run's :class:`~para2body_ros.physics.stick.StickSimulator` (bundle 1
is the run's own simulator, whose topics, phase, events and summary are the node's, as for one
drop) and publishes every bundle under ``bundle_<k>/``: its state topics
(:data:`~.publishing.BUNDLE_STATE_TOPICS`), ``phase`` and ``events`` (its exit is its
``release``; its ``equilibrium`` and ``ground`` carry its own summary; the last ``ground`` the
stick's footprint, also the node's ``stick_landed`` event). doc/sim_node.md, "A stick of
bundles".
"""

import json
import math

from para2body_ros.physics import engine, EventKind
from para2body_ros.physics.stick import StickSimulator
from para2body_ros.physics.summary import RunTracker
from para2body_ros.ros import cdr, stick_params
from para2body_ros.ros.publishing import BUNDLE_STATE_TOPICS
from std_msgs.msg import String


class Bundles:
    """
    The bundles of one run of a stick.

    :param runs: the node's :class:`~.run.Runs` (its number, times, outputs, events, landing).
    :param config: the node's configuration; ``settings`` its parameters; ``scene`` the
        :class:`~para2body_ros.physics.spatial.SpatialSimulator` keywords; ``origin`` the drop
        zone (latitude, longitude, elevation); ``landing_fields`` :func:`.run.landing_fields`.
    """

    def __init__(self, runs, config, settings, scene, origin, landing_fields):
        self._runs = runs
        self._landing_fields = landing_fields
        configs = stick_params.bundle_configs(config, settings.bundles,
                                              list(settings.bundle_cases))
        delay = settings.reefing_cut_delay
        self.stick = StickSimulator(
            configs, exit_intervals=stick_params.intervals(settings.bundles,
                                                           settings.exit_interval_s),
            cut_delay=delay if delay >= 0.0 else None, **scene)
        self._target = (settings.target_x, settings.target_y)
        # Every bundle's nose is the one aircraft's: crabbed into the start's mean wind.
        nose = engine.air_heading(configs[0], scene['wind'], settings.heading,
                                  settings.release_altitude_m, settings.aircraft_track)
        self._packers = [cdr.StatePacker(c, nose, origin) for c in configs]
        self._trackers = [RunTracker(len(c.stages)) for c in configs]
        self._phases = [None] * settings.bundles

    def events(self, bundle_events, stepped=False):
        """
        Emit every bundle's events on its ``bundle_<k>/events``; return bundle 1's.

        Bundle 1's events go on as the run's own (``events``, the summary, the landing); each
        bundle's tracker takes every step (``stepped``) or the events of a command.
        """
        runs, stick, landing_fields = self._runs, self.stick, self._landing_fields
        ours = [event for k, event in bundle_events if k == 0]
        for k, (sim, tracker) in enumerate(zip(stick.sims, self._trackers)):
            mine = [event for j, event in bundle_events if j == k]
            if not stepped:
                for event in mine:
                    tracker.add(event)
                continue
            tension = sim.tension
            if mine or tension > tracker.threshold:
                tracker.step(sim.t, tension, mine)
        for k, event in bundle_events:
            fields = {'event': event.kind.value, 'bundle': k + 1, 'run': runs.number,
                      't': runs._sim_time(event.t), 'run_time': event.t,
                      'phase': stick.sims[k].phase_at(event.t).value}
            if event.stage is not None:
                fields['stage'] = event.stage
            if event.kind is EventKind.RELEASE:
                fields['altitude_m'] = event.sample.altitude_c
                fields['exit_time_s'] = stick.exit_offsets[k]
            if event.kind in (EventKind.EQUILIBRIUM, EventKind.GROUND):
                fields.update(self._trackers[k].summary(runs._sim_time))
                fields.update(landing_fields(stick.sims[k].touchdown))
            if event.kind is EventKind.GROUND and stick.landed:
                fields.update(self.footprint())
                # The node's own events say so too: the stick's footprint and every landing.
                runs.emit({'event': 'stick_landed', 'run': runs.number, 't': fields['t'],
                           'phase': runs.sim.phase.value, **self.footprint(),
                           'bundles': [landing_fields(s.touchdown) for s in stick.sims]})
            runs._out.publish(f'bundle_{k + 1}/events', runs.now_ns,
                              msg=String(data=json.dumps(fields)))
            if k > 0:
                runs._logger.info(f'bundle {k + 1}: {event.kind.value} at t = '
                                  f"{fields['t']:.3f} s (run {runs.number})")
                if event.kind is EventKind.GROUND:
                    runs._landed()
        self._publish_phases()
        return ours

    def footprint(self):
        """Return the stick's footprint and its centre's distance to the target, m."""
        length, width, cx, cy = self.stick.footprint()
        return {'stick_length_m': length, 'stick_width_m': width, 'stick_centre_x_m': cx,
                'stick_centre_y_m': cy,
                'stick_miss_distance_m': math.dist((cx, cy), self._target)}

    def _publish_phases(self):
        runs = self._runs
        for k, sim in enumerate(self.stick.sims):
            phase = sim.phase
            if phase is not self._phases[k]:
                self._phases[k] = phase
                runs._out.publish(f'bundle_{k + 1}/phase', runs.now_ns,
                                  msg=String(data=phase.value))

    def publish_state(self, now):
        """Publish every bundle's state topics under ``bundle_<k>/`` at ``now`` (ns)."""
        out = self._runs._out
        for k, (sim, packer) in enumerate(zip(self.stick.sims, self._packers)):
            t = sim.t
            y = sim.state.tolist()
            radius = math.sqrt(sim.canopy_at(t)[0] / math.pi)
            packed, _ = packer.pack(now, y, sim.tension, radius, sim.wind.velocity(y[2], t),
                                    sim.release_time is None, sim.aircraft_state())
            for topic, data in zip(cdr.StatePacker.TOPICS, packed):
                if topic in BUNDLE_STATE_TOPICS:
                    out.publish(f'bundle_{k + 1}/{topic}', now, data=data)
