"""
The manual's commands run as written.

Every fenced block marked runnable (info string ``bash runnable`` or ``python runnable``, see
``doc/development.md``, "Testing the docs") in ``README.md`` and ``doc/*.md`` is run, in a
temporary directory laid out like the repository root after ``make run``: ``.venv/bin/`` holds
the installation's executables (and ``python``), and is first on ``PATH``; ``config/`` is the
installed one. A bash block runs under ``set -euo pipefail``, so every command in it must
succeed; a block followed by a ``text output`` block must print exactly that text.

Every other command block (``bash``, not runnable) must be listed in ``doc/development.md``
with the test that covers it, or why none can.
"""

import re
import sys

from helpers import docs
from helpers.env import CONFIG_DIR, executable, REPO
import pytest

BLOCK_TIMEOUT_S = 300.0

COMMAND_LANGUAGES = ('bash', 'sh', 'shell', 'console')

SCRIPTS = ['analyze', 'carp', 'carp_release', 'figures', 'montecarlo', 'optimize', 'recover',
           'replay', 'sim_node', 'sweep']


def _runnable():
    found = []
    for name in docs.pages():
        page = docs.blocks(name)
        for index, block in enumerate(page):
            if not block.runnable:
                continue
            following = page[index + 1] if index + 1 < len(page) else None
            expected = None
            if following is not None and following.info[:2] == ('text', 'output'):
                after = block.line + block.text.count('\n') + 1  # index after the fence
                between = docs.read(name).splitlines()[after:following.line - 1]
                if all(not line.strip() for line in between):
                    expected = following.text
            found.append(pytest.param(block, expected, id=f'{name}:{block.line}'))
    return found


def _venv(root):
    """Make ``root/.venv/bin`` hold the executables under test and this interpreter."""
    bin_dir = root / '.venv' / 'bin'
    bin_dir.mkdir(parents=True)
    targets = {name: executable(name) for name in SCRIPTS}
    targets['python'] = sys.executable
    for name, target in targets.items():
        wrapper = bin_dir / name
        wrapper.write_text(f'#!/bin/sh\nexec "{target}" "$@"\n')
        wrapper.chmod(0o755)
    (root / 'config').symlink_to(CONFIG_DIR, target_is_directory=True)
    return bin_dir


@pytest.mark.parametrize('block, expected', _runnable())
def test_a_runnable_block_runs(block, expected, tmp_path, run_exe, ros_env):
    work = tmp_path / 'work'
    work.mkdir()
    bin_dir = _venv(work)
    env = dict(ros_env, PATH=f'{bin_dir}:{ros_env.get("PATH", "/usr/bin:/bin")}')
    if block.language == 'python':
        script = work / 'block.py'
        script.write_text(block.text)
        command = [bin_dir / 'python', script]
    else:
        assert block.language == 'bash', f'{block.page}:{block.line}: runnable is bash or python'
        script = tmp_path / 'block.sh'
        script.write_text(block.text)
        command = ['bash', '-euo', 'pipefail', script]
    done = run_exe(command, env=env, cwd=work, timeout=BLOCK_TIMEOUT_S)
    assert done.returncode == 0, f'{block.page}:{block.line}\n{done}'
    if expected is not None:
        assert done.stdout == expected, f'{block.page}:{block.line}: the output shown\n{done}'


def test_the_runnable_blocks_are_found():
    ids = [param.id for param in _runnable()]
    assert len(ids) >= 8, ids
    shown = [param.id for param in _runnable() if param.values[1] is not None]
    assert len(shown) >= 3, f'blocks with a text output: {shown}'
    assert any(i.startswith('doc/core.md') for i in ids), 'the physics core example runs'


def _first_command(block):
    for line in block.text.splitlines():
        command = line.split(' #')[0].strip().rstrip(' \\')
        if command:
            return command
    return ''


def _coverage():
    """Return ``{(page, first command): covering text}`` of doc/development.md's list."""
    rows = docs.table_rows('doc/development.md', first_header='page')
    listed = {}
    for row in rows:
        commands = re.findall(r'`([^`]+)`', row[1])
        assert len(commands) == 1, row
        listed[(row[0].strip('`'), commands[0])] = row[2]
    return listed


def test_every_other_command_block_is_covered_by_a_test_or_says_why_not():
    listed = _coverage()
    missing, stale = [], set(listed)
    for name in docs.pages():
        for block in docs.blocks(name):
            if block.language not in COMMAND_LANGUAGES or block.runnable:
                continue
            key = (name, _first_command(block))
            stale.discard(key)
            if key not in listed:
                missing.append(f'{name}:{block.line}: `{key[1]}`')
                continue
            tests = re.findall(r'`(test/[^`]+\.py)`', listed[key])
            assert tests or listed[key].startswith('none:'), listed[key]
            for test in tests:
                assert (REPO / test).is_file(), f'doc/development.md names {test}'
    assert missing == [], 'unmarked command blocks missing from doc/development.md'
    assert sorted(stale) == [], 'doc/development.md lists blocks that no page has'
