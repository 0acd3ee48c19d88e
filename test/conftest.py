"""
Shared fixtures of the para2body_ros tests.

Every test runs with DDS kept on this machine: the autouse fixture :func:`ros_isolation` sets
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and gives each test its own ``ROS_DOMAIN_ID`` in
``os.environ``, so in-process nodes and every subprocess a test starts see only that test's
peers. Tests import the *installed* package (run ``<venv>/bin/pytest`` from the repository root,
as ``make test`` does, or ``colcon test``): :mod:`helpers.env` takes the source tree off
``sys.path`` and finds the executables and data of the installation under test.

Fixtures for tests:

``ros_env``
    A copy of ``os.environ`` for subprocesses, as a user's shell would have it
    (``AMENT_PREFIX_PATH`` starts with the installation under test and includes the venv; see
    :func:`helpers.env.make_ros_env`).
``run_exe``
    Run a program (a name resolved by :func:`helpers.env.executable`, or a path) with a timeout
    and captured text output; returns a :class:`RunResult` (``.check()`` asserts the exit code,
    ``str()`` shows everything for an assertion message).
"""

import itertools
import os
from pathlib import Path
import subprocess

from helpers.env import DEFAULT_TIMEOUT_S, executable, make_ros_env, PACKAGE_PREFIX
import pytest

# ROS_DOMAIN_IDs 1..100: clear of the default 0 and inside the range ROS 2 recommends on Linux
# (higher ids run into the ephemeral port range). The offset spreads concurrent pytest runs on
# one machine over different ids; set P2B_TEST_DOMAIN_OFFSET to make the ids reproducible.
DOMAIN_ID_FIRST = 1
DOMAIN_ID_COUNT = 100
_DOMAIN_OFFSET = int(os.environ.get('P2B_TEST_DOMAIN_OFFSET', os.getpid()))
_test_index = itertools.count()


def pytest_report_header(config):
    """Name the installation under test in pytest's header."""
    import para2body_ros
    return [f'para2body_ros under test: {PACKAGE_PREFIX} '
            f'(module {Path(para2body_ros.__file__).parent})']


@pytest.fixture(autouse=True)
def ros_isolation(monkeypatch, tmp_path):
    """
    Keep DDS on loopback and give this test a ROS_DOMAIN_ID of its own.

    Also makes the test's temporary directory the working directory and points ``ROS_LOG_DIR``
    there, so nothing a test writes to a relative path (run logs, ROS logs) lands in the source
    tree or the home directory. Environment and working directory are restored afterwards.

    :returns: the ROS_DOMAIN_ID of this test (an int).
    """
    domain_id = DOMAIN_ID_FIRST + (_DOMAIN_OFFSET + next(_test_index)) % DOMAIN_ID_COUNT
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    monkeypatch.delenv('ROS_LOCALHOST_ONLY', raising=False)  # deprecated; conflicts with range
    monkeypatch.delenv('ROS_STATIC_PEERS', raising=False)
    monkeypatch.setenv('ROS_LOG_DIR', str(tmp_path / 'ros_log'))
    monkeypatch.chdir(tmp_path)
    return domain_id


@pytest.fixture
def ros_env(ros_isolation):
    """Return the subprocess environment of :func:`make_ros_env` for this test."""
    return make_ros_env()


class RunResult(subprocess.CompletedProcess):
    """A finished process whose ``str()`` shows command, exit code and output."""

    def __str__(self):
        """Return the command, exit code, stdout and stderr, for assertion messages."""
        return (f'command: {self.args}\nexit code: {self.returncode}\n'
                f'stdout:\n{self.stdout}\nstderr:\n{self.stderr}')

    def check(self, returncode=0):
        """
        Fail the test unless the process exited with ``returncode``.

        :param returncode: the expected exit code.
        :returns: this result, for chaining.
        """
        assert self.returncode == returncode, str(self)
        return self


@pytest.fixture
def run_exe(ros_isolation, tmp_path):
    """
    Return a function running a program the way a user would, with a timeout.

    ``run_exe(cmd, *, env=None, cwd=None, timeout=DEFAULT_TIMEOUT_S, stdin_text=None)``:
    ``cmd`` is a list whose first item is a path or a program's name (an executable of the
    installation under test, or a tool such as ``ruff``: :func:`helpers.env.executable`);
    ``env`` defaults to :func:`make_ros_env`; ``cwd`` defaults to the test's temporary
    directory (never the source tree, so ``python -c`` cannot import it). Output is captured as
    text. A timeout fails the test with the output seen so far. Returns a :class:`RunResult`;
    the exit code is not checked: call ``.check()`` or assert with ``str(result)`` as message.
    """
    def run(cmd, *, env=None, cwd=None, timeout=DEFAULT_TIMEOUT_S, stdin_text=None):
        cmd = [str(c) for c in cmd]
        if os.sep not in cmd[0]:
            cmd[0] = str(executable(cmd[0]))
        try:
            done = subprocess.run(
                cmd, env=make_ros_env() if env is None else env,
                cwd=str(tmp_path if cwd is None else cwd), input=stdin_text, text=True,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, timeout=timeout, check=False)
        except subprocess.TimeoutExpired as exc:
            pytest.fail(f'timed out after {timeout} s: {cmd}\n'
                        f'stdout:\n{_text(exc.stdout)}\nstderr:\n{_text(exc.stderr)}')
        return RunResult(done.args, done.returncode, done.stdout, done.stderr)
    return run


def _text(data):
    if isinstance(data, bytes):
        return data.decode(errors='replace')
    return data or ''
