"""
PNG plots of a recorded run (matplotlib with the Agg backend, imported inside the functions).

* :func:`plot_trajectory`: both bodies in the vertical plane of the aircraft's track, the
  distance along the track heading against altitude, with the suspension line drawn at
  regular time intervals;
* :func:`plot_time_series`: speeds, line angle theta and line tension against sim time, with
  release, reefing cut and equilibrium marked;
* :func:`plot_ground_track`: both bodies seen from above (map x east, y north), with the
  release point, the landing point, the target and the constant wind's drift.
"""

import math

LINE_INTERVAL_S = 1.0
"""Sim time between two drawings of the line in :func:`plot_trajectory`, in s."""

_MARKS = (('release_time_s', 'release', 'tab:green'),
          ('cut_time_s', 'reefing cut', 'tab:purple'),
          ('equilibrium_time_s', 'equilibrium', 'tab:red'),
          ('landing_time_s', 'landing', 'black'))


def _marks(summary, keys):
    """Return ``[(t, label, color)]`` of the events in ``keys``, those at one time merged."""
    marks = []
    for key, label, color in _MARKS:
        t = summary.get(key)
        if key not in keys or t is None:
            continue
        for i, (t_other, label_other, color_other) in enumerate(marks):
            if abs(t - t_other) < 1e-6:
                marks[i] = (t_other, f'{label_other} + {label}', color_other)
                break
        else:
            marks.append((t, label, color))
    return marks


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def plot_trajectory(run, summary, *, filename, line_interval=LINE_INTERVAL_S):
    """
    Write the trajectory plot (along-track distance against altitude, line at intervals).

    The along-track distance is the map position projected on the track heading (the
    configuration's ``heading``; map x when the log has none).

    :param run: an :class:`~para2body_ros.analysis.analyze.Run`.
    :param summary: its :func:`~para2body_ros.analysis.analyze.summarize` result.
    :param filename: the PNG file to write.
    :param line_interval: sim time between two drawings of the line, in s.
    :returns: ``filename``.
    """
    plt = _pyplot()
    heading = run.heading
    c, s = math.cos(heading), math.sin(heading)
    cargo = {t: (p[0] * c + p[1] * s, p[2]) for t, p in run.cargo.items()}
    parachute = {t: (p[0] * c + p[1] * s, p[2]) for t, p in run.parachute.items()}
    times = run.times()
    fig, ax = plt.subplots(figsize=(10, 6.5), dpi=100)
    try:
        t_rel = summary['release_time_s']
        start = t_rel if t_rel is not None else (times[0] if times else 0.0)
        carried = [t for t in times if t <= start]
        if len(carried) > 1:
            ax.plot([cargo[t][0] for t in carried], [cargo[t][1] for t in carried],
                    color='0.6', lw=1.2, ls='--', label='carried (in the aircraft)')
        times = [t for t in times if t >= start]
        ptimes = [t for t in times if t in parachute]
        ax.plot([cargo[t][0] for t in times], [cargo[t][1] for t in times],
                color='tab:blue', lw=1.6, label='cargo')
        ax.plot([parachute[t][0] for t in ptimes], [parachute[t][1] for t in ptimes],
                color='tab:orange', lw=1.6, label='parachute')
        next_t = start
        drawn = False
        for t in ptimes:
            if t + 1e-9 < next_t:
                continue
            (x0, z0), (x1, z1) = cargo[t], parachute[t]
            ax.plot([x0, x1], [z0, z1], color='0.35', lw=0.9,
                    label=None if drawn else f'line every {line_interval:g} s')
            drawn = True
            next_t = t + line_interval
        all_times = run.times()
        marks = ('release_time_s', 'cut_time_s', 'equilibrium_time_s', 'landing_time_s')
        for t, label, color in _marks(summary, marks):
            x, z = _at(cargo, all_times, t)
            ax.plot([x], [z], 'o', color=color, ms=6, label=f'{label} (t = {t:.2f} s)')
        ax.set_xlabel(f'distance along the track heading ({math.degrees(heading):.1f} deg ENU '
                      'yaw) [m]')
        ax.set_ylabel('altitude above ground [m]')
        ax.set_title('Trajectory of cargo and parachute (vertical plane of the track)')
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='upper right', fontsize=8)
        fig.tight_layout()
        fig.savefig(filename)
    finally:
        plt.close(fig)
    return filename


def _at(series, times, t):
    import bisect
    i = min(max(bisect.bisect_left(times, t), 0), len(times) - 1)
    return series[times[i]]


