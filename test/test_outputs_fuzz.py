"""
The studies' outputs are whole or absent, whatever happens to the run (issue 17, item 3).

Seeded and bounded campaigns over each class of failure:

* clashing paths, generated: an output equal to an input or to another output through the
  same path spelt otherwise, a symbolic link, a hard link; a folder; a special file. Refused
  before any work (exit 2, one line), every file as it was, nothing left behind;
* SIGINT and SIGTERM at random points of a ``montecarlo`` run with every output format, on one
  and on two workers: exit 130/143 with one line and no output (or, when the run finished
  first, every output complete), a file that was there before untouched, no temporary file;
* a full disk (a small tmpfs) under every output, and a full ``TMPDIR``: exit 1, one line that
  names the output (or the temporary folder) and the full disk, nothing left on it;
* a Dask scheduler killed during the run, and addresses that accept connections but do not
  speak Dask: one line, exit 1 (lost) or 2 (refused within the 5 s), no output.
"""

import contextlib
import hashlib
import json
import os
from pathlib import Path
import random
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

from helpers.dask_cluster import SubprocessCluster
from helpers.env import make_ros_env, TOOLS_BIN
from para2body_ros.studies import figures, montecarlo, optimize, sweep
import pytest

SEED = 20261222

PROFILE = 'altitude_m,east_mps,north_mps\n0,1,0\n100,3,1\n400,6,2\n'

# A small, quick run (about 0.05 s a drop-chunk) and every output of montecarlo.
QUICK = ('--cases', '1', '--release-altitude', '40', '--dt', '0.05', '--progress', 'off')
PLOTS = ('landing_scatter.png', 'peak_tension.png', 'landing_speed.png')
TOOLS = {'montecarlo': montecarlo, 'sweep': sweep, 'optimize': optimize, 'figures': figures}


def _run(capsys, tool, args):
    """Return ``(exit code, stderr lines)`` of ``tool.main(args)``, in this process."""
    try:
        code = TOOLS[tool].main([str(a) for a in args])
    except SystemExit as stop:
        code = stop.code
    _, err = capsys.readouterr()
    return code, [line for line in err.splitlines() if line.strip()]


def _snapshot(folder):
    """Return ``{relative path: sha256 or 'dir' or link target}`` of everything in ``folder``."""
    found = {}
    for root, dirs, names in os.walk(folder):
        for name in dirs + names:
            path = Path(root, name)
            key = str(path.relative_to(folder))
            if path.is_symlink():
                found[key] = 'link:' + os.readlink(path)
            elif path.is_dir():
                found[key] = 'dir'
            elif path.is_file():
                found[key] = hashlib.sha256(path.read_bytes()).hexdigest()
            else:
                found[key] = 'special'
    return found


def _temporaries(folder):
    return [p for p in Path(folder).rglob('*') if '.part' in p.name]


# Clashing paths.

def _spellings(path, folder, rng):
    """Return other names of the file ``path`` (in ``folder``): relative, dotted, links."""
    name = path.name
    links = folder / f'link{rng.randrange(10**6)}'
    links.mkdir()
    (links / 'sym').symlink_to(path)
    os.link(path, links / 'hard')
    (links / 'dir').symlink_to(folder, target_is_directory=True)
    return [str(path), f'{folder}/./{name}', f'{links}/../{name}', str(links / 'sym'),
            str(links / 'hard'), str(links / 'dir' / name)]


def _clash_cases(rng, folder):
    """Yield ``(tool, args, words)``: generated command lines whose outputs clash."""
    profile = folder / 'profile.csv'
    dispersions = folder / 'disp.yaml'
    params = folder / 'drop.yaml'
    old = folder / 'old.csv'
    profile.write_text(PROFILE)
    dispersions.write_text('filling_time: normal:10%\n')
    params.write_text('/**:\n  ros__parameters:\n    case: 1\n')
    old.write_text('an output of before\n')
    inputs = {'montecarlo': [('--wind-profile', profile), ('--dispersions', dispersions),
                             ('--params-file', params)],
              'sweep': [('--wind-profile', profile), ('--params-file', params)],
              'optimize': [('--dispersions', dispersions), ('--params-file', params)]}
    outputs = {'montecarlo': ['--json', '--csv', '--parquet', '--geojson', '--summary'],
               'sweep': ['--json', '--csv'], 'optimize': ['--json']}
    fifo = folder / 'fifo'
    os.mkfifo(fifo)
    for _ in range(12):
        tool = rng.choice(['montecarlo', 'optimize', 'sweep'])
        ground = ['--to-ground'] if tool == 'sweep' else []
        kind = rng.choice(['input', 'output', 'special'])
        out = rng.choice(outputs[tool])
        if kind == 'input':
            option, path = rng.choice(inputs[tool])
            if tool == 'sweep' and option == '--params-file':
                ground = []
            spelt = rng.choice(_spellings(path, folder, rng))
            args = ground + [option, path, out, spelt]
            yield tool, args, f'is the same file as the input {option}'
        elif kind == 'output' and len(outputs[tool]) > 1:
            first, second = rng.sample(outputs[tool], 2)
            spelt = rng.choice(_spellings(old, folder, rng))
            yield tool, ground + [first, old, second, spelt], 'is the same file as the output'
        else:
            special, words = rng.choice([('/dev/null', 'is not a regular file'),
                                         (fifo, 'is not a regular file'),
                                         (folder, 'is a folder')])
            yield tool, ground + [out, special], words


