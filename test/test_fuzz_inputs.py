"""
Generated hostile files against every reader of a file a user names (issue 17, item 1).

Seeded generators mutate a valid document of each reader (wind profile CSV and YAML, dispersion
summary JSON, dispersion file YAML, params file YAML, plain and ROS) into: typed trouble (a
400-digit or 5000-digit integer, ``1e400``, NaN, infinities, booleans, null, lists and mappings
where a number belongs, dates, binary, sets, unknown tags, long text), keys of other types,
nesting thousands deep (flow and block style, balanced or not), alias bombs, files over the size
caps (sparse), CSV fields over the csv module's limit, NUL bytes, invalid UTF-8; and every kind
of non-regular file (FIFO, directory, character device, socket, a symbolic link to each, a
dangling link, a link loop), also for the run-log readers. Every case must end, quickly, in a
value the reader accepts or in its own error class with one line naming the file. The watched
files of a running ``sim_node`` (in-process) get the same files, a FIFO swapped in among them:
the node logs one line, keeps its last good wind and ellipses, and steps on. The commands that
read these files and fly drops are run as subprocesses for the budget and the exit codes.
"""

import json
import math
import os
from pathlib import Path
import random
import socket
import threading

from helpers.inproc import node_factory, step
from para2body_ros.physics.errors import Para2BodyError
from para2body_ros.physics.landing_ellipse import DispersionFileError, read_summary
from para2body_ros.physics.wind import read_profile_rows, WindFileError
from para2body_ros.recording.bag import read_metadata_yaml
from para2body_ros.recording.errors import RecordingError
from para2body_ros.recording.reader import RunLog
from para2body_ros.recording.recover import recover
from para2body_ros.studies import dispersions, scans
from para2body_ros.user_files import MAX_DEPTH, MAX_DOCUMENT_BYTES, MAX_FILE_BYTES
import pytest
from rclpy.parameter import Parameter
import yaml

SEED = 17_2026
CASES = 60
"""Generated cases per reader and class."""

CALL_TIMEOUT_S = 30.0
"""A reader that has not returned by then is hung (a case takes milliseconds)."""

MAX_MESSAGE = 1000


# The readers, each with a valid document, its file suffix and its error class.

WIND_ROWS = [{'altitude_m': 0.0, 'east_mps': 1.0, 'north_mps': 0.0},
             {'altitude_m': 150.0, 'east_mps': 3.5, 'north_mps': -1.25},
             {'altitude_m': 600.0, 'speed_mps': 7.0, 'from_deg': 250.0}]
WIND_ROWS[2] = {'altitude_m': 600.0, 'east_mps': 6.0, 'north_mps': 2.0}

SUMMARY = {'drops': 200, 'mean_point_of_impact_m': {'east': 10.0, 'north': 2.0},
           'ellipses': [{'sigma': 1, 'semi_major_m': 20.0, 'semi_minor_m': 5.0,
                         'orientation_deg_from_east': 30.0, 'probability': 0.39},
                        {'sigma': 2, 'semi_major_m': 40.0, 'semi_minor_m': 10.0,
                         'orientation_deg_from_east': 30.0}]}

DISPERSIONS = {'filling_time': 'normal:0.5',
               'wind_east': {'distribution': 'uniform', 'low': -3, 'high': 3},
               'release_delay_s': {'distribution': 'triangular', 'low': -1, 'mode': 0,
                                   'high': 1.5}}

PARAMS = {'case': 3, 'filling_time': 3.0, 'line_length': 20.0}
ROS_PARAMS = {'/**': {'ros__parameters': {'case': 3, 'filling_time': 3.0,
                                          'publish_rate_hz': 50.0}}}


def _check_rows(rows):
    assert rows and all(math.isfinite(v) for row in rows for v in row)
    assert all(a[0] < b[0] for a, b in zip(rows, rows[1:]))


def _check_ellipses(ellipses):
    assert 1 <= len(ellipses) <= 32
    assert all(math.isfinite(v) for e in ellipses for v in (e.east, e.semi_major, e.yaw))


