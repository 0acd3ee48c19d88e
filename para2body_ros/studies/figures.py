"""
``figures``: the report's Figs 4-12 regenerated from the model as PNG files, without ROS.

doc/studies.md, "figures";
``doc/reproduce.md`` compares the figures with the report.
"""

import dataclasses
import json
import math
import os
import sys

import numpy as np

from . import cluster, scans
from .output_files import check_paths, OutputError, PathClashError, run_command, Sink
from .scans import ScanError
from .. import cli
from ..physics import EventKind, Simulator, table1
from ..physics.units import FT, LBF

FIGURES = ('fig4', 'fig5', 'fig6', 'fig7', 'fig8', 'fig9', 'fig10', 'fig11', 'fig12')

GROUPS = (
    ('cases 11-16', (11, 12, 13, 14, 15, 16)),
    ('cases 1, 17-20', (1, 17, 18, 19, 20)),
    ('cases 46-48, 52-53, 55', (46, 47, 48, 52, 53, 55)),
    ('cases 49-51, 54, 56-57', (49, 50, 51, 54, 56, 57)),
    ('cases 26-29, 40, 58', (26, 27, 28, 29, 40, 58)),
)
"""The five line-length groups of the report's Fig 7 (each varies t_f only)."""

LINE_CASES = (7, 6, 5, 4, 8, 3, 9, 2, 11, 21, 10, 1, 22, 23)
"""Cases that differ from case 1 in l only (Fig 5)."""

ANGLE_CASES = (25, 35, 1, 34, 24)
"""Cases that differ from case 1 in Phi_0 only (Fig 9)."""

REEF_CASES = (45, 41, 1, 42, 43)
"""Cases that differ from case 1 in l_r only, hence in T(0)/W_c (Fig 11)."""

SPEED_CASES = (30, 32, 36, 1, 39, 37, 33, 31, 38)
"""Cases with another initial speed V_a - V_r and t_f (V_a - V_r) ~ 1260 ft (Fig 12)."""

MAX_SCAN = 100_000
"""The most points of one scan."""

FILL_DISTANCE_FT = 1260.0
"""The report's speed cases keep t_f (V_a - V_r) at about 180 fps x 7 s (D5's table check)."""


@dataclasses.dataclass
class Settings:
    """How finely to compute: the step and the scan spacings."""

    dt: float = 0.01
    t_end: float = 300.0
    line_step_ft: float = 1.0
    fill_step_s: float = 0.1
    angle_step_deg: float = 0.25
    reef_step_ft: float = 0.25
    speed_step_fps: float = 1.0
    workers: int = 1

    @classmethod
    def quick(cls, workers=1):
        """Coarse scans for a quick look (and the tests)."""
        return cls(dt=0.04, line_step_ft=5.0, fill_step_s=0.5, angle_step_deg=2.5,
                   reef_step_ft=2.5, speed_step_fps=10.0, workers=workers)


def _arange(start, stop, step):
    return cli.inclusive_range(start, stop, step, MAX_SCAN)


