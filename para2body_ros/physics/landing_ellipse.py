"""
The landing ellipses of a dispersion study, read back from its summary file.

``montecarlo --summary PATH`` writes, among the figures of a Monte Carlo dispersion, the mean
point of impact and the 1, 2 and 3-sigma ellipses of the landing points in ``map`` (east,
north). :func:`read_summary` reads those back, checked, for ``sim_node`` to draw on the ground
(its ``dispersion_summary_file`` parameter; doc/foxglove.md, "Landing ellipse"). No ROS.
"""

import dataclasses
import math

from para2body_ros import user_files
from para2body_ros.physics.errors import ConfigFileError
from para2body_ros.physics.scenario import MAP_EXTENT_M  # |east|, |north|, semi-axes at most

MAX_ELLIPSES = 32
"""Most ellipses a summary may hold (``montecarlo`` writes the 1, 2 and 3-sigma ones)."""


@dataclasses.dataclass(frozen=True)
class LandingEllipse:
    """
    One k-sigma ellipse of the landing points, in ``map``.

    :ivar sigma: k.
    :ivar east: east of its centre (the mean point of impact), m.
    :ivar north: north of its centre, m.
    :ivar semi_major: semi-major axis, m.
    :ivar semi_minor: semi-minor axis, m.
    :ivar yaw: direction of the major axis, rad counter-clockwise from east (ENU yaw).
    :ivar probability: that of a bivariate normal inside it.
    """

    sigma: float
    east: float
    north: float
    semi_major: float
    semi_minor: float
    yaw: float
    probability: float


class DispersionFileError(ConfigFileError):
    """A dispersion summary file cannot be read or lacks the ellipses; one line, naming it."""

    def __init__(self, path, problem, where=''):
        """
        Describe what is wrong with the file, in one line.

        :param path: the file.
        :param problem: what is wrong and what is accepted, as a phrase.
        :param where: the place in it ('line 3 column 2'), or '' for the whole file.
        """
        self.where = where
        place = f'{path}, {where}' if where else f'{path}'
        super().__init__('dispersion_summary_file', path, problem,
                         f'dispersion summary {place}: {problem}')


_HINT = 'accepted: the JSON of montecarlo --summary, with at least 2 drops landed'


def read_summary(path):
    """
    Return the landing ellipses of a ``montecarlo --summary`` file, smallest first.

    Read by :mod:`para2body_ros.user_files`: a regular file of at most
    :data:`~para2body_ros.user_files.MAX_DOCUMENT_BYTES`, nested at most
    :data:`~para2body_ros.user_files.MAX_DEPTH` deep; at most :data:`MAX_ELLIPSES` ellipses.

    :raises DispersionFileError: for a file that cannot be read, is not JSON, or lacks the
        mean point of impact or the ellipses, or holds a value that is not a finite number in
        range; the message names the file and the key.
    """
    try:
        summary = user_files.load_json(path)
    except user_files.UserFileError as error:
        raise DispersionFileError(path, f'{error.problem}; {_HINT}', error.where) from None
    if not isinstance(summary, dict):
        raise DispersionFileError(path, f'holds {user_files.kind_of(summary)}, not an object; '
                                  f'{_HINT}')
    mean = summary.get('mean_point_of_impact_m')
    if not isinstance(mean, dict):
        raise DispersionFileError(path, f"has no 'mean_point_of_impact_m'; {_HINT}")
    east = _number(path, mean, 'east', 'mean_point_of_impact_m', MAP_EXTENT_M)
    north = _number(path, mean, 'north', 'mean_point_of_impact_m', MAP_EXTENT_M)
    ellipses = summary.get('ellipses')
    if not isinstance(ellipses, list) or not ellipses:
        raise DispersionFileError(path, f"has no 'ellipses' (a non-empty list); {_HINT}")
    if len(ellipses) > MAX_ELLIPSES:
        raise DispersionFileError(path, f"'ellipses' holds {len(ellipses)}: accepted at most "
                                  f'{MAX_ELLIPSES}')
    out = []
    for i, e in enumerate(ellipses):
        where = f'ellipses[{i}]'
        if not isinstance(e, dict):
            raise DispersionFileError(path, f'{where} is not an object; {_HINT}')
        sigma = _number(path, e, 'sigma', where, 10.0, low=0.0, closed=False)
        major = _number(path, e, 'semi_major_m', where, MAP_EXTENT_M)
        minor = _number(path, e, 'semi_minor_m', where, major)
        yaw = _number(path, e, 'orientation_deg_from_east', where, 360.0, low=-360.0)
        probability = (_number(path, e, 'probability', where, 1.0) if 'probability' in e
                       else 1.0 - math.exp(-0.5 * sigma * sigma))
        out.append(LandingEllipse(sigma=sigma, east=east, north=north, semi_major=major,
                                  semi_minor=minor, yaw=math.radians(yaw),
                                  probability=probability))
    return tuple(sorted(out, key=lambda ellipse: ellipse.sigma))


def _number(path, mapping, key, where, high, low=None, closed=True):
    """Return ``mapping[key]``, a finite number in [low, high] (low: 0, or -high for a point)."""
    if low is None:
        low = -high if where == 'mean_point_of_impact_m' else 0.0
    value = mapping.get(key)
    name = f'{where}.{key}'
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        shown = 'missing' if key not in mapping else f'{user_files.shown(value)}, not a number'
        raise DispersionFileError(path, f'{name} is {shown}; {_HINT}')
    bracket = '[' if closed else '('
    accepted = f'accepted {bracket}{low:g}, {high:g}]'
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number) or number > high or number < low or (
            not closed and number == low):
        raise DispersionFileError(
            path, f'{name} = {user_files.shown(value)} is out of range: {accepted}')
    return number
