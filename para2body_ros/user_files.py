"""
The one reader of every file a user names (profiles, dispersions, summaries, params files).

Wind profiles, dispersion files and summaries, the params files of the studies and the files
``sim_node`` watches all come through here. Every such file is hostile until read: it may be a
FIFO, a device, a directory, gigabytes long, nested ten thousand deep, hold a 400-digit
integer, ``1e400``, ``.nan`` or a list where a number belongs. This module reads it within
fixed limits and turns whatever it cannot use into one :class:`UserFileError`: a line naming
the file, the place in it (``line 4``, ``rows[2].east_mps``) and what is accepted. The callers
turn that into their own error class.

- :func:`read_bytes`: regular files only (checked with ``stat`` before the open, and with
  ``fstat`` on the descriptor opened ``O_NONBLOCK``: a FIFO, a device or a directory is never
  read, and no open blocks), at most :data:`MAX_FILE_BYTES`; :func:`read_text` decodes UTF-8.
- :func:`load_yaml`, :func:`load_json` (and :func:`loads_yaml`, :func:`loads_json` of text): at
  most :data:`MAX_DOCUMENT_BYTES`, nested at most :data:`MAX_DEPTH` deep (checked before the
  parse, without recursion), at most :data:`MAX_NODES` values (an alias counted at each use),
  mapping keys text only, values mappings, lists, text, numbers, booleans or null.
- :func:`csv_rows`: CSV rows, a field as long as the file.
- :func:`number`: a value as a finite float, refusing booleans, containers, integers too large
  for a float, NaN and infinities.

Standard library and PyYAML only; no ROS, no numpy.
"""

import csv
import io
import json
import math
import os
import re
import stat

from para2body_ros.errors import Para2BodyError

MAX_FILE_BYTES = 16 * 1024 * 1024
"""Largest CSV file read, in bytes (a wind profile of 100,000 rows is about 4 MB)."""

MAX_DOCUMENT_BYTES = 1024 * 1024
"""Largest YAML or JSON file read, in bytes. PyYAML builds about 1 MB of rows a second on one
core, and ``sim_node`` reads a watched file between two steps: 1 MiB bounds that pause (a
sounding of 10,000 levels in YAML is 0.6 MB, a dispersion summary 2 kB)."""

MAX_DEPTH = 32
"""Deepest nesting of lists and mappings accepted (a ROS params file needs 4 or 5)."""

MAX_NODES = 250_000
"""Most values (scalars, lists, mappings; an alias once per use) in one document: four times
what a 1 MiB wind profile in YAML holds, and a quarter of a second to walk."""

MAX_SHOWN = 40
"""Longest echo of a value in a message; longer ones are cut with their length given."""

_KINDS = ((stat.S_ISDIR, 'a directory'), (stat.S_ISFIFO, 'a FIFO'),
          (stat.S_ISCHR, 'a character device'), (stat.S_ISBLK, 'a block device'),
          (stat.S_ISSOCK, 'a socket'))


class UserFileError(Para2BodyError, ValueError):
    """
    A file a user named cannot be used; ``str()`` is one line naming it and the place.

    :ivar path: the file, as given.
    :ivar where: the place in it (``'line 4'``, ``'rows[2].east_mps'``), or ``''``.
    :ivar problem: what is wrong and what is accepted, as a phrase.
    """

    def __init__(self, path, where, problem):
        self.path = str(path)
        self.where = where
        self.problem = problem
        place = f'{path}, {where}' if where else f'{path}'
        super().__init__(f'{place}: {problem}')


def shown(value):
    """
    Return a short, one-line, recursion-free echo of a value read from a file.

    Scalars as ``repr`` (cut to :data:`MAX_SHOWN` characters, the length given); a list or a
    mapping by its kind and size only, never its contents.
    """
    if isinstance(value, dict):
        return f'a mapping of {len(value)} key{"s" if len(value) != 1 else ""}'
    if isinstance(value, (list, tuple)):
        return f'a list of {len(value)} item{"s" if len(value) != 1 else ""}'
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10 ** 30:
        digits = len(str(abs(value))) if value.bit_length() < 14000 else 'over 4000'
        return f'an integer of {digits} digits'
    if not isinstance(value, (str, bytes, int, float, bool, type(None))):
        return f'a {type(value).__name__}'
    text = repr(value)
    if len(text) <= MAX_SHOWN:
        return text
    return f'{text[:MAX_SHOWN - 10]}... ({len(text)} characters)'


