"""
ROS 2 message definitions for MCAP schemas, built from the installed interface files.

rosbag2 stores, for every recorded type, a ``ros2msg`` schema whose text is the type's own
``.msg`` file followed by every type it depends on, each once, each preceded by a line of 80
``=`` and a ``MSG: pkg/Type`` line (no ``/msg/`` there: Foxglove's parser rejects it). This
module builds exactly that text from the ``.msg`` files installed under ``share/<pkg>/msg/``,
never from a hand-copied string, and reads the type hash (``RIHS01_...``) that rosbag2 puts in
channel metadata from the ``.json`` type description installed beside each ``.msg``.

Share directories are looked up in ``AMENT_PREFIX_PATH`` (in order) and then ``sys.prefix``
(a venv with ROS wheels installs them there without setting ``AMENT_PREFIX_PATH``).

Example::

    definition = message_definition('geometry_msgs/msg/PoseStamped')
    definition.name        # 'geometry_msgs/msg/PoseStamped'  (the MCAP schema name)
    definition.encoding    # 'ros2msg'
    definition.text        # the root .msg, then a line of '=' and 'MSG: std_msgs/Header'...
    definition.type_hash   # 'RIHS01_10f3...'
"""

from dataclasses import dataclass
import functools
import json
import os
from pathlib import Path
import re
import sys

from para2body_ros.recording.errors import RecordingError

#: The line that separates the definitions in a ``ros2msg`` schema text (80 ``=``).
DELIMITER = '=' * 80

#: Field types of the ROS interface language that are not messages.
PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})

_NAME = r'[A-Za-z][A-Za-z0-9_]*'
_TYPE_NAME = re.compile(rf'^({_NAME})/(?:(msg)/)?({_NAME})$')


@dataclass(frozen=True)
class MessageDefinition:
    """
    What an MCAP schema and a rosbag2 topic need to know about one message type.

    :param name: full type name ``pkg/msg/Type`` (the MCAP schema name rosbag2 writes).
    :param encoding: MCAP schema encoding, always ``'ros2msg'``.
    :param text: the concatenated definition text (root first, then each dependency once).
    :param type_hash: the type's ``RIHS01_...`` hash, or ``''`` when no description is installed.
    :param dependencies: ``pkg/Type`` names of every nested type, in the order they appear.
    """

    name: str
    encoding: str
    text: str
    type_hash: str
    dependencies: tuple


def split_type_name(type_name):
    """
    Split a message type name into package and type.

    :param type_name: ``pkg/msg/Type`` or ``pkg/Type``.
    :returns: ``(pkg, Type)``.
    :raises RecordingError: if the name is not of either form.
    """
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise RecordingError(
            f"message type name '{type_name}' is not of the form 'pkg/msg/Type'")
    return match.group(1), match.group(3)


def share_directories():
    """
    List the directories searched for ``<pkg>/msg/<Type>.msg``.

    :returns: ``share`` directories of each ``AMENT_PREFIX_PATH`` entry, then of ``sys.prefix``,
        without duplicates.
    """
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    seen = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share not in seen:
            seen.append(share)
    return seen


def _find_interface_file(package, type_name, suffix):
    for share in share_directories():
        candidate = share / package / 'msg' / f'{type_name}{suffix}'
        if candidate.is_file():
            return candidate
    return None


def _field_dependencies(text, package):
    """Return the nested message types of a .msg text, as 'pkg/Type', in order of appearance."""
    found = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith('#'):
            continue
        field_type = line.split()[0]
        # 'Type[]', 'Type[3]', 'Type[<=3]', 'string<=10', 'string<=10[]'.
        base = field_type.split('[', 1)[0].split('<=', 1)[0]
        if base in PRIMITIVE_TYPES:
            continue
        parts = base.split('/')
        if len(parts) == 1:
            dependency = f'{package}/{parts[0]}'
        elif len(parts) == 2:
            dependency = base
        elif len(parts) == 3 and parts[1] == 'msg':
            dependency = f'{parts[0]}/{parts[2]}'
        else:
            raise RecordingError(
                f"cannot understand field type '{field_type}' in a definition of package "
                f"'{package}'")
        if dependency not in found:
            found.append(dependency)
    return found


@functools.lru_cache(maxsize=None)
def _msg_text(package, type_name):
    path = _find_interface_file(package, type_name, '.msg')
    if path is None:
        searched = ', '.join(str(s) for s in share_directories())
        raise RecordingError(
            f"no installed definition of '{package}/msg/{type_name}': "
            f'{package}/msg/{type_name}.msg not found under {searched}')
    try:
        return path.read_text(encoding='utf-8')
    except OSError as err:
        raise RecordingError(f'cannot read {path}: {err.strerror}') from None


def type_hash(type_name):
    """
    Read the ``RIHS01_...`` hash of a message type from its installed type description.

    :param type_name: ``pkg/msg/Type`` or ``pkg/Type``.
    :returns: the hash string, or ``''`` if no ``<Type>.json`` is installed (rosbag2 writes an
        empty string in that case too).
    :raises RecordingError: if the description exists but cannot be read or has no hash.
    """
    package, name = split_type_name(type_name)
    path = _find_interface_file(package, name, '.json')
    if path is None:
        return ''
    full = f'{package}/msg/{name}'
    try:
        description = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError) as err:
        raise RecordingError(f'cannot read type description {path}: {err}') from None
    for entry in description.get('type_hashes', []):
        if entry.get('type_name') == full:
            return entry['hash_string']
    raise RecordingError(f"type description {path} has no hash for '{full}'")


@functools.lru_cache(maxsize=None)
def message_definition(type_name):
    """
    Build the rosbag2 ``ros2msg`` schema of a message type from the installed ``.msg`` files.

    The text is the type's ``.msg`` verbatim, then, depth first and in sorted order as
    rosbag2's ``LocalMessageDefinitionSource`` does, each dependency not yet written, as
    a newline, 80 ``=``, a newline, ``MSG: pkg/Type``, a newline, then its ``.msg`` text.

    :param type_name: ``pkg/msg/Type`` (``pkg/Type`` is accepted too).
    :returns: a :class:`MessageDefinition` named ``pkg/msg/Type``.
    :raises RecordingError: if the type, or one of its dependencies, is not installed.
    """
    package, name = split_type_name(type_name)
    root = f'{package}/{name}'
    seen = {root}
    order = []

    def append(pkg, typ, depth):
        if depth > 64:
            raise RecordingError(f"definition of '{type_name}' nests more than 64 levels deep")
        text = _msg_text(pkg, typ)
        parts = [text]
        for dependency in sorted(_field_dependencies(text, pkg)):
            if dependency in seen:
                continue
            seen.add(dependency)
            order.append(dependency)
            dep_pkg, dep_type = dependency.split('/')
            parts.append(f'\n{DELIMITER}\nMSG: {dependency}\n')
            parts.append(append(dep_pkg, dep_type, depth + 1))
        return ''.join(parts)

    text = append(package, name, 0)
    return MessageDefinition(
        name=f'{package}/msg/{name}',
        encoding='ros2msg',
        text=text,
        type_hash=type_hash(type_name),
        dependencies=tuple(order),
    )
