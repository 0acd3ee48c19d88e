"""
Shared fixtures of the para2body_ros tests.

Every test runs with DDS kept on this machine: the autouse fixture :func:`ros_isolation` sets
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and gives each test its own ``ROS_DOMAIN_ID`` in
``os.environ``, so in-process nodes and every subprocess a test starts see only that test's
peers; under pytest-xdist (``make test``, ``make check``) each worker draws its ids from a block
of its own (:func:`domain_ids`). Tests import the *installed* package (run ``<venv>/bin/pytest``
from the repository root, as ``make test`` does, or ``colcon test``): :mod:`helpers.env` takes
the source tree off ``sys.path`` and finds the executables and data of the installation under
test.

Fixtures for tests:

``ros_env``
    A copy of ``os.environ`` for subprocesses, as a user's shell would have it
    (``AMENT_PREFIX_PATH`` starts with the installation under test and includes the venv; see
    :func:`helpers.env.make_ros_env`).
``run_exe``
    Run a program (a name resolved by :func:`helpers.env.executable`, or a path) with a timeout
    and captured text output; returns a :class:`~helpers.in_process.RunResult` (``.check()``
    asserts the exit code, ``str()`` shows everything for an assertion message).
``run_main``
    Run an executable of the package in the test's own process, through its console-script
    entry point (``main()`` with ``sys.argv`` set as the script would have it); the same
    kind of result. For argument errors and other runs where a new process adds nothing.
``make_node``
    ``make(**params) -> (node, seen)``: in-process SimNodes on a private context
    (:func:`helpers.inproc.node_factory`, :data:`~helpers.inproc.LOCKSTEP` under the test's
    parameters, run logs under the test's directory), destroyed after the test.
``dask_cluster``
    The session's Dask cluster (``.client``, ``.address``): the LocalCluster of two
    single-threaded worker processes that ``--dask local`` starts, made once per pytest
    process and shared by every Dask test (grouped on one xdist worker).
"""

import ast
import itertools
import os
from pathlib import Path
import subprocess
import sys

from helpers import in_process
from helpers.env import DEFAULT_TIMEOUT_S, executable, make_ros_env, PACKAGE_PREFIX
import pytest

# pytest rewrites every test module's asserts on import, 4 s of a pytest process's start-up,
# and caches the result as bytecode unless told to write none (PYTHONDONTWRITEBYTECODE, which
# the Makefile sets to keep the source tree free of __pycache__). This process (and each xdist
# worker) writes its bytecode under the venv instead, beside nothing of the source tree; the
# processes the tests start still write none (a test may start one with a file-size limit, and
# a bytecode file cut short breaks every later import of that module).
if sys.dont_write_bytecode and sys.pycache_prefix is None:
    sys.pycache_prefix = str(Path(sys.prefix) / '.para2body_ros-pycache')
    sys.dont_write_bytecode = False

# ROS_DOMAIN_IDs 1..232: clear of the default 0, and 232 is the highest Fast DDS can map to UDP
# ports (7400 + 250 * id + offsets). Each pytest process (each xdist worker: gw0 the first block,
# gw1 the next, ...) takes a block of its own, so that two tests running at once never share an
# id. The block's first id is the process's own, in os.environ from pytest_configure on: what
# runs outside a test's own environment (module- and session-scoped fixtures, which pytest sets
# up before the test's ros_isolation) meets no other process's nodes. Each test takes the next
# of the other ids, starting at an offset (the pid, or P2B_TEST_DOMAIN_OFFSET to make the ids
# reproducible) that spreads concurrent pytest runs on one machine.
DOMAIN_ID_FIRST = 1
DOMAIN_ID_LAST = 232
_DOMAIN_IDS = DOMAIN_ID_LAST - DOMAIN_ID_FIRST + 1


