"""QoS profiles in rosbag2's Jazzy form: dump, parse back (v9 names and v8 integers), rclpy."""

from mcap.reader import make_reader
from para2body_ros.recording import LATCHED, QosProfile, RecordingError, RunRecorder
from para2body_ros.recording.qos import (
    dump_offered_qos_profiles,
    INFINITE_NS,
    parse_offered_qos_profiles,
)
import pytest
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    qos_profile_sensor_data,
    QoSProfile,
    ReliabilityPolicy,
)
import yaml

JAZZY_TEXT = """\
- history: keep_last
  depth: 1
  reliability: reliable
  durability: transient_local
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 0
    nsec: 0
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false
"""


def test_dump_is_the_jazzy_yaml_sequence():
    qos = QosProfile(depth=1, durability='transient_local', deadline_ns=INFINITE_NS,
                     liveliness='automatic', liveliness_lease_duration_ns=INFINITE_NS)
    assert dump_offered_qos_profiles([qos]) == JAZZY_TEXT
    assert parse_offered_qos_profiles(JAZZY_TEXT) == [qos]
    assert dump_offered_qos_profiles([]) == ''
    assert parse_offered_qos_profiles('') == [] and parse_offered_qos_profiles(None) == []


def test_metadata_v8_integers_parse_to_the_same_profile():
    v8 = yaml.safe_load(JAZZY_TEXT)
    v8[0].update(history=1, reliability=1, durability=1, liveliness=1)
    assert parse_offered_qos_profiles(yaml.safe_dump(v8)) == parse_offered_qos_profiles(
        JAZZY_TEXT)


def test_foxy_infinities_become_rmw_infinite():
    data = yaml.safe_load(JAZZY_TEXT)
    data[0]['deadline'] = {'sec': 0x7FFFFFFF, 'nsec': 0xFFFFFFFF}
    assert parse_offered_qos_profiles(data)[0].deadline_ns == INFINITE_NS


@pytest.mark.parametrize('bad, match', [
    ('- history: keep_last\n', 'lacks'),
    ('{history: 1}', 'must be a list'),
    ('- [1, 2', 'not valid YAML'),
])
def test_bad_profiles_raise(bad, match):
    with pytest.raises(RecordingError, match=match):
        parse_offered_qos_profiles(bad)


def test_invalid_field_values_raise():
    with pytest.raises(RecordingError, match='durability'):
        QosProfile(durability='latched')
    with pytest.raises(RecordingError, match='depth'):
        QosProfile(depth=-1)
    with pytest.raises(RecordingError, match='deadline_ns'):
        QosProfile(deadline_ns=-5)


def test_rclpy_profiles_convert_both_ways():
    latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         deadline=Duration(seconds=2))
    ours = QosProfile.from_rclpy(latched)
    assert ours == QosProfile(depth=1, durability='transient_local', deadline_ns=2 * 10 ** 9)
    back = ours.to_rclpy()
    assert back == latched
    sensor = QosProfile.from_rclpy(qos_profile_sensor_data)
    assert (sensor.reliability, sensor.depth) == ('best_effort', 5)
    assert sensor.to_rclpy() == qos_profile_sensor_data


def test_recorder_accepts_an_rclpy_profile(tmp_path):
    with RunRecorder(tmp_path, 'r') as rec:
        rec.add_topic('/phase', 'std_msgs/msg/String',
                      QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    with open(rec.mcap_path, 'rb') as f:
        channel, = make_reader(f).get_summary().channels.values()
    assert parse_offered_qos_profiles(channel.metadata['offered_qos_profiles']) == [LATCHED]
