"""
The output files of a run: the per-drop table (JSON lines, CSV, Parquet) and the GeoJSON.

The per-drop outputs stream chunk by chunk, in drop order (:func:`columns` of the plan); the
summary, the GeoJSON of the impact points and the ellipses and the plots are written from the
spooled figures at the end. Each is whole or absent (:class:`RunOutputs`, :mod:`..output_files`):
a JSON-lines, CSV or Parquet file of all N drops (Parquet: its footer written), a summary, a
GeoJSON, three PNGs; a run that does not finish (an error, a full disk, a lost scheduler, a
signal) leaves none of them, and the files of those names that were there before untouched.
"""

import csv
import dataclasses
import itertools
import json
import math
import os

import numpy as np

from .flight import columns
from .plots import plot, PLOT_NAMES
from ..output_files import OutputError
from ...physics.geodesy import LocalTangentPlane


def _ellipse_ring(centre, e, steps=72):
    """Return the (east, north) ring of an :func:`ellipse` about ``centre``, closed."""
    a = np.radians(e['orientation_deg_from_east'])
    s = np.linspace(0.0, 2.0 * math.pi, steps + 1)
    u = e['semi_major_m'] * np.cos(s)
    v = e['semi_minor_m'] * np.sin(s)
    return (centre[0] + u * math.cos(a) - v * math.sin(a),
            centre[1] + u * math.sin(a) + v * math.cos(a))


def geojson_features(summary, impacts, origin, target=None, bundle_impacts=None):
    """
    Yield the GeoJSON features: impact points, ellipses, mean point, target, release point.

    A stick's run has every bundle's impact points (``bundle_impacts``: blocks ``(drop,
    bundle, east, north)`` of bundles 2 .. K; each impact then has its ``bundle``) and, with a
    drop zone, the zone's rectangle (``kind`` ``drop_zone``, with its in-zone probability).

    :param impacts: an iterable of blocks ``(drop, east, north)`` of the landed drops, ``map``.
    :param origin: the drop zone origin (latitude, longitude), deg, and its height above the
        ellipsoid (m, 0 when not given): ``map``'s origin.
    """
    # The tangent plane of sim_node's NavSatFix topics and of carp: a point lands where the
    # node's fix would put it.
    plane = LocalTangentPlane((origin[0], origin[1], origin[2] if len(origin) > 2 else 0.0))

    def lonlat(east, north):
        return [[round(lon, 9), round(lat, 9)] for lat, lon, _ in
                (plane.geodetic(float(x), float(y)) for x, y in zip(east, north))]

    stick = bundle_impacts is not None
    blocks = ((drops, [1.0] * len(drops) if stick else None, east, north)
              for drops, east, north in impacts)
    for drops_landed, bundles, east, north in itertools.chain(blocks, bundle_impacts or ()):
        for k, (drop, x, y, xy) in enumerate(zip(drops_landed, east, north, lonlat(east, north))):
            properties = {'kind': 'impact', 'drop': int(drop), 'east_m': float(x),
                          'north_m': float(y)}
            if stick:
                properties['bundle'] = int(bundles[k])
            yield {'type': 'Feature', 'geometry': {'type': 'Point', 'coordinates': xy},
                   'properties': properties}
    centre = summary.get('mean_point_of_impact_m')
    if centre:
        c = (centre['east'], centre['north'])
        for e in summary['ellipses']:
            ring = lonlat(*_ellipse_ring(c, e))
            yield {'type': 'Feature', 'geometry': {'type': 'Polygon', 'coordinates': [ring]},
                   'properties': dict(kind='ellipse', **e)}
        yield {'type': 'Feature', 'geometry': {
            'type': 'Point', 'coordinates': lonlat(np.array([c[0]]), np.array([c[1]]))[0]},
            'properties': {'kind': 'mean_point_of_impact'}}
    zone = summary.get('stick') or {}
    if target is not None and zone.get('drop_zone_track'):  # a stick's drop-zone rectangle
        ux, uy = zone['drop_zone_track']
        half_l, half_w = 0.5 * zone['drop_zone_length_m'], 0.5 * zone['drop_zone_width_m']
        corners = [(a * half_l, b * half_w) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1),
                                                         (-1, -1))]
        east = np.array([target[0] + a * ux - b * uy for a, b in corners])
        north = np.array([target[1] + a * uy + b * ux for a, b in corners])
        yield {'type': 'Feature', 'geometry': {'type': 'Polygon',
                                               'coordinates': [lonlat(east, north)]},
               'properties': {'kind': 'drop_zone', 'length_m': zone['drop_zone_length_m'],
                              'width_m': zone['drop_zone_width_m'],
                              'in_zone_probability': zone['in_zone_probability']}}
    marks = [('release_point', (0.0, 0.0))]
    if target is not None:
        marks.append(('target', target))
    for kind, (east, north) in marks:
        yield {'type': 'Feature', 'geometry': {
            'type': 'Point', 'coordinates': lonlat(np.array([east]), np.array([north]))[0]},
            'properties': {'kind': kind}}


def geojson(summary, drops_landed, points, origin, target=None):
    """
    Return a GeoJSON FeatureCollection of :func:`geojson_features`, held in memory.

    :param drops_landed: the drop index of each point; ``points`` (2, N) in ``map``, m.
    """
    impacts = [(drops_landed, points[0], points[1])]
    return {'type': 'FeatureCollection',
            'features': list(geojson_features(summary, impacts, origin, target))}