class Study:
    """Runs the cases and scans behind the figures, and keeps the numbers."""

    def __init__(self, settings):
        """Use ``settings`` (a :class:`Settings`) for every run."""
        self.s = settings

    def run(self, configs):
        """Return the batch result of ``configs``."""
        return scans.run_scan(cluster.Runner(self.s.workers),
                              scans.ScanPlan(list(configs), self.s.dt, self.s.t_end),
                              name='figures')

    def cases(self, numbers):
        """Return per-case records of Table I cases."""
        configs = [table1.case(n) for n in numbers]
        return self.records(configs, self.run(configs), {'case': list(numbers)})

    @staticmethod
    def records(configs, result, extra=None):
        """Return ``{column: list}`` of the figures of merit of a batch run."""
        s_de = np.array([c.penetration for c in configs])
        loss = result.altitude_loss
        data = {
            'L': [c.dimensionless_line_length for c in configs],
            'l_ft': [c.line_length / FT for c in configs],
            't_f_s': [c.filling_time for c in configs],
            'Phi_0_deg': [math.degrees(c.flight_path_angle) for c in configs],
            'l_r_ft': [c.reefing_line_length / FT for c in configs],
            'V_0_fps': [(c.aircraft_speed - c.release_speed) / FT for c in configs],
            'V_0_over_V_e': [(c.aircraft_speed - c.release_speed) / c.equilibrium_test_speed
                             for c in configs],
            'T0_over_W_c': [float(t) / (c.cargo_mass * c.gravity)
                            for t, c in zip(result.initial_tension, configs)],
            'S_De_ft': list(s_de / FT),
            'z_eq_ft': _listed(loss / FT),
            'z_eq_over_SDe': _listed(loss / s_de),
            't_eq_s': _listed(result.t_eq),
            'class': list(result.approach),
        }
        data.update(extra or {})
        return data

    def scan(self, base, **ranges):
        """Return records of ``base`` with one SI field over a list of values."""
        (name, values), = ranges.items()
        configs = [dataclasses.replace(base, **{name: v}) for v in values]
        return self.records(configs, self.run(configs))

    def trajectory(self, number):
        """Return the cargo trajectory of a case: x, z (ft and /S_De) and its equilibrium."""
        config = table1.case(number)
        run = Simulator(config).run(self.s.dt, t_end=self.s.t_end)
        eq = run.event(EventKind.EQUILIBRIUM)
        s_de = config.penetration
        return {
            'case': number, 'L': config.dimensionless_line_length,
            't_f_s': config.filling_time, 'Phi_0_deg': math.degrees(config.flight_path_angle),
            'S_De_ft': s_de / FT,
            'x_ft': list(run['x_c'] / FT), 'z_ft': list(run['z_c'] / FT),
            'x_eq_ft': eq.sample.x_c / FT if eq else None,
            'z_eq_ft': eq.sample.z_c / FT if eq else None,
            't_eq_s': eq.t if eq else None,
            'peak_tension_lbf': float(np.max(run.tension)) / LBF,
        }


def _listed(array):
    return [float(v) if math.isfinite(v) else None for v in array]


# The data of each figure.

def data_fig4(study):
    """Fig 4: case 1's cargo trajectory."""
    return {'trajectories': [study.trajectory(1)]}


def data_fig5(study):
    """Fig 5: altitude loss against L, Table I points and a scan of l."""
    values = [v * FT for v in _arange(1.0, 240.0, study.s.line_step_ft)]
    return {'points': study.cases(LINE_CASES),
            'scan': study.scan(table1.case(1), line_length=values)}


def data_fig6(study):
    """Fig 6: an asymptotic (case 4, L ~ 1) and an oscillatory (case 1, L ~ 3.4) trajectory."""
    return {'trajectories': [study.trajectory(4), study.trajectory(1)]}


def data_fig7(study):
    """Fig 7: altitude loss against t_f for the five line-length groups."""
    groups = []
    for label, numbers in GROUPS:
        base = table1.case(numbers[0])
        heavy = base.cargo_mass > 2.0 * table1.case(1).cargo_mass
        stop = 80.0 if heavy else 30.0
        step = study.s.fill_step_s * (2.5 if heavy else 1.0)
        values = _arange(1.0, stop, step)
        points = study.cases(numbers)
        scan = study.scan(base, filling_time=values)
        groups.append({'label': label, 'L': base.dimensionless_line_length,
                       'S_De_ft': base.penetration / FT, 'points': points, 'scan': scan,
                       'minimum': minimum(scan['t_f_s'], scan['z_eq_ft'])})
    return {'groups': groups}


def data_fig8(study):
    """Fig 8: short (case 12, 3 s), near-optimum (case 11, 7 s) and long (case 16, 13 s) t_f."""
    return {'trajectories': [study.trajectory(n) for n in (12, 11, 16)]}


def data_fig9(study):
    """Fig 9: altitude loss against the flight-path angle Phi_0."""
    values = [math.radians(v) for v in _arange(-45.0, 45.0, study.s.angle_step_deg)]
    return {'points': study.cases(ANGLE_CASES),
            'scan': study.scan(table1.case(1), flight_path_angle=values)}


def data_fig10(study):
    """Fig 10: Phi_0 = +30 deg (case 24) and -30 deg (case 25) trajectories."""
    return {'trajectories': [study.trajectory(24), study.trajectory(25)]}