READERS = {
    'wind_yaml': ('.yaml', {'rows': WIND_ROWS}, read_profile_rows, WindFileError, _check_rows),
    'summary_json': ('.json', SUMMARY, read_summary, DispersionFileError, _check_ellipses),
    'dispersions_yaml': ('.yaml', DISPERSIONS, dispersions.load, dispersions.DispersionError,
                         lambda out: out and all(d.name for d in out)),
    'params_yaml': ('.yaml', PARAMS, scans.load_params, scans.ScanError,
                    lambda out: isinstance(out, tuple)),
    'ros_params_yaml': ('.yaml', ROS_PARAMS, scans.load_params, scans.ScanError,
                        lambda out: isinstance(out, tuple)),
}
"""``name: (suffix, valid document, reader, error class, check of an accepted result)``."""


# Hostile values, as the text each format writes them in.

def _big_int(rng):
    return rng.choice(['9' * 400, '-' + '9' * 400, '1' + '0' * rng.randint(309, 4000),
                       '9' * 5000])


YAML_VALUES = [
    '1e400', '-1e400', '.nan', '.NaN', '.inf', '-.inf', 'true', 'false', 'null', '~', '[]', '{}',
    '[1, [2, [3]]]', '{a: 1, b: [2]}', '"text"', "'1e7'", '2001-01-01', '2001-13-45',
    '2001-01-01 10:00:00', '!!binary aGVsbG8=', '!!set {a, b}', '0x1F', '0o17', '1_000',
    '12:30:00', '!!float "nan"', '!!int "99999999999999999999999999999999999999999999"',
    '!!python/object:os.system [ls]', '!!str 5', '*undefined', '"\\u0000"', '""', "''",
    '"' + 'x' * 200_000 + '"', '1e-400', '-0.0', '5e-324', '1.7976931348623157e308',
    '!!timestamp 2001-01-01', '!!omap [{a: 1}]', '!!pairs [{a: 1}]', '? a', '&anchor 3',
    '"\\ud800"', '|\n  block\n  text',
]

JSON_VALUES = [
    '1e400', '-1e400', '1E+309', 'NaN', 'Infinity', '-Infinity', 'true', 'false', 'null', '[]',
    '{}', '[1, [2, [3]]]', '{"a": 1}', '"text"', '"1.5"', '"' + 'x' * 200_000 + '"', '-0',
    '5e-324', '1e-400', '"\\ud800"', '"\\u0000"', '0', '-1', '1.5', '3',
]

YAML_KEYS = ['1', '-7', 'true', 'null', '1.5', '.nan', '[1, 2]', '{a: 1}', '2001-01-01',
             '"k\\nk"', '"' + 'k' * 100_000 + '"', '!!binary aGk=', '"filling_time "', '""']


def _hostile_value(rng, flavour):
    if rng.random() < 0.2:
        return _big_int(rng)
    if rng.random() < 0.15:
        return _deep_text(rng, flavour, rng.choice([MAX_DEPTH + 1, 200, 1000, 5000]))
    return rng.choice(YAML_VALUES if flavour == 'yaml' else JSON_VALUES)


def _deep_text(rng, flavour, depth, balanced=True):
    """Nesting ``depth`` deep: lists or mappings, flow style (YAML block style for lists)."""
    inner = '1'
    if flavour == 'yaml' and rng.random() < 0.3:
        return '- ' * depth + inner if balanced else '[' * depth
    if rng.random() < 0.5:
        opening, closing = '[', ']'
    else:
        opening, closing = ('{"a": ', '}') if flavour == 'json' else ('{a: ', '}')
    return opening * depth + inner + (closing * depth if balanced else '')


class Raw:
    """A value written into the file as this raw text (a hostile one)."""

    def __init__(self, text):
        self.text = text


def _emit(value, flavour):
    """Write a document in flow style (YAML flow or JSON), Raw parts as they are."""
    if isinstance(value, Raw):
        return value.text
    if isinstance(value, dict):
        items = []
        for key, item in value.items():
            key_text = key.text if isinstance(key, Raw) else json.dumps(str(key))
            items.append(f'{key_text}: {_emit(item, flavour)}')
        return '{' + ', '.join(items) + '}'
    if isinstance(value, list):
        return '[' + ', '.join(_emit(item, flavour) for item in value) + ']'
    return json.dumps(value)


