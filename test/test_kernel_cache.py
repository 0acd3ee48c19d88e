"""
The flight kernel on a cold cache and in a package directory that is not writable.

numba caches the compiled kernel next to its source (``physics/__pycache__``, warmed by
``make install``); where that directory is not writable it uses its user-wide cache
(``~/.cache/numba``). Here the installed package is mounted read-only in a mount namespace of
its own (``unshare -m``, with only loopback: ``-n``) and ``HOME`` is an empty directory, so the
first process compiles: ``sim_node`` says so in one log line and flies its drop; the next
process loads the kernel from the user-wide cache. Never a failure.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys

from helpers.env import executable, make_ros_env
import para2body_ros
import pytest

pytestmark = pytest.mark.system

SCRIPT = r"""
set -e
ip link set lo up
mount --bind "$PKG" "$PKG"
mount -o remount,ro,bind "$PKG"
if touch "$PKG/.writable" 2>/dev/null; then echo 'the package is still writable'; exit 3; fi
"$SIM_NODE" --ros-args -p record:=false -p exit_on_landing:=true -p real_time_factor:=0.0 \
    -p release_altitude_m:=30.0 -p auto_release_time:=0.1
echo '== second process'
"$PYTHON" -P -c 'from para2body_ros.physics import engine; engine.main()'
"""


def _can_unshare():
    if shutil.which('unshare') is None or shutil.which('ip') is None:
        return False
    probe = subprocess.run(['unshare', '-m', '-n', 'true'], capture_output=True)
    return probe.returncode == 0


@pytest.mark.skipif(not _can_unshare(), reason='needs unshare -m -n (a mount namespace)')
def test_a_read_only_package_compiles_once_into_the_user_cache_and_says_so(tmp_path):
    home = tmp_path / 'home'
    home.mkdir()
    env = make_ros_env(HOME=str(home), XDG_CACHE_HOME=None, NUMBA_CACHE_DIR=None,
                       PKG=str(Path(para2body_ros.__file__).parent),
                       SIM_NODE=str(executable('sim_node')), PYTHON=sys.executable)
    done = subprocess.run(['unshare', '-m', '-n', 'bash', '-c', SCRIPT], env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=900)
    log = done.stdout
    assert done.returncode == 0, log
    first, second = log.split('== second process')
    cold = [line for line in first.splitlines() if 'flight kernel compiled in' in line]
    assert len(cold) == 1, first
    assert "numba's cache was cold" in cold[0] and str(home) in cold[0], cold[0]
    assert 'landed' in first and 'Traceback' not in log, log
    loaded = [line for line in second.splitlines() if line.startswith('flight kernel')]
    assert len(loaded) == 1 and loaded[0].startswith("flight kernel loaded from numba's cache")
    assert str(home) in loaded[0], loaded[0]
    assert any(home.rglob('*.nbi')), 'no cache index under the user-wide cache'
    assert not os.path.exists(Path(para2body_ros.__file__).parent / '.writable')
