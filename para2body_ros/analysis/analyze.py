"""
``analyze``: the summary of a recorded run, its time series as CSV, and PNG plots.

It uses only the log (no ROS, no physics core): the messages are decoded with the schema texts
stored in the file (:class:`~para2body_ros.recording.reader.MessageDecoder`). The topics are those
of ``sim_node``, found by name suffix so a namespace (``/drop1/cargo/pose``) works:
``cargo/pose`` and ``parachute/pose`` (position; the orientation is "along the line", so the
line angle theta = 2 atan2(q_y, q_w) + 90 deg), ``cargo/twist`` and ``parachute/twist``
(speeds), ``line/tension``, ``phase`` and ``events`` (JSON). Times are log times (= sim time),
in s.

Where the numbers come from:

* release, reefing cut, full open, equilibrium and landing times: the ``events`` topic, which
  carries the located times; without it, the first ``phase`` message of the phase (exact to
  one physics step);
* altitude loss to equilibrium: the cargo altitude at release (from the release event, else
  interpolated) minus the cargo altitude interpolated at the equilibrium time;
* peak tension: the largest published ``line/tension`` sample after release, with its time
  (resolution: one publish period, 1/50 s for the node's default); when the node's events
  report a larger ``peak_tension_n`` (tracked every physics step), that value is the peak, at
  the events' ``peak_tension_time_s`` (the sim time of that step; a log without it keeps the
  sample's time);
* opening-shock factor: peak tension / W_c, W_c (cargo weight) from the run-configuration
  metadata record (``para2body_ros/config``: ``cargo_weight_n``, or ``cargo_mass`` times
  ``gravity``) or ``--cargo-weight``; unknown otherwise, and the output says so;
* landing speed: cargo speed extrapolated to the landing time from the last two samples
  before it (the landed state holds still, with zero velocity);
* theta_max: the largest line angle from the horizontal between release and equilibrium (the
  report's measure); max swing: the largest deviation of the line from the vertical after it
  first reaches the vertical.

Exit status: 0 when the summary was printed, 1 when the log cannot be read or holds no
``cargo/pose``, 2 for bad command-line arguments.
"""

import argparse
import bisect
import csv
import json
import math
from pathlib import Path
import sys

from para2body_ros.recording import CONFIG_METADATA_NAME
from para2body_ros.recording.errors import RecordingError
from para2body_ros.recording.reader import MessageDecoder, RunLog

CONFIG_METADATA = CONFIG_METADATA_NAME
"""Name of the MCAP metadata record holding the run configuration."""

STANDARD_GRAVITY = 9.80665
"""g_n, in m/s^2, used with ``cargo_mass`` when the configuration has no ``gravity``."""

STREAMS = ('cargo/pose', 'parachute/pose', 'cargo/twist', 'parachute/twist', 'line/tension',
           'phase', 'events')
"""The topic suffixes analyze reads."""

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
    'parachute_speed_m_s', 'theta_deg', 'tension_n')
"""Columns of ``--csv``, one row per published cargo pose."""

_NS = 1e9


class AnalysisError(RecordingError):
    """The log holds no data analyze can use (the message says what is missing)."""