def plot_time_series(run, summary, *, filename):
    """
    Write speeds, theta and tension against time, with release, cut and equilibrium marked.

    :param run: an :class:`~para2body_ros.analysis.analyze.Run`.
    :param summary: its :func:`~para2body_ros.analysis.analyze.summarize` result.
    :param filename: the PNG file to write.
    :returns: ``filename``.
    """
    plt = _pyplot()
    fig, (ax_v, ax_th, ax_t) = plt.subplots(3, 1, sharex=True, figsize=(10, 9), dpi=100)
    try:
        for series, label, color in ((run.cargo_velocity, 'cargo', 'tab:blue'),
                                     (run.parachute_velocity, 'parachute', 'tab:orange')):
            ts = sorted(series)
            ax_v.plot(ts, [math.hypot(*series[t]) for t in ts], color=color, lw=1.3,
                      label=label)
        ax_v.set_ylabel('speed [m/s]')
        ts = sorted(run.theta)
        ax_th.plot(ts, [math.degrees(run.theta[t]) for t in ts], color='tab:blue', lw=1.3,
                   label='theta (line angle from horizontal)')
        ax_th.axhline(90.0, color='0.5', lw=0.8, ls=':', label='vertical (90 deg)')
        ax_th.set_ylabel('theta [deg]')
        tension = sorted(run.tension)
        ax_t.plot([t for t, _ in tension], [f / 1000.0 for _, f in tension], color='tab:brown',
                  lw=1.3, label='line tension')
        t_sample, sample = summary.get('peak_tension_sample_time_s'), \
            summary.get('peak_tension_sample_n')
        if t_sample is not None and sample is not None:
            ax_t.plot([t_sample], [sample / 1000.0], 'v', color='black', ms=6,
                      label=f'peak sample {sample / 1000.0:.1f} kN')
        ax_t.set_ylabel('tension [kN]')
        ax_t.set_xlabel('sim time [s]')
        marks = _marks(summary, ('release_time_s', 'cut_time_s', 'equilibrium_time_s'))
        for ax in (ax_v, ax_th, ax_t):
            for t, label, color in marks:
                # Label the event lines once, in the top panel.
                ax.axvline(t, color=color, lw=1.0, ls='--',
                           label=f'{label} (t = {t:.2f} s)' if ax is ax_v else None)
            ax.grid(True, alpha=0.3)
            ax.legend(loc='upper right', fontsize=8)
        ax_v.set_title('Speeds, line angle and line tension')
        fig.tight_layout()
        fig.savefig(filename)
    finally:
        plt.close(fig)
    return filename


def plot_ground_track(run, summary, *, filename):
    """
    Write the ground track: cargo and parachute in the map x-y plane, seen from above.

    Marks the release point, the landing point and the target where the summary has them. A
    constant wind is drawn as the drift it alone gives over the time of fall (W times t), from
    the release point: in still-air terms, where the landing point moved to.

    :param run: an :class:`~para2body_ros.analysis.analyze.Run`.
    :param summary: its :func:`~para2body_ros.analysis.analyze.summarize` result.
    :param filename: the PNG file to write.
    :returns: ``filename``.
    """
    plt = _pyplot()
    times = run.times()
    fig, ax = plt.subplots(figsize=(9, 8), dpi=100)
    try:
        t_rel = summary['release_time_s']
        start = t_rel if t_rel is not None else times[0]
        carried = [t for t in times if t <= start]
        if len(carried) > 1:
            ax.plot([run.cargo[t][0] for t in carried], [run.cargo[t][1] for t in carried],
                    color='0.6', lw=1.2, ls='--', label='carried (in the aircraft)')
        times = [t for t in times if t >= start]
        ptimes = [t for t in times if t in run.parachute]
        ax.plot([run.cargo[t][0] for t in times], [run.cargo[t][1] for t in times],
                color='tab:blue', lw=1.6, label='cargo')
        ax.plot([run.parachute[t][0] for t in ptimes], [run.parachute[t][1] for t in ptimes],
                color='tab:orange', lw=1.2, label='parachute')
        points = [(summary['release_x_m'], summary['release_y_m'], 'o', 'tab:green',
                   'release point'),
                  (summary['landing_x_m'], summary['landing_y_m'], 'o', 'black',
                   'landing point'),
                  (summary['target_x_m'], summary['target_y_m'], 'X', 'tab:red', 'target')]
        for x, y, marker, color, label in points:
            if x is not None and y is not None:
                ax.plot([x], [y], marker, color=color, ms=9,
                        label=f'{label} ({x:.1f}, {y:.1f}) m')
        miss = summary.get('miss_distance_m')
        if miss is not None and summary['target_x_m'] is not None \
                and summary['landing_x_m'] is not None:
            ax.plot([summary['target_x_m'], summary['landing_x_m']],
                    [summary['target_y_m'], summary['landing_y_m']], color='tab:red', lw=0.9,
                    ls=':', label=f'miss distance {miss:.1f} m')
        east, north = summary.get('wind_east_m_s'), summary.get('wind_north_m_s')
        if east is not None and (east, north) != (0.0, 0.0) \
                and summary['release_x_m'] is not None:
            span = summary.get('time_of_fall_s') or (times[-1] - start if times else 0.0)
            x0, y0 = summary['release_x_m'], summary['release_y_m']
            x1, y1 = x0 + east * span, y0 + north * span
            # The shaft as a line, so that the axes take it in; the head as an annotation.
            ax.plot([x0, x1], [y0, y1], color='tab:cyan', lw=1.6,
                    label=f'wind drift ({east:.1f}, {north:.1f}) m/s x {span:.1f} s')
            ax.annotate('', xy=(x1, y1), xytext=(x0, y0),
                        arrowprops={'arrowstyle': '-|>', 'color': 'tab:cyan', 'lw': 1.6,
                                    'shrinkA': 0, 'shrinkB': 0})
        ax.set_xlabel('map x (east) [m]')
        ax.set_ylabel('map y (north) [m]')
        ax.set_title('Ground track (map frame, seen from above)')
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
        fig.tight_layout()
        fig.savefig(filename)
    finally:
        plt.close(fig)
    return filename


def plot_run(run, summary, directory):
    """
    Write every plot of a run into ``directory``.

    :returns: the paths written.
    """
    return [plot_trajectory(run, summary, filename=directory / 'trajectory.png'),
            plot_time_series(run, summary, filename=directory / 'time_series.png'),
            plot_ground_track(run, summary, filename=directory / 'ground_track.png')]