def data_fig11(study):
    """Fig 11: altitude loss against the initial acceleration T(0)/W_c (a scan of l_r)."""
    values = [v * FT for v in _arange(5.0, 45.0, study.s.reef_step_ft)]
    return {'points': study.cases(REEF_CASES),
            'scan': study.scan(table1.case(1), reefing_line_length=values)}


def data_fig12(study):
    """Fig 12: altitude loss against the initial speed, t_f (V_a - V_r) kept at 1260 ft."""
    base = table1.case(1)
    configs = []
    for v0 in _arange(70.0, 400.0, study.s.speed_step_fps):
        configs.append(dataclasses.replace(
            base, aircraft_speed=base.release_speed + v0 * FT,
            filling_time=FILL_DISTANCE_FT / v0))
    return {'points': study.cases(SPEED_CASES),
            'scan': Study.records(configs, study.run(configs))}


def minimum(x, z):
    """Return the scan minimum ``{'x', 'z', 'index', 'interior', 'neighbours'}`` of z(x)."""
    z = np.array([np.inf if v is None else v for v in z])
    k = int(np.argmin(z))
    lo, hi = max(k - 2, 0), min(k + 3, len(z))
    return {'x': x[k], 'z': float(z[k]), 'index': k, 'interior': 0 < k < len(z) - 1,
            'neighbours': [[x[j], float(z[j])] for j in range(lo, hi)]}


# Plotting (matplotlib is imported here only, with the Agg backend).

CLASS_COLOURS = {'asymptotic': 'tab:blue', 'slight': 'tab:green', 'oscillatory': 'tab:red'}


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _twin_right(ax, s_de_ft, label='altitude loss (ft)'):
    twin = ax.secondary_yaxis('right', functions=(lambda z: z * s_de_ft,
                                                  lambda z: z / s_de_ft))
    twin.set_ylabel(label)
    return twin


def _twin_top(ax, scale, label):
    twin = ax.secondary_xaxis('top', functions=(lambda x: x * scale, lambda x: x / scale))
    twin.set_xlabel(label)
    return twin


def _finish(fig, path, title):
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    _pyplot().close(fig)


def plot_trajectories(data, path, title):
    """Cargo x against altitude loss, both over S_De, with ft twins; equilibrium marked."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 4.8))
    trajectories = data['trajectories']
    s_de = trajectories[0]['S_De_ft']
    for tr in trajectories:
        label = (f"case {tr['case']}: L = {tr['L']:.2f}, t_f = {tr['t_f_s']:g} s, "
                 f"Phi_0 = {tr['Phi_0_deg']:g} deg")
        if tr['z_eq_ft'] is not None:
            label += f", z_eq = {tr['z_eq_ft']:.0f} ft"
        line, = ax.plot(np.array(tr['x_ft']) / s_de, np.array(tr['z_ft']) / s_de, label=label)
        if tr['z_eq_ft'] is not None:
            ax.plot(tr['x_eq_ft'] / s_de, tr['z_eq_ft'] / s_de, 'o', color=line.get_color())
    ax.invert_yaxis()
    ax.set_xlabel('x / S_De (cargo, forward)')
    ax.set_ylabel('z / S_De (cargo altitude loss)')
    _twin_right(ax, s_de)
    _twin_top(ax, s_de, 'x (ft)')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='upper right')
    _finish(fig, path, title + ' (o: equilibrium)')


def _scatter_scan(ax, x, scan, label='fine scan'):
    z = scan['z_eq_over_SDe']
    for cls, colour in CLASS_COLOURS.items():
        pick = [i for i, c in enumerate(scan['class']) if c == cls and z[i] is not None]
        if pick:
            ax.plot([x[i] for i in pick], [z[i] for i in pick], '.', ms=3, color=colour,
                    label=f'{label}: {cls}')


def _points(ax, x, points, marker='s', colour='k', label='Table I cases'):
    z = points['z_eq_over_SDe']
    ax.plot(x, z, marker, color=colour, mfc='none', ms=7, label=label)
    for xi, zi, n in zip(x, z, points['case']):
        if zi is not None:
            ax.annotate(str(n), (xi, zi), textcoords='offset points', xytext=(4, 4),
                        fontsize=6)


def plot_against(data, key, path, title, xlabel, top=None):
    """Altitude loss over S_De against one quantity ``key``: points, scan, twin axes."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 4.8))
    _scatter_scan(ax, data['scan'][key], data['scan'])
    _points(ax, data['points'][key], data['points'])
    s_de = data['points']['S_De_ft'][0]
    ax.set_xlabel(xlabel)
    ax.set_ylabel('z_eq / S_De (altitude loss to equilibrium)')
    _twin_right(ax, s_de)
    if top:
        _twin_top(ax, *top)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    _finish(fig, path, title)


