"""
``analyze`` and ``replay`` on damaged and unusual logs: a one-line error or a correct result.

Every damaged log is made from a real ``sim_node`` log (a short drop recorded by the node in
this process) and every tool runs as a user runs it, in a subprocess with a timeout, so a hang
fails the test. Each known class of damage has a test; :func:`test_fuzzed_copies` adds seeded
random damage (flipped bytes, truncations, zeroed ranges, damaged ``metadata.yaml``).
"""

from concurrent.futures import ThreadPoolExecutor
import json
import math
import random
import re
import shutil
import signal
import subprocess
import threading

from geometry_msgs.msg import PoseStamped
from helpers.env import make_ros_env, PACKAGE_LIB
from helpers.run_log_samples import record_node_run, RecordedRun, rewrite_log
from mcap.reader import make_reader
from mcap.writer import IndexType, Writer
from para2body_ros.analysis import analyze
from para2body_ros.recording import CONFIG_METADATA_NAME
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String

TIMEOUT_S = 60.0
FUZZ_CASES = 20
FUZZ_SEED = 20261214


@pytest.fixture(scope='module')
def drop(tmp_path_factory):
    """Record a short full drop of sim_node (case 1 from 30 m, release at 1 s, to the ground)."""
    return record_node_run(tmp_path_factory.mktemp('runs'), release_altitude_m=30.0)


@pytest.fixture(scope='module')
def intact(drop):
    """Return analyze's summary of the intact drop log."""
    return analyze.summarize(analyze.read_run(drop.bag_dir))


def copy_bag(drop, tmp_path, name='bag'):
    """Return a copy of the drop's bag directory (``metadata.yaml`` and the ``.mcap``)."""
    target = tmp_path / name
    shutil.copytree(drop.bag_dir, target)
    return RecordedRun(target, target / drop.mcap_path.name)


def one_line_error(result, tool, code=1):
    """Assert a one-line ``<tool>: error:`` and no traceback; return the error line."""
    assert result.returncode == code, str(result)
    assert 'Traceback' not in result.stderr, str(result)
    errors = [line for line in result.stderr.splitlines() if line.startswith(f'{tool}: error:')]
    assert len(errors) == 1, str(result)
    return errors[0]


def strict_json(text):
    """Parse JSON, refusing ``NaN`` and ``Infinity`` (not JSON, though Python prints them)."""
    def refuse(token):
        raise ValueError(f'{token} is not JSON')
    return json.loads(text, parse_constant=refuse)


def _figures(summary):
    """Return the summary without what names the file."""
    return {k: v for k, v in summary.items() if k not in ('log', 'plots')}


def _chunk_starts(path):
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    return sorted(index.chunk_start_offset for index in summary.chunk_indexes)


@pytest.mark.parametrize('tool', ['analyze', 'replay'])
def test_a_zeroed_chunk_is_reported_not_skipped(tool, drop, tmp_path, run_exe):
    data = bytearray(drop.mcap_path.read_bytes())
    start = _chunk_starts(drop.mcap_path)[1]
    data[start:start + 64] = bytes(64)
    damaged = tmp_path / 'zeroed.mcap'
    damaged.write_bytes(bytes(data))
    args = ['--csv', tmp_path / 'run.csv'] if tool == 'analyze' else ['--rate', '100']
    line = one_line_error(run_exe([tool, damaged, *args], timeout=TIMEOUT_S), tool)
    assert 'chunk 2 of' in line and f'byte {start}' in line, line
    assert not (tmp_path / 'run.csv').exists()  # no CSV with rows silently missing


@pytest.mark.parametrize('tool', ['analyze', 'replay'])
def test_a_damaged_summary_is_refused(tool, drop, tmp_path, run_exe):
    """A topic renamed in the summary's copy of its channel (the summary has a CRC)."""
    data = bytearray(drop.mcap_path.read_bytes())
    footer = data[-8 - 29:-8]  # the 29-byte footer record before the closing magic
    summary_start = int.from_bytes(footer[9:17], 'little')
    where = data.index(b'/line/tension', summary_start) + len('/line/')
    data[where] = ord('T')
    damaged = tmp_path / 'summary.mcap'
    damaged.write_bytes(bytes(data))
    line = one_line_error(run_exe([tool, damaged], timeout=TIMEOUT_S), tool)
    assert 'the summary section is damaged' in line and 'recover' in line, line


