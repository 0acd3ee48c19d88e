"""
Both install paths serve ``ros2 run``: a plain ``pip install .`` and ``colcon build``.

``ros2run`` (not on PyPI) finds ``<exe>`` as the executable file of that name under
``<prefix>/lib/<package>/``, ``<prefix>`` being the package's prefix in the ament index, and
executes it directly; :func:`ros2_run_path` does the same lookup. Each test runs every console
script of the distribution, so a new entry in setup.py is covered without editing this file.
"""

import importlib.metadata
import os
from pathlib import Path
import shlex
import shutil
import sys
import sysconfig
import xml.etree.ElementTree as ElementTree

from ament_index_python.packages import get_package_prefix

PACKAGE = 'para2body_ros'
REPO = Path(__file__).resolve().parents[1]
WRAPPER_MARKER = 'para2body_ros pip wrapper'  # as written by setup.py
# Not copied into the colcon workspace: what a fresh clone does not have.
_NOT_SOURCE = ('.git', 'build', 'install', 'log', '__pycache__', '*.egg-info', '.pytest_cache',
               '.ruff_cache', 'runs')


def console_scripts(dist):
    """Return the console-script names of a distribution, sorted."""
    return sorted(ep.name for ep in dist.entry_points if ep.group == 'console_scripts')


def ros2_run_path(prefix, executable):
    """
    Find ``executable`` as ``ros2 run`` does, under ``<prefix>/lib/<package>/``.

    :param prefix: the package's prefix from the ament index.
    :param executable: the executable's name.
    :returns: its path; the test fails unless exactly one executable file has that name.
    """
    found = []
    for dirpath, dirnames, filenames in os.walk(Path(prefix) / 'lib' / PACKAGE):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith('.'))
        found += [Path(dirpath) / f for f in filenames
                  if f == executable and os.access(Path(dirpath) / f, os.X_OK)]
    assert len(found) == 1, f'ros2 run would find {found} for {executable} under {prefix}'
    return found[0]


def repo_config_files():
    """Return the repository's ``config/`` files, relative to it, sorted."""
    root = REPO / 'config'
    return sorted(p.relative_to(root) for p in root.rglob('*') if p.is_file())


def assert_share_complete(share):
    """Check ``share/para2body_ros`` holds package.xml and every file of ``config/``."""
    assert (share / 'package.xml').read_bytes() == (REPO / 'package.xml').read_bytes()
    expected = repo_config_files()
    assert expected, f'{REPO / "config"} has no files'
    for relative in expected:
        installed = share / 'config' / relative
        assert installed.is_file(), f'{installed} is missing'
        assert installed.read_bytes() == (REPO / 'config' / relative).read_bytes(), (
            f'{installed} differs from the repository copy')


def test_imports_resolve_to_the_installed_package():
    """The tests exercise the installed package, never the source tree beside them."""
    import para2body_ros
    location = Path(para2body_ros.__file__).resolve()
    assert (REPO / PACKAGE) not in location.parents, (
        f'para2body_ros was imported from the source tree ({location}); run the tests with '
        '<venv>/bin/pytest after a non-editable install, as `make test` does')
    assert location.parent == Path(sysconfig.get_paths()['purelib']).resolve() / PACKAGE


def test_pip_install_serves_ros2_run(monkeypatch, run_exe):
    """After ``pip install .``, with AMENT_PREFIX_PATH=<venv>, every executable runs."""
    monkeypatch.setenv('AMENT_PREFIX_PATH', sys.prefix)
    prefix = Path(get_package_prefix(PACKAGE))
    assert prefix.resolve() == Path(sys.prefix).resolve()

    dist = importlib.metadata.distribution(PACKAGE)
    scripts = console_scripts(dist)
    assert scripts, f'{PACKAGE} declares no console scripts'
    installed = sorted(p.name for p in (prefix / 'lib' / PACKAGE).iterdir())
    assert installed == scripts, 'lib/para2body_ros/ must hold exactly the console scripts'

    for name in scripts:
        wrapper = ros2_run_path(prefix, name)
        assert WRAPPER_MARKER in wrapper.read_text()
        run_exe([wrapper, '--help']).check()
        run_exe([prefix / 'bin' / name, '--help']).check()

    assert_share_complete(prefix / 'share' / PACKAGE)
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()


def _copy_source(destination):
    """Copy the repository as a fresh clone would have it (no venvs, no build trees)."""
    def ignore(directory, names):
        skipped = set(shutil.ignore_patterns(*_NOT_SOURCE)(directory, names))
        return skipped | {n for n in names if (Path(directory) / n / 'pyvenv.cfg').exists()}
    shutil.copytree(REPO, destination, ignore=ignore)


def test_colcon_build_serves_ros2_run(tmp_path, run_exe, ros_env):
    """``colcon build`` of the package; after sourcing the install, every executable runs."""
    source = tmp_path / 'ws' / 'src' / PACKAGE
    _copy_source(source)
    build, install, log = (tmp_path / 'ws' / d for d in ('build', 'install', 'log'))
    env = dict(ros_env, COLCON_HOME=str(tmp_path / 'colcon_home'))
    run_exe([
        'colcon', '--log-base', log, 'build', '--base-paths', source.parent,
        '--build-base', build, '--install-base', install,
        '--event-handlers', 'console_cohesion+', 'desktop_notification-', 'terminal_title-',
    ], env=env, cwd=tmp_path / 'ws', timeout=300).check()

    prefix = install / PACKAGE
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    scripts = console_scripts(next(importlib.metadata.distributions(name=PACKAGE, path=[site])))
    assert scripts, f'{PACKAGE} declares no console scripts'

    # As a user of a Jazzy install would: source the workspace, resolve the package's prefix
    # through the ament index, run <prefix>/lib/<package>/<exe> (here with the venv standing in
    # for /opt/ros/jazzy, hence AMENT_PREFIX_PATH=<venv>).
    python = shlex.quote(sys.executable)
    query = ('from ament_index_python.packages import get_package_prefix; import para2body_ros; '
             f'print(get_package_prefix({PACKAGE!r})); print(para2body_ros.__file__)')
    script = '\n'.join([
        'set -e',
        f'export AMENT_PREFIX_PATH={shlex.quote(sys.prefix)}',
        f'source {shlex.quote(str(install / "setup.bash"))}',
        f'{python} -c {shlex.quote(query)}',
    ])
    shown = run_exe(['/bin/bash', '-c', script], env=env).check().stdout.split()
    assert Path(shown[0]) == prefix, shown
    assert prefix in Path(shown[1]).parents, f'imported {shown[1]}, not the colcon install'

    for name in scripts:
        executable = ros2_run_path(prefix, name)
        assert WRAPPER_MARKER not in executable.read_text(), (
            f'{executable} is the pip wrapper; colcon must install the real script there')
        sourced = script + f'\n{shlex.quote(str(executable))} --help'
        run_exe(['/bin/bash', '-c', sourced], env=env).check()

    assert_share_complete(prefix / 'share' / PACKAGE)
    assert not (prefix / 'bin').exists(), 'colcon must not install scripts into bin/'


def test_package_xml_matches_the_installed_distribution():
    """package.xml is format 3, ament_python, and agrees with setup.py on name and version."""
    manifest = ElementTree.parse(REPO / 'package.xml').getroot()
    assert manifest.get('format') == '3'
    assert manifest.findtext('name') == PACKAGE
    assert manifest.findtext('version') == importlib.metadata.version(PACKAGE)
    assert manifest.find('export/build_type').text == 'ament_python'
