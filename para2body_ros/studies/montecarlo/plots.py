"""The plots of a run: the landing scatter with its ellipses, and histograms of the loads."""

import os

import numpy as np

MAX_PLOTTED = 20000
"""Impact points drawn in the scatter at most (an even subsample of the landed drops)."""


def _every(source, step):
    """Return the landing points of every ``step``-th landed drop, (2, k), from the blocks."""
    parts, seen = [], 0
    for east, north in source.points():
        first = (-seen) % step
        parts.append(np.stack([east[first::step], north[first::step]]))
        seen += east.size
    return np.concatenate(parts, axis=1) if parts else np.zeros((2, 0))


def _histogram(blocks, count, low, high, scale):
    """Return ``(counts, edges)``: the histogram matplotlib's ``hist`` would draw, by blocks."""
    bins = min(60, max(10, count // 20))
    edges = np.histogram_bin_edges(np.array([low * scale, high * scale]), bins=bins)
    counts = np.zeros(bins)
    for block in blocks():
        counts += np.histogram(block * scale, bins=edges)[0]
    return counts, edges


PLOT_NAMES = ('landing_scatter.png', 'peak_tension.png', 'landing_speed.png')
"""The files of :func:`plot`."""


def plot(directory, summary, source, target=None, paths=None):
    """
    Write landing_scatter.png, peak_tension.png and landing_speed.png to ``directory``.

    :param source: the run's :class:`Accumulator` (read back in blocks).
    :param paths: ``{name: path}`` to write each of :data:`PLOT_NAMES` to instead (PNG
        whatever the name: the temporary files of whole-or-absent outputs).
    :returns: the paths written.
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    from matplotlib.patches import Ellipse
    if paths is None:
        os.makedirs(directory, exist_ok=True)
        paths = {name: os.path.join(directory, name) for name in PLOT_NAMES}
    written = []

    def save(fig, name):
        try:
            fig.savefig(paths[name], dpi=110, format='png')
        finally:
            plt.close(fig)
        written.append(paths[name])
    fig, ax = plt.subplots(figsize=(7, 7))
    landed = source.landed
    step = max(1, landed // MAX_PLOTTED)
    points = _every(source, step)
    ax.scatter(points[0], points[1], s=4, alpha=0.4, color='tab:blue',
               label=f'impact points ({landed}'
                     f'{", every " + str(step) + "th shown" if step > 1 else ""})')
    centre = summary.get('mean_point_of_impact_m')
    if centre:
        c = (centre['east'], centre['north'])
        for e, colour in zip(summary['ellipses'], ('tab:green', 'tab:orange', 'tab:red')):
            ax.add_patch(Ellipse(c, 2 * e['semi_major_m'], 2 * e['semi_minor_m'],
                                 angle=e['orientation_deg_from_east'], fill=False,
                                 color=colour, lw=1.5, label=f"{e['sigma']} sigma ellipse"))
        ax.plot(*c, 'k+', ms=12, mew=2, label='mean point of impact')
    ax.plot(0.0, 0.0, 'k^', ms=8, label='release point (the CARP if released there)')
    if target is not None:
        ax.plot(*target, 'rx', ms=12, mew=2, label='target')
    ax.set_xlabel('east, m (map)')
    ax.set_ylabel('north, m (map)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    ax.set_title('Landing dispersion')
    save(fig, 'landing_scatter.png')
    for name, field, scale, label in (
            ('peak_tension', 'peak_tension', 1e-3, 'peak line tension, kN'),
            ('landing_speed', 'landing_speed', 1.0, 'landing speed, m/s')):
        blocks, count, low, high = source.values(field)
        fig, ax = plt.subplots(figsize=(7, 4))
        if count:
            counts, edges = _histogram(blocks, count, low, high, scale)
            ax.hist(edges[:-1], bins=edges, weights=counts, color='tab:blue')
        ax.set_xlabel(label)
        ax.set_ylabel('drops')
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        save(fig, f'{name}.png')
    return written