def domain_ids(worker=None, workers=None, offset=None):
    """
    Return ``(process id, endless iterator of test ids)``: the ROS_DOMAIN_IDs of one process.

    :param worker: the xdist worker's name (``gw0``, ``gw1``, ...), ``''`` outside xdist
        (default: ``PYTEST_XDIST_WORKER``).
    :param workers: how many workers there are (default: ``PYTEST_XDIST_WORKER_COUNT``, 1).
    :param offset: where among its test ids the process starts (default:
        ``P2B_TEST_DOMAIN_OFFSET``, else the pid).
    :raises pytest.UsageError: for more workers than blocks of two ids.
    """
    worker = os.environ.get('PYTEST_XDIST_WORKER', '') if worker is None else worker
    workers = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1')) if workers is None \
        else workers
    if offset is None:
        offset = int(os.environ.get('P2B_TEST_DOMAIN_OFFSET', os.getpid()))
    index = int(worker[2:]) if worker.startswith('gw') else 0
    size = _DOMAIN_IDS // max(workers, 1)
    if size < 2 or index >= workers:
        raise pytest.UsageError(
            f'xdist worker {worker} of {workers}: at most {_DOMAIN_IDS // 2} workers get '
            'ROS_DOMAIN_IDs of their own')
    first = DOMAIN_ID_FIRST + index * size
    tests = size - 1
    return first, (first + 1 + (offset + k) % tests for k in itertools.count())


_process_domain_id, _test_domain_ids = None, None


def pytest_configure(config):
    """Give this pytest process its own ROS_DOMAIN_ID (see DOMAIN_ID_FIRST), on loopback."""
    global _process_domain_id, _test_domain_ids
    _process_domain_id, _test_domain_ids = domain_ids()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(_process_domain_id)
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.pop('ROS_STATIC_PEERS', None)


