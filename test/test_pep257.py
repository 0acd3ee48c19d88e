"""The docstrings pass ament_pep257 (pydocstyle with the ROS 2 "ament" convention)."""

from ament_pep257.main import main
from helpers.env import REPO
import pytest

LINT_PATHS = ['para2body_ros', 'test', 'bench', 'setup.py']


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(monkeypatch, capsys):
    """``ament_pep257`` with the ament convention finds nothing."""
    monkeypatch.chdir(REPO)
    rc = main(argv=[p for p in LINT_PATHS if (REPO / p).exists()])
    problems = [line for line in capsys.readouterr().err.splitlines() if '.py:' in line]
    assert rc == 0, f'ament_pep257 found {len(problems)} problems:\n' + '\n'.join(problems)
