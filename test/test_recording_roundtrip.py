"""Record real rclpy-serialised messages, then read the run log back with every reader we have."""

from pathlib import Path
import re

from helpers.recording_samples import check_ros2msg_schema, sample, TOPICS
from mcap.reader import make_reader
from para2body_ros.recording import message_definition, QosProfile, RecordingError, RunRecorder
from para2body_ros.recording.bag import read_metadata_yaml
from para2body_ros.recording.qos import parse_offered_qos_profiles
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Nodetype
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

STEP_NS = 10_000_000  # 100 Hz
STEPS = 450  # 4.5 s of sim time: several time-closed chunks
START_NS = 5_000_000_000


def _record(record_dir, name='run', **kwargs):
    """Record STEPS steps of every sample topic; return the recorder and what was written."""
    written = []
    rec = RunRecorder(record_dir, name, **kwargs)
    for topic, (type_name, _, qos) in TOPICS.items():
        rec.add_topic(topic, type_name, qos)
    rec.add_metadata('para2body_ros/config', {'mass_kg': '100.0', 'case': '1'})
    for i in range(STEPS):
        t = START_NS + i * STEP_NS
        for k, topic in enumerate(TOPICS):
            # Not every topic every step, so counts differ per channel.
            if i % (k + 1):
                continue
            msg = sample(topic, i, t)
            assert rec.write(topic, serialize_message(msg), t)
            written.append((topic, t, msg))
    assert rec.close()
    return rec, written


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    record_dir = tmp_path_factory.mktemp('runs')
    return _record(record_dir)


def _read(rec):
    with open(rec.mcap_path, 'rb') as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        messages = list(reader.iter_messages(log_time_order=False))
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return header, summary, messages, metadata


def test_layout_is_a_rosbag2_bag(recorded):
    rec, _ = recorded
    assert rec.bag_dir.is_dir()
    assert sorted(p.name for p in rec.bag_dir.iterdir()) == ['metadata.yaml', 'run_0.mcap']
    assert rec.mcap_path == rec.bag_dir / 'run_0.mcap'


def test_header_profile(recorded):
    header, _, _, _ = _read(recorded[0])
    assert header.profile == 'ros2'
    assert header.library.startswith('para2body_ros.recording')


def test_schemas_are_rosbag2_ros2msg(recorded):
    _, summary, _, _ = _read(recorded[0])
    assert {s.name for s in summary.schemas.values()} == {t for t, _, _ in TOPICS.values()}
    for schema in summary.schemas.values():
        text, names = check_ros2msg_schema(schema)
        # Parsed as rosbag2/rosbags would: every nested type resolves within the text.
        types = get_types_from_msg(text, schema.name)
        assert set(types) == {schema.name} | {n.replace('/', '/msg/') for n in names}
        for _, fields in types.values():
            for _, (kind, detail) in fields:
                if kind == Nodetype.NAME:
                    assert detail in types
                elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE) and detail[0][0] == Nodetype.NAME:
                    assert detail[0][1] in types


def test_schema_lists_every_transitive_dependency():
    text = message_definition('visualization_msgs/msg/MarkerArray').text
    names = set(re.findall(r'^MSG: (.*)$', text, flags=re.MULTILINE))
    assert {'visualization_msgs/Marker', 'std_msgs/Header', 'builtin_interfaces/Time',
            'builtin_interfaces/Duration', 'geometry_msgs/Pose', 'geometry_msgs/Point',
            'geometry_msgs/Quaternion', 'geometry_msgs/Vector3', 'std_msgs/ColorRGBA',
            'sensor_msgs/CompressedImage', 'visualization_msgs/UVCoordinate',
            'visualization_msgs/MeshFile'} == names
    # The root text comes first, verbatim, as in the installed .msg.
    assert text.startswith('Marker[] markers')


def test_channels_carry_cdr_qos_and_type_hash(recorded):
    _, summary, _, _ = _read(recorded[0])
    assert {c.topic for c in summary.channels.values()} == set(TOPICS)
    for channel in summary.channels.values():
        type_name, _, qos = TOPICS[channel.topic]
        assert channel.message_encoding == 'cdr'
        assert summary.schemas[channel.schema_id].name == type_name
        assert parse_offered_qos_profiles(channel.metadata['offered_qos_profiles']) == [qos]
        assert channel.metadata['topic_type_hash'] == message_definition(type_name).type_hash
        assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
    latched = [c for c in summary.channels.values() if c.topic == '/phase'][0]
    assert 'durability: transient_local' in latched.metadata['offered_qos_profiles']


def test_every_message_decodes_with_rclpy_to_the_same_values(recorded):
    rec, written = recorded
    _, summary, messages, _ = _read(rec)
    assert len(messages) == len(written)
    for (schema, channel, message), (topic, t, original) in zip(messages, written):
        assert channel.topic == topic
        assert message.log_time == message.publish_time == t
        cls = TOPICS[topic][1]
        assert schema.name == TOPICS[topic][0]
        assert deserialize_message(message.data, cls) == original