# The system tier: tests of whole installations and processes (colcon, a fresh venv, HIL runs of
# both nodes, the Foxglove server process, Dask clusters, SIGKILL/SIGINT, tmpfs, fuzz campaigns)
# and the long runs. `make check` leaves them out (`-m "not system"`); `make test` runs
# everything. A module listed here is system as a whole; a test id marks one test (every
# parametrization of it). A module may also mark itself (`pytestmark = pytest.mark.system`) or
# one test (`@pytest.mark.system`). test_tiers.py checks that every name here exists.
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
    'test_golden.py': "the kernel against every golden figure of 78c5ff8's engines",
    'test_flake8.py': 'the ament linters (make check runs ruff)',
    'test_pep257.py': 'the ament linters (make check runs ruff)',
}
SYSTEM_TESTS = {
    # Long runs: whole drops, scans, studies and statistics (seconds to tens of seconds of CPU
    # each; the fast tier keeps each executable's and module's quick cases).
    'test_physics_atmosphere.py::test_the_kernel_computes_the_standard_atmosphere_as_the_'
    'model_does',
    'test_physics_dynamics.py::test_cartesian_accelerations_project_onto_eqs_2_to_6',
    'test_physics_dynamics.py::test_line_oscillates_at_the_spring_mass_period',
    'test_physics_dynamics.py::test_lone_bodies_reach_their_terminal_speeds',
    'test_physics_spatial.py::test_a_lone_body_reaches_the_wind_plus_its_terminal_velocity',
    'test_physics_dynamics.py::test_the_kernels_step_equals_the_reference_step_bit_for_bit',
    'test_physics_spatial.py::test_the_kernels_step_equals_the_reference_step_bit_for_bit',
    'test_physics_wind.py::test_the_kernel_evaluates_every_model_as_velocity_does',
    'test_sim_node_reefing.py::test_the_cutters_disreef_and_the_events_name_the_stages',
    'test_sim_node_reefing.py::test_the_staged_preset_flies_its_two_stages',
    'test_sweep_ground.py::test_shear_and_turbulence_are_seeded_and_the_same_on_any_worker_'
    'count',
    'test_analyze.py::test_constant_wind_and_ground_track_plot',
    'test_analyze.py::test_csv_and_plots',
    'test_analyze.py::test_landing_point_and_time_of_fall_of_a_planar_log',
    'test_analyze.py::test_landing_point_from_the_last_pose_or_none',
    'test_analyze.py::test_miss_distance_to_the_recorded_target',
    'test_analyze.py::test_target_topic_and_ground_event_landing_point',
    'test_analyze.py::test_fallbacks_without_events_or_configuration',
    'test_batch_optimize.py::test_cli_prints_the_optimum_and_rejects_bad_bounds',
    'test_fuzz_inputs.py::test_a_running_sim_node_keeps_its_last_good_file',
    'test_foxglove_replay.py::test_replay_port_in_use_is_one_line',
    'test_montecarlo.py::test_the_command_writes_every_output',
    'test_montecarlo.py::test_the_distributions_have_their_moments_and_stay_in_range',
    'test_montecarlo.py::test_the_robust_optimiser_scores_every_candidate_on_the_same_drops',
    'test_montecarlo.py::test_the_summary_is_the_same_from_any_chunking',
    'test_physics_spatial.py::test_a_turbulent_drop_is_reproducible_from_its_seed_whatever_'
    'the_step',
    'test_physics_spatial_batch.py::test_batch_equals_the_single_case_core_on_a_mixed_set',
    'test_physics_spatial_batch.py::test_turbulence_per_configuration_with_seeds',
    'test_physics_wind.py::test_dryden_variance_autocorrelation_and_spectrum_match_the_model',
    'test_recording_faults.py::test_the_reserve_stays_ahead_of_what_finishing_the_file_needs',
    'test_sim_node_inproc.py::test_after_landing_only_the_final_state_is_recorded',
    'test_sweep_ground.py::test_a_profile_file_in_each_form_is_the_wind_it_tabulates',
    'test_sweep_ground_batch.py::test_auto_flies_large_groups_on_the_batch_engine',
    'test_analyze.py::test_on_a_log_of_the_real_node',
    # (a merged log of two whole runs, analyzed five ways; the fast tier keeps the stick's
    # analysis in test_sim_node_stick's recorded stick)
    'test_analyze.py::test_a_stick_log_reports_every_bundle_and_the_footprint',
    'test_batch.py::test_a_case_alone_shuffled_or_on_two_workers_gives_identical_numbers',
    'test_batch_figures.py::test_every_figure_is_a_non_empty_png',
    'test_batch_figures.py::test_fig5_loss_grows_with_line_length_and_asymptotic_below_1_5',
    'test_batch_figures.py::test_fig7_optimum_opening_time',
    'test_batch_figures.py::test_trajectory_figures_show_the_report_cases',
    'test_carp.py::test_gusty_drops_scatter_about_the_mean_wind_plan',
    'test_carp_release.py::test_replans_for_a_descending_track_and_releases_on_sim_time',
    'test_montecarlo.py::test_parquet_holds_the_csv_and_json_rows',
    'test_physics_spatial_batch.py::test_results_do_not_depend_on_grouping_chunks_or_order',
    'test_sim_node_inproc.py::test_every_event_carries_the_phase_after_it',
    'test_sim_node_record.py::test_lockstep_runs_are_recorded_completely',
    'test_sweep_ground_batch.py::test_the_batch_engine_gives_the_single_case_cores_drops',
    # Dask clusters.
    'test_montecarlo.py::test_a_worker_killed_mid_run_changes_nothing',
    'test_montecarlo.py::test_a_dask_scheduler_and_two_workers_give_the_local_numbers',
    'test_montecarlo.py::test_chunks_workers_and_dask_give_bit_identical_drops',
    'test_montecarlo_stick.py::test_dask_gives_the_local_sticks',
    'test_montecarlo.py::test_a_dispersion_file_and_dask_local_give_the_local_numbers',
    'test_montecarlo.py::test_an_unreachable_scheduler_is_one_line_exit_2_within_10_s',
    # Signals, a full disk (tmpfs).
    'test_recording_faults.py::test_read_only_record_dir_is_refused',
    'test_recording_faults.py::test_full_disk_mid_run_is_recorded_not_raised',
    'test_recording_faults.py::test_a_long_run_on_a_small_disk_ends_sealed_with_summary_and_'
    'metadata',
    'test_sim_node_record.py::test_full_disk_mid_run_keeps_simulating_and_reports_on_diagnostics',
    'test_sim_node_record.py::test_sigkill_then_recover_keeps_every_closed_chunk',
    'test_sim_node_record.py::test_sigint_and_sigterm_finish_the_log',
    # Several processes over DDS beyond each executable's and topic family's smoke test (which
    # stay: test_sim_node_api, test_sim_node_record's exit_on_landing, test_replay's first,
    # test_foxglove_replay, test_sim_node_wind_dds, test_carp_release's plans).
    'test_landing_ellipse.py::test_the_ellipses_reach_dds_the_log_and_foxglove',
    'test_replay.py::test_foreign_mcap_synthesised_clock_and_loop',
    'test_replay.py::test_recorded_commands_are_left_out_by_default',
    'test_replay.py::test_replay_of_a_sim_node_log',
    'test_replay.py::test_topic_filter_and_start_offset',
    'test_sim_node_clock.py::test_an_owner_and_a_follower_share_one_clock',
    # Fuzz campaigns and generated inputs.
    'test_fuzz_inputs.py::test_generated_csv_profiles_are_read_or_refused_in_one_line',
    'test_fuzz_inputs.py::test_generated_documents_are_read_or_refused_in_one_line',
    'test_sweep_ground.py::test_fuzzed_drop_inputs_end_in_a_result_or_one_line',
    'test_sweep_inputs.py::test_fuzzed_inputs_end_in_a_result_or_one_line',
    # The runnable doc blocks (each a shell with the installed executables).
    'test_doc_blocks.py::test_a_runnable_block_runs',
}