@pytest.mark.parametrize('tool', ['analyze', 'replay'])
def test_metadata_yaml_that_is_not_utf8(tool, drop, tmp_path, run_exe):
    bag = copy_bag(drop, tmp_path)
    path = bag.bag_dir / 'metadata.yaml'
    path.write_bytes(path.read_bytes().replace(b'mcap', b'mc\xffp', 1))
    line = one_line_error(run_exe([tool, bag.bag_dir], timeout=TIMEOUT_S), tool)
    assert 'metadata.yaml is not UTF-8 text (byte 0xff' in line, line


def test_replay_params_file_that_is_not_utf8_or_missing(drop, tmp_path, run_exe):
    params = tmp_path / 'replay.yaml'
    params.write_bytes(b'/**:\n  ros__parameters:\n    note: "\xff\xfe"\n')
    for path in (params, tmp_path / 'missing.yaml'):
        result = run_exe(['replay', drop.bag_dir, '--ros-args', '--params-file', path],
                         timeout=TIMEOUT_S)
        line = one_line_error(result, 'replay', code=2)
        assert f'--params-file {path}' in line and ', at /' not in line, line
    line = one_line_error(run_exe(['replay', drop.bag_dir, '--ros-args', '--bogus'],
                                  timeout=TIMEOUT_S), 'replay', code=2)
    assert line.endswith('unknown ROS arguments: --bogus'), line


@pytest.mark.parametrize('tool', ['analyze', 'replay'])
def test_metadata_yaml_alias_bomb(tool, drop, tmp_path, run_exe):
    """A billion-laughs metadata.yaml is refused at once (printing it would never end)."""
    bag = copy_bag(drop, tmp_path)
    lines = ['a0: &a0 [' + ', '.join(['lol'] * 9) + ']']
    lines += [f'a{i}: &a{i} [' + ', '.join([f'*a{i - 1}'] * 9) + ']' for i in range(1, 10)]
    lines += ['rosbag2_bagfile_information:', '  storage_identifier: *a9',
              '  relative_file_paths: [*a9]']
    (bag.bag_dir / 'metadata.yaml').write_text('\n'.join(lines) + '\n')
    line = one_line_error(run_exe([tool, bag.bag_dir], timeout=TIMEOUT_S), tool)
    assert 'a YAML alias at line 2, column 10' in line and 'not allowed' in line, line
    nested = '[' * 50_000 + ']' * 50_000
    (bag.bag_dir / 'metadata.yaml').write_text(f'rosbag2_bagfile_information: {nested}\n')
    line = one_line_error(run_exe([tool, bag.bag_dir], timeout=TIMEOUT_S), tool)
    assert 'nested too deeply' in line, line


def test_a_damaged_schema_is_a_one_line_error(drop, tmp_path, run_exe):
    """A schema that still parses but names other fields; one that no longer parses."""
    with open(drop.mcap_path, 'rb') as stream:
        schemas = {s.name: s.data for s in make_reader(stream).get_summary().schemas.values()}
    pose = schemas['geometry_msgs/msg/PoseStamped']
    for old, new, words in ((b'Point position', b'Point pmsition', 'schema in the log is damaged'),
                            (b'float64 x', b'flo\xe1t64 x', 'cannot be parsed')):
        assert old in pose
        damaged = rewrite_log(drop.mcap_path, tmp_path / 'schema.mcap', schemas={
            'geometry_msgs/msg/PoseStamped': pose.replace(old, new, 1)})
        line = one_line_error(run_exe(['analyze', damaged], timeout=TIMEOUT_S), 'analyze')
        assert words in line and 'PoseStamped' in line, line


def test_deeply_nested_events_json_is_counted_not_fatal(drop, intact, tmp_path, run_exe):
    deep = serialize_message(String(data='[' * 100_000 + ']' * 100_000))
    log = rewrite_log(drop.mcap_path, tmp_path / 'nested.mcap',
                      add=[('/events', 2 * 10**9, deep)])
    result = run_exe(['analyze', log, '--json'], timeout=TIMEOUT_S).check()
    summary = strict_json(result.stdout)
    assert summary['unreadable_events'] == 1
    assert {k: v for k, v in _figures(summary).items() if k != 'unreadable_events'} == \
        {k: v for k, v in _figures(intact).items() if k != 'unreadable_events'}
    text = run_exe(['analyze', log], timeout=TIMEOUT_S).check().stdout
    assert '1 message(s) on /events are not a JSON event (ignored)' in text, text