def _emit_block(value):
    """Write a YAML document in block style, Raw parts as they are."""
    raws = {}

    def swap(node):
        if isinstance(node, Raw):
            marker = f'RAW{len(raws)}X'
            raws[marker] = node.text
            return marker
        if isinstance(node, dict):
            return {swap(k): swap(v) for k, v in node.items()}
        if isinstance(node, list):
            return [swap(v) for v in node]
        return node
    text = yaml.safe_dump(swap(value), default_flow_style=False, sort_keys=False, width=1 << 30)
    for marker, raw in raws.items():
        if '\n' in raw and not raw.startswith('|'):
            raw = json.dumps(raw)
        text = text.replace(marker, raw.replace('\n', '\n  ') if raw.startswith('|') else raw)
    return text


def _places(value, trail=()):
    """Yield the trail of every node of a document (the root is ``()``)."""
    yield trail
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _places(item, trail + (key,))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from _places(item, trail + (i,))


def _replaced(value, trail, new):
    if not trail:
        return new
    head, rest = trail[0], trail[1:]
    if isinstance(value, dict):
        return {k: (_replaced(v, rest, new) if k == head else v) for k, v in value.items()}
    return [(_replaced(v, rest, new) if i == head else v) for i, v in enumerate(value)]


def _rekeyed(value, trail, new_key):
    """Rename the key at ``trail`` (a mapping's key) to ``new_key``."""
    if len(trail) == 1:
        return {(new_key if k == trail[0] else k): v for k, v in value.items()}
    head, rest = trail[0], trail[1:]
    if isinstance(value, dict):
        return {k: (_rekeyed(v, rest, new_key) if k == head else v) for k, v in value.items()}
    return [(_rekeyed(v, rest, new_key) if i == head else v) for i, v in enumerate(value)]


def _mutations(rng, document, flavour, kind):
    """Return one mutated document's text of ``kind`` ('typed', 'keys', 'deep', 'alias')."""
    places = list(_places(document))
    if kind == 'typed':
        mutated = document
        for _ in range(rng.randint(1, 3)):
            trail = rng.choice(list(_places(mutated)))
            mutated = _replaced(mutated, trail, Raw(_hostile_value(rng, flavour)))
    elif kind == 'keys':
        keyed = [t for t in places if t and isinstance(_at(document, t[:-1]), dict)]
        trail = rng.choice(keyed)
        key = rng.choice(YAML_KEYS) if flavour == 'yaml' else json.dumps(
            rng.choice(['', 'k\nk', 'k' * 100_000, trail[-1] + ' ', '\u0000']))
        mutated = _rekeyed(document, trail, Raw(key))
    elif kind == 'deep':
        depth = rng.choice([MAX_DEPTH + 1, MAX_DEPTH + 2, 100, 999, 1001, 5000, 50_000])
        mutated = _replaced(document, rng.choice(places),
                            Raw(_deep_text(rng, flavour, depth, balanced=rng.random() < 0.8)))
    else:  # an alias bomb: each level holds nine uses of the one below
        levels = rng.randint(6, 9)
        lines = ['bomb0: &b0 [1, 2, 3, 4, 5, 6, 7, 8, 9]']
        lines += [f'bomb{i}: &b{i} [' + ', '.join([f'*b{i - 1}'] * 9) + ']'
                  for i in range(1, levels)]
        return '\n'.join(lines) + '\n' + _emit_block(document)
    if flavour == 'yaml' and rng.random() < 0.5:
        return _emit_block(mutated)
    return _emit(mutated, flavour)


def _at(value, trail):
    for key in trail:
        value = value[key]
    return value


def _call(fn, *args):
    """Call ``fn(*args)`` in a thread; fail if it does not return (a hang, e.g. on a FIFO)."""
    box = {}

    def run():
        try:
            box['value'] = fn(*args)
        except BaseException as error:  # noqa: BLE001 - reported by the caller
            box['error'] = error
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(CALL_TIMEOUT_S)
    assert not thread.is_alive(), f'{fn.__name__}{args} hung for {CALL_TIMEOUT_S} s'
    return box


def _outcome(name, path, label):
    """Read ``path`` with reader ``name``: an accepted value, or its own one-line error."""
    _, _, reader, error_class, check = READERS[name]
    box = _call(reader, path)
    if 'error' not in box:
        check(box['value'])
        return 'accepted'
    error = box['error']
    assert isinstance(error, error_class), (label, path, repr(error))
    _one_line(error, path, label)
    return 'refused'


def _one_line(error, path, label):
    message = str(error)
    assert '\n' not in message and '\r' not in message, (label, message[:300])
    assert str(path) in message, (label, message[:300])
    assert len(message) <= MAX_MESSAGE, (label, len(message), message[:300])