# Tests with wall-clock tolerances (a release within 20 ms, a pace kept while a client stalls,
# a flood answered in time): `make test` runs them after the others, in one process, so that no
# other test of the suite competes with them for the two cores. All are system tests too.
REALTIME_MODULES = {
    'test_carp_release_hil.py': 'releases in real time, within 20 ms',
    'test_sim_node_hil.py': 'commands at sim times over DDS, real-time pacing',
    'test_sim_node_liveness.py': 'answers within deadlines under floods',
    'test_foxglove_server.py': 'the pace kept while the server process stalls',
    'test_fuzz_topics.py': 'hostile topics counted within deadlines',
}
REALTIME_TESTS = {
    'test_recording_signals.py::test_sigkill_loses_at_most_one_second_of_sim_time',
    'test_sim_node_clock.py::test_an_owner_and_a_follower_share_one_clock',
}


# Under xdist, the longest tests (tens of seconds to two minutes each: a colcon build and test,
# a cold kernel compile, fuzz campaigns, fresh venvs) go first, so that they run beside the many
# short ones instead of alone at the end. In one process the order is pytest's (a test moved
# away from its module would make the module's fixtures twice).
LONGEST_FIRST = (
    'test_install.py::test_colcon_test_runs_the_suite_on_the_colcon_install',
    'test_kernel_cache.py::test_a_read_only_package_compiles_once_into_the_user_cache_and_says_so',
    'test_recording_damage.py::test_fuzzed_damage_never_crashes_hangs_or_loses_an_intact_chunk',
    'test_install.py::test_makefile_keeps_the_venv_equal_to_the_locks',
    'test_flake8.py::test_flake8',
    'test_sweep_ground.py::test_fuzzed_drop_inputs_end_in_a_result_or_one_line',
    'test_carp_release.py::test_replans_for_a_descending_track_and_releases_on_sim_time',
    'test_sweep_inputs.py::test_fuzzed_inputs_end_in_a_result_or_one_line',
    'test_fuzz_inputs.py::test_the_nodes_refuse_a_params_file_that_is_no_regular_file',
    'test_outputs_fuzz.py::test_a_signal_at_a_random_point_leaves_every_output_whole_or_absent',
    'test_install.py::test_colcon_build_serves_ros2_run',
    'test_install.py::test_pip_install_serves_ros2_run',
)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark the system tier and its realtime part (the lists above); the longest first."""
    first = {test_id: k for k, test_id in enumerate(LONGEST_FIRST)}
    rank = {}
    for item in items:
        module = Path(str(item.fspath)).name
        test_id = f'{module}::{item.originalname}'
        realtime = module in REALTIME_MODULES or test_id in REALTIME_TESTS
        if realtime or module in SYSTEM_MODULES or test_id in SYSTEM_TESTS:
            item.add_marker(pytest.mark.system)
        if realtime:
            item.add_marker(pytest.mark.realtime)
        rank[item.nodeid] = first.get(test_id, len(first))
    if getattr(config.option, 'numprocesses', None):  # (in one process: a module's order)
        items.sort(key=lambda item: rank[item.nodeid])  # (stable: the rest keep their order)


# Under pytest-xdist, tests that share a fixture wider than a test run on one worker, so that
# the fixture is made once: every test of a module that uses one of the module's module-scoped
# fixtures (a recorded run, a table of results) is in that module's group, and every test using
# a session fixture named here in that fixture's group. xdist's own `--dist loadgroup` cannot
# do it with pytest 9 (it renames the tests' node ids, which pytest 9 no longer reads), so
# `--dist loadgroup` here is this scheduler: xdist's loadscope with these groups as scopes and
# every other test a scope of its own (distributed one by one as `--dist load` does).
SESSION_GROUPS = {
    'dask_cluster': 'dask',
}
# Helper modules whose numba functions compile where their cache is cold (a new venv, a changed
# kernel: helpers.kernel_step.load_compiled): the tests calling them share one worker, so they
# compile once. {helper module: group}.
COMPILING_HELPERS = {
    'helpers.kernel_step': 'numba',
}


def _fixture_scope(decorator):
    """Return the scope a ``@pytest.fixture(...)`` decorator gives (``'function'`` else)."""
    if isinstance(decorator, ast.Call):
        for keyword in decorator.keywords:
            if keyword.arg == 'scope' and isinstance(keyword.value, ast.Constant):
                return keyword.value.value
    return 'function'


def test_groups(test_dir):
    """
    Return ``{(module file name, test function name): group}`` for the tests of ``test_dir``.

    Read from the sources: which test functions take a module-scoped fixture of their module
    (or a fixture of the module that takes one), or a fixture of :data:`SESSION_GROUPS`, or
    call a function of :data:`COMPILING_HELPERS`.
    """
    groups = {}
    for path in sorted(Path(test_dir).glob('test_*.py')):
        tree = ast.parse(path.read_text(encoding='utf-8'))
        functions = [node for node in tree.body if isinstance(node, ast.FunctionDef)]
        compiled = {alias.asname or alias.name: COMPILING_HELPERS[node.module]
                    for node in tree.body
                    if isinstance(node, ast.ImportFrom) and node.module in COMPILING_HELPERS
                    for alias in node.names}
        fixtures = {f.name: f for f in functions
                    if any('fixture' in ast.unparse(d) for d in f.decorator_list)}
        shared = {name for name, f in fixtures.items()
                  if any(_fixture_scope(d) in ('module', 'package') for d in f.decorator_list)}
        changed = True
        while changed:  # fixtures of the module that take a shared one share it too
            more = {name for name, f in fixtures.items()
                    if {a.arg for a in f.args.args} & shared} - shared
            shared |= more
            changed = bool(more)
        for f in functions:
            if not f.name.startswith('test_'):
                continue
            args = {a.arg for a in f.args.args}
            session = sorted(SESSION_GROUPS[a] for a in args & set(SESSION_GROUPS))
            if session:
                groups[path.name, f.name] = session[0]
            elif args & shared:
                groups[path.name, f.name] = path.name
            else:
                used = {n.id for n in ast.walk(f) if isinstance(n, ast.Name)} & set(compiled)
                if used:
                    groups[path.name, f.name] = compiled[min(used)]
    return groups


@pytest.hookimpl(optionalhook=True)  # (a hook of pytest-xdist: colcon test may run without it)
def pytest_xdist_make_scheduler(config, log):
    """Under ``--dist loadgroup``: the grouping scheduler described above test_groups."""
    if config.getvalue('dist') != 'loadgroup':
        return None
    from xdist.scheduler import LoadScopeScheduling
    groups = test_groups(Path(__file__).resolve().parent)

    class GroupScheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid):
            path, _, rest = nodeid.partition('::')
            return groups.get((Path(path).name, rest.split('[')[0]), nodeid)
    return GroupScheduling(config, log)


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
    domain_id = next(_test_domain_ids)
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


@pytest.fixture
def run_exe(ros_isolation, tmp_path):
    """
    Return a function running a program the way a user would, with a timeout.

    ``run_exe(cmd, *, env=None, cwd=None, timeout=DEFAULT_TIMEOUT_S, stdin_text=None)``:
    ``cmd`` is a list whose first item is a path or a program's name (an executable of the
    installation under test, or a tool such as ``ruff``: :func:`helpers.env.executable`);
    ``env`` defaults to :func:`make_ros_env`; ``cwd`` defaults to the test's temporary
    directory (never the source tree, so ``python -c`` cannot import it). Output is captured as
    text. A timeout fails the test with the output seen so far. Returns a
    :class:`~helpers.in_process.RunResult`; the exit code is not checked: call ``.check()`` or
    assert with ``str(result)`` as message.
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
        return in_process.RunResult(done.args, done.returncode, done.stdout, done.stderr)
    return run