def plot_fig7(data, path, title):
    """Altitude loss against t_f for the five groups: non-dimensional and dimensional panels."""
    plt = _pyplot()
    fig, (ax, ax_ft) = plt.subplots(1, 2, figsize=(11.0, 5.6))
    colours = ('tab:blue', 'tab:orange', 'tab:green', 'tab:red', 'tab:purple')
    for group, colour in zip(data['groups'], colours):
        label = f"L = {group['L']:.2f} ({group['label']}, S_De = {group['S_De_ft']:.1f} ft)"
        for axis, key in ((ax, 'z_eq_over_SDe'), (ax_ft, 'z_eq_ft')):
            scan, points = group['scan'], group['points']
            axis.plot(scan['t_f_s'], [np.nan if v is None else v for v in scan[key]], '.',
                      ms=2.5, color=colour, label=label)
            axis.plot(points['t_f_s'], [np.nan if v is None else v for v in points[key]],
                      'o', mfc='none', color=colour, ms=6)
        m = group['minimum']
        ax_ft.plot(m['x'], m['z'], 'v', color=colour, ms=8)
        ax.plot(m['x'], m['z'] / group['S_De_ft'], 'v', color=colour, ms=8)
    for axis in (ax, ax_ft):
        axis.set_xlabel('t_f, parachute filling time (s)')
        axis.set_xscale('log')
        axis.grid(alpha=0.3, which='both')
    ax.set_ylabel('z_eq / S_De')
    ax_ft.set_ylabel('z_eq (ft)')
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc='lower center', ncol=3, fontsize=7,
               markerscale=3)
    fig.suptitle(title + ' (dots: scan; o: Table I cases; v: scan minimum)', fontsize=10)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(path, dpi=90)
    plt.close(fig)


TITLES = {
    'fig4': 'Fig 4 analogue: case 1 cargo trajectory',
    'fig5': 'Fig 5: altitude loss to equilibrium against line length L = l / S_De',
    'fig6': 'Fig 6 analogue: trajectories for two line lengths',
    'fig7': 'Fig 7: altitude loss to equilibrium against opening time t_f',
    'fig8': 'Fig 8 analogue: short, near-optimum and long opening time (L = 1.93)',
    'fig9': 'Fig 9: altitude loss against flight-path inclination Phi_0',
    'fig10': 'Fig 10 analogue: Phi_0 = +30 deg and -30 deg',
    'fig11': 'Fig 11: altitude loss against initial acceleration T(0) / W_c',
    'fig12': 'Fig 12: altitude loss against initial speed (t_f (V_a - V_r) = 1260 ft)',
}


