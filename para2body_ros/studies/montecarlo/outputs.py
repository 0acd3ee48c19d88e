"""
The output files of a run: the per-drop table (JSON lines, CSV, Parquet) and the GeoJSON.

The per-drop outputs stream chunk by chunk, in drop order (:func:`columns` of the plan); the
GeoJSON of the impact points and the ellipses is written from the spooled points at the end.
"""

import json
import math
import os

import numpy as np

from .flight import columns
from ...physics.geodesy import LocalTangentPlane


def _ellipse_ring(centre, e, steps=72):
    """Return the (east, north) ring of an :func:`ellipse` about ``centre``, closed."""
    a = np.radians(e['orientation_deg_from_east'])
    s = np.linspace(0.0, 2.0 * math.pi, steps + 1)
    u = e['semi_major_m'] * np.cos(s)
    v = e['semi_minor_m'] * np.sin(s)
    return (centre[0] + u * math.cos(a) - v * math.sin(a),
            centre[1] + u * math.sin(a) + v * math.cos(a))


def geojson_features(summary, impacts, origin, target=None):
    """
    Yield the GeoJSON features: impact points, ellipses, mean point, target, release point.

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

    for drops_landed, east, north in impacts:
        for drop, x, y, xy in zip(drops_landed, east, north, lonlat(east, north)):
            yield {'type': 'Feature', 'geometry': {'type': 'Point', 'coordinates': xy},
                   'properties': {'kind': 'impact', 'drop': int(drop), 'east_m': float(x),
                                  'north_m': float(y)}}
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


def write_geojson(stream, summary, impacts, origin, target=None):
    """Write the FeatureCollection of :func:`geojson_features` to ``stream``, one by one."""
    stream.write('{"type": "FeatureCollection", "features": [')
    for k, feature in enumerate(geojson_features(summary, impacts, origin, target)):
        stream.write((', ' if k else '') + json.dumps(feature))
    stream.write(']}')


def parquet_columns(plan):
    """Return the Parquet columns ``[(name, kind)]``: :func:`columns`, each with its type."""
    kinds = {'drop': 'int', 'case': 'int', 'reef_time_clamped': 'bool', 'status': 'string',
             'error': 'string', 'momentum_form': 'string', 'class': 'string'}
    return [(name, kinds.get(name, 'float')) for name in columns(plan)]


OUTPUT_OPTIONS = ('--json', '--csv', '--parquet')
"""The per-drop outputs, streamed chunk by chunk."""


def open_outputs(parser, args, plan):
    """Open the per-drop outputs and check the others' folders; refuse in one line."""
    outputs = {}

    def refuse(message):
        discard(outputs, args)
        parser.error(message)
    for option in OUTPUT_OPTIONS:
        path = getattr(args, option[2:])
        if not path:
            continue
        mode, newline = {'--json': ('w', None), '--csv': ('w', ''), '--parquet': ('wb', None)}[
            option]
        try:
            outputs[option] = open(path, mode, newline=newline)
        except OSError as error:
            refuse(f'{option}: cannot write {path!r}: {error.strerror}')
        if option == '--parquet':
            from ..parquet import ParquetTable, ParquetUnavailableError
            try:
                outputs[option] = ParquetTable(outputs[option], parquet_columns(plan))
            except ParquetUnavailableError as error:
                refuse(f'--parquet: {error} (pip install -r requirements.txt)')
    for option, path in (('--geojson', args.geojson), ('--summary', args.summary)):
        if path:
            folder = os.path.dirname(os.path.abspath(path))
            if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
                refuse(f'{option}: cannot write {path!r}: no writable folder {folder!r}')
    return outputs


def discard(outputs, args):
    """Close and remove the output files opened before a refusal (nothing written half)."""
    for option, stream in list(outputs.items()):
        try:
            stream.close()
        except OSError:
            pass
        try:
            os.remove(getattr(args, option[2:]))
        except OSError:
            pass
    outputs.clear()