class Run:
    """
    The time series of one run, read from a log.

    Attributes (lists, times in s): ``cargo`` and ``parachute`` map log time to
    ``(x, altitude)``; ``theta`` (rad, from the cargo pose orientation); ``cargo_velocity`` and
    ``parachute_velocity`` map log time to ``(vx, vz)``; ``tension`` is a list of
    ``(t, N)``; ``phases`` a list of ``(t, phase)``; ``events`` a list of dicts (with ``t``);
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
        self.events = []
        self.metadata = {}
        self.topics = {}
        self.start = None
        self.end = None

    def times(self):
        """Return the sorted log times of the cargo poses, in s."""
        return sorted(self.cargo)


def _pick_topics(topics, namespace):
    found = {}
    prefix = None if namespace is None else '/' + namespace.strip('/')
    for suffix in STREAMS:
        matches = []
        for name in topics:
            if prefix is not None:
                if name == f'{prefix}/{suffix}'.replace('//', '/'):
                    matches.append(name)
            elif name == '/' + suffix or name.endswith('/' + suffix):
                matches.append(name)
        if len(matches) > 1:
            raise AnalysisError(
                f'the log has {len(matches)} {suffix} topics ({", ".join(sorted(matches))}); '
                'choose one with --namespace')
        if matches:
            found[suffix] = matches[0]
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
    run = Run()
    with RunLog(path) as log:
        run.topics = _pick_topics(log.topics, namespace)
        run.metadata = log.metadata()
        decoder = MessageDecoder(log)
        stream_of = {topic: suffix for suffix, topic in run.topics.items()}
        for message in log.messages(topics=list(stream_of)):
            t = message.log_time_ns / _NS
            stream = stream_of[message.topic]
            msg = decoder.decode(message)
            if stream in ('cargo/pose', 'parachute/pose'):
                p = msg.pose.position
                target = run.cargo if stream == 'cargo/pose' else run.parachute
                target[t] = (p.x, p.z)
                if stream == 'cargo/pose':
                    q = msg.pose.orientation
                    run.theta[t] = 2.0 * math.atan2(q.y, q.w) + 0.5 * math.pi
            elif stream in ('cargo/twist', 'parachute/twist'):
                v = msg.twist.linear
                target = run.cargo_velocity if stream == 'cargo/twist' else \
                    run.parachute_velocity
                target[t] = (v.x, v.z)
            elif stream == 'line/tension':
                run.tension.append((t, msg.data))
            elif stream == 'phase':
                run.phases.append((t, msg.data))
            else:
                try:
                    fields = json.loads(msg.data)
                except ValueError:
                    continue
                if isinstance(fields, dict) and isinstance(fields.get('event'), str):
                    fields.setdefault('t', t)
                    run.events.append(fields)
        run.start = None if log.start_ns is None else log.start_ns / _NS
        run.end = None if log.end_ns is None else log.end_ns / _NS
    if not run.cargo:
        raise AnalysisError(f'{run.topics["cargo/pose"]} holds no message')
    return run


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
        if fields['event'] == kind and isinstance(fields.get('t'), (int, float)):
            return float(fields['t']), 'events'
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
            reported = {k: v for k, v in fields.items()
                        if k in ('release_time_s', 'cut_time_s', 'altitude_loss_to_equilibrium_m',
                                 'time_to_equilibrium_s', 'peak_tension_n',
                                 'peak_tension_time_s', 'landing_speed_m_s')}
    return reported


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
            return float(config['cargo_weight_n']), f'{CONFIG_METADATA} cargo_weight_n'
        if 'cargo_mass' in config:
            if 'gravity' in config:
                return (float(config['cargo_mass']) * float(config['gravity']),
                        f'{CONFIG_METADATA} cargo_mass * gravity')
            return (float(config['cargo_mass']) * STANDARD_GRAVITY,
                    f'{CONFIG_METADATA} cargo_mass * standard gravity')
    except ValueError:
        return None, f'{CONFIG_METADATA} holds a cargo mass that is not a number'
    return None, f'{CONFIG_METADATA} has no cargo_mass; pass --cargo-weight N'


def _speed(v):
    return math.hypot(v[0], v[1])


def summarize(run, weight_override=None):
    """
    Return the run summary (see the module docstring); ``None`` for what did not happen.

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
        alt_rel = next((float(f['altitude_m']) for f in run.events
                        if f['event'] == 'release' and isinstance(f.get('altitude_m'),
                                                                  (int, float))), None)
        if alt_rel is None:
            alt_rel = _interp(run.cargo, t_rel)[1]
    out['release_altitude_m'] = alt_rel
    if t_rel is not None and t_eq is not None:
        alt_eq = _interp(run.cargo, t_eq)[1]
        out['equilibrium_altitude_m'] = alt_eq
        out['altitude_loss_to_equilibrium_m'] = alt_rel - alt_eq
        out['time_to_equilibrium_s'] = t_eq - t_rel
    else:
        out['equilibrium_altitude_m'] = None
        out['altitude_loss_to_equilibrium_m'] = None
        out['time_to_equilibrium_s'] = None

    after = [(t, f) for t, f in run.tension if t_rel is None or t >= t_rel]
    reported = _node_reported(run)
    if after:
        t_peak, sample_peak = max(after, key=lambda item: item[1])
    else:
        t_peak = sample_peak = None
    peak, peak_source = sample_peak, 'line/tension samples'
    node_peak = reported.get('peak_tension_n')
    t_sample = t_peak
    if isinstance(node_peak, (int, float)) and (peak is None or node_peak > peak):
        peak, peak_source = float(node_peak), 'events (every physics step)'
        node_time = reported.get('peak_tension_time_s')
        if isinstance(node_time, (int, float)):
            t_peak = float(node_time)  # the step of the peak, not a 50 Hz sample's time
    out['peak_tension_n'] = peak
    out['peak_tension_source'] = peak_source if peak is not None else None
    out['peak_tension_sample_n'] = sample_peak
    out['peak_tension_time_s'] = t_peak
    out['peak_tension_sample_time_s'] = t_sample
    weight, weight_source = cargo_weight(run.metadata, weight_override)
    out['cargo_weight_n'] = weight
    out['cargo_weight_source'] = weight_source
    out['opening_shock_factor'] = None if weight is None or peak is None or weight <= 0.0 \
        else peak / weight

    out['landing_speed_m_s'] = None
    if t_land is not None:
        # The landed state holds still: extrapolate the last two samples before contact.
        before = sorted(t for t in run.cargo_velocity if t < t_land)
        if len(before) >= 2:
            t0, t1 = before[-2], before[-1]
            s0, s1 = _speed(run.cargo_velocity[t0]), _speed(run.cargo_velocity[t1])
            out['landing_speed_m_s'] = s1 + (s1 - s0) * (t_land - t1) / (t1 - t0)
        elif before:
            out['landing_speed_m_s'] = _speed(run.cargo_velocity[before[-1]])

    thetas = sorted(run.theta.items())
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
    return out