def make_figures(out_dir, settings, only=FIGURES, data_path=None, paths=None, data_stream=None):
    """
    Compute and write the figures ``only`` into ``out_dir``; return their data by name.

    Writes ``<name>.png`` per figure, and with ``data_path`` a JSON file of all the data.

    :param paths: ``{name: path}`` to write each figure to instead (the temporary files of
        whole-or-absent outputs, :mod:`.output_files`); ``data_stream`` likewise for the JSON.
    """
    if paths is None:
        os.makedirs(out_dir, exist_ok=True)
        paths = {name: os.path.join(out_dir, f'{name}.png') for name in only}
    study = Study(settings)
    data = {}
    w_c = table1.case(1).cargo_mass * table1.case(1).gravity / LBF
    v_e = table1.case(1).equilibrium_test_speed / FT
    for name in only:
        data[name] = globals()[f'data_{name}'](study)
        path = paths[name]
        title = TITLES[name]
        if name in ('fig4', 'fig6', 'fig8', 'fig10'):
            plot_trajectories(data[name], path, title)
        elif name == 'fig5':
            plot_against(data[name], 'L', path, title, 'L = l / S_De',
                         top=(data[name]['points']['S_De_ft'][0], 'l (ft)'))
        elif name == 'fig7':
            plot_fig7(data[name], path, title)
        elif name == 'fig9':
            plot_against(data[name], 'Phi_0_deg', path, title,
                         'Phi_0 (deg; < 0: aircraft climbing)')
        elif name == 'fig11':
            plot_against(data[name], 'T0_over_W_c', path, title,
                         'T(0) / W_c (initial cargo acceleration, g)',
                         top=(w_c, 'T(0) (lbf)'))
        elif name == 'fig12':
            plot_against(data[name], 'V_0_over_V_e', path, title,
                         '(V_a - V_r) / V_e (initial cargo speed)', top=(v_e, 'V_a - V_r (fps)'))
    data['settings'] = dataclasses.asdict(settings)
    if data_stream is not None:
        json.dump(data, data_stream)
    elif data_path:
        with open(data_path, 'w') as stream:
            json.dump(data, stream)
    return data


def build_parser():
    """Return the command-line parser."""
    parser = cli.Parser(prog='figures', description="Regenerate the report's Figs 4-12 as PNG.")
    parser.add_argument('--out', default='figures', help='output folder (default ./figures)')
    parser.add_argument('--only', default=','.join(FIGURES),
                        help=f'comma list of figures (default all: {",".join(FIGURES)})')
    parser.add_argument('--quick', action='store_true',
                        help='coarse scans and dt = 40 ms (a few seconds)')
    parser.add_argument('--dt', type=cli.step_size, default=None,
                        help='integration step in s (default 0.01, 0.04 with --quick)')
    parser.add_argument('--workers', type=cli.worker_count, default=1,
                        help='processes for the scans (0: one per CPU)')
    parser.add_argument('--json', metavar='PATH', help='also write the data behind the figures')
    return parser


def main(argv=None):
    """
    Run the command line; return the exit status.

    0: done; 1: a figure could not be made or written; 2: bad arguments; 130, 143: stopped by
    SIGINT, SIGTERM. The figures and ``--json`` are whole or absent (:mod:`.output_files`):
    every one written, or none.
    """
    return run_command('figures', _main, argv)


def _main(argv, files):
    parser = build_parser()
    args = parser.parse_args(argv)
    only = [name.strip() for name in args.only.split(',') if name.strip()]
    unknown = [name for name in only if name not in FIGURES]
    if unknown or not only:
        parser.error(f'--only: {cli.shown(unknown[0] if unknown else args.only)} is not a figure: '
                     f'accepted {", ".join(FIGURES)}')
    settings = Settings.quick(args.workers) if args.quick else Settings(workers=args.workers)
    if args.dt is not None:
        try:
            cli.check_steps(args.dt, settings.t_end)
        except ValueError as error:
            parser.error(str(error))
        settings.dt = args.dt
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        parser.error(f'--out: {args.out!r} is a file: accepted a folder (made if missing)')
    pngs = {name: os.path.join(args.out, f'{name}.png') for name in only}
    try:
        check_paths([], [*(('--out', path) for path in pngs.values()), ('--json', args.json)])
        files.folder('--out', args.out)
        paths = {name: files.place('--out', path) for name, path in pngs.items()}
        data_stream = Sink(files, '--json', args.json) if args.json else None
    except (PathClashError, OutputError) as error:
        parser.error(str(error))
    try:
        make_figures(args.out, settings, only, paths=paths, data_stream=data_stream)
        files.commit()
    except OutputError as error:
        print(f'figures: error: {error}: no figure written', file=sys.stderr)
        return 1
    except OSError as error:
        print(f'figures: error: {OutputError("--out", args.out, error)}: no figure written',
              file=sys.stderr)
        return 1
    except ScanError as error:
        print(f'figures: error: {error}: no figure written', file=sys.stderr)
        return 1
    for name in only:
        print(os.path.join(args.out, f'{name}.png'))
    return 0


if __name__ == '__main__':
    sys.exit(main())