def _typestore_from_file(summary):
    store = get_typestore(Stores.EMPTY)
    for schema in summary.schemas.values():
        store.register(get_types_from_msg(schema.data.decode(), schema.name))
    return store


def test_every_message_consumes_all_its_bytes(recorded):
    rec, _ = recorded
    _, summary, messages, _ = _read(rec)
    store = _typestore_from_file(summary)
    for schema, _, message in messages:
        # rosbags raises 'CDR message size mismatch' if more than the padding is left over.
        store.deserialize_cdr(message.data, schema.name)


def test_a_wrong_schema_is_caught_by_the_size_check():
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg('float32 data\n', 'std_msgs/msg/Float64'))
    from rosbags.serde import SerdeError
    from std_msgs.msg import Float64
    with pytest.raises(SerdeError, match='size mismatch'):
        store.deserialize_cdr(serialize_message(Float64(data=1.5)), 'std_msgs/msg/Float64')


def test_summary_statistics_and_indexes(recorded):
    rec, written = recorded
    _, summary, _, metadata = _read(rec)
    stats = summary.statistics
    assert stats.message_count == len(written)
    assert stats.message_start_time == START_NS
    assert stats.message_end_time == max(t for _, t, _ in written)
    assert stats.channel_count == len(TOPICS)
    assert stats.schema_count == len(TOPICS)
    by_topic = {c.id: c.topic for c in summary.channels.values()}
    expected = {}
    for topic, _, _ in written:
        expected[topic] = expected.get(topic, 0) + 1
    assert {by_topic[k]: v for k, v in stats.channel_message_counts.items()} == expected
    assert stats.chunk_count == len(summary.chunk_indexes) >= 5
    for index in summary.chunk_indexes:
        assert index.compression == 'zstd'
        assert index.compressed_size < index.uncompressed_size
        assert index.message_index_offsets and index.message_index_length > 0
        assert index.message_end_time - index.message_start_time < 1_000_000_000
    assert {m.name for m in summary.metadata_indexes} == {'para2body_ros/config', 'rosbag2'}
    assert metadata['para2body_ros/config'] == {'mass_kg': '100.0', 'case': '1'}


def test_rosbag2_metadata_record_matches_metadata_yaml(recorded):
    rec, _ = recorded
    _, _, _, metadata = _read(rec)
    in_file = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert in_file == read_metadata_yaml(rec.bag_dir)


def test_metadata_yaml_agrees_with_the_file(recorded):
    rec, written = recorded
    meta = read_metadata_yaml(rec.bag_dir)
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    assert meta['ros_distro'] == 'jazzy'
    assert meta['relative_file_paths'] == ['run_0.mcap']
    assert meta['message_count'] == len(written)
    first, last = START_NS, max(t for _, t, _ in written)
    assert meta['starting_time'] == {'nanoseconds_since_epoch': first}
    assert meta['duration'] == {'nanoseconds': last - first}
    assert meta['files'] == [{'path': 'run_0.mcap',
                              'starting_time': {'nanoseconds_since_epoch': first},
                              'duration': {'nanoseconds': last - first},
                              'message_count': len(written)}]
    assert meta['compression_format'] == '' and meta['compression_mode'] == ''
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert set(topics) == set(TOPICS)
    for name, entry in topics.items():
        type_name, _, qos = TOPICS[name]
        md = entry['topic_metadata']
        assert md['type'] == type_name
        assert md['serialization_format'] == 'cdr'
        assert [QosProfile.from_dict(d) for d in md['offered_qos_profiles']] == [qos]
        assert md['type_description_hash'] == message_definition(type_name).type_hash
        assert entry['message_count'] == sum(1 for t, _, _ in written if t == name)


@pytest.mark.parametrize('which', ['dir', 'file'])
def test_rosbags_reads_every_message_without_ros(recorded, which):
    rec, written = recorded
    path = rec.bag_dir if which == 'dir' else rec.mcap_path
    with AnyReader([Path(path)]) as reader:
        assert {c.topic for c in reader.connections} == set(TOPICS)
        got = []
        for connection, timestamp, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            got.append((connection.topic, timestamp))
    assert sorted(got) == sorted((topic, t) for topic, t, _ in written)
    with Rosbag2Reader(path) as reader:
        assert reader.message_count == len(written)
        assert sum(1 for _ in reader.messages()) == len(written)
        for connection in reader.connections:
            assert connection.msgcount == sum(1 for t, _, _ in written if t == connection.topic)
            qos = connection.ext.offered_qos_profiles
            assert len(qos) == 1
            assert qos[0].durability.name.lower() == TOPICS[connection.topic][2].durability