def _text(data):
    if isinstance(data, bytes):
        return data.decode(errors='replace')
    return data or ''


@pytest.fixture
def run_main(ros_isolation):
    """
    Return :func:`helpers.in_process.run_main`: an executable of the package in this process.

    ``run_main(cmd, *, stdin_text=None)``, ``cmd[0]`` a console script of the package
    (``montecarlo``, ``sim_node``, ...): its entry point called as the script calls it, in the
    test's temporary directory and environment, output captured at the file descriptors;
    returns the same kind of result as ``run_exe``. For argument errors and the other runs
    whose subject is what ``main`` does, where a process of its own adds nothing (each
    executable keeps tests that start it for real).
    """
    return in_process.run_main


@pytest.fixture
def make_node(tmp_path):
    """Yield ``make(**params) -> (node, seen)``: in-process SimNodes, destroyed after the test."""
    from helpers.inproc import node_factory  # (rclpy and the node: only where a test asks)
    with node_factory(tmp_path / 'runs') as make:
        yield make


class _DaskCluster:
    """The session's LocalCluster: ``client`` and ``address`` of its scheduler."""

    def __init__(self):
        from para2body_ros.studies import cluster
        self.client, self._cluster = cluster.dask_client(workers=2)
        self.address = self._cluster.scheduler_address

    def close(self):
        self.client.close()
        self._cluster.close()


@pytest.fixture(scope='session')
def _session_dask_cluster():
    started = _DaskCluster()
    yield started
    started.close()


@pytest.fixture
def dask_cluster(_session_dask_cluster):
    """
    Return the session's Dask cluster, with its two workers up.

    The LocalCluster that ``--dask local`` starts (``studies.cluster.dask_client``: two
    single-threaded worker processes under nannies, everything on 127.0.0.1, no dashboard:
    its HTTP server on a free port), started once per pytest process; a worker a test killed
    has been restarted by its nanny before the next test gets the cluster.
    """
    _session_dask_cluster.client.wait_for_workers(2, timeout=90)
    return _session_dask_cluster
