"""
The files ``sim_node``'s parameters name, taken again when they change on disk.

``wind_profile_file`` and ``dispersion_summary_file`` are each a :class:`WatchedFile`: read
when the parameter is set (and at start-up), and again when the file's stamp (inode, size,
modification time) changes, checked by a wall-clock timer every :data:`PERIOD_S`. A file that
no longer reads keeps what the last good one gave, and the node says so in one line.
doc/sim_node.md ("Parameters": ``wind_profile_file``, ``dispersion_summary_file``).
"""

import dataclasses
import os

from para2body_ros.physics import InvalidConfigError
from para2body_ros.physics.landing_ellipse import read_summary
from para2body_ros.ros import parameters
from para2body_ros.ros.conversions import NS

PERIOD_S = 0.5
"""Wall-clock period at which the watched files are checked for a change on disk."""


def file_stamp(path):
    """Return what tells a change of the file at ``path`` (``None``: no path, or no file)."""
    if not path:
        return None
    try:
        stat = os.stat(path)
    except OSError:
        return None
    return (stat.st_ino, stat.st_size, stat.st_mtime_ns)


class WatchedFile:
    """
    What a file gives (:attr:`value`), kept up to date with the file.

    :param what: the file, in a log line (``'wind profile file'``).
    :param short: the value, in a log line (``'wind'``): ``'<short> refused, <keeps>: ...'``.
    :param keeps: what stays after a refusal (``'the last good wind stays'``).
    :param read: ``read(path)`` returns the value of the file at ``path`` (``''``: none); raises
        :class:`~para2body_ros.physics.InvalidConfigError` for a file that cannot be taken.
        The one place the file is read.
    :param logger: the node's logger (``error``).
    :param path: the file at start-up; it is read now, and its error raised.
    :param on_change: ``on_change(path)``, called after :meth:`check` took a changed file.
    """

    def __init__(self, what, short, keeps, read, logger, path, on_change=None):
        self._what, self._short, self._keeps = what, short, keeps
        self._read = read
        self._logger = logger
        self._on_change = on_change
        self.path = path
        self._stamp = file_stamp(path)
        self.value = read(path)

    def take(self, path, refusal=None):
        """
        Read the file at ``path`` now (its parameter was set); return whether it was taken.

        :param refusal: how a refusal's log line starts (default: ``'<short> refused'``); the
            value stays as it was then.
        """
        self.path = path
        self._stamp = file_stamp(path)
        try:
            self.value = self._read(path)
        except InvalidConfigError as exc:
            self._logger.error(f'{refusal or self._short + " refused"}, {self._keeps}: {exc}')
            return False
        return True

    def check(self):
        """Take the file again if it changed on disk since it was read (a wall-clock timer)."""
        path = self.path
        if not path or file_stamp(path) == self._stamp:
            return
        if self.take(path, f"{self._what} '{path}' changed and is refused"):
            if self._on_change is not None:
                self._on_change(path)


class NodeFiles:
    """
    The files of a ``sim_node``: the wind profile, flown in, and the dispersion summary, drawn.

    :param node: the node (its ``settings`` and logger).
    :param runs: its :class:`~.run.Runs` (a changed wind profile is flown from the next step).
    :param scene: its :class:`~.scene.Scene` (the summary's ellipses are drawn in it).
    :raises InvalidConfigError: for a file that cannot be taken at start-up.

    :meth:`check` is the node's wall-clock timer callback (every :data:`PERIOD_S`).
    """

    def __init__(self, node, runs, scene):
        self._node, self._runs, self._scene = node, runs, scene
        settings, logger = node.settings, node.get_logger()
        self.wind = WatchedFile('wind profile file', 'wind', 'the last good wind stays',
                                self._read_wind, logger, settings.wind_profile_file,
                                self._wind_changed)
        self.dispersion = WatchedFile(
            'dispersion summary file', 'dispersion summary', 'the last good ellipses stay',
            read_dispersion, logger, settings.dispersion_summary_file,
            self._dispersion_changed)
        scene.set_ellipses(self.dispersion.value)

    def take(self, names):
        """Take the files of a batch of changed parameters; return whether the wind changed."""
        settings = self._node.settings
        wind = bool(names & parameters.WIND_NAMES) and self.wind.take(settings.wind_profile_file)
        if 'dispersion_summary_file' in names and self.dispersion.take(
                settings.dispersion_summary_file):
            self._scene.set_ellipses(self.dispersion.value)
        return wind

    def check(self):
        """Take each file again if it changed on disk."""
        self.wind.check()
        self.dispersion.check()

    def _read_wind(self, path):
        values = dataclasses.asdict(self._node.settings)
        return parameters.wind_of({**values, 'wind_profile_file': path})

    def _wind_changed(self, path):
        self._node.get_logger().info(f"wind profile file '{path}' changed: flying in it from "
                                     f't = {self._runs.now_ns / NS:.3f} s')
        self._runs.fly_new_wind({'wind_profile_file': path}, 'file changed')

    def _dispersion_changed(self, path):
        self._scene.set_ellipses(self.dispersion.value)
        self._node.get_logger().info(f"dispersion summary file '{path}' changed: its landing "
                                     'ellipses are drawn')


def read_dispersion(path):
    """
    Return the landing ellipses of a dispersion summary file, 1 sigma first; ``()`` for ''.

    :raises DispersionFileError: (an ``InvalidConfigError``) for a file that cannot be drawn.
    """
    return read_summary(path) if path else ()