def test_chunks_close_on_the_byte_cap(tmp_path):
    rec, written = _record(tmp_path, chunk_bytes=4096, chunk_duration_ns=10 ** 15)
    _, summary, messages, _ = _read(rec)
    assert len(messages) == len(written)
    assert len(summary.chunk_indexes) > 10
    # The cap is checked after each message, so a chunk exceeds it by at most one message.
    # The first chunk also holds every schema and channel, so it closes after one message.
    largest = max(len(d.data) for _, _, d in messages) + 31
    first, *rest = sorted(summary.chunk_indexes, key=lambda i: i.chunk_start_offset)
    assert first.message_start_time == first.message_end_time
    assert all(i.uncompressed_size < 4096 + largest for i in rest)


def test_chunks_close_after_wall_time_when_sim_pauses(tmp_path):
    import time
    rec = RunRecorder(tmp_path, 'paused', chunk_wall_s=0.2)
    rec.add_topic('/line/tension', 'std_msgs/msg/Float64')
    from std_msgs.msg import Float64
    for i in range(5):
        rec.write('/line/tension', serialize_message(Float64(data=float(i))), i)
    deadline = time.monotonic() + 5.0
    while rec.stats().durable < 5 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert rec.stats().durable == 5 and rec.stats().chunks == 1
    rec.close()


def test_empty_run_is_a_valid_bag(tmp_path):
    rec = RunRecorder(tmp_path, 'empty')
    rec.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    assert rec.close()
    _, summary, messages, _ = _read(rec)
    assert messages == [] and summary.statistics.message_count == 0
    assert read_metadata_yaml(rec.bag_dir)['message_count'] == 0
    with AnyReader([rec.bag_dir]) as reader:
        assert [c.topic for c in reader.connections] == ['/clock']
        assert list(reader.messages()) == []


def test_close_is_idempotent_and_later_writes_are_dropped(tmp_path):
    from std_msgs.msg import Float64
    with RunRecorder(tmp_path, 'r') as rec:
        rec.add_topic('/x', 'std_msgs/msg/Float64')
        assert rec.write('/x', serialize_message(Float64(data=1.0)), 1)
    assert rec.closed
    size = rec.mcap_path.stat().st_size
    assert rec.close() and rec.close()
    assert rec.write('/x', serialize_message(Float64(data=2.0)), 2) is False
    assert rec.stats().dropped == 1 and rec.stats().written == 1
    assert rec.mcap_path.stat().st_size == size


def test_programming_errors_raise(tmp_path):
    with RunRecorder(tmp_path, 'r') as rec:
        with pytest.raises(RecordingError, match='absolute'):
            rec.add_topic('x', 'std_msgs/msg/Float64')
        with pytest.raises(RecordingError, match='no installed definition'):
            rec.add_topic('/x', 'std_msgs/msg/NoSuchType')
        with pytest.raises(RecordingError, match='not of the form'):
            rec.add_topic('/x', 'Float64')
        rec.add_topic('/x', 'std_msgs/msg/Float64')
        rec.add_topic('/x', 'std_msgs/msg/Float64')  # same again: fine
        with pytest.raises(RecordingError, match='other QoS or type'):
            rec.add_topic('/x', 'std_msgs/msg/String')
        with pytest.raises(RecordingError, match='not added'):
            rec.write('/y', b'\0\1\0\0', 0)
        with pytest.raises(RecordingError, match='outside'):
            rec.write('/x', b'\0\1\0\0', -1)
        with pytest.raises(RecordingError, match='reserved'):
            rec.add_metadata('rosbag2', {})
        with pytest.raises(RecordingError, match='str to str'):
            rec.add_metadata('config', {'mass': 1.0})
    with pytest.raises(RecordingError, match='already exists'):
        RunRecorder(tmp_path, 'r')
    with pytest.raises(RecordingError, match='run name'):
        RunRecorder(tmp_path, 'a/b')


@pytest.mark.parametrize('content, reason', [
    (b'rosbag2_bagfile_information: {version: 9}\n# \xff\xfe\n', 'not UTF-8'),
    (b'a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n'
     b'c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: [*c, *c, *c, *c, *c, *c, *c, *c, *c]\n',
     'alias'),
    (b'[' * 5000 + b']' * 5000, 'nested too deeply'),
    (b'rosbag2_bagfile_information: [1, 2]\n', 'not a mapping'),
    (b'key: [unclosed\n', 'not valid YAML'),
])
def test_a_bad_metadata_yaml_is_one_clear_error(tmp_path, content, reason):
    (tmp_path / 'metadata.yaml').write_bytes(content)
    with pytest.raises(RecordingError, match=reason) as info:
        read_metadata_yaml(tmp_path)
    assert str(tmp_path / 'metadata.yaml') in str(info.value)
    assert len(str(info.value).splitlines()) == 1