@pytest.mark.parametrize('name', sorted(READERS))
@pytest.mark.parametrize('kind', ['typed', 'keys', 'deep', 'alias'])
def test_generated_documents_are_read_or_refused_in_one_line(tmp_path, name, kind):
    suffix, document, *_ = READERS[name]
    flavour = 'json' if suffix == '.json' else 'yaml'
    if kind == 'alias' and flavour == 'json':
        pytest.skip('JSON has no aliases')
    rng = random.Random(f'{SEED}-{name}-{kind}')
    outcomes = []
    cases = CASES // 3 if kind == 'alias' else CASES  # (each walks MAX_NODES values)
    for case in range(cases):
        text = _mutations(rng, document, flavour, kind)
        path = tmp_path / f'{kind}_{case}{suffix}'
        path.write_text(text, encoding='utf-8', errors='surrogatepass')
        outcomes.append(_outcome(name, path, f'{kind} case {case}: {text[:200]!r}'))
    # Each class is made of trouble: most cases are refused (some hostile values are fine,
    # e.g. a number written as text in a wind profile, or a long text where text belongs).
    assert outcomes.count('refused') >= cases // 3, outcomes


@pytest.mark.parametrize('name', sorted(READERS))
def test_the_valid_documents_are_read(tmp_path, name):
    suffix, document, *_ = READERS[name]
    for style, text in [('flow', _emit(document, 'json')), ('block', _emit_block(document))]:
        if suffix == '.json' and style == 'block':
            continue
        path = tmp_path / f'{style}{suffix}'
        path.write_text(text)
        assert _outcome(name, path, style) == 'accepted'


# CSV wind profiles.

CSV_ROWS = [['altitude_m', 'east_mps', 'north_mps'], ['0', '1', '0'], ['150', '3.5', '-1.25'],
            ['600', '6', '2']]

CSV_FIELDS = ['1e400', '-1e400', 'nan', 'NaN', 'inf', '-inf', 'Infinity', '9' * 400,
              '9' * 5000, '', ' ', 'abc', '1_000', '0x1p3', '1e-400', '--1', '1,5', 'true',
              '1' * 200_000, '"', '\u0000', '1\u00a0', '\u0661', '٣']


def _csv_case(rng):
    rows = [list(r) for r in CSV_ROWS]
    roll = rng.random()
    if roll < 0.55:
        for _ in range(rng.randint(1, 3)):
            row = rng.randrange(len(rows))
            rows[row][rng.randrange(len(rows[row]))] = rng.choice(CSV_FIELDS)
    elif roll < 0.7:
        row = rng.randrange(len(rows))
        rows[row] = rows[row] + ['x'] * rng.randint(1, 5) if rng.random() < 0.5 else \
            rows[row][:rng.randint(0, 2)]
    elif roll < 0.8:
        rows[rng.randrange(len(rows))][0] = 'x' * rng.choice([131_073, 500_000, 2_000_000])
    text = '\n'.join(','.join(r) for r in rows) + '\n'
    data = text.encode('utf-8', 'surrogatepass')
    if roll >= 0.9:
        at = rng.randrange(len(data))
        data = data[:at] + rng.choice([b'\xff', b'\xc3', b'\x00', b'\r', b'"\n"']) + data[at:]
    elif roll >= 0.8:
        data = data[:-1] + b'\n' + b'1,2,3\n' * rng.choice([10, 200_000])  # unsorted, or many
    return data


def test_generated_csv_profiles_are_read_or_refused_in_one_line(tmp_path):
    rng = random.Random(f'{SEED}-csv')
    outcomes = []
    for case in range(2 * CASES):
        data = _csv_case(rng)
        path = tmp_path / f'case_{case}.csv'
        path.write_bytes(data)
        box = _call(read_profile_rows, path)
        if 'error' in box:
            assert isinstance(box['error'], WindFileError), (case, data[:200], box['error'])
            _one_line(box['error'], path, f'csv case {case}')
            outcomes.append('refused')
        else:
            _check_rows(box['value'])
            outcomes.append('accepted')
    assert outcomes.count('refused') >= CASES


# Files over the caps, without writing them (sparse), and just under.