def brief(text):
    """Return ``text`` on one line (whitespace runs made one space), cut to :data:`MAX_SHOWN`."""
    text = ' '.join(str(text).split())
    if len(text) <= MAX_SHOWN:
        return text
    return f'{text[:MAX_SHOWN - 10]}... ({len(text)} characters)'


def kind_of(value):
    """Return the kind of a parsed value as a phrase: 'a mapping', 'a list', 'text', ..."""
    if isinstance(value, bool):
        return 'a boolean'
    if isinstance(value, dict):
        return 'a mapping'
    if isinstance(value, list):
        return 'a list'
    if isinstance(value, str):
        return 'text'
    if isinstance(value, (int, float)):
        return 'a number'
    if value is None:
        return 'null'
    return f'a {type(value).__name__}'


# Reading.

def _refuse_kind(path, mode):
    for test, kind in _KINDS:
        if test(mode):
            raise UserFileError(path, '', f'cannot read it ({kind}): accepted a regular file')
    if not stat.S_ISREG(mode):
        raise UserFileError(path, '', 'cannot read it (not a regular file): accepted a '
                            'regular file')


def read_bytes(path, limit=MAX_FILE_BYTES):
    """
    Return the bytes of the regular file ``path``, at most ``limit`` of them.

    A FIFO, a device, a socket or a directory (or a symbolic link to one) is refused without
    being read, and without an open that could block (``O_NONBLOCK``).

    :raises UserFileError: for a missing, unreadable, non-regular or too large file.
    """
    try:
        before = os.stat(path)
        _refuse_kind(path, before.st_mode)
        flags = os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | getattr(os, 'O_CLOEXEC', 0)
        fd = os.open(path, flags)
    except OSError as error:
        raise UserFileError(path, '', f'cannot read it ({error.strerror or error})') from None
    try:
        opened = os.fstat(fd)
        _refuse_kind(path, opened.st_mode)  # swapped for another kind after the stat
        if opened.st_size > limit:
            raise UserFileError(path, '', f'{opened.st_size} bytes, larger than {limit} bytes: '
                                f'accepted at most {limit} bytes')
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as error:
        raise UserFileError(path, '', f'cannot read it ({error.strerror or error})') from None
    finally:
        os.close(fd)
    if size > limit:
        raise UserFileError(path, '', f'larger than {limit} bytes: accepted at most {limit} '
                            'bytes')
    return b''.join(chunks)


def open_regular(path):
    """
    Open the regular file ``path`` for binary reading (a seekable file object).

    For the readers that stream a large file (run logs): the same refusal of non-regular files
    as :func:`read_bytes`, no size cap.

    :raises UserFileError: for a missing, unreadable or non-regular file.
    """
    try:
        _refuse_kind(path, os.stat(path).st_mode)
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY
                     | getattr(os, 'O_CLOEXEC', 0))
    except OSError as error:
        raise UserFileError(path, '', f'cannot read it ({error.strerror or error})') from None
    try:
        _refuse_kind(path, os.fstat(fd).st_mode)
        os.set_blocking(fd, True)
        return os.fdopen(fd, 'rb')
    except BaseException:
        os.close(fd)
        raise


def decode(path, data):
    """Return ``data`` as UTF-8 text (a BOM dropped), or refuse it naming the line."""
    try:
        return data.decode('utf-8-sig')
    except UnicodeDecodeError as error:
        line = data[:error.start].count(b'\n') + 1
        raise UserFileError(path, f'line {line}', f'not UTF-8 text (byte '
                            f'0x{data[error.start]:02x}): accepted UTF-8 text') from None


def read_text(path, limit=MAX_FILE_BYTES):
    """Return the UTF-8 text of the regular file ``path`` (:func:`read_bytes`)."""
    return decode(path, read_bytes(path, limit))


# Structure.

def _place(trail):
    """Return a key path (``rows[2].east_mps``) from a trail of ``(parent, key)`` links."""
    keys = []
    while trail is not None:
        trail, key = trail
        keys.append(key)
    text = ''
    for key in reversed(keys):
        text += f'[{key}]' if isinstance(key, int) else (f'.{key}' if text else f'{key}')
    return text


