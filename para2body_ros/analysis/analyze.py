"""
``analyze``: the summary of a recorded ``sim_node`` run, its time series as CSV, and PNG plots.

It reads the log alone, with no ROS and no physics core. The figures, where each comes from and
the exit status: doc/recording.md, "analyze".
"""

import argparse
import bisect
import csv
import json
import math
import os
from pathlib import Path
import re
import sys

from para2body_ros.recording import CONFIG_METADATA_NAME
from para2body_ros.recording.errors import RecordingError
from para2body_ros.recording.reader import MessageDecoder, RunLog

CONFIG_METADATA = CONFIG_METADATA_NAME
"""Name of the MCAP metadata record holding the run configuration."""

STANDARD_GRAVITY = 9.80665
"""g_n, in m/s^2, used with ``cargo_mass`` when the configuration has no ``gravity``."""

STREAMS = ('cargo/pose', 'parachute/pose', 'cargo/twist', 'parachute/twist', 'line/tension',
           'phase', 'events', 'target')
"""The topic suffixes analyze reads."""

STREAM_TYPES = {
    'cargo/pose': 'geometry_msgs/msg/PoseStamped',
    'parachute/pose': 'geometry_msgs/msg/PoseStamped',
    'cargo/twist': 'geometry_msgs/msg/TwistStamped',
    'parachute/twist': 'geometry_msgs/msg/TwistStamped',
    'line/tension': 'std_msgs/msg/Float64',
    'phase': 'std_msgs/msg/String',
    'events': 'std_msgs/msg/String',
    'target': 'geometry_msgs/msg/PointStamped',
}
"""The message type ``sim_node`` publishes on each stream."""

PHASE_OF_EVENT = {
    'release': None,  # any phase other than carried
    'reefing_cut': 'inflating',
    'full_open': 'open',
    'equilibrium': 'equilibrium',
    'ground': 'landed',
}

CSV_COLUMNS = (
    't_s', 'phase', 'cargo_x_m', 'cargo_altitude_m', 'parachute_x_m', 'parachute_altitude_m',
    'cargo_vx_m_s', 'cargo_vz_m_s', 'cargo_speed_m_s', 'parachute_vx_m_s', 'parachute_vz_m_s',
    'parachute_speed_m_s', 'theta_deg', 'tension_n', 'cargo_y_m', 'parachute_y_m',
    'cargo_vy_m_s', 'parachute_vy_m_s')
"""Columns of ``--csv``, one row per published cargo pose (map frame: x east, y north).

The y columns come last so that the columns of a planar run keep their places."""

BUNDLE_POSE = re.compile(r'^(.*)/bundle_([1-9][0-9]*)/cargo/pose$')
"""A stick's bundle k publishes under ``<namespace>/bundle_<k>/`` (sim_node with K > 1)."""

ON_GROUND_M = 0.01
"""Highest cargo altitude (m) at which the last pose of a log counts as on the ground."""

_NS = 1e9


class AnalysisError(RecordingError):
    """The log holds no data analyze can use (the message says what is missing)."""


class Run:
    """
    The time series of one run, read from a log.

    Attributes (times in s, map frame: x east, y north, z up): ``cargo`` and ``parachute`` map
    log time to ``(x, y, altitude)``; ``theta`` (rad, from the cargo pose orientation);
    ``cargo_velocity`` and ``parachute_velocity`` map log time to ``(vx, vy, vz)``; ``tension``
    is a list of ``(t, N)``; ``phases`` a list of ``(t, phase)``; ``targets`` a list of
    ``(t, (x, y))`` from the ``target`` topic; ``events`` a list of dicts (with ``t``),
    ``unreadable_events`` the number of ``events`` messages that are not a JSON event;
    ``metadata`` the MCAP metadata records; ``topics`` the topic used for each stream.
    """

    def __init__(self):
        self.cargo = {}
        self.parachute = {}
        self.theta = {}
        self.cargo_velocity = {}
        self.parachute_velocity = {}
        self.tension = []
        self.phases = []
        self.targets = []
        self.events = []
        self.unreadable_events = 0
        self.metadata = {}
        self.topics = {}
        self.start = None
        self.end = None

    def times(self):
        """Return the sorted log times of the cargo poses, in s."""
        return sorted(self.cargo)

    @property
    def heading(self):
        """Return the aircraft's track heading, ENU yaw in rad, from the configuration (or 0)."""
        return track_heading(self.metadata)


