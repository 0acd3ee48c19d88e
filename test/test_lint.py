"""Lint the repository's Python files with ruff, configured to the ament style (ruff.toml)."""

from helpers.env import REPO
import pytest

LINT_PATHS = ['para2body_ros', 'test', 'bench', 'setup.py']


@pytest.mark.linter
def test_ruff_clean(run_exe):
    """The package, the tests, the benchmarks and setup.py pass ``ruff check``."""
    paths = [p for p in LINT_PATHS if (REPO / p).exists()]
    result = run_exe(
        ['ruff', 'check', '--no-cache', '--config', REPO / 'ruff.toml', *paths], cwd=REPO)
    assert result.returncode == 0, (
        f'{result}\nRun `make lint` to list them again; many are auto-fixable with '
        f'`.venv/bin/ruff check --fix {" ".join(paths)}`.')