@pytest.mark.parametrize('name, suffix, cap', [
    ('wind_csv', '.csv', MAX_FILE_BYTES), ('wind_yaml', '.yaml', MAX_DOCUMENT_BYTES),
    ('summary_json', '.json', MAX_DOCUMENT_BYTES),
    ('dispersions_yaml', '.yaml', MAX_DOCUMENT_BYTES),
    ('params_yaml', '.yaml', MAX_DOCUMENT_BYTES)])
def test_files_over_the_size_cap_are_refused_unread(tmp_path, name, suffix, cap):
    reader, error_class = ((read_profile_rows, WindFileError) if name.startswith('wind')
                           else READERS[name][2:4])
    for size in (cap + 1, 4 * cap, 1 << 40):
        path = tmp_path / f'big_{size}{suffix}'
        with open(path, 'wb') as stream:
            stream.truncate(size)  # sparse: no disk used
        box = _call(reader, path)
        assert isinstance(box.get('error'), error_class), box
        _one_line(box['error'], path, size)
        assert f'accepted at most {cap} bytes' in str(box['error'])


# Every kind of non-regular file, for every reader, run logs included.

def _non_regular(folder, suffix):
    """Yield ``(label, path)`` of a FIFO, directory, devices, a socket and links to them."""
    folder.mkdir(parents=True, exist_ok=True)
    fifo = folder / f'fifo{suffix}'
    os.mkfifo(fifo)
    yield 'FIFO', fifo
    directory = folder / f'dir{suffix}'
    directory.mkdir()
    yield 'directory', directory
    for device in ('/dev/zero', '/dev/null', '/dev/urandom', '/dev/tty'):
        if os.path.exists(device):
            link = folder / f'{Path(device).name}{suffix}'
            link.symlink_to(device)
            yield f'link to {device}', link
    sock_path = folder / f'sock{suffix}'
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(str(sock_path))
    try:
        yield 'socket', sock_path
        for target, label in ((fifo, 'FIFO'), (directory, 'directory'), (sock_path, 'socket')):
            link = folder / f'link_to_{label}{suffix}'
            link.symlink_to(target)
            yield f'link to a {label}', link
        dangling = folder / f'dangling{suffix}'
        dangling.symlink_to(folder / 'nowhere')
        yield 'dangling link', dangling
        loop = folder / f'loop{suffix}'
        loop.symlink_to(loop)
        yield 'link loop', loop
    finally:
        server.close()


NON_REGULAR_READERS = {
    'wind_csv': ('.csv', read_profile_rows, WindFileError),
    'wind_yaml': ('.yaml', read_profile_rows, WindFileError),
    'summary_json': ('.json', read_summary, DispersionFileError),
    'dispersions_yaml': ('.yaml', dispersions.load, dispersions.DispersionError),
    'params_yaml': ('.yaml', scans.load_params, scans.ScanError),
    'run_log': ('.mcap', RunLog, RecordingError),
    'recover': ('.mcap', recover, RecordingError),
}


@pytest.mark.parametrize('name', sorted(NON_REGULAR_READERS))
def test_non_regular_files_are_refused_without_blocking(tmp_path, name):
    suffix, reader, error_class = NON_REGULAR_READERS[name]
    seen = 0
    for label, path in _non_regular(tmp_path / 'files', suffix):
        box = _call(reader, path)
        assert isinstance(box.get('error'), error_class), (label, box)
        message = str(box['error'])
        assert '\n' not in message and str(path) in message, (label, message)
        seen += 1
    assert seen >= 10