def _pick_topics(topics, namespace):
    """Return ``{stream: topic}``, by name suffix and message type (see :data:`STREAM_TYPES`)."""
    found = {}
    prefix = None if namespace is None else '/' + namespace.strip('/')
    for suffix in STREAMS:
        named = []
        for name in topics:
            if prefix is not None:
                if name == f'{prefix}/{suffix}'.replace('//', '/'):
                    named.append(name)
            elif name == '/' + suffix or name.endswith('/' + suffix):
                named.append(name)
        matches = [name for name in named if topics[name].type_name == STREAM_TYPES[suffix]]
        if len(matches) > 1:
            raise AnalysisError(
                f'the log has {len(matches)} {suffix} topics ({", ".join(sorted(matches))}); '
                'choose one with --namespace')
        if matches:
            found[suffix] = matches[0]
        elif suffix == 'cargo/pose' and named:
            name = sorted(named)[0]
            raise AnalysisError(f'{name} is {topics[name].type_name}, not '
                                f'{STREAM_TYPES[suffix]}: not a sim_node run log')
    if 'cargo/pose' not in found:
        where = '' if namespace is None else f' in namespace {prefix}'
        raise AnalysisError(f'the log has no cargo/pose topic{where}: not a sim_node run log')
    return found


def read_run(path, namespace=None):
    """
    Read the time series of a run log.

    :param path: a bag directory or an ``.mcap`` file.
    :param namespace: the node's namespace when the log holds several.
    :returns: a :class:`Run`.
    :raises RecordingError: if the log cannot be read or is not a run log.
    """
    return read_runs(path, [namespace])[0]


def read_runs(path, namespaces):
    """
    Read the time series of several runs of one log in one pass (a stick's bundles).

    :param namespaces: the namespace of each run (as :func:`read_run`'s).
    :returns: a :class:`Run` per namespace, in order.
    :raises RecordingError: if the log cannot be read or is not a run log.
    """
    runs = [Run() for _ in namespaces]
    with RunLog(path) as log:
        if log.message_count == 0:
            raise AnalysisError(f'{log.path} holds no messages: nothing to analyze')
        metadata = log.metadata()
        streams_of = {}  # topic: [(run, suffix)]
        for run, namespace in zip(runs, namespaces):
            run.topics = _pick_topics(log.topics, namespace)
            run.metadata = metadata
            for suffix, topic in run.topics.items():
                streams_of.setdefault(topic, []).append((run, suffix))
        decoder = MessageDecoder(log)
        for message in log.messages(topics=list(streams_of)):
            msg = decoder.decode(message)
            t = message.log_time_ns / _NS
            try:
                for run, suffix in streams_of[message.topic]:
                    _add_message(run, suffix, t, msg)
            except (AttributeError, TypeError) as err:
                # Decoded with the log's own schema text: a damaged schema can still parse.
                raise AnalysisError(
                    f'{message.topic} at {message.log_time_ns} ns is not a usable '
                    f'{message.type_name} ({err}): the schema in the log is damaged') from None
        for run in runs:
            run.start = None if log.start_ns is None else log.start_ns / _NS
            run.end = None if log.end_ns is None else log.end_ns / _NS
    for run in runs:
        if not run.cargo:
            raise AnalysisError(f'{run.topics["cargo/pose"]} holds no message')
    return runs


def _add_message(run, stream, t, msg):
    if stream in ('cargo/pose', 'parachute/pose'):
        p = msg.pose.position
        target = run.cargo if stream == 'cargo/pose' else run.parachute
        target[t] = (float(p.x), float(p.y), float(p.z))
        if stream == 'cargo/pose':
            # The orientation is "along the line": a pitch of theta - 90 deg about y.
            q = msg.pose.orientation
            run.theta[t] = 2.0 * math.atan2(q.y, q.w) + 0.5 * math.pi
    elif stream in ('cargo/twist', 'parachute/twist'):
        v = msg.twist.linear
        target = run.cargo_velocity if stream == 'cargo/twist' else run.parachute_velocity
        target[t] = (float(v.x), float(v.y), float(v.z))
    elif stream == 'line/tension':
        run.tension.append((t, float(msg.data)))
    elif stream == 'phase':
        run.phases.append((t, str(msg.data)))
    elif stream == 'target':
        run.targets.append((t, (float(msg.point.x), float(msg.point.y))))
    else:
        try:
            fields = json.loads(msg.data)
        except (ValueError, RecursionError):
            fields = None
        if isinstance(fields, dict) and isinstance(fields.get('event'), str):
            fields.setdefault('t', t)
            run.events.append(fields)
        else:
            run.unreadable_events += 1


