"""
The summary of a run: landing statistics and loads, streamed chunk by chunk in bounded memory.

:func:`summary_of` gives the mean point of impact, the CEP50/CEP95 about the target and about
the mean point, the 1/2/3-sigma ellipses and the percentiles of the loads, from an
:class:`Accumulator` that took the chunks as they came (:mod:`..streaming`); :func:`summarize`
gives the same of points held in memory. doc/physics.md, "Monte Carlo: dispersions and
statistics".
"""

import math

import numpy as np

from .plan import STATUSES
from .. import streaming

ELLIPSE_SIGMAS = (1, 2, 3)
"""The k-sigma ellipses of the summary."""

LOAD_PERCENTILES = (5, 50, 95, 99)
"""The percentiles of the loads in the summary."""

LOADS = (('peak_tension_n', 'peak_tension'), ('landing_speed_mps', 'landing_speed'),
         ('time_of_fall_s', 'time_of_fall'), ('z_eq_m', 'altitude_loss'))
"""The summary's load figures: (summary key, :class:`Chunk` field)."""


STICK_FIELDS = ('stick_length', 'stick_width')
"""The spooled figures of a stick's footprint (:class:`Chunk` fields, m)."""


def stage_fields(stages):
    """Return the spooled per-stage peak-tension fields of N reefing stages (N + 1 of them)."""
    return tuple(f'stage_peak_tension_{j}' for j in range(1, stages + 2)) if stages else ()


class Accumulator:
    """
    The summary's inputs, taken from the chunks as they stream, in bounded memory.

    The landing points' count, mean and co-moments (:class:`.streaming.PointMoments`), the
    status counts, and a :class:`.streaming.Spool` of the few per-drop figures the order
    statistics, the plots and the GeoJSON need (the landed drops' index and landing point, the
    finite loads): files in a temporary folder, read back in blocks. :meth:`close` removes
    them.
    """

    POINTS = ('drop', 'east', 'north')
    BUNDLE_POINTS = ('bundle_drop', 'bundle', 'bundle_east', 'bundle_north')
    """A stick's bundles 2 .. K of the landed drops: drop, bundle, landing point (drop order)."""

    def __init__(self, stages=0, bundles=1, zone=None):
        """
        Start empty.

        :param stages: a staged canopy's reefing stages N (0: none): the peak tension of each
            stage 1 .. N + 1 is spooled too (``stage_peak_tension_K``).
        :param bundles: K, the bundles of a stick (1: none): its length and width are spooled
            too, and with a drop ``zone`` ``(length, width)`` the sticks all in it counted.
        """
        self.counts = dict.fromkeys(STATUSES, 0)
        self.total = 0
        self.moments = streaming.PointMoments()
        self.stages = stages
        self.bundles = bundles
        self.zone = zone
        self.in_zone = 0
        self.spool = streaming.Spool(self.POINTS + tuple(field for _, field in LOADS)
                                     + stage_fields(stages) + ((STICK_FIELDS + self.BUNDLE_POINTS)
                                                               if bundles > 1 else ()))

    def add(self, chunk):
        """Take a :class:`Chunk`'s numbers (not its objects)."""
        landed = chunk.status == 0
        for k, name in enumerate(STATUSES):
            self.counts[name] += int((chunk.status == k).sum())
        self.total += len(chunk)
        east, north = chunk.east[landed], chunk.north[landed]
        self.moments.add(np.stack([east, north]))
        self.spool.append('drop', np.arange(chunk.lo, chunk.hi, dtype=float)[landed])
        self.spool.append('east', east)
        self.spool.append('north', north)
        flown = chunk.status != 2
        for name, values in (('peak_tension', chunk.peak_tension[flown]),
                             ('landing_speed', chunk.landing_speed[landed]),
                             ('time_of_fall', chunk.time_of_fall[landed]),
                             ('altitude_loss', chunk.altitude_loss[flown])):
            self.spool.append(name, values[np.isfinite(values)])
        for j, name in enumerate(stage_fields(self.stages)):
            values = chunk.stage_peak_tension[flown, j]
            self.spool.append(name, values[np.isfinite(values)])
        if self.bundles > 1:
            for name in STICK_FIELDS:
                values = getattr(chunk, name)
                self.spool.append(name, values[np.isfinite(values)])
            self.in_zone += int(np.nansum(chunk.in_zone))
            east_k, north_k = chunk.bundle_east[:, 1:], chunk.bundle_north[:, 1:]
            down = np.isfinite(east_k) & landed[:, None]
            drops = np.arange(chunk.lo, chunk.hi, dtype=float)[:, None]
            self.spool.append('bundle_drop', np.broadcast_to(drops, east_k.shape)[down])
            self.spool.append('bundle', np.broadcast_to(
                np.arange(2.0, self.bundles + 1.0), east_k.shape)[down])
            self.spool.append('bundle_east', east_k[down])
            self.spool.append('bundle_north', north_k[down])

    @property
    def landed(self):
        """Return the number of landing points."""
        return self.spool.count['east']

    def points(self, size=streaming.BLOCK):
        """Yield the landing points in blocks ``(east, north)``, in drop order."""
        yield from self.spool.zipped(('east', 'north'), size)

    def values(self, field):
        """Return ``(blocks, count, low, high)`` of a load figure (:data:`LOADS` field)."""
        s = self.spool
        return (lambda: s.blocks(field), s.count[field], s.low[field], s.high[field])

    def close(self):
        """Remove the spooled files."""
        self.spool.close()