def check_tree(path, document, *, max_depth=MAX_DEPTH, max_nodes=MAX_NODES, text_keys=True):
    """
    Walk a parsed document without recursion; refuse what no reader here can take.

    Refused: nesting deeper than ``max_depth``, more than ``max_nodes`` values (an alias or a
    shared object counted at each use: an alias bomb stops here), a mapping key that is not
    text (with ``text_keys``), and any value other than a mapping, a list, text, a number, a
    boolean or null (YAML's timestamps, sets and binary).

    :returns: ``document``.
    :raises UserFileError: naming the place (the key path) and what is accepted.
    """
    stack = [(document, 0, None)]
    count = 0
    while stack:
        value, depth, trail = stack.pop()
        count += 1
        if count > max_nodes:
            raise UserFileError(path, '', f'more than {max_nodes} values (aliases counted at '
                                f'each use): accepted at most {max_nodes}')
        if isinstance(value, (dict, list)):
            if depth >= max_depth:
                raise UserFileError(path, _place(trail), f'nested deeper than {max_depth} '
                                    f'levels: accepted at most {max_depth}')
            if isinstance(value, list):
                stack.extend((item, depth + 1, (trail, i)) for i, item in enumerate(value))
                continue
            for key, item in value.items():
                if text_keys and not isinstance(key, str):
                    raise UserFileError(path, _place(trail) or 'the top level',
                                        f'key {shown(key)} is {kind_of(key)}: accepted text '
                                        'keys only')
                stack.append((item, depth + 1, (trail, key)))
        elif not (value is None or isinstance(value, (str, int, float))):
            raise UserFileError(path, _place(trail), f'{kind_of(value)} '
                                f'({brief(value)}): accepted a mapping, a list, text, a '
                                'number, a boolean or null')
    return document


def _line_of(text, offset):
    return text.count('\n', 0, offset) + 1


# A string (also one left open: its end never backtracks), or a bracket.
_JSON_TOKENS = re.compile(r'"(?:[^"\\]|\\.?)*"?|[\[\]{}]')
_JSON_STEPS = {'[': 1, '{': 1, ']': -1, '}': -1}


def _json_depth_check(path, text, max_depth):
    """Refuse JSON nested deeper than ``max_depth`` (brackets outside strings), no recursion."""
    if text.count('[') + text.count('{') <= max_depth:
        return
    depth = 0
    for match in _JSON_TOKENS.finditer(text):
        depth += _JSON_STEPS.get(match.group(), 0)
        if depth > max_depth:
            raise UserFileError(path, f'line {_line_of(text, match.start())}',
                                f'nested deeper than {max_depth} levels: accepted at most '
                                f'{max_depth}')


def loads_json(path, text, *, max_depth=MAX_DEPTH, max_nodes=MAX_NODES):
    """
    Parse JSON text read from ``path`` (or a message: ``path`` names it) within the limits.

    :raises UserFileError: for text that is not JSON, too deep, too large or of other types.
    """
    _json_depth_check(path, text, max_depth)
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise UserFileError(path, f'line {error.lineno} column {error.colno}',
                            f'not valid JSON ({error.msg})') from None
    except (ValueError, RecursionError) as error:  # a number of over 4300 digits
        raise UserFileError(path, '', f'not JSON this reader takes '
                            f'({_first_line(error)})') from None
    return check_tree(path, document, max_depth=max_depth, max_nodes=max_nodes)


def load_json(path, limit=MAX_DOCUMENT_BYTES):
    """Read and parse the JSON file ``path`` (:func:`read_text`, :func:`loads_json`)."""
    return loads_json(path, read_text(path, limit))


def _first_line(error):
    text = ' '.join(str(error).split()) or type(error).__name__
    return text if len(text) <= 120 else text[:110] + '...'


def _yaml_depth_check(yaml, loader, path, text, max_depth, max_nodes):
    """Refuse YAML nested too deep from its parse events, before PyYAML composes (recursively)."""
    depth = 0
    count = 0
    for event in yaml.parse(text, Loader=loader):
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > max_depth:
                raise UserFileError(path, f'line {event.start_mark.line + 1}',
                                    f'nested deeper than {max_depth} levels: accepted at most '
                                    f'{max_depth}')
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1
        elif not isinstance(event, (yaml.ScalarEvent, yaml.AliasEvent)):
            continue
        count += 1
        if count > max_nodes:
            raise UserFileError(path, '', f'more than {max_nodes} values: accepted at most '
                                f'{max_nodes}')


