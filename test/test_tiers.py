"""The suite's own machinery: the system tier's lists, the ROS_DOMAIN_IDs of xdist workers."""

import ast
import itertools
import os
from pathlib import Path
import signal
import sys
import time

import conftest
from helpers import in_process
import pytest

TEST_DIR = Path(__file__).resolve().parent


def _test_functions(module):
    tree = ast.parse((TEST_DIR / module).read_text(encoding='utf-8'))
    return {node.name for node in tree.body
            if isinstance(node, ast.FunctionDef) and node.name.startswith('test_')}


def test_every_system_module_and_test_exists():
    """A renamed test or module would leave the list silently and land in the fast tier."""
    modules = {**conftest.SYSTEM_MODULES, **conftest.REALTIME_MODULES}
    missing = [m for m in modules if not (TEST_DIR / m).is_file()]
    for test_id in sorted(conftest.SYSTEM_TESTS | conftest.REALTIME_TESTS):
        module, name = test_id.split('::')
        listed = conftest.REALTIME_MODULES if test_id in conftest.REALTIME_TESTS else modules
        if module in listed:
            missing.append(f'{test_id} (its module is system as a whole)')
        elif not (TEST_DIR / module).is_file() or name not in _test_functions(module):
            missing.append(test_id)
    for test_id in conftest.LONGEST_FIRST:
        module, name = test_id.split('::')
        if not (TEST_DIR / module).is_file() or name not in _test_functions(module):
            missing.append(f'{test_id} (LONGEST_FIRST)')
    assert missing == []


def test_xdist_workers_draw_from_disjoint_blocks_of_ids():
    for workers in (1, 2, 3, 4, 8, 116):
        seen = []
        for index in range(workers):
            own, tests = conftest.domain_ids(f'gw{index}', workers, offset=12345)
            ids = set(itertools.islice(tests, 1000))
            assert own not in ids  # the process's own id (its wider fixtures) is no test's
            ids.add(own)
            assert min(ids) >= conftest.DOMAIN_ID_FIRST and max(ids) <= conftest.DOMAIN_ID_LAST
            assert len(ids) == 232 // workers  # every id of the block, the tests' in turn
            seen.append(ids)
        for a, b in itertools.combinations(seen, 2):
            assert not a & b, workers
    # Outside xdist the process has the whole range; consecutive tests get consecutive ids.
    own, tests = conftest.domain_ids('', 1, offset=0)
    assert own == 1 and [next(tests) for _ in range(3)] == [2, 3, 4]


def test_this_process_and_this_test_have_ids_of_their_own(ros_isolation):
    assert conftest._process_domain_id is not None  # the conftest pytest loaded
    assert int(os.environ['ROS_DOMAIN_ID']) == ros_isolation != conftest._process_domain_id
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_tests_sharing_a_wider_fixture_are_grouped_for_xdist():
    groups = conftest.test_groups(TEST_DIR)
    # A module-scoped fixture (test_analyze's recorded drop), directly or through another one.
    assert groups['test_analyze.py', 'test_summary_agrees_with_the_physics_core'] == \
        'test_analyze.py'
    assert ('test_analyze.py', 'test_on_a_log_of_the_real_node') not in groups
    # The session's Dask cluster: one group across modules.
    assert groups['test_montecarlo.py', 'test_a_worker_killed_mid_run_changes_nothing'] == \
        groups['test_sweep_dask.py', 'test_a_scan_on_a_scheduler_two_workers_and_dask_local'] \
        == 'dask'
    assert ('test_cli.py', 'test_inclusive_range') not in groups


def test_more_workers_than_ids_is_refused():
    with pytest.raises(pytest.UsageError, match='at most 116 workers'):
        conftest.domain_ids('gw0', 117, offset=0)


def test_run_main_gives_what_the_process_gives(run_main, run_exe):
    """In this process and in a real one: the same exit codes and output, the state restored."""
    argv, handler = sys.argv, signal.getsignal(signal.SIGINT)
    for cmd in (['carp', '--help'], ['carp', '--dt', '-1'], ['recover', 'missing.mcap']):
        here, there = run_main(cmd), run_exe(cmd)
        assert (here.returncode, here.stdout, here.stderr) == (
            there.returncode, there.stdout, there.stderr), (here, there)
    assert sys.argv is argv and signal.getsignal(signal.SIGINT) is handler


def test_a_run_in_process_past_its_timeout_fails_the_test():
    start = time.monotonic()
    with pytest.raises(in_process.InProcessTimeout, match='timed out after 0.2 s'):
        with in_process._deadline(0.2, ['forever']):
            while True:
                time.sleep(0.01)
    assert time.monotonic() - start < 5.0
