"""
rosbag2 bag-directory metadata (``metadata.yaml``), Jazzy format (version 9).

A rosbag2 bag is a directory ``<bag>/`` holding ``<bag>_0.mcap`` and ``metadata.yaml``. The
YAML's root key is ``rosbag2_bagfile_information``; under it, in rosbag2's key order::

    version: 9
    storage_identifier: mcap
    duration: {nanoseconds: <last log time - first log time>}
    starting_time: {nanoseconds_since_epoch: <first log time>}
    message_count: <n>
    topics_with_message_count:
      - topic_metadata:
          name: /topic
          type: pkg/msg/Type
          serialization_format: cdr
          offered_qos_profiles: [<QoS mappings, see para2body_ros.recording.qos>]
          type_description_hash: RIHS01_...
        message_count: <n>
    compression_format: ''
    compression_mode: ''
    relative_file_paths: [<bag>_0.mcap]
    files:
      - {path: <bag>_0.mcap, starting_time: ..., duration: ..., message_count: <n>}
    custom_data: {<str>: <str>} or null
    ros_distro: jazzy

Compression is per MCAP chunk, so ``compression_format``/``compression_mode`` stay empty, as
rosbag2 writes them for MCAP chunk compression. The same mapping (without the root key) is
stored in the MCAP file as the metadata record ``rosbag2`` / ``serialized_metadata``, which
is where rosbag2 reads the version from when given the bare ``.mcap``.

The topics must agree with the MCAP channels (name, type, QoS): the ``rosbags`` reader
silently yields no message for a topic whose ``metadata.yaml`` entry differs from its channel.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path

from para2body_ros import user_files
from para2body_ros.recording.errors import RecordingError
from para2body_ros.recording.qos import dump_offered_qos_profiles, parse_offered_qos_profiles
import yaml

#: rosbag2 metadata version written by Jazzy.
METADATA_VERSION = 9
#: Name of the metadata file in a bag directory.
METADATA_FILENAME = 'metadata.yaml'
#: Value of ``ros_distro``.
ROS_DISTRO = 'jazzy'

FOXGLOVE_FRAMES_SUFFIX = '_foxglove_frames.mcap'
"""Ending of the file ``sim_node`` may write beside the log (``record_foxglove_frames``): the
Foxglove transforms, ``<bag>/<bag>_foxglove_frames.mcap``; not part of the rosbag2 log."""


@dataclass(frozen=True)
class TopicInfo:
    """
    One recorded topic, as both the MCAP channel and ``metadata.yaml`` describe it.

    :param name: the topic name (``/sim/clock``...).
    :param type_name: ``pkg/msg/Type``.
    :param offered_qos_profiles: tuple of :class:`~para2body_ros.recording.qos.QosProfile`.
    :param type_hash: ``RIHS01_...`` or ``''``.
    :param serialization_format: always ``'cdr'`` here.
    """

    name: str
    type_name: str
    offered_qos_profiles: tuple = ()
    type_hash: str = ''
    serialization_format: str = 'cdr'

    def channel_metadata(self):
        """
        Return the MCAP channel metadata rosbag2 writes for this topic.

        :returns: ``{'offered_qos_profiles': <YAML string>, 'topic_type_hash': <hash>}``.
        """
        return {
            'offered_qos_profiles': dump_offered_qos_profiles(self.offered_qos_profiles),
            'topic_type_hash': self.type_hash,
        }

    @classmethod
    def from_channel(cls, topic, schema_name, message_encoding, metadata):
        """
        Rebuild a topic from an MCAP channel and its schema name.

        :param topic: channel topic.
        :param schema_name: the channel's schema name (``pkg/msg/Type``).
        :param message_encoding: the channel's message encoding.
        :param metadata: the channel metadata mapping.
        :returns: the :class:`TopicInfo`.
        :raises RecordingError: if ``offered_qos_profiles`` cannot be parsed.
        """
        return cls(
            name=topic,
            type_name=schema_name,
            offered_qos_profiles=tuple(
                parse_offered_qos_profiles(metadata.get('offered_qos_profiles', ''))),
            type_hash=metadata.get('topic_type_hash', ''),
            serialization_format=message_encoding,
        )


@dataclass
class BagSummary:
    """
    Counts and times of one MCAP file, enough to write ``metadata.yaml``.

    :param file_name: the MCAP file name, relative to the bag directory.
    :param topics: the :class:`TopicInfo` of each channel, in channel order.
    :param message_counts: messages per topic name.
    :param start_ns: earliest log time (0 when there is no message).
    :param end_ns: latest log time (0 when there is no message).
    :param custom_data: ``custom_data`` mapping of ``str`` to ``str``, or ``None``.
    """

    file_name: str
    topics: list
    message_counts: dict
    start_ns: int = 0
    end_ns: int = 0
    custom_data: dict = field(default=None)

    @property
    def message_count(self):
        """Total number of messages."""
        return sum(self.message_counts.values())

    def to_dict(self):
        """
        Return the rosbag2 ``BagMetadata`` mapping (the content under the root key).

        :returns: a ``dict`` in rosbag2's key order.
        """
        count = self.message_count
        start = self.start_ns if count else 0
        duration = max(0, self.end_ns - self.start_ns) if count else 0
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [
                {
                    'topic_metadata': {
                        'name': t.name,
                        'type': t.type_name,
                        'serialization_format': t.serialization_format,
                        'offered_qos_profiles': [q.to_dict() for q in t.offered_qos_profiles],
                        'type_description_hash': t.type_hash,
                    },
                    'message_count': self.message_counts.get(t.name, 0),
                }
                for t in self.topics
            ],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.file_name],
            'files': [{
                'path': self.file_name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': count,
            }],
            'custom_data': dict(self.custom_data) if self.custom_data else None,
            'ros_distro': ROS_DISTRO,
        }

    def serialized_metadata(self):
        """
        Return the YAML rosbag2 stores in the MCAP ``rosbag2`` metadata record.

        :returns: YAML text of :meth:`to_dict`.
        """
        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=False)


def write_metadata_yaml(bag_dir, summary):
    """
    Write ``<bag_dir>/metadata.yaml`` atomically (temporary file, then rename).

    :param bag_dir: the bag directory.
    :param summary: a :class:`BagSummary`.
    :returns: the path written.
    :raises RecordingError: if the file cannot be written.
    """
    path = Path(bag_dir) / METADATA_FILENAME
    tmp = path.with_name(f'.{METADATA_FILENAME}.tmp')
    text = yaml.safe_dump({'rosbag2_bagfile_information': summary.to_dict()},
                          sort_keys=False, default_flow_style=False)
    try:
        with open(tmp, 'w', encoding='utf-8') as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as err:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise RecordingError(f'cannot write {path}: {err.strerror or err}') from None
    return path


#: Largest ``metadata.yaml`` read, in bytes (rosbag2 writes a few kB per topic).
MAX_METADATA_BYTES = 16 << 20


class _PlainLoader(yaml.SafeLoader):
    """
    A safe YAML loader that refuses aliases.

    rosbag2 never writes them, and an alias bomb would make every reader of the result walk an
    exponential tree.
    """

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.YAMLError(f'a YAML alias at line {mark.line + 1}, column '
                                 f'{mark.column + 1} (rosbag2 metadata has none: not allowed)')
        return super().compose_node(parent, index)


def load_yaml(text, what):
    """
    Parse rosbag2 metadata YAML (``metadata.yaml`` or a ``serialized_metadata`` value).

    :param text: the YAML text.
    :param what: what it is, for the error message (a path or a record name).
    :returns: the parsed value.
    :raises RecordingError: if it is not valid YAML or uses aliases.
    """
    try:
        return yaml.load(text, Loader=_PlainLoader)  # a SafeLoader: no arbitrary objects
    except yaml.YAMLError as err:
        raise RecordingError(f'{what} is not valid YAML: {str(err).splitlines()[0]}') from None
    except RecursionError:
        raise RecordingError(f'{what} is nested too deeply') from None


def read_metadata_yaml(bag_dir):
    """
    Read ``<bag_dir>/metadata.yaml``.

    :param bag_dir: the bag directory.
    :returns: the mapping under ``rosbag2_bagfile_information``.
    :raises RecordingError: if the file is missing, unreadable, larger than
        :data:`MAX_METADATA_BYTES`, not UTF-8, not YAML or not rosbag2 metadata.
    """
    path = Path(bag_dir) / METADATA_FILENAME
    try:
        raw = user_files.read_bytes(path, MAX_METADATA_BYTES)  # a regular file, never a FIFO
    except user_files.UserFileError as err:
        raise RecordingError(f'{path}: {err.problem}') from None
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as err:
        raise RecordingError(f'{path} is not UTF-8 text (byte {err.object[err.start]:#04x} at '
                             f'offset {err.start})') from None
    data = load_yaml(text, path)
    if not isinstance(data, dict) or 'rosbag2_bagfile_information' not in data:
        raise RecordingError(f'{path} has no rosbag2_bagfile_information')
    info = data['rosbag2_bagfile_information']
    if not isinstance(info, dict):
        raise RecordingError(f'{path}: rosbag2_bagfile_information is not a mapping')
    return info