def test_plots_without_line_tension(drop, tmp_path, run_exe):
    log = rewrite_log(drop.mcap_path, tmp_path / 'no_tension.mcap',
                      drop_topics=('/line/tension',))
    plots = tmp_path / 'plots'
    result = run_exe(['analyze', log, '--json', '--plots', plots], timeout=TIMEOUT_S).check()
    summary = strict_json(result.stdout)
    assert summary['peak_tension_source'].startswith('events')
    assert summary['peak_tension_sample_n'] is None
    assert all((plots / name).stat().st_size > 10_000
               for name in ('trajectory.png', 'time_series.png'))
    text = run_exe(['analyze', log], timeout=TIMEOUT_S).check().stdout
    assert "(value from the node's events; no line/tension sample after release" in text, text


def test_replay_skips_a_topic_name_ros_refuses(drop, tmp_path, run_exe):
    log = rewrite_log(drop.mcap_path, tmp_path / 'bad_name.mcap',
                      rename={'/cargo/twist': '/cargo/9twist'})
    with open(log, 'rb') as stream:
        stats = make_reader(stream).get_summary()
    counts = {stats.channels[c].topic: n
              for c, n in stats.statistics.channel_message_counts.items()}
    playable = sum(n for t, n in counts.items()
                   if t not in ('/cargo/9twist', '/release', '/reefing_cut'))
    result = run_exe(['replay', log, '--rate', '100'], timeout=TIMEOUT_S).check()
    output = result.stdout + result.stderr
    assert "'/cargo/9twist' is not a valid ROS topic name" in output, output
    assert f'played {playable} messages' in output, output