class _Arrays:
    """The :class:`Accumulator` interface over arrays held in memory (:func:`summarize`)."""

    def __init__(self, points, loads):
        self.points_array = np.asarray(points, dtype=float)
        self.moments = streaming.PointMoments()
        self.moments.add(self.points_array)
        self.loads = {}
        for name, values in (loads or {}).items():
            values = np.asarray(values, dtype=float)
            self.loads[name] = values[np.isfinite(values)]

    @property
    def landed(self):
        return self.points_array.shape[1]

    def points(self, size=streaming.BLOCK):
        p = self.points_array
        for lo in range(0, p.shape[1], size):
            yield p[0, lo:lo + size], p[1, lo:lo + size]

    def values(self, name):
        v = self.loads[name]
        if not v.size:
            return (lambda: iter(()), 0, math.inf, -math.inf)
        step = streaming.BLOCK
        return (lambda: (v[lo:lo + step] for lo in range(0, v.size, step)), v.size,
                float(v.min()), float(v.max()))


def ellipse(covariance, k):
    """
    Return the k-sigma ellipse of a 2-D sample covariance: semi-axes, orientation, probability.

    The semi-axes are k times the square roots of the covariance's eigenvalues; the orientation
    is the major axis's angle, counter-clockwise from east (ENU yaw) and as a bearing
    (clockwise from north); the probability is that of a bivariate normal inside it,
    1 - exp(-k^2 / 2).
    """
    values, vectors = np.linalg.eigh(covariance)
    major = vectors[:, 1]
    yaw = math.degrees(math.atan2(major[1], major[0])) % 180.0
    return {'sigma': k, 'semi_major_m': k * math.sqrt(max(values[1], 0.0)),
            'semi_minor_m': k * math.sqrt(max(values[0], 0.0)),
            'orientation_deg_from_east': yaw, 'bearing_deg': (90.0 - yaw) % 180.0,
            'probability': 1.0 - math.exp(-0.5 * k * k)}


def cep(source, centre):
    """
    Return (CEP50, CEP95), m: the median and 95th percentile of the distances to ``centre``.

    :param source: an :class:`Accumulator` (or its in-memory form); the distances are
        computed block by block on each pass of :func:`.streaming.percentiles`.
    """
    cx, cy = float(centre[0]), float(centre[1])

    def distances():
        for east, north in source.points():
            yield np.hypot(east - cx, north - cy)
    low, high = math.inf, -math.inf
    for r in distances():
        low, high = min(low, float(r.min())), max(high, float(r.max()))
    p = streaming.percentiles(distances, source.landed, (50.0, 95.0), low, high)
    return p[50.0], p[95.0]


def _percentiles(blocks, count, low, high):
    if not count:
        return None
    out = {f'p{p}': v for p, v in zip(LOAD_PERCENTILES, streaming.percentiles(
        blocks, count, LOAD_PERCENTILES, low, high).values())}
    out.update(mean=math.fsum(float(b.sum()) for b in blocks()) / count, max=high)
    return out