def _fmt(value, spec, unit=''):
    if value is None:
        return 'n/a'
    return f'{value:{spec}}{unit}'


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
    if s['peak_tension_n'] is not None:
        peak_line += f' at t = {_fmt(s["peak_tension_time_s"], ".3f", " s")}'
        if s['peak_tension_source'].startswith('events'):
            peak_line += (f" (value from the node's events; largest published sample "
                          f'{_fmt(s["peak_tension_sample_n"], ".0f", " N")})')
    lines.append(peak_line)
    if s['opening_shock_factor'] is None:
        lines.append(f'  opening-shock factor:     unknown: cargo weight W_c unknown '
                     f'({s["cargo_weight_source"]})')
    else:
        lines.append(f'  opening-shock factor:     {s["opening_shock_factor"]:.3f} '
                     f'(peak tension / W_c, W_c = {s["cargo_weight_n"]:.1f} N from '
                     f'{s["cargo_weight_source"]})')
    lines += [
        f'  landing:                  t = {when("landing_time_s", "ground")}, speed '
        f'{_fmt(s["landing_speed_m_s"], ".3f", " m/s")}',
        f'  theta max (to equil.):    {_fmt(s["theta_max_deg"], ".2f", " deg")}',
        f'  max swing from vertical:  {_fmt(s["max_swing_deg"], ".2f", " deg")}',
    ]
    return '\n'.join(lines) + '\n'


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
            row = [repr(t), phases[k][1] if k >= 0 else '', repr(cargo[0]), repr(cargo[1])]
            row += [repr(para[0]), repr(para[1])] if para else ['', '']
            row += [repr(vc[0]), repr(vc[1]), repr(_speed(vc))] if vc else ['', '', '']
            row += [repr(vp[0]), repr(vp[1]), repr(_speed(vp))] if vp else ['', '', '']
            row.append(repr(math.degrees(theta)) if theta is not None else '')
            row.append(repr(tension[t]) if t in tension else '')
            writer.writerow(row)
            rows += 1
    return rows


def build_parser():
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='analyze',
        description='Summarise a recorded sim_node run (from the log alone): release and cut '
                    'times, altitude loss and time to equilibrium, peak tension and the '
                    'opening-shock factor, landing speed, line angle; optionally write PNG '
                    'plots and a CSV of the time series.')
    parser.add_argument('log', help='a bag directory (with metadata.yaml) or an .mcap file')
    parser.add_argument('--plots', metavar='DIR',
                        help='write trajectory.png and time_series.png into DIR')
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
        run = read_run(args.log, args.namespace)
        summary = summarize(run, args.cargo_weight)
        if args.csv:
            write_csv(run, args.csv)
        if args.plots:
            from para2body_ros.analysis import plots
            directory = Path(args.plots)
            directory.mkdir(parents=True, exist_ok=True)
            summary['plots'] = [str(p) for p in plots.plot_run(run, summary, directory)]
    except RecordingError as err:
        print(f'analyze: error: {err}', file=sys.stderr)
        return 1
    except OSError as err:
        print(f'analyze: error: {err.filename}: {err.strerror or err}', file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        sys.stdout.write(format_summary(args.log, summary))
        if args.csv:
            print(f'  csv:                      {args.csv}')
        for path in summary.get('plots', ()):
            print(f'  plot:                     {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