def test_a_bag_whose_metadata_is_a_fifo_is_refused_without_blocking(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    os.mkfifo(bag / 'metadata.yaml')
    for reader in (read_metadata_yaml, RunLog):
        box = _call(reader, bag)
        assert isinstance(box.get('error'), RecordingError), box
        assert 'a FIFO' in str(box['error']) and 'accepted a regular file' in str(box['error'])


def test_every_refusal_is_a_package_error():
    for error_class in (WindFileError, DispersionFileError, dispersions.DispersionError,
                        RecordingError):
        assert issubclass(error_class, Para2BodyError)


# The files a running sim_node watches: swapped for hostile ones under it.

def _hostile_replacements(rng, folder, suffix, document, count):
    """Yield ``(label, writer)``: each writer puts a hostile file at a path."""
    flavour = 'json' if suffix == '.json' else 'yaml'
    kinds = ['typed', 'keys', 'deep'] + ([] if flavour == 'json' else ['alias'])
    for case in range(count):
        kind = rng.choice(kinds)
        text = _mutations(rng, document, flavour, kind)

        def write(path, text=text):
            tmp = path.with_name(path.name + '.new')
            tmp.write_text(text, encoding='utf-8', errors='surrogatepass')
            os.replace(tmp, path)
        yield f'{kind} {case}', write

    def fifo(path):
        tmp = path.with_name(path.name + '.fifo')
        os.mkfifo(tmp)
        os.replace(tmp, path)

    def directory(path):
        os.unlink(path)
        path.mkdir()

    def zero(path):
        if path.is_dir():
            path.rmdir()
        tmp = path.with_name(path.name + '.link')
        tmp.symlink_to('/dev/zero')
        os.replace(tmp, path)

    def big(path):
        tmp = path.with_name(path.name + '.big')
        with open(tmp, 'wb') as stream:
            stream.truncate(1 << 34)
        os.replace(tmp, path)
    yield from (('FIFO', fifo), ('symlink to /dev/zero', zero), ('16 GiB sparse', big),
                ('directory', directory))


@pytest.mark.parametrize('parameter, suffix, document', [
    ('wind_profile_file', '.yaml', {'rows': WIND_ROWS}),
    ('dispersion_summary_file', '.json', SUMMARY)])
def test_a_running_sim_node_keeps_its_last_good_file(tmp_path, parameter, suffix, document):
    path = tmp_path / f'watched{suffix}'
    path.write_text(_emit(document, 'json'))
    rng = random.Random(f'{SEED}-watched-{parameter}')
    with node_factory(tmp_path / 'runs') as make:
        node, seen = make(**{parameter: str(path)})
        logged = []
        node.get_logger().error = logged.append  # the node's error lines, as it logs them
        reader = read_profile_rows if parameter == 'wind_profile_file' else read_summary

        def current():
            return node.wind if parameter == 'wind_profile_file' else node._files.dispersion.value
        good = current()
        assert good
        refused = 0
        for label, write in _hostile_replacements(rng, tmp_path, suffix, document, 40):
            before = len(logged)
            write(path)
            taken = 'error' not in _call(reader, path)  # some mutations are valid files
            box = _call(node._files.check)
            assert 'error' not in box, (label, box)
            if taken:
                assert current() is not good, label
                good = current()
            else:
                assert current() is good, label
                refused += 1
            new_lines = logged[before:]
            assert all('\n' not in line for line in new_lines), new_lines
            assert len(new_lines) <= 1, (label, new_lines)
            ok, message = step(node)
            assert ok, (label, message)
        assert refused >= 20
        # A good file again: taken.
        if path.is_dir():
            path.rmdir()
        path.unlink(missing_ok=True)
        path.write_text(_emit(document, 'json'))
        node._files.check()
        assert step(node)[0]
        result, = node.set_parameters([Parameter(parameter, value=str(tmp_path / 'gone'))])
        assert not result.successful and '\n' not in result.reason
        assert seen.messages  # it published all along


# The commands: refusals before any work, with the budget named, and recover's exit code.

def _one_line_error(result, prog, code=2):
    assert result.returncode == code, str(result)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'{prog}: error: '), str(result)
    return lines[0]


@pytest.mark.system
def test_commands_refuse_hostile_files_in_one_line(run_exe, tmp_path):
    fifo = tmp_path / 'fifo.yaml'
    os.mkfifo(fifo)
    deep = tmp_path / 'deep.yaml'
    deep.write_text('[' * 100_000)
    zero = tmp_path / 'zero.csv'
    zero.symlink_to('/dev/zero')
    cases = [
        (['montecarlo', '--cases', '1', '--n', '3', '--dispersions', '/dev/zero'],
         'montecarlo', 'a character device'),
        (['montecarlo', '--cases', '1', '--n', '3', '--dispersions', str(deep)], 'montecarlo',
         'nested deeper than'),
        (['sweep', '--params-file', str(fifo)], 'sweep', 'a FIFO'),
        (['carp', '--params-file', str(deep)], 'carp', 'nested deeper than'),
        (['carp', '--wind-profile', str(zero)], 'carp', 'a character device'),
    ]
    for cmd, prog, words in cases:
        line = _one_line_error(run_exe(cmd, timeout=120), prog)
        assert words in line, line