def loads_yaml(path, text, *, max_depth=MAX_DEPTH, max_nodes=MAX_NODES):
    """
    Parse YAML text read from ``path`` (safe tags only) within the limits.

    :raises UserFileError: for text that is not YAML (naming the line), too deep, too large,
        or holding keys that are not text or values of other types (timestamps, sets).
    """
    import yaml
    loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)  # libyaml's parser when built in
    try:
        _yaml_depth_check(yaml, loader, path, text, max_depth, max_nodes)
        document = yaml.load(text, Loader=loader)
    except UserFileError:
        raise
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f'line {mark.line + 1}' if mark is not None else ''
        problem = getattr(error, 'problem', None) or _first_line(error)
        if 'maximum nesting depth' in problem:  # libyaml's own cap (1000), met scanning ahead
            raise UserFileError(path, where, f'nested deeper than {max_depth} levels: accepted '
                                f'at most {max_depth}') from None
        raise UserFileError(path, where, f'not valid YAML ({problem})') from None
    except Exception as error:  # noqa: BLE001 - PyYAML's constructors on hostile scalars
        # A timestamp that is no date, an integer of over 4300 digits, an unhashable key; an
        # explicit tag on a scalar its constructor cannot take raises what that constructor
        # meets: '!!int ""' an IndexError, '!!timestamp x' an AttributeError, '!!bool x' a
        # KeyError.
        text = _first_line(error)
        if not isinstance(error, (ValueError, TypeError, OverflowError, RecursionError)):
            text = f'{type(error).__name__}: {text}'
        raise UserFileError(path, '', f'not YAML this reader takes ({text}): accepted '
                            'plain YAML scalars, or standard tags on values they fit') from None
    return check_tree(path, document, max_depth=max_depth, max_nodes=max_nodes)


def load_yaml(path, limit=MAX_DOCUMENT_BYTES):
    """Read and parse the YAML file ``path`` (:func:`read_text`, :func:`loads_yaml`)."""
    return loads_yaml(path, read_text(path, limit))


def csv_rows(path, text):
    """
    Yield ``(line_number, fields)`` of CSV text (the line a row starts on).

    Fields may be as long as the file (the csv module's own limit of 131,072 characters is
    raised to :data:`MAX_FILE_BYTES`); lines may end in LF, CRLF or CR alone.

    :raises UserFileError: for text the csv module refuses (a NUL byte), naming the line.
    """
    if csv.field_size_limit() < MAX_FILE_BYTES:
        csv.field_size_limit(MAX_FILE_BYTES)
    reader = csv.reader(io.StringIO(text, newline=None))  # CR, LF or CRLF line ends
    line = 1
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as error:
            raise UserFileError(path, f'line {reader.line_num}',
                                f'not CSV ({_first_line(error)}): accepted comma-separated '
                                'rows, one per line') from None
        yield line, row
        line = reader.line_num + 1


# Values.

def number(path, where, name, value, *, text=False, accepted='a finite number'):
    """
    Return a file's value as a finite float.

    :param name: the key or column, for the message.
    :param text: accept a number written as text too (``'12.5'``; CSV fields are text).
    :param accepted: the accepted range, as a phrase.
    :raises UserFileError: for a boolean, text (unless ``text``), a list, a mapping, null, an
        integer too large for a float, NaN or an infinity.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, str)) or (
            isinstance(value, str) and not text):
        raise UserFileError(path, where, f'{name} = {shown(value)} is not a number: accepted '
                            f'{accepted}')
    try:
        result = float(value)
    except ValueError:
        raise UserFileError(path, where, f'{name} = {shown(value)} is not a number: accepted '
                            f'{accepted}') from None
    except OverflowError:
        raise UserFileError(path, where, f'{name} = {shown(value)} is out of range: accepted '
                            f'{accepted}') from None
    if not math.isfinite(result):
        raise UserFileError(path, where, f'{name} = {shown(value)} is not finite: accepted '
                            f'{accepted}')
    return result
