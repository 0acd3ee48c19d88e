"""The package, tests, benchmarks and setup.py pass ament_flake8 (the ROS 2 Jazzy linter)."""

from ament_flake8.main import main_with_errors
from helpers.env import REPO
import pytest

LINT_PATHS = ['para2body_ros', 'test', 'bench', 'setup.py']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch):
    """``ament_flake8`` with its own configuration finds nothing."""
    monkeypatch.chdir(REPO)  # it honours AMENT_IGNORE markers below the working directory
    rc, errors = main_with_errors(argv=[p for p in LINT_PATHS if (REPO / p).exists()])
    assert rc == 0, f'ament_flake8 found {len(errors)} problems:\n' + '\n'.join(errors)
