"""The data files of the installation under test: ``share/para2body_ros`` and its ``config/``."""

from helpers.env import PACKAGE_SHARE


def share_dir():
    """
    Return the share directory of the installation under test (``package.xml``, ``config/``).

    :raises FileNotFoundError: when it holds no ``package.xml`` and ``config/``.
    """
    if not ((PACKAGE_SHARE / 'package.xml').is_file() and (PACKAGE_SHARE / 'config').is_dir()):
        raise FileNotFoundError(f'{PACKAGE_SHARE} holds no package.xml and config/: install the '
                                'package (`make install`)')
    return PACKAGE_SHARE


def config_path(name):
    """Return the path of a file under the installation's ``config/`` directory."""
    return share_dir() / 'config' / name