def write_geojson(stream, summary, impacts, origin, target=None, bundle_impacts=None):
    """Write the FeatureCollection of :func:`geojson_features` to ``stream``, one by one."""
    stream.write('{"type": "FeatureCollection", "features": [')
    for k, feature in enumerate(geojson_features(summary, impacts, origin, target,
                                                 bundle_impacts)):
        stream.write((', ' if k else '') + json.dumps(feature))
    stream.write(']}')


def parquet_columns(plan):
    """Return the Parquet columns ``[(name, kind)]``: :func:`columns`, each with its type."""
    kinds = {'drop': 'int', 'case': 'int', 'reef_time_clamped': 'bool', 'status': 'string',
             'stick_in_zone': 'bool',
             'error': 'string', 'momentum_form': 'string', 'class': 'string'}
    return [(name, kinds.get(name, 'float')) for name in columns(plan)]


OUTPUT_OPTIONS = ('--json', '--csv', '--parquet')
"""The per-drop outputs, streamed chunk by chunk."""

SUMMARY_OPTIONS = ('--summary', '--geojson', '--plots')
"""The outputs of the summary, written at the end."""


def output_paths(args):
    """Return ``[(option, path)]`` of every file the run writes (each plot by name)."""
    paths = [(option, getattr(args, option[2:])) for option in OUTPUT_OPTIONS + SUMMARY_OPTIONS
             if option != '--plots' and getattr(args, option[2:])]
    if args.plots:
        paths += [('--plots', os.path.join(args.plots, name)) for name in PLOT_NAMES]
    return paths


class RunOutputs:
    """
    A run's output files, whole or absent: temporary files of an :class:`.OutputSet`.

    Made at the start (so a folder that cannot take them is refused before any work), the
    per-drop files take each chunk's objects as it comes (:meth:`write`), the summary's files
    are written by :meth:`finish`; the caller commits the set then. Every write error is an
    :class:`.OutputError` naming the option and the path.
    """

    def __init__(self, files, args, plan):
        """
        Create the temporary file of every output of ``args`` in ``files``.

        :raises OutputError: when one cannot be made; ParquetUnavailableError without pyarrow.
        """
        self.files = files
        self.paths = dict(output_paths(args))
        self.header = columns(plan)
        self.json = self.csv = self.parquet = self.summary = self.geojson = None
        self.plots = {}
        if args.json:
            self.json = files.stream('--json', args.json)
        if args.csv:
            self.csv_stream = files.stream('--csv', args.csv, newline='')
            self.csv = csv.writer(self.csv_stream)
            self._guard('--csv', self.csv.writerow, self.header)
        if args.parquet:
            from ..parquet import ParquetTable
            stream = files.stream('--parquet', args.parquet, 'wb')
            self.parquet = self._guard('--parquet', ParquetTable, stream, parquet_columns(plan))
            files.on_discard(self.parquet.abort)
        if args.summary:
            self.summary = files.stream('--summary', args.summary)
        if args.geojson:
            self.geojson = files.stream('--geojson', args.geojson)
        if args.plots:
            files.folder('--plots', args.plots)
            self.plots = {name: files.place('--plots', os.path.join(args.plots, name))
                          for name in PLOT_NAMES}

    @property
    def per_drop(self):
        """Return whether any output takes the drops' objects."""
        return bool(self.json or self.csv or self.parquet)

    def _guard(self, option, write, *args, **kwargs):
        """Call ``write(*args)``; an ``OSError`` is the :class:`.OutputError` of ``option``."""
        try:
            return write(*args, **kwargs)
        except OSError as error:
            path = self.paths.get(option, '')
            raise OutputError(option, path, error) from None

    def write(self, chunk, plan):
        """Write the objects of a :class:`.flight.Chunk`'s drops to the per-drop outputs."""
        if not self.per_drop:
            return
        records = chunk.records(plan)
        if self.json:
            self._guard('--json', self.json.write,
                        ''.join(json.dumps(obj) + '\n' for obj in records))
        if self.csv:
            rows = [['' if obj.get(c) is None else obj.get(c) for c in self.header]
                    for obj in records]
            self._guard('--csv', self.csv.writerows, rows)
        if self.parquet:
            self._guard('--parquet', self.parquet.write, records)

    def finish(self, summary, acc, plan):
        """Complete the per-drop files and write the summary's (then commit the set)."""
        if self.parquet:
            self._guard('--parquet', self.parquet.close)
        if self.summary:
            self._guard('--summary', json.dump, summary, self.summary, indent=1)
        if self.geojson:
            impacts = acc.spool.zipped(acc.POINTS)
            bundles = acc.spool.zipped(acc.BUNDLE_POINTS) if acc.bundles > 1 else None
            self._guard('--geojson', write_geojson, self.geojson, summary, impacts,
                        dataclasses.astuple(plan.scenario.drop_zone), plan.target, bundles)
        if self.plots:
            try:
                plot(None, summary, acc, plan.target, paths=self.plots)
            except OSError as error:
                raise OutputError('--plots', self.paths['--plots'], error) from None
