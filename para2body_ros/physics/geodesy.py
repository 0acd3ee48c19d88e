"""
The drop zone's ``map`` on the WGS-84 ellipsoid: map points to latitude and longitude and back.

``map`` is the local tangent plane (ENU: x east, y north, z up) at the drop zone's origin, taken
as equirectangular with the WGS-84 radii of curvature at the origin's latitude (meridian M,
prime vertical N): latitude = lat0 + y / M, longitude = lon0 + x / (N cos lat0), altitude =
h0 + z. Over a drop zone of tens of kilometres this is good to centimetres (the plane's
curvature and the change of the radii with latitude are neglected). Standard library only.
"""

import math

WGS84_A = 6378137.0
"""Semi-major axis of the WGS-84 ellipsoid, m."""

WGS84_E2 = 6.69437999014e-3
"""First eccentricity squared of the WGS-84 ellipsoid."""

_POLE_RADIUS_M = 1e-6
"""Below this radius of the parallel (at a pole) longitude is not defined: it is the origin's."""


class LocalTangentPlane:
    """
    The drop zone's ``map`` on the WGS-84 ellipsoid (module docstring).

    :param origin: (latitude deg, longitude deg, ellipsoidal height m) of the map origin.
    """

    def __init__(self, origin):
        self.origin = tuple(float(v) for v in origin)
        lat0 = self.origin[0]
        s2 = math.sin(math.radians(lat0)) ** 2
        meridian = WGS84_A * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2) ** 1.5
        across = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s2) * math.cos(math.radians(lat0))
        self.meridian_radius = meridian
        self.parallel_radius = across
        self._deg_per_north_m = math.degrees(1.0 / meridian)
        self._deg_per_east_m = math.degrees(1.0 / across) if across > _POLE_RADIUS_M else 0.0

    def geodetic(self, x, y, z=0.0):
        """Return ``(latitude, longitude, altitude)`` (deg, deg, m) of the map point."""
        lat0, lon0, h0 = self.origin
        lon = lon0 + x * self._deg_per_east_m
        if not -180.0 <= lon <= 180.0:
            lon = (lon + 180.0) % 360.0 - 180.0
        return lat0 + y * self._deg_per_north_m, lon, h0 + z

    def local(self, latitude, longitude, altitude=None):
        """
        Return the map point ``(x, y, z)`` of a geodetic position (inverse of :meth:`geodetic`).

        The longitude difference is taken the short way round (across the antimeridian too);
        ``altitude`` ``None`` gives z = 0 (on the ground plane).
        """
        lat0, lon0, h0 = self.origin
        y = (latitude - lat0) / self._deg_per_north_m
        if self._deg_per_east_m == 0.0:
            x = 0.0
        else:
            dlon = (longitude - lon0 + 180.0) % 360.0 - 180.0
            x = dlon / self._deg_per_east_m
        z = 0.0 if altitude is None else altitude - h0
        return x, y, z