def summary_of(source, target=None, counts=None, loads=None):
    """
    Return the summary of an :class:`Accumulator`'s drops (doc/studies.md, "montecarlo").

    The mean point and the covariance of the ellipses come from the streamed moments; the CEPs
    and the load percentiles are exact order statistics of the spooled figures (numpy's
    ``linear`` percentiles), found in a few passes over them in bounded memory.

    :param loads: ``{summary key: field}`` of the loads to give (default :data:`LOADS`).
    """
    n = source.landed
    out = {'drops': counts, 'landed': int(n)}
    if n >= 2:
        mean = source.moments.mean
        cep50, cep95 = cep(source, mean)
        out['mean_point_of_impact_m'] = {'east': float(mean[0]), 'north': float(mean[1])}
        out['cep_about_mean_m'] = {'cep50': cep50, 'cep95': cep95}
        if target is not None:
            t50, t95 = cep(source, target)
            out['target_m'] = {'east': float(target[0]), 'north': float(target[1])}
            out['cep_about_target_m'] = {'cep50': t50, 'cep95': t95}
            out['mean_miss_m'] = float(math.hypot(mean[0] - target[0], mean[1] - target[1]))
        covariance = source.moments.covariance
        out['ellipses'] = [ellipse(covariance, k) for k in ELLIPSE_SIGMAS]
    for name, field in (dict(LOADS) if loads is None else loads).items():
        out[name] = _percentiles(*source.values(field))
    stages = getattr(source, 'stages', 0) if loads is None else 0
    if stages:  # a staged canopy: the peak tension's percentiles per stage (None: not flown)
        out['stage_peak_tension_n'] = {
            f'stage_{j}': _percentiles(*source.values(field))
            for j, field in enumerate(stage_fields(stages), 1)}
    bundles = getattr(source, 'bundles', 1) if loads is None else 1
    if bundles > 1:  # a stick: its footprint, and the sticks all inside the drop zone
        stick = {'bundles': bundles,
                 'stick_length_m': _percentiles(*source.values('stick_length')),
                 'stick_width_m': _percentiles(*source.values('stick_width'))}
        if source.zone is not None:
            total = source.total
            stick.update({'drop_zone_length_m': source.zone[0],
                          'drop_zone_width_m': source.zone[1], 'in_zone': source.in_zone,
                          'in_zone_probability': source.in_zone / total if total else None})
        out['stick'] = stick
    return out


def summarize(points, target=None, loads=None, counts=None):
    """
    Return the summary of landing points ``points`` (2, N), m, in ``map``, held in memory.

    The same statistics as :func:`summary_of` on a streamed run.

    :param target: the target (east, north), m, or ``None`` (no CEP about it).
    :param loads: ``{name: values}`` whose percentiles to give.
    :param counts: ``{status: drops}``.
    """
    source = _Arrays(points, loads)
    return summary_of(source, target, counts, {name: name for name in (loads or {})})


def format_summary(summary):
    """Return the summary as lines of text."""
    lines = []
    counts = summary['drops']
    lines.append('drops: ' + ', '.join(f'{v} {k}' for k, v in counts.items()))
    mpi = summary.get('mean_point_of_impact_m')
    if mpi:
        lines.append(f"mean point of impact: east {mpi['east']:.2f} m, north "
                     f"{mpi['north']:.2f} m")
        c = summary['cep_about_mean_m']
        lines.append(f"CEP50 / CEP95 about the mean point: {c['cep50']:.2f} / {c['cep95']:.2f} m")
        if 'cep_about_target_m' in summary:
            c = summary['cep_about_target_m']
            lines.append(f"CEP50 / CEP95 about the target: {c['cep50']:.2f} / {c['cep95']:.2f} "
                         f"m (mean point {summary['mean_miss_m']:.2f} m from it)")
        for e in summary['ellipses']:
            lines.append(f"{e['sigma']} sigma ellipse ({100 * e['probability']:.1f} %): semi-axes "
                         f"{e['semi_major_m']:.2f} x {e['semi_minor_m']:.2f} m, major axis "
                         f"{e['orientation_deg_from_east']:.1f} deg from east (bearing "
                         f"{e['bearing_deg']:.1f} deg)")
    for name, unit in (('peak_tension_n', 'N'), ('landing_speed_mps', 'm/s'),
                       ('time_of_fall_s', 's'), ('z_eq_m', 'm')):
        p = summary.get(name)
        if p:
            parts = ', '.join(f'{k} {v:.4g}' for k, v in p.items())
            lines.append(f'{name} ({unit}): {parts}')
    stick = summary.get('stick')
    if stick:
        for name in ('stick_length_m', 'stick_width_m'):
            p = stick[name]
            parts = ', '.join(f'{k} {v:.4g}' for k, v in p.items()) if p else 'none landed'
            lines.append(f"{name} (m, {stick['bundles']} bundles): {parts}")
        if 'in_zone' in stick:
            probability = stick['in_zone_probability']
            lines.append(f"all {stick['bundles']} bundles in the {stick['drop_zone_length_m']:g} "
                         f"x {stick['drop_zone_width_m']:g} m drop zone: {stick['in_zone']} "
                         'drops, probability '
                         + ('n/a' if probability is None else f'{probability:.4f}'))
    for stage, p in (summary.get('stage_peak_tension_n') or {}).items():
        parts = ', '.join(f'{k} {v:.4g}' for k, v in p.items()) if p else 'not flown'
        lines.append(f'{stage} peak_tension_n (N): {parts}')
    return lines