def test_replay_says_why_it_waits_at_a_gap(drop, tmp_path):
    """A message a million seconds after the others: replay says so, and Ctrl-C ends it."""
    log = rewrite_log(drop.mcap_path, tmp_path / 'gap.mcap',
                      add=[('/events', 10**15, serialize_message(String(data='{}')))])
    process = subprocess.Popen([str(PACKAGE_LIB / 'replay'), str(log), '--rate', '100'],
                               env=make_ros_env(), stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    watchdog = threading.Timer(TIMEOUT_S, process.kill)  # no line: fail, do not hang
    watchdog.start()
    try:
        lines = []
        for line in process.stdout:
            lines.append(line)
            if 'next message at log time 1000000.000 s' in line:
                break
        assert 'a gap in the log' in lines[-1], ''.join(lines)
        process.send_signal(signal.SIGINT)
        rest = process.communicate(timeout=TIMEOUT_S)[0]
    finally:
        watchdog.cancel()
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0 and 'Traceback' not in rest, rest


@pytest.mark.parametrize('tool', ['analyze', 'replay'])
def test_a_time_no_ros_time_can_hold(tool, drop, tmp_path, run_exe):
    log = rewrite_log(drop.mcap_path, tmp_path / 'late.mcap',
                      add=[('/cargo/pose', 2**64 - 1, serialize_message(PoseStamped()))])
    line = one_line_error(run_exe([tool, log], timeout=TIMEOUT_S), tool)
    assert '18446744073709551615 ns is beyond the latest time ROS can represent' in line, line


def test_json_has_null_for_nan_weight_and_poses(drop, tmp_path, run_exe):
    config = {'cargo_mass': 'nan', 'gravity': '9.81'}
    nan_pose = PoseStamped()
    nan_pose.pose.position.x = nan_pose.pose.position.z = math.nan
    log = rewrite_log(drop.mcap_path, tmp_path / 'nan.mcap',
                      metadata={CONFIG_METADATA_NAME: config},
                      add=[('/cargo/pose', 2 * 10**9 + 1, serialize_message(nan_pose))])
    summary = strict_json(run_exe(['analyze', log, '--json'], timeout=TIMEOUT_S).check().stdout)
    assert summary['cargo_weight_n'] is None and summary['opening_shock_factor'] is None
    assert 'gives W_c = nan N' in summary['cargo_weight_source']
    text = run_exe(['analyze', log, '--csv', tmp_path / 'nan.csv'], timeout=TIMEOUT_S).check()
    figures = [line.replace('W_c = nan N', '') for line in text.stdout.splitlines()
               if str(tmp_path) not in line]
    assert not any(re.search(r'\bnan\b', line) for line in figures), text.stdout  # n/a
    assert ',nan,' in (tmp_path / 'nan.csv').read_text()  # the CSV keeps the recorded value
    result = run_exe(['analyze', log, '--plots', tmp_path / 'plots'], timeout=TIMEOUT_S).check()
    assert (tmp_path / 'plots' / 'trajectory.png').exists(), str(result)


def test_plots_of_values_no_axis_can_span(drop, tmp_path, run_exe):
    """A diverged state: both bodies near the float limits, so an axis range overflows."""
    far, other = PoseStamped(), PoseStamped()
    far.pose.position.x, far.pose.position.z = 1e308, -1e308
    other.pose.position.x, other.pose.position.z = -1e308, 1e308
    log = rewrite_log(drop.mcap_path, tmp_path / 'far.mcap',
                      add=[('/cargo/pose', 2 * 10**9 + 1, serialize_message(far)),
                           ('/parachute/pose', 2 * 10**9 + 1, serialize_message(other))])
    line = one_line_error(run_exe(['analyze', log, '--plots', tmp_path / 'plots'],
                                  timeout=TIMEOUT_S), 'analyze')
    assert 'cannot draw the plots' in line, line


@pytest.mark.parametrize('tool', ['analyze', 'replay'])
def test_an_empty_log_says_it_holds_no_messages(tool, tmp_path, run_exe):
    """What ``recover`` writes from a log cut short right after its header."""
    path = tmp_path / 'empty.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start('ros2', 'para2body_ros')
        writer.finish()
    line = one_line_error(run_exe([tool, path], timeout=TIMEOUT_S), tool)
    assert line.endswith(f'{path} holds no messages: nothing to '
                         f'{"analyze" if tool == "analyze" else "play"}'), line


def test_metadata_found_without_a_metadata_index(drop, intact, tmp_path, run_exe):
    log = rewrite_log(drop.mcap_path, tmp_path / 'no_index.mcap',
                      index_types=IndexType.ALL & ~IndexType.METADATA)
    with open(log, 'rb') as stream:
        assert not make_reader(stream).get_summary().metadata_indexes
    summary = strict_json(run_exe(['analyze', log, '--json'], timeout=TIMEOUT_S).check().stdout)
    assert summary['cargo_weight_source'] == intact['cargo_weight_source']
    assert _figures(summary) == _figures(intact)


def test_a_log_without_statistics(drop, intact, tmp_path, run_exe):
    """The statistics record is optional in MCAP: the counts and times come from one read."""
    log = rewrite_log(drop.mcap_path, tmp_path / 'no_stats.mcap', statistics=False)
    with open(log, 'rb') as stream:
        assert make_reader(stream).get_summary().statistics is None
    summary = strict_json(run_exe(['analyze', log, '--json'], timeout=TIMEOUT_S).check().stdout)
    assert _figures(summary) == _figures(intact)
    assert summary['log']['end_s'] == intact['log']['end_s']
    played = []
    for path in (drop.bag_dir, log):
        result = run_exe(['replay', path, '--rate', '100', '--start-offset', '1'],
                         timeout=TIMEOUT_S).check()
        played.append(re.search(r'played (\d+) messages', result.stdout + result.stderr)[1])
    assert played[0] == played[1] and int(played[0]) > 0, played


def test_a_run_that_never_released(tmp_path, run_exe):
    rec = record_node_run(tmp_path / 'runs', t_end=3.0, auto_release_time=-1.0)
    summary = strict_json(run_exe(['analyze', rec.bag_dir, '--json'],
                                  timeout=TIMEOUT_S).check().stdout)
    assert summary['release_time_s'] is None
    assert summary['peak_tension_n'] is None and summary['opening_shock_factor'] is None
    assert summary['peak_tension_missing'] == 'the run never released'
    text = run_exe(['analyze', rec.bag_dir], timeout=TIMEOUT_S).check().stdout
    assert 'peak tension:             n/a (the run never released)' in text, text
    assert 'opening-shock factor:     n/a (the run never released)' in text, text
    assert '0 N' not in text and '0.000 (peak' not in text, text


# Fuzzing: seeded damaged copies of the real log.

def _damage(rng, drop, directory, k):
    """
    Write damaged copy ``k`` of the drop's bag.

    :returns: ``(bag dir, what was done, [(first, end) byte ranges damaged in the .mcap])``.
    """
    bag = copy_bag(drop, directory, f'case{k}')
    data = bytearray(bag.mcap_path.read_bytes())
    chunks = _chunk_starts(bag.mcap_path)
    kind = rng.choice(['flip', 'flip', 'flip structure', 'truncate', 'zero', 'zero chunk start',
                       'metadata.yaml'])
    if kind == 'flip':
        positions = [rng.randrange(len(data)) for _ in range(rng.randint(1, 8))]
    elif kind == 'flip structure':  # outside the chunks' compressed data: header, summary...
        last = chunks[-1] + 64
        positions = [rng.choice([rng.randrange(c, c + 64) for c in chunks]
                                + [rng.randrange(0, chunks[0]), rng.randrange(last, len(data))])
                     for _ in range(rng.randint(1, 4))]
    if kind in ('flip', 'flip structure'):
        for i in positions:
            data[i] ^= 1 << rng.randrange(8)
        what = f'{kind} at {positions}'
        ranges = [(i, i + 1) for i in positions]
    elif kind == 'truncate':
        size = rng.randrange(len(data))
        ranges = [(size, len(data))]
        del data[size:]
        what = f'truncated to {size} bytes'
    elif kind in ('zero', 'zero chunk start'):
        start = rng.choice(chunks) if kind == 'zero chunk start' else rng.randrange(len(data))
        length = 64 if kind == 'zero chunk start' else rng.randint(1, 4096)
        data[start:start + length] = bytes(len(data[start:start + length]))
        what = f'{length} bytes zeroed at {start}'
        ranges = [(start, start + length)]
    else:
        path = bag.bag_dir / 'metadata.yaml'
        text = bytearray(path.read_bytes())
        how = rng.choice(['flip', 'truncate', 'garbage'])
        if how == 'flip':
            for _ in range(rng.randint(1, 4)):
                text[rng.randrange(len(text))] ^= 1 << rng.randrange(8)
        elif how == 'truncate':
            del text[rng.randrange(len(text)):]
        else:
            text = bytearray(rng.randbytes(rng.randint(1, 512)))
        path.write_bytes(bytes(text))
        what = f'metadata.yaml: {how}'
        ranges = []
    bag.mcap_path.write_bytes(bytes(data))
    return bag.bag_dir, what, ranges


def _run(tool, args):
    try:
        done = subprocess.run([str(PACKAGE_LIB / tool), *map(str, args)], env=make_ros_env(),
                              capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    except subprocess.TimeoutExpired:
        return None
    return done


def _config_record(path):
    """Return the byte range of the run configuration record in an MCAP file."""
    with open(path, 'rb') as stream:
        indexes = make_reader(stream).get_summary().metadata_indexes
    (index,) = [i for i in indexes if i.name == CONFIG_METADATA_NAME]
    return index.offset, index.offset + index.length


def _check(tool, done, what, intact, expected, config_damaged):
    assert done is not None, f'{tool} hung on: {what}'
    report = f'{tool} on {what}:\nexit {done.returncode}\n{done.stdout}\n{done.stderr}'
    assert 'Traceback' not in done.stderr, report
    if done.returncode != 0:
        assert done.returncode in (1, 2), report
        errors = [line for line in done.stderr.splitlines() if line.startswith(f'{tool}: error:')]
        assert len(errors) == 1, report
        return 'error'
    if tool == 'analyze':
        summary = _figures(strict_json(done.stdout))
        if config_damaged:
            # MCAP metadata records have no checksum: damage in the run configuration record
            # may change W_c (and the factor) undetectably. Everything else must be exact.
            for key in ('cargo_weight_n', 'cargo_weight_source', 'opening_shock_factor'):
                summary.pop(key)
                intact = {k: v for k, v in intact.items() if k != key}
        assert summary == _figures(intact), report
        assert expected[1].read_text() == expected[0], report  # the whole time series
    else:
        assert f'played {expected} messages' in done.stdout + done.stderr, report
    return 'correct'


@pytest.mark.parametrize('tool', ['analyze', 'replay'])
def test_fuzzed_copies(tool, drop, intact, tmp_path, run_exe):
    """Seeded damaged copies: each a one-line error (exit 1 or 2) or the intact result."""
    rng = random.Random(f'{FUZZ_SEED}-{tool}')
    count = FUZZ_CASES if tool == 'analyze' else FUZZ_CASES // 2
    cases = [_damage(rng, drop, tmp_path, k) for k in range(count)]
    if tool == 'analyze':
        # The CSV of a log analyze accepts must be the intact log's, row for row.
        analyze.write_csv(analyze.read_run(drop.bag_dir), tmp_path / 'intact.csv')
        expected = [((tmp_path / 'intact.csv').read_text(), bag / 'run.csv')
                    for bag, _, _ in cases]
        commands = [[bag, '--json', '--csv', bag / 'run.csv'] for bag, _, _ in cases]
    else:
        done = run_exe(['replay', drop.bag_dir, '--rate', '100'], timeout=TIMEOUT_S).check()
        played = int(re.search(r'played (\d+) messages', done.stdout + done.stderr).group(1))
        expected = [played] * len(cases)
        commands = [[bag, '--rate', '100'] for bag, _, _ in cases]
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda args: _run(tool, args), commands))
    first, end = _config_record(drop.mcap_path)
    outcomes = [_check(tool, done, what, _figures(intact), want,
                       any(a < end and b > first for a, b in ranges))
                for done, (_, what, ranges), want in zip(results, cases, expected)]
    assert 'error' in outcomes  # the generator does damage
