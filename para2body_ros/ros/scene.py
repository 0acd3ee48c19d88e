"""
The scene ``sim_node`` draws in ``markers`` after the bodies: target, CARP, landing, ellipses.

A CARP published on ``carp`` (carp_release's latched ``PointStamped``) stays across runs; the
landing point is the run's own. The landing ellipses of a dispersion study
(``dispersion_summary_file``) are about its planned release point, so they are drawn once a
release point is known: the CARP received, then the run's own release. doc/sim_node.md
(``markers``).
"""

from para2body_ros.ros import guards, parameters

CARP_EXTENT_M = 10.0 * parameters.MAP_EXTENT_M
"""Largest |x|, |y| or |z| of a CARP taken from ``carp`` (as carp_release's poses), m."""


class Scene:
    """
    The scene markers of the current run, handed to its packer (:class:`~.cdr.StatePacker`).

    :param ellipses: the study's landing ellipses about its planned release point
        (:class:`~para2body_ros.physics.landing_ellipse.LandingEllipse`, 1 sigma first).
    """

    def __init__(self, ellipses=()):
        self._shown = {}  # 'carp' and 'landing', once known
        self._ellipses = tuple(ellipses)
        self._release_point = None
        self._packer = None
        self._target = None

    def new_run(self, packer, target):
        """Draw into a new run's ``packer``: no landing, no release point; the CARP stays."""
        self._packer, self._target = packer, target
        self._shown.pop('landing', None)
        self._release_point = None
        self._draw()

    def released(self, point):
        """Draw the ellipses about the run's release point ``(x, y)`` from now on."""
        self._release_point = point
        self._draw()

    def landed(self, point):
        """Draw the landing point ``(x, y)``."""
        self._draw(landing=point)

    def set_ellipses(self, ellipses):
        """Draw a dispersion study's landing ellipses instead of the last ones."""
        self._ellipses = tuple(ellipses)
        self._draw()

    def on_carp(self, msg):
        """
        Draw a CARP received on ``carp`` (a ``PointStamped`` in ``map``).

        :raises guards.InputError: for a point that is not finite or beyond
            :data:`CARP_EXTENT_M`, or a stamp below zero (the last good CARP stays).
        """
        guards.stamp_ns(msg.header.stamp, 'header.stamp')
        self._draw(carp=guards.point(msg.point, 'point', CARP_EXTENT_M))

    def placed_ellipses(self):
        """
        Return the landing ellipses about the release point, ``()`` while it is unknown.

        A study's landing points are from the ground point below its planned release point:
        the run's release point once released, before that the CARP received on ``carp``
        (where carp_release will release).
        """
        anchor = self._release_point
        if anchor is None and self._shown.get('carp') is not None:
            anchor = self._shown['carp'][:2]
        if anchor is None:
            return ()
        x, y = anchor
        return tuple((x + e.east, y + e.north, e.semi_major, e.semi_minor, e.yaw)
                     for e in self._ellipses)

    def _draw(self, **changes):
        self._shown.update(changes)
        if self._packer is not None:
            self._packer.set_scene(target=self._target, ellipses=self.placed_ellipses(),
                                   **self._shown)
