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


# The system tier: tests of whole installations and processes (colcon, a fresh venv, HIL runs of
# both nodes, the Foxglove server process, Dask clusters, SIGKILL/SIGINT, fuzz campaigns) and the
# few long sweeps. `make check` leaves them out (`-m "not system"`); `make test` runs everything.
# A module listed here is system as a whole; a test id marks one test.
SYSTEM_MODULES = {
    'test_install.py': 'pip venvs and colcon builds',
    'test_carp_release_hil.py': 'carp_release and sim_node in the loop',
    'test_sim_node_hil.py': 'sim_node in the loop with a peer node',
    'test_sim_node_liveness.py': 'floods and long calls over DDS',
    'test_foxglove_server.py': 'the Foxglove server process',
    'test_sweep_dask.py': 'a Dask scheduler and workers',
    'test_damaged_logs.py': 'fuzzed run logs',
    'test_recording_damage.py': 'fuzzed run logs',
    'test_recording_signals.py': 'signals to recording processes',
    'test_sim_node_fuzz.py': 'fuzzed parameters',
    'test_flake8.py': 'the ament linters (make check runs ruff)',
    'test_pep257.py': 'the ament linters (make check runs ruff)',
}
SYSTEM_TESTS = {
    'test_physics_spatial_batch.py::test_results_do_not_depend_on_grouping_chunks_or_order',
    'test_sweep_ground_batch.py::test_the_batch_engine_gives_the_single_case_cores_drops',
    'test_montecarlo.py::test_a_worker_killed_mid_run_changes_nothing',
    'test_montecarlo.py::test_a_dask_scheduler_and_two_workers_give_the_local_numbers',
    'test_montecarlo.py::test_chunks_workers_and_dask_give_bit_identical_drops',
    'test_montecarlo.py::test_a_dispersion_file_and_dask_local_give_the_local_numbers',
    'test_montecarlo.py::test_parquet_holds_the_csv_and_json_rows',
    'test_montecarlo.py::test_an_unreachable_scheduler_is_one_line_exit_2_within_10_s',
    'test_sim_node_record.py::test_lockstep_runs_are_recorded_completely',
    'test_sim_node_record.py::test_full_disk_mid_run_keeps_simulating_and_reports_on_diagnostics',
    'test_sim_node_record.py::test_sigkill_then_recover_keeps_every_closed_chunk',
    'test_sim_node_record.py::test_sigint_and_sigterm_finish_the_log',
    'test_sweep_ground.py::test_fuzzed_drop_inputs_end_in_a_result_or_one_line',
    'test_sweep_inputs.py::test_fuzzed_inputs_end_in_a_result_or_one_line',
    'test_sim_node_inproc.py::test_every_event_carries_the_phase_after_it',
    'test_doc_blocks.py::test_a_runnable_block_runs',
}


def pytest_collection_modifyitems(config, items):
    """Mark the system tier (see SYSTEM_MODULES and SYSTEM_TESTS)."""
    for item in items:
        module = Path(str(item.fspath)).name
        test_id = f'{module}::{item.originalname}'
        if module in SYSTEM_MODULES or test_id in SYSTEM_TESTS:
            item.add_marker(pytest.mark.system)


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