def _number(value):
    """Return ``value`` as a finite float, or ``None`` (not a number, NaN, inf, too large)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        value = float(value)
    except OverflowError:
        return None
    return value if math.isfinite(value) else None


def _interp(series, t):
    """Linearly interpolate ``{time: value or tuple}`` at ``t`` (clamped at the ends)."""
    times = sorted(series)
    if not times:
        return None
    i = bisect.bisect_left(times, t)
    if i < len(times) and times[i] == t:
        return series[times[i]]
    if i == 0:
        return series[times[0]]
    if i == len(times):
        return series[times[-1]]
    t0, t1 = times[i - 1], times[i]
    a, b = series[t0], series[t1]
    w = (t - t0) / (t1 - t0)
    if isinstance(a, tuple):
        return tuple(x + w * (y - x) for x, y in zip(a, b))
    return a + w * (b - a)


def _event_time(run, kind):
    """Return ``(time, source)`` of the first event ``kind``, from events or the phase topic."""
    for fields in run.events:
        if fields['event'] == kind and _number(fields.get('t')) is not None:
            return _number(fields['t']), 'events'
    phase = PHASE_OF_EVENT.get(kind, False)
    if phase is False:
        return None, None
    for t, value in run.phases:
        if (phase is None and value != 'carried') or value == phase:
            return t, 'phase'
    return None, None


def _node_reported(run):
    """Return the summary fields of the last equilibrium or ground event (``{}`` if none)."""
    reported = {}
    for fields in run.events:
        if fields['event'] in ('equilibrium', 'ground'):
            reported = {k: _number(v) for k, v in fields.items()
                        if k in ('release_time_s', 'cut_time_s', 'altitude_loss_to_equilibrium_m',
                                 'time_to_equilibrium_s', 'peak_tension_n',
                                 'peak_tension_time_s', 'landing_speed_m_s', 'landing_x_m',
                                 'landing_y_m', 'miss_distance_m', 'time_of_fall_s')}
    return reported


def _stage_figures(run):
    """
    Return the canopy's ``(stage_cut_times_s, stage_peak_tension_n)`` from the node's events.

    From the last equilibrium or ground event, lists of N and N + 1 (N + 1 the open canopy; the
    report's canopy is N = 1, its reefed stage and full open), a number or ``None`` where not
    reached; ``(None, None)`` for a log whose events lack them.
    """
    cuts = peaks = None
    for fields in run.events:
        if fields['event'] in ('equilibrium', 'ground'):
            c, p = fields.get('stage_cut_times_s'), fields.get('stage_peak_tension_n')
            if isinstance(c, list) and isinstance(p, list) and len(p) == len(c) + 1:
                cuts, peaks = [_number(v) for v in c], [_number(v) for v in p]
    return cuts, peaks


def cargo_weight(metadata, override=None):
    """
    Return ``(W_c in N, source)`` from the run configuration, or ``(None, reason)``.

    :param metadata: the MCAP metadata records ``{name: {key: value}}``.
    :param override: ``--cargo-weight`` (N), which wins when given.
    """
    if override is not None:
        return override, '--cargo-weight'
    config = metadata.get(CONFIG_METADATA)
    if config is None:
        return None, f'the log has no {CONFIG_METADATA} metadata record; pass --cargo-weight N'
    try:
        if 'cargo_weight_n' in config:
            weight, source = float(config['cargo_weight_n']), f'{CONFIG_METADATA} cargo_weight_n'
        elif 'cargo_mass' not in config:
            return None, f'{CONFIG_METADATA} has no cargo_mass; pass --cargo-weight N'
        elif 'gravity' in config:
            weight = float(config['cargo_mass']) * float(config['gravity'])
            source = f'{CONFIG_METADATA} cargo_mass * gravity'
        else:
            weight = float(config['cargo_mass']) * STANDARD_GRAVITY
            source = f'{CONFIG_METADATA} cargo_mass * standard gravity'
    except ValueError:
        return None, (f'{CONFIG_METADATA} holds a cargo mass or weight that is not a number; '
                      'pass --cargo-weight N')
    if not (math.isfinite(weight) and weight > 0.0):
        return None, f'{source} gives W_c = {weight} N, not a weight > 0; pass --cargo-weight N'
    return weight, source


def _speed(v):
    return math.sqrt(sum(c * c for c in v))


def summarize(run, weight_override=None):
    """
    Return the run summary (doc/recording.md, "analyze"); ``None`` for what did not happen.

    :param run: a :class:`Run`.
    :param weight_override: W_c in N from the command line, or ``None``.
    :returns: a JSON-ready dict.
    """
    times = {}
    sources = {}
    for kind in ('release', 'reefing_cut', 'full_open', 'equilibrium', 'ground'):
        times[kind], sources[kind] = _event_time(run, kind)
    t_rel, t_eq, t_land = times['release'], times['equilibrium'], times['ground']
    out = {
        'log': {'start_s': run.start, 'end_s': run.end, 'topics': run.topics},
        'release_time_s': t_rel,
        'cut_time_s': times['reefing_cut'],
        'full_open_time_s': times['full_open'],
        'equilibrium_time_s': t_eq,
        'landing_time_s': t_land,
        'time_sources': {k: v for k, v in sources.items() if v is not None},
    }
    alt_rel = None
    if t_rel is not None:
        alt_rel = next((_number(f.get('altitude_m')) for f in run.events
                        if f['event'] == 'release' and _number(f.get('altitude_m')) is not None),
                       None)
        if alt_rel is None:
            alt_rel = _interp(run.cargo, t_rel)[2]
    out['release_altitude_m'] = alt_rel
    if t_rel is not None and t_eq is not None:
        alt_eq = _interp(run.cargo, t_eq)[2]
        out['equilibrium_altitude_m'] = alt_eq
        out['altitude_loss_to_equilibrium_m'] = alt_rel - alt_eq
        out['time_to_equilibrium_s'] = t_eq - t_rel
    else:
        out['equilibrium_altitude_m'] = None
        out['altitude_loss_to_equilibrium_m'] = None
        out['time_to_equilibrium_s'] = None

    # A peak needs a release: before it the line is stowed and carries nothing. Without an
    # events or phase topic the log cannot tell, and every sample counts.
    knows_release = bool(run.events or run.phases)
    released = t_rel is not None or not knows_release
    after = [(t, f) for t, f in run.tension
             if released and (t_rel is None or t >= t_rel) and math.isfinite(f) and f > 0.0]
    reported = _node_reported(run)
    if after:
        t_peak, sample_peak = max(after, key=lambda item: item[1])
    else:
        t_peak = sample_peak = None
    peak, peak_source = sample_peak, 'line/tension samples'
    node_peak = reported.get('peak_tension_n')
    t_sample = t_peak
    if released and node_peak is not None and node_peak > 0.0 \
            and (peak is None or node_peak > peak):
        peak, peak_source = node_peak, 'events (every physics step)'
        if reported.get('peak_tension_time_s') is not None:
            t_peak = reported['peak_tension_time_s']  # the step of the peak, not a sample's
    out['peak_tension_n'] = peak
    out['peak_tension_source'] = peak_source if peak is not None else None
    out['peak_tension_sample_n'] = sample_peak
    out['peak_tension_time_s'] = t_peak
    out['peak_tension_sample_time_s'] = t_sample
    out['peak_tension_missing'] = None if peak is not None else (
        'the run never released' if not released else 'no line tension after release in the log')
    weight, weight_source = cargo_weight(run.metadata, weight_override)
    out['cargo_weight_n'] = weight
    out['cargo_weight_source'] = weight_source
    out['opening_shock_factor'] = None if weight is None or peak is None else peak / weight

    out['landing_speed_m_s'] = None
    velocity = [None, None, None]
    if t_land is not None:
        # The landed state holds still: extrapolate the last two samples before contact.
        before = sorted(t for t in run.cargo_velocity if t < t_land)
        if len(before) >= 2:
            t0, t1 = before[-2], before[-1]
            w = (t_land - t1) / (t1 - t0)
            s0, s1 = _speed(run.cargo_velocity[t0]), _speed(run.cargo_velocity[t1])
            out['landing_speed_m_s'] = s1 + (s1 - s0) * w
            velocity = [b + (b - a) * w
                        for a, b in zip(run.cargo_velocity[t0], run.cargo_velocity[t1])]
        elif before:
            out['landing_speed_m_s'] = _speed(run.cargo_velocity[before[-1]])
            velocity = list(run.cargo_velocity[before[-1]])
    out['landing_vx_m_s'], out['landing_vy_m_s'], out['landing_vz_m_s'] = velocity
    out.update(_ground_track(run, t_rel, t_land))

    thetas = sorted((t, th) for t, th in run.theta.items() if math.isfinite(th))
    released = [(t, th) for t, th in thetas if t_rel is None or t >= t_rel]
    until_eq = [th for t, th in released if t_eq is None or t <= t_eq]
    out['theta_max_deg'] = math.degrees(max(until_eq)) if until_eq else None
    swing = None
    vertical = next((i for i, (_, th) in enumerate(released) if th >= 0.5 * math.pi), None)
    if vertical is not None:
        tail = [abs(th - 0.5 * math.pi) for t, th in released[vertical:]
                if t_land is None or t <= t_land]
        swing = math.degrees(max(tail)) if tail else None
    out['max_swing_deg'] = swing
    out['node_reported'] = reported
    out['stage_cut_times_s'], out['stage_peak_tension_n'] = _stage_figures(run)
    if out['miss_distance_m'] is None and reported.get('miss_distance_m') is not None:
        # The node knew its target even if this log does not say where it is.
        out['miss_distance_m'] = reported['miss_distance_m']
        out['miss_distance_source'] = 'events'
    out['unreadable_events'] = run.unreadable_events
    return add_stick(out, [out], run.heading)  # a stick of one (summarize_log: of K)


def _config_number(config, key):
    """Return the configuration record's ``key`` as a finite float, or ``None``."""
    try:
        return _number(float(config[key]))
    except (KeyError, TypeError, ValueError):
        return None


def target_point(run):
    """
    Return ``((x, y), source)`` of the target in ``map``, or ``(None, reason)``.

    From the configuration record's ``target_x`` and ``target_y``, else from the last message
    of the ``target`` topic; a log with neither has no target (never a guessed origin).
    """
    config = run.metadata.get(CONFIG_METADATA) or {}
    x, y = _config_number(config, 'target_x'), _config_number(config, 'target_y')
    if x is not None and y is not None:
        return (x, y), f'{CONFIG_METADATA} target_x, target_y'
    finite = [(t, p) for t, p in run.targets if all(math.isfinite(c) for c in p)]
    if finite:
        return max(finite, key=lambda item: item[0])[1], run.topics['target']
    return None, 'the log has no target'


def track_heading(metadata):
    """Return the aircraft's track heading (ENU yaw, rad) from the configuration, else 0."""
    heading = _config_number(metadata.get(CONFIG_METADATA) or {}, 'heading')
    return 0.0 if heading is None else heading


def constant_wind(metadata):
    """
    Return the recorded wind ``(east, north)`` in m/s if it is the same everywhere, else ``None``.

    The wind is constant when the configuration record has ``wind_east`` and ``wind_north``
    and no profile file, shear or turbulence on top of them.
    """
    config = metadata.get(CONFIG_METADATA) or {}
    east, north = _config_number(config, 'wind_east'), _config_number(config, 'wind_north')
    if east is None or north is None:
        return None
    if config.get('wind_profile_file', '').strip() \
            or (_config_number(config, 'wind_shear_exponent') or 0.0) != 0.0 \
            or config.get('turbulence', 'none').strip() not in ('', 'none'):
        return None
    return east, north


def _ground_track(run, t_rel, t_land):
    """Return the landing point, time of fall, release point, target and miss distance."""
    out = {'landing_x_m': None, 'landing_y_m': None, 'landing_point_source': None}
    ground = next((f for f in reversed(run.events) if f['event'] == 'ground'
                   and _number(f.get('landing_x_m')) is not None
                   and _number(f.get('landing_y_m')) is not None), None)
    times = run.times()
    if ground is not None:
        out['landing_x_m'], out['landing_y_m'] = ground['landing_x_m'], ground['landing_y_m']
        out['landing_point_source'] = 'events'
    elif t_land is not None:
        after = next((t for t in times if t >= t_land), None)
        if after is not None and run.cargo[after][2] <= ON_GROUND_M:
            # The landed state holds the contact state: the first pose from contact on is it.
            out['landing_x_m'], out['landing_y_m'] = run.cargo[after][:2]
            out['landing_point_source'] = 'cargo/pose at ground contact'
        else:
            out['landing_x_m'], out['landing_y_m'] = _interp(run.cargo, t_land)[:2]
            out['landing_point_source'] = 'cargo/pose interpolated at the landing time'
    elif not (run.events or run.phases) and run.cargo[times[-1]][2] <= ON_GROUND_M:
        # Without events or phases only the pose can tell that the cargo is down.
        out['landing_x_m'], out['landing_y_m'] = run.cargo[times[-1]][:2]
        out['landing_point_source'] = 'last cargo/pose (on the ground)'
    out['time_of_fall_s'] = None if t_rel is None or t_land is None else t_land - t_rel
    release = _interp(run.cargo, t_rel)[:2] if t_rel is not None else (None, None)
    out['release_x_m'], out['release_y_m'] = release
    target, target_source = target_point(run)
    out['target_x_m'], out['target_y_m'] = target if target is not None else (None, None)
    out['target_source'] = target_source
    out['miss_distance_m'] = None
    out['miss_distance_source'] = None
    if target is not None and out['landing_x_m'] is not None:
        out['miss_distance_m'] = math.hypot(out['landing_x_m'] - target[0],
                                            out['landing_y_m'] - target[1])
        out['miss_distance_source'] = 'landing point and target'
    wind = constant_wind(run.metadata)
    out['wind_east_m_s'], out['wind_north_m_s'] = wind if wind is not None else (None, None)
    return out


def bundle_namespaces(topics, namespace=None):
    """
    Return ``[(k, namespace of bundle k)]`` of a stick's log, by k; ``[]`` for one bundle.

    :param topics: the log's topics (names).
    :param namespace: the node's namespace (``--namespace``), ``None`` for any; a namespace
        that is itself a bundle's (``/sim/bundle_2``) picks that bundle alone: ``[]``.
    :raises AnalysisError: if bundles of several nodes are in the log and none was chosen.
    """
    prefix = None if namespace is None else '/' + namespace.strip('/')
    found = {}
    for name in topics:
        match = BUNDLE_POSE.match(name)
        if match and (prefix is None or match.group(1) == prefix.rstrip('/')):
            found.setdefault(match.group(1), []).append(int(match.group(2)))
    if len(found) > 1:
        raise AnalysisError(f'the log has the bundles of {len(found)} simulators '
                            f'({", ".join(sorted(p or "/" for p in found))}); choose one with '
                            '--namespace')
    if not found:
        return []
    (node, ks), = found.items()
    return [(k, f'{node}/bundle_{k}') for k in sorted(ks)]


def footprint(points, track):
    """
    Return a stick's ``(length, width, centre_x, centre_y)`` from its landing points, m.

    The extent of the points along the track's unit vector ``track`` (east, north) and across
    it, and the centre of that rectangle: the physics core's ``stick.footprint``, here in plain
    Python (analyze has no physics core). Any missing point gives ``None`` for all four.
    """
    if not points or any(p is None or None in p for p in points):
        return None, None, None, None
    ux, uy = track
    x0, y0 = points[0]
    along = [(x - x0) * ux + (y - y0) * uy for x, y in points]
    across = [(y - y0) * ux - (x - x0) * uy for x, y in points]
    lo, hi, right, left = min(along), max(along), min(across), max(across)
    mid_along, mid_across = 0.5 * (lo + hi), 0.5 * (left + right)
    return (hi - lo, left - right, x0 + (mid_along * ux - mid_across * uy),
            y0 + (mid_along * uy + mid_across * ux))


def stick_track(summaries, heading):
    """
    Return the unit vector (east, north) of a stick's track: first exit to last, else heading.

    The exits are the release points of the bundles' summaries (the aircraft's ground track
    between them); with one bundle, or exits at one point, the configuration's heading.
    """
    first, last = summaries[0], summaries[-1]
    points = [(s['release_x_m'], s['release_y_m']) for s in (first, last)]
    if None not in points[0] + points[1]:
        dx, dy = points[1][0] - points[0][0], points[1][1] - points[0][1]
        length = math.hypot(dx, dy)
        if length > 1e-6:
            return dx / length, dy / length
    return math.cos(heading), math.sin(heading)


def add_stick(summary, summaries, heading):
    """
    Add the stick to ``summary``: ``bundles`` (one object per bundle) and its footprint.

    :param summaries: each bundle's :func:`summarize` (one: the run itself).
    :param heading: the track heading of the configuration (ENU yaw, rad).
    """
    summary['bundles'] = [
        {'bundle': k, 'landing_x_m': s['landing_x_m'], 'landing_y_m': s['landing_y_m'],
         'time_of_fall_s': s['time_of_fall_s'], 'miss_distance_m': s['miss_distance_m'],
         'release_time_s': s['release_time_s'], 'peak_tension_n': s['peak_tension_n']}
        for k, s in enumerate(summaries, start=1)]
    points = [None if s['landing_x_m'] is None else (s['landing_x_m'], s['landing_y_m'])
              for s in summaries]
    track = stick_track(summaries, heading)
    (summary['stick_length_m'], summary['stick_width_m'], summary['stick_centre_x_m'],
     summary['stick_centre_y_m']) = footprint(points, track)
    summary['stick_track'] = list(track)
    return summary


def summarize_log(path, namespace=None, weight_override=None):
    """
    Return ``(run, summary)`` of a log: one bundle's run, or a stick's (K > 1 bundles).

    A stick's summary is its first bundle's (its release is the green light), with every
    bundle in ``bundles`` and the stick's footprint; ``run`` is the first bundle's.
    """
    with RunLog(path) as log:
        topics = list(log.topics)
    bundles = bundle_namespaces(topics, namespace)
    if not bundles:
        run = read_run(path, namespace)
        return run, summarize(run, weight_override)
    runs = read_runs(path, [ns for _, ns in bundles])
    summaries = [summarize(r, weight_override) for r in runs]
    summary = dict(summaries[0])
    return runs[0], add_stick(summary, summaries, runs[0].heading)


def _fmt(value, spec, unit=''):
    if value is None or not math.isfinite(value):
        return 'n/a'
    return f'{value:{spec}}{unit}'


def _point(x, y):
    if x is None or y is None:
        return 'n/a'
    return f'x = {_fmt(x, ".2f", " m")} east, y = {_fmt(y, ".2f", " m")} north'


def format_summary(path, summary):
    """Return the human-readable summary text (several lines)."""
    s = summary
    src = s['time_sources']

    def when(key, kind):
        text = _fmt(s[key], '.3f', ' s')
        return text + (' (from phase topic)' if src.get(kind) == 'phase' else '')

    lines = [
        f'run log: {path}',
        f'  sim time in log:          {_fmt(s["log"]["start_s"], ".3f")} .. '
        f'{_fmt(s["log"]["end_s"], ".3f", " s")}',
        f'  release:                  t = {when("release_time_s", "release")}'
        f'  at altitude {_fmt(s["release_altitude_m"], ".2f", " m")}',
        f'  reefing cut:              t = {when("cut_time_s", "reefing_cut")}',
        f'  full open:                t = {when("full_open_time_s", "full_open")}',
        f'  equilibrium:              t = {when("equilibrium_time_s", "equilibrium")}',
        f'  time to equilibrium:      {_fmt(s["time_to_equilibrium_s"], ".3f", " s")} '
        'after release',
        f'  altitude loss to equil.:  {_fmt(s["altitude_loss_to_equilibrium_m"], ".2f", " m")}',
    ]
    peak_line = f'  peak tension:             {_fmt(s["peak_tension_n"], ".0f", " N")}'
    if s['peak_tension_n'] is None:
        peak_line += f' ({s["peak_tension_missing"]})'
    else:
        peak_line += f' at t = {_fmt(s["peak_tension_time_s"], ".3f", " s")}'
        if s['peak_tension_source'].startswith('events'):
            sample = s['peak_tension_sample_n']
            peak_line += (" (value from the node's events; " + (
                'no line/tension sample after release in the log)' if sample is None else
                f'largest published sample {_fmt(sample, ".0f", " N")})'))
    lines.append(peak_line)
    if s['stage_peak_tension_n'] is not None:
        lines.append('  peak tension per stage:   ' + ', '.join(
            f'{j} {_fmt(v, ".0f", " N")}' for j, v in enumerate(s['stage_peak_tension_n'], 1))
            + ' (the last: full open)')
        lines.append('  stage disreefs:           ' + ', '.join(
            f'{j} t = {_fmt(v, ".3f", " s")}' for j, v in enumerate(s['stage_cut_times_s'], 1)))
    if s['peak_tension_n'] is None:
        lines.append(f'  opening-shock factor:     n/a ({s["peak_tension_missing"]})')
    elif s['opening_shock_factor'] is None:
        lines.append(f'  opening-shock factor:     unknown: cargo weight W_c unknown '
                     f'({s["cargo_weight_source"]})')
    else:
        lines.append(f'  opening-shock factor:     {s["opening_shock_factor"]:.3f} '
                     f'(peak tension / W_c, W_c = {s["cargo_weight_n"]:.1f} N from '
                     f'{s["cargo_weight_source"]})')
    lines += [
        f'  landing:                  t = {when("landing_time_s", "ground")}, speed '
        f'{_fmt(s["landing_speed_m_s"], ".3f", " m/s")}',
        f'  time of fall:             {_fmt(s["time_of_fall_s"], ".3f", " s")} '
        '(release to ground contact)',
        '  landing point:            ' + _point(s['landing_x_m'], s['landing_y_m'])
        + ('' if s['landing_x_m'] is None else f' ({s["landing_point_source"]})'),
        '  target:                   ' + (
            _point(s['target_x_m'], s['target_y_m']) + f' ({s["target_source"]})'
            if s['target_x_m'] is not None else f'n/a ({s["target_source"]})'),
        f'  miss distance:            {_fmt(s["miss_distance_m"], ".2f", " m")}' + (
            ' (from the events)' if s['miss_distance_source'] == 'events' else
            '' if s['miss_distance_m'] is not None else
            ' (no landing point)' if s['target_x_m'] is not None else
            f' ({s["target_source"]})'),
        f'  theta max (to equil.):    {_fmt(s["theta_max_deg"], ".2f", " deg")}',
        f'  max swing from vertical:  {_fmt(s["max_swing_deg"], ".2f", " deg")}',
    ]
    if len(s.get('bundles', ())) > 1:
        lines.append(f'  stick:                    {len(s["bundles"])} bundles, length '
                     f'{_fmt(s["stick_length_m"], ".2f", " m")} along the track, width '
                     f'{_fmt(s["stick_width_m"], ".2f", " m")}, centre '
                     + _point(s['stick_centre_x_m'], s['stick_centre_y_m']))
        for b in s['bundles']:
            lines.append(f'  bundle {b["bundle"]:<3d}               exit t = '
                         f'{_fmt(b["release_time_s"], ".3f", " s")}, landing '
                         + _point(b['landing_x_m'], b['landing_y_m'])
                         + f', fall {_fmt(b["time_of_fall_s"], ".3f", " s")}, miss '
                         + _fmt(b['miss_distance_m'], '.2f', ' m'))
    if s['unreadable_events']:
        lines.append(f'  events:                   {s["unreadable_events"]} message(s) on '
                     f'{s["log"]["topics"]["events"]} are not a JSON event (ignored)')
    return '\n'.join(lines) + '\n'


def to_json(summary):
    """
    Return the summary as JSON text: strict JSON, NaN and infinities as ``null``.

    The log's values can be NaN (a diverged run records NaN poses); ``json.dumps`` would print
    ``NaN``, which JSON readers refuse.
    """
    def strict(value):
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {key: strict(item) for key, item in value.items()}
        if isinstance(value, (list, tuple)):
            return [strict(item) for item in value]
        return value
    return json.dumps(strict(summary), indent=2, allow_nan=False)


def write_csv(run, path):
    """
    Write the time series as CSV, one row per published cargo pose (see :data:`CSV_COLUMNS`).

    Values of other topics are taken at the same log time (empty when none was published).

    :returns: the number of rows written.
    """
    tension = dict(run.tension)
    phases = sorted(run.phases)
    rows = 0
    with open(path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(CSV_COLUMNS)
        k = -1
        for t in run.times():
            while k + 1 < len(phases) and phases[k + 1][0] <= t:
                k += 1
            cargo = run.cargo[t]
            para = run.parachute.get(t)
            vc = run.cargo_velocity.get(t)
            vp = run.parachute_velocity.get(t)
            theta = run.theta.get(t)
            row = [repr(t), phases[k][1] if k >= 0 else '', repr(cargo[0]), repr(cargo[2])]
            row += [repr(para[0]), repr(para[2])] if para else ['', '']
            row += [repr(vc[0]), repr(vc[2]), repr(_speed(vc))] if vc else ['', '', '']
            row += [repr(vp[0]), repr(vp[2]), repr(_speed(vp))] if vp else ['', '', '']
            row.append(repr(math.degrees(theta)) if theta is not None else '')
            row.append(repr(tension[t]) if t in tension else '')
            row += [repr(cargo[1]), repr(para[1]) if para else '']
            row += [repr(vc[1]) if vc else '', repr(vp[1]) if vp else '']
            writer.writerow(row)
            rows += 1
    return rows


def build_parser():
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='analyze',
        description='Summarise a recorded sim_node run (from the log alone): release and cut '
                    'times, altitude loss and time to equilibrium, peak tension and the '
                    'opening-shock factor, landing speed, line angle, landing point, time of '
                    'fall and miss distance to the target; optionally write PNG plots and a '
                    'CSV of the time series.')
    parser.add_argument('log', help='a bag directory (with metadata.yaml) or an .mcap file')
    parser.add_argument('--plots', metavar='DIR',
                        help='write trajectory.png, time_series.png and ground_track.png '
                             'into DIR')
    parser.add_argument('--csv', metavar='PATH', help='write the time series as CSV to PATH')
    parser.add_argument('--json', action='store_true',
                        help='print the summary as JSON instead of text')
    parser.add_argument('--cargo-weight', metavar='N', type=float,
                        help='cargo weight W_c in newtons (default: from the run '
                             'configuration recorded in the log)')
    parser.add_argument('--namespace', metavar='NS',
                        help="the node's namespace, when the log holds several simulators")
    return parser


def main(argv=None):
    """
    Run ``analyze``.

    :param argv: arguments without the program name (default ``sys.argv[1:]``).
    :returns: the exit status.
    """
    args = build_parser().parse_args(argv)
    if args.cargo_weight is not None and not (args.cargo_weight > 0.0
                                              and math.isfinite(args.cargo_weight)):
        print(f'analyze: error: --cargo-weight {args.cargo_weight} must be a finite weight > 0 N',
              file=sys.stderr)
        return 2
    try:
        run, summary = summarize_log(args.log, args.namespace, args.cargo_weight)
        if args.csv:
            write_csv(run, args.csv)
        if args.plots:
            from para2body_ros.analysis import plots
            directory = Path(args.plots)
            directory.mkdir(parents=True, exist_ok=True)
            try:
                summary['plots'] = [str(p) for p in plots.plot_run(run, summary, directory)]
            except (ArithmeticError, ValueError, RuntimeError) as err:
                # matplotlib on values beyond what an axis can span (a diverged run)
                raise AnalysisError(f'{args.log}: cannot draw the plots: '
                                    f'{str(err).strip() or type(err).__name__}') from None
    except RecordingError as err:
        text = str(err)
        print(f'analyze: error: {text if args.log in text else f"{args.log}: {text}"}',
              file=sys.stderr)
        return 1
    except OSError as err:
        print(f'analyze: error: {err.filename}: {err.strerror or err}', file=sys.stderr)
        return 1
    try:
        if args.json:
            print(to_json(summary))
        else:
            sys.stdout.write(format_summary(args.log, summary))
            if args.csv:
                print(f'  csv:                      {args.csv}')
            for path in summary.get('plots', ()):
                print(f'  plot:                     {path}')
        sys.stdout.flush()
    except BrokenPipeError:
        # A reader that stopped early (`analyze log | head -3`): no traceback at exit.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