def test_clashing_paths_are_refused_before_any_work(capsys, tmp_path):
    rng = random.Random(SEED)
    folder = tmp_path / 'files'
    folder.mkdir()
    for k, (tool, args, words) in enumerate(_clash_cases(rng, folder)):
        before = _snapshot(folder)
        start = time.monotonic()
        code, err = _run(capsys, tool, args)
        assert code == 2 and len(err) == 1, (k, tool, args, err)
        assert err[0].startswith(f'{tool}: error: ') and words in err[0], (k, args, err)
        assert time.monotonic() - start < 5.0, 'refused before any work'
        assert _snapshot(folder) == before, (k, args)


# Signals at random points of a run.

def _outputs(folder):
    return {'--json': folder / 'a.jsonl', '--csv': folder / 'a.csv',
            '--parquet': folder / 'a.parquet', '--geojson': folder / 'a.geojson',
            '--summary': folder / 'summary.json', '--plots': folder / 'plots'}


def _check_complete(out, n):
    """Assert that every output of ``_outputs`` is there and whole, of ``n`` drops."""
    rows = out['--json'].read_text().splitlines()
    assert len(rows) == n and all(json.loads(r)['drop'] == k for k, r in enumerate(rows))
    assert len(out['--csv'].read_text().splitlines()) == n + 1
    import pyarrow.parquet as pq
    assert pq.read_table(out['--parquet']).num_rows == n
    assert json.loads(out['--geojson'].read_text())['type'] == 'FeatureCollection'
    assert json.loads(out['--summary'].read_text())['n'] == n
    for name in PLOTS:
        assert (out['--plots'] / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def _montecarlo_args(out, n, workers):
    args = [str(TOOLS_BIN / 'montecarlo'), *QUICK, '--release-altitude', '150', '--n', str(n),
            '--chunk-size', '200', '--workers', workers, '--target-x', '60']
    for option, path in out.items():
        args += [option, str(path)]
    return args


@pytest.mark.system
def test_a_signal_at_a_random_point_leaves_every_output_whole_or_absent(tmp_path):
    rng = random.Random(SEED)
    env = make_ros_env()
    n = 2400
    # One whole run first: its outputs are complete, and its length places the signals.
    (tmp_path / 'whole').mkdir()
    out = _outputs(tmp_path / 'whole')
    start = time.monotonic()
    subprocess.run(_montecarlo_args(out, n, '1'), env=env, capture_output=True, check=True,
                   timeout=300)
    length = time.monotonic() - start
    _check_complete(out, n)
    stopped = 0
    for k in range(6):
        folder = tmp_path / f'run{k}'
        folder.mkdir()
        out = _outputs(folder)
        out['--csv'].write_text('an older table\n')  # replaced only by a complete one
        signum = rng.choice([signal.SIGINT, signal.SIGTERM])
        workers = rng.choice(['1', '2'])
        proc = subprocess.Popen(_montecarlo_args(out, n, workers), env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        # Once the command runs (its temporary files made: the interpreter's start, which no
        # program can handle signals in, is over), at a random point up to past its end.
        started = time.monotonic()
        while not _temporaries(folder) and proc.poll() is None:
            time.sleep(0.01)
        delay = rng.uniform(0.0, 1.1) * max(0.5, length - (time.monotonic() - started))
        time.sleep(delay)
        proc.send_signal(signum)
        stdout, stderr = proc.communicate(timeout=120)
        lines = [line for line in stderr.splitlines() if line.strip()]
        what = (k, signum, workers, round(delay, 2), proc.returncode, stderr)
        assert not _temporaries(folder), what
        if proc.returncode == 0:  # it finished first: every output is complete
            _check_complete(out, n)
            continue
        assert proc.returncode == 128 + signum, what
        assert len(lines) == 1 and 'Traceback' not in stderr, what
        if 'in place' in lines[0]:  # the signal came during the final renames
            _check_complete(out, n)
            continue
        name = signal.Signals(signum).name
        assert lines[0].startswith(f'montecarlo: stopped by {name}'), what
        assert sorted(p.name for p in folder.iterdir()) == ['a.csv'], what
        assert out['--csv'].read_text() == 'an older table\n', what
        stopped += 1
    assert stopped >= 3, f'only {stopped} of 6 runs were stopped: the test tests little'


# A full disk.

@pytest.fixture
def small_disk(tmp_path):
    """Mount a 256 KiB tmpfs for the test (skip it where mounting is impossible)."""
    mount = tmp_path / 'small'
    mount.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=256k', 'tmpfs', str(mount)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here (needs root and CAP_SYS_ADMIN): '
                    f'{done.stderr.strip()}')
    try:
        yield mount
    finally:
        subprocess.run(['umount', '-l', str(mount)], check=False)


def _fill(mount, leave):
    """Fill ``mount`` until about ``leave`` bytes are free."""
    with contextlib.suppress(FileNotFoundError):
        (mount / 'filler').unlink()
    free = os.statvfs(mount).f_bavail * os.statvfs(mount).f_frsize
    with open(mount / 'filler', 'wb') as stream:
        with contextlib.suppress(OSError):
            stream.write(b'\0' * max(0, free - leave))


@pytest.mark.system
@pytest.mark.parametrize('option, leave', [
    ('--json', 8192), ('--csv', 8192), ('--parquet', 4096), ('--geojson', 8192),
    ('--summary', 512), ('--plots', 16384)])
def test_a_full_disk_under_any_output_leaves_nothing_and_says_so(capsys, small_disk, option,
                                                                 leave, tmp_path):
    _fill(small_disk, leave)
    before = _snapshot(small_disk)
    path = small_disk / ('plots' if option == '--plots' else f'out{option[1:]}')
    others = ['--csv', tmp_path / 'beside.csv'] if option != '--csv' else []
    code, err = _run(capsys, 'montecarlo', [*QUICK, '--n', '600', option, path, *others])
    assert code == 1 and len(err) == 1, err
    assert err[0].startswith(f'montecarlo: error: {option}: cannot write '), err
    assert 'No space left on device' in err[0] and 'is full' in err[0], err
    assert err[0].endswith('no output written'), err
    assert _snapshot(small_disk) == before
    assert not (tmp_path / 'beside.csv').exists() and not _temporaries(tmp_path)


@pytest.mark.system
def test_a_full_tmpdir_is_named_as_the_temporary_folder(capsys, small_disk, tmp_path,
                                                        monkeypatch):
    _fill(small_disk, 1024)
    monkeypatch.setattr(tempfile, 'tempdir', str(small_disk))
    out = tmp_path / 'a.csv'
    code, err = _run(capsys, 'montecarlo', [*QUICK, '--n', '20000', '--dt', '0.1', '--csv',
                                            out])
    assert code == 1 and len(err) == 1, err
    assert f"the temporary folder '{small_disk}' (TMPDIR)" in err[0], err
    assert 'No space left on device' in err[0] and 'cannot write the outputs' not in err[0]
    assert not out.exists() and not _temporaries(tmp_path)
    assert [p.name for p in small_disk.iterdir()] == ['filler']


@pytest.mark.system
def test_a_full_disk_under_sweep_optimize_and_figures(capsys, small_disk):
    _fill(small_disk, 2048)
    code, err = _run(capsys, 'sweep', ['--cases', 'all', '--dt', '0.05', '--engine', 'batch',
                                       '--json', small_disk / 'table.jsonl'])
    assert code == 1 and len(err) == 1 and 'is full' in err[0], err
    assert err[0].startswith('sweep: error: --json: cannot write'), err
    assert [p.name for p in small_disk.iterdir()] == ['filler']
    _fill(small_disk, 256)
    code, err = _run(capsys, 'optimize', ['--cases', '11', '--t-f', '5:7', '--step', '1',
                                          '--dt', '0.05', '--json', small_disk / 'best.json'])
    assert code == 1 and len(err) == 1 and 'is full' in err[0], err
    assert err[0].startswith('optimize: error: --json: cannot write'), err
    assert sorted(p.name for p in small_disk.iterdir()) == ['filler']
    code, err = _run(capsys, 'figures', ['--quick', '--only', 'fig4', '--out',
                                         small_disk / 'figures'])
    assert code == 1 and len(err) == 1 and 'No space left on device' in err[0], err
    assert err[0].startswith('figures: error: --out: cannot write'), err
    assert sorted(p.name for p in small_disk.iterdir()) == ['filler']


# Dask: a scheduler killed during the run, and listeners that do not speak Dask.

@pytest.fixture
def dask_cluster(tmp_path):
    started = SubprocessCluster(tmp_path)
    started.client.close()
    started.client = None
    yield started
    started.close()


@pytest.mark.system
def test_a_scheduler_killed_during_the_run_is_one_line_and_no_output(tmp_path, dask_cluster):
    rng = random.Random(SEED)
    folder = tmp_path / 'out'
    folder.mkdir()
    out = _outputs(folder)
    args = [str(TOOLS_BIN / 'montecarlo'), *QUICK, '--release-altitude', '300', '--n', '4000',
            '--chunk-size', '100', '--dask-scheduler', dask_cluster.address]
    for option, path in out.items():
        args += [option, str(path)]
    proc = subprocess.Popen(args, env=make_ros_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    # Kill it once the run is under way: the CSV's temporary file has rows.
    deadline = time.monotonic() + 90.0
    while time.monotonic() < deadline and proc.poll() is None:
        parts = [p for p in _temporaries(folder) if p.suffix == '.csv']
        if parts and parts[0].stat().st_size > 20_000:
            break
        time.sleep(0.05)
    time.sleep(rng.uniform(0.0, 1.0))
    dask_cluster.procs[0].kill()
    start = time.monotonic()
    _, stderr = proc.communicate(timeout=60)
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert proc.returncode == 1, stderr
    assert len(lines) == 1 and 'Traceback' not in stderr, stderr
    assert lines[0].startswith('montecarlo: error: --dask-scheduler: lost the Dask scheduler '
                               f"at '{dask_cluster.address}' during the run"), lines
    assert lines[0].endswith('no output written'), lines
    assert list(folder.iterdir()) == []
    assert time.monotonic() - start < 30.0


def _listener(mode):
    """Start a loopback listener that accepts and then: ``silent``, ``byte``, ``close``."""
    server = socket.socket()
    server.bind(('127.0.0.1', 0))
    server.listen(16)
    held = []

    def serve():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            held.append(conn)
            if mode == 'byte':
                conn.sendall(b'\x01')
            elif mode == 'close':
                conn.close()
    threading.Thread(target=serve, daemon=True).start()
    return server, held


@pytest.mark.system
@pytest.mark.parametrize('tool', ['montecarlo', 'sweep'])
@pytest.mark.parametrize('mode, words', [
    ('silent', 'accepts connections but says nothing within 5 s'),
    ('byte', 'did not complete its handshake within 5 s'),
    ('close', 'closed the connection without a Dask handshake'),
])
def test_an_address_that_does_not_speak_dask_is_refused_within_5_s(capsys, tmp_path, tool,
                                                                   mode, words):
    server, held = _listener(mode)
    address = f'tcp://127.0.0.1:{server.getsockname()[1]}'
    out = tmp_path / 'a.csv'
    args = {'montecarlo': [*QUICK, '--n', '3'],
            'sweep': ['--cases', '1', '--scan', 'l=80,90', '--dt', '0.05']}[tool]
    start = time.monotonic()
    try:
        code, err = _run(capsys, tool, [*args, '--csv', out, '--dask-scheduler', address])
    finally:
        server.close()
        for conn in held:
            conn.close()
    elapsed = time.monotonic() - start
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f'{tool}: error: --dask-scheduler: ') and words in err[0], err
    assert address in err[0]
    assert not out.exists() and not _temporaries(tmp_path)
    # 5 s of the promise, its 0.25 s of grace, and importing Dask on a loaded machine.
    assert elapsed < 5.0 + 0.25 + 3.0, elapsed


def test_commands_say_no_traceback_when_a_signal_comes_before_the_run(tmp_path):
    """SIGTERM while the command starts up (interpreter, imports): nothing but one line."""
    env = make_ros_env()
    out = tmp_path / 'a.csv'
    proc = subprocess.Popen([sys.executable, '-c',
                             'import os, signal, sys\n'
                             'from para2body_ros.studies import montecarlo\n'
                             'os.kill(os.getpid(), signal.SIGTERM)\n'],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.communicate(timeout=120)
    assert proc.returncode == -signal.SIGTERM  # outside main: Python's default, no handler
    code = ('import os, signal, sys\n'
            'from para2body_ros.studies import montecarlo\n'
            'signal.setitimer(signal.ITIMER_REAL, 0.05)\n'
            'signal.signal(signal.SIGALRM, lambda *a: os.kill(os.getpid(), signal.SIGTERM))\n'
            f'sys.exit(montecarlo.main(["--n", "5000", "--csv", {str(out)!r}]))\n')
    done = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                          text=True, timeout=120)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 143 and len(lines) == 1, done.stderr
    assert lines[0].startswith('montecarlo: stopped by SIGTERM'), lines
    assert not out.exists() and not _temporaries(tmp_path)