@pytest.mark.system
@pytest.mark.parametrize('args, words', [
    (['--dt', '1e-300'], 'dt = 1e-300 s makes 1.9e+302 steps'),
    (['--release-altitude', '100000', '--dt', '0.0001'], 'accepted at most 3e+06 steps per drop'),
    (['--release-altitude', '100000'], 'steps to the bound t = '),
])
def test_carp_refuses_a_drop_over_the_step_budget_before_any_work(run_exe, args, words):
    line = _one_line_error(run_exe(['carp', *args], timeout=120), 'carp')
    assert words in line and 'accepted at most 3e+06 steps per drop' in line, line


def test_the_planning_drop_refuses_generated_steps_over_the_budget():
    from para2body_ros.limits import MAX_STEPS
    from para2body_ros.physics import table1
    from para2body_ros.physics.carp import fall_bound, simulate_drop, StepBudgetError
    rng = random.Random(f'{SEED}-budget')
    config = table1.case(1)
    for _ in range(40):
        altitude = 10 ** rng.uniform(1, 300)
        dt = 10 ** rng.uniform(-300, 0)
        bound = fall_bound(config, altitude)
        if bound / dt <= MAX_STEPS:
            continue
        with pytest.raises((StepBudgetError, ValueError)) as raised:
            _call_value(simulate_drop, config, altitude=altitude, dt=dt)
        assert '\n' not in str(raised.value)


def _call_value(fn, *args, **kwargs):
    box = _call(lambda: fn(*args, **kwargs))
    if 'error' in box:
        raise box['error']
    return box['value']


def _recorded_log(folder):
    """Record a small run log (two topics, several chunks); return (path, first chunk span)."""
    from mcap.reader import make_reader
    from para2body_ros.recording import RunRecorder
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64
    rec = RunRecorder(folder, 'run', chunk_duration_ns=500_000_000)
    rec.add_topic('/x', 'std_msgs/msg/Float64')
    for i in range(300):
        rec.write('/x', serialize_message(Float64(data=float(i))), i * 10_000_000)
    assert rec.close()
    with open(rec.mcap_path, 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    first = min(chunks, key=lambda c: c.chunk_start_offset)
    return rec.mcap_path, first.chunk_start_offset, first.chunk_start_offset + first.chunk_length


def test_recover_exits_1_on_a_log_cut_inside_its_first_chunk(tmp_path, run_main):
    path, start, end = _recorded_log(tmp_path / 'runs')
    data = path.read_bytes()
    rng = random.Random(f'{SEED}-recover')
    for cut in sorted({start + 1, end - 1, *(rng.randrange(start, end) for _ in range(2))}):
        cut_path = tmp_path / f'cut_{cut}.mcap'
        cut_path.write_bytes(data[:cut])
        out = tmp_path / f'out_{cut}.mcap'
        result = run_main(['recover', str(cut_path), str(out)])
        line = _one_line_error(result, 'recover', code=1)
        assert 'nothing to recover' in line and 'no complete message' in line, line
        assert not out.exists() and cut_path.read_bytes() == data[:cut]
    # In place too: the input stays as it was, no backup is made.
    cut_path = tmp_path / 'in_place.mcap'
    cut_path.write_bytes(data[:end - 1])
    _one_line_error(run_main(['recover', str(cut_path)]), 'recover', code=1)
    assert cut_path.read_bytes() == data[:end - 1]
    assert not (tmp_path / 'in_place.mcap.orig').exists()


@pytest.mark.system
def test_the_nodes_refuse_a_params_file_that_is_no_regular_file(run_exe, tmp_path):
    log, _, _ = _recorded_log(tmp_path / 'runs')
    for label, path in _non_regular(tmp_path / 'params', '.yaml'):
        if label in ('link to /dev/null', 'link to /dev/tty', 'link to /dev/urandom',
                     'dangling link', 'link loop'):
            continue  # (one device is enough here, /dev/zero; a missing file is rcl's to name)
        for cmd, prog in ((['sim_node'], 'sim_node'), (['carp_release'], 'carp_release'),
                          (['replay', str(log)], 'replay')):
            result = run_exe([*cmd, '--ros-args', '--params-file', str(path)], timeout=60)
            line = _one_line_error(result, prog)
            assert f"cannot read the params file '{path}'" in line, (label, line)
