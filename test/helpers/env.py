"""
The installation under test, and the environment of the subprocesses the tests start.

The suite tests the installation of para2body_ros that it imports: a pip venv (``make test``) or
a colcon install (``colcon test``, whose environment puts the install first on ``PYTHONPATH``
and ``AMENT_PREFIX_PATH``). Its executables and data files are found as ROS finds them, through
the ament index of that environment (``<prefix>/lib/para2body_ros/<exe>``, as ``ros2 run``
does, and ``<prefix>/share/para2body_ros``), never beside ``sys.executable``.
"""

import os
from pathlib import Path
import shutil
import sys
import sysconfig

PACKAGE = 'para2body_ros'
REPO = Path(__file__).resolve().parents[2]

# `python -m pytest` (how `colcon test` runs the suite, from the source directory) puts the
# working directory first on sys.path: take the source tree off it before anything imports
# para2body_ros, so the tests exercise the installation, never the sources beside them.
sys.path[:] = [p for p in sys.path if Path(p or os.curdir).resolve() != REPO]

# Startup allowance: every Python start in a ROS-wheels venv re-executes itself once
# (ros_wheels_bootstrapper sets LD_LIBRARY_PATH), and rclpy imports are slow on 2 cores.
DEFAULT_TIMEOUT_S = 120.0

# Where the tools running the tests live (ruff, colcon): the venv of this interpreter.
TOOLS_BIN = Path(sys.executable).parent


def ament_prefixes():
    """
    Return the prefixes the ament index is searched in, in order.

    ``AMENT_PREFIX_PATH`` first; then ``sys.prefix``, which the README's pip-venv set-up adds
    (the ROS wheels do not set ``AMENT_PREFIX_PATH``).
    """
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        prefixes.append(sys.prefix)
    return [Path(p) for p in prefixes]


def find_package_prefix():
    """
    Return the prefix of the installation under test, from the ament index.

    :raises RuntimeError: if no prefix holds the package, or if the first one is not where
        ``import para2body_ros`` comes from (two installations mixed up).
    """
    marker = Path('share', 'ament_index', 'resource_index', 'packages', PACKAGE)
    found = [p for p in ament_prefixes() if (p / marker).is_file()]
    if not found:
        raise RuntimeError(
            f'{PACKAGE} is in no ament index of {os.pathsep.join(map(str, ament_prefixes()))}: '
            'install it (`make install`) or source the colcon install (`source '
            'install/setup.bash`) before running the tests')
    import para2body_ros
    module = Path(para2body_ros.__file__).absolute()
    roots = import_roots(found[0])
    if module.parent.parent not in roots and module.resolve().parent.parent not in roots:
        raise RuntimeError(
            f'the tests import {PACKAGE} from {module.parent}, but the ament index resolves it '
            f'to {found[0]}: the executables and data would belong to another installation')
    return found[0]


def import_roots(prefix):
    """
    Return the directories an installation under ``prefix`` imports packages from.

    Its ``site-packages``, and the directories a develop install links there (``*.pth`` and
    ``*.egg-link`` files, as ``colcon build --symlink-install`` writes them).
    """
    where = {'base': str(prefix), 'platbase': str(prefix)}
    site = Path(sysconfig.get_path('purelib', vars=where))
    roots = {site, site.resolve()}
    for link in [*site.glob('*.pth'), *site.glob('*.egg-link')]:
        for line in link.read_text(errors='replace').splitlines():
            if line.strip() and not line.startswith(('#', 'import ', '.')):
                roots.update({Path(line.strip()).absolute(), Path(line.strip()).resolve()})
    return roots


PACKAGE_PREFIX = find_package_prefix()
PACKAGE_LIB = PACKAGE_PREFIX / 'lib' / PACKAGE
PACKAGE_SHARE = PACKAGE_PREFIX / 'share' / PACKAGE
CONFIG_DIR = PACKAGE_SHARE / 'config'


def executable(name):
    """
    Return the path of a program as a user's shell would run it.

    An executable of the package is ``<prefix>/lib/para2body_ros/<name>`` of the installation
    under test (what ``ros2 run para2body_ros <name>`` runs); any other program (``ruff``,
    ``colcon``) is taken from the venv running the tests, else from ``PATH``.

    :param name: the program's name.
    :returns: its path.
    :raises FileNotFoundError: if there is no such program.
    """
    for candidate in (PACKAGE_LIB / name, TOOLS_BIN / name):
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(
            f'{name!r} is neither in {PACKAGE_LIB} nor in {TOOLS_BIN} nor on PATH (the '
            'development tools come with `pip install -r requirements-dev.txt`)')
    return Path(found)


def make_ros_env(**overrides):
    """
    Return a copy of ``os.environ`` for a subprocess, as a user's shell would have it.

    ``AMENT_PREFIX_PATH`` starts with the prefix of the installation under test and ends with
    ``sys.prefix`` (the README's pip-venv set-up), and the bootstrapper's guard variable is
    dropped, so a child Python re-executes itself with the library path of its own venv exactly
    as when started from a shell.

    :param overrides: variables to set; a value of ``None`` removes the variable.
    :returns: the environment, a new dict.
    """
    env = dict(os.environ)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    prefixes = [str(PACKAGE_PREFIX)]
    prefixes += [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(dict.fromkeys(prefixes))
    for name, value in overrides.items():
        if value is None:
            env.pop(name, None)
        else:
            env[name] = str(value)
    return env
