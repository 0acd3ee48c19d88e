"""Locate the package's installed data (``share/para2body_ros``) without importing ROS."""

import functools
import os
from pathlib import Path
import sys

PACKAGE = 'para2body_ros'


@functools.lru_cache(maxsize=None)
def share_dir():
    """
    Return the package's share directory, holding ``package.xml`` and ``config/``.

    Looked up, in order: the source tree this module sits in (a checkout), the ament index
    (``AMENT_PREFIX_PATH``, as after ``colcon build`` or with a pip venv exported), and
    ``<sys.prefix>/share/para2body_ros`` (a plain ``pip install .``).

    :raises FileNotFoundError: when none of them has the package's data.
    """
    source = Path(__file__).resolve().parent.parent
    candidates = [source]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)))
    except Exception:  # noqa: BLE001 - not installed, or the index has no such package
        pass
    candidates.append(Path(sys.prefix) / 'share' / PACKAGE)
    for candidate in candidates:
        if (candidate / 'package.xml').is_file() and (candidate / 'config').is_dir():
            return candidate
    raise FileNotFoundError(
        f'cannot find the {PACKAGE} data (package.xml, config/) in any of: '
        + os.pathsep.join(str(c) for c in candidates))


def config_path(name):
    """Return the path of a file under the package's ``config/`` directory."""
    return share_dir() / 'config' / name
