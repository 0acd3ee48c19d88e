"""Real ROS 2 messages of the types a run log holds, for the recording tests."""

import re

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, TwistStamped, WrenchStamped
from nav_msgs.msg import Path
from para2body_ros.recording import message_definition
from para2body_ros.recording.qos import LATCHED, QosProfile, SENSOR_DATA
from rosgraph_msgs.msg import Clock
from std_msgs.msg import ColorRGBA, Empty, Float64, String
from visualization_msgs.msg import Marker, MarkerArray

#: topic -> (type name, message class, offered QoS)
TOPICS = {
    '/clock': ('rosgraph_msgs/msg/Clock', Clock, QosProfile(depth=1, reliability='best_effort')),
    '/line/tension': ('std_msgs/msg/Float64', Float64, QosProfile()),
    '/cargo/pose': ('geometry_msgs/msg/PoseStamped', PoseStamped, QosProfile()),
    '/markers': ('visualization_msgs/msg/MarkerArray', MarkerArray, QosProfile(depth=5)),
    '/phase': ('std_msgs/msg/String', String, LATCHED),
    '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray', DiagnosticArray, QosProfile()),
    '/cargo/path': ('nav_msgs/msg/Path', Path, LATCHED),
    '/line/wrench': ('geometry_msgs/msg/WrenchStamped', WrenchStamped, SENSOR_DATA),
    '/cargo/twist': ('geometry_msgs/msg/TwistStamped', TwistStamped, QosProfile()),
    '/release': ('std_msgs/msg/Empty', Empty, QosProfile(depth=1)),
}


def stamp(t_ns):
    """Return a builtin_interfaces/Time for a time in ns."""
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def sample(topic, i, t_ns):
    """Build the i-th message of a topic at sim time t_ns, with fields that vary with i."""
    x = 0.25 * i
    if topic == '/clock':
        return Clock(clock=stamp(t_ns))
    if topic == '/line/tension':
        return Float64(data=1234.5 + x)
    if topic == '/cargo/pose':
        msg = PoseStamped()
        msg.header.stamp = stamp(t_ns)
        msg.header.frame_id = 'map'
        msg.pose.position.x = x
        msg.pose.position.z = 1000.0 - x
        msg.pose.orientation.w = 1.0
        return msg
    if topic == '/markers':
        markers = []
        for k in range(3):
            m = Marker()
            m.header.stamp = stamp(t_ns)
            m.header.frame_id = 'map'
            m.ns = 'line' if k == 0 else 'body'
            m.id = k
            m.type = Marker.LINE_STRIP if k == 0 else Marker.SPHERE
            m.pose.orientation.w = 1.0
            m.scale.x = 0.1 * (k + 1)
            m.color = ColorRGBA(r=1.0, g=0.5, b=0.0, a=1.0)
            if k == 0:
                m.points = [Point(x=x, y=0.0, z=1000.0), Point(x=x, y=0.0, z=990.0 - i % 7)]
            m.text = f'marker {k} at {i}'
            markers.append(m)
        return MarkerArray(markers=markers)
    if topic == '/phase':
        return String(data=['reefed', 'disreefed', 'released', 'landed'][i % 4] + 'é' * (i % 3))
    if topic == '/diagnostics':
        msg = DiagnosticArray()
        msg.header.stamp = stamp(t_ns)
        msg.status = [DiagnosticStatus(
            level=DiagnosticStatus.OK if i % 2 else DiagnosticStatus.WARN,
            name='para2body/recorder', message=f'ok {i}', hardware_id='sim',
            values=[KeyValue(key='messages', value=str(i)), KeyValue(key='k', value='v')])]
        return msg
    if topic == '/cargo/path':
        msg = Path()
        msg.header.stamp = stamp(t_ns)
        msg.header.frame_id = 'map'
        for k in range(i % 5 + 1):
            p = PoseStamped()
            p.header.frame_id = 'map'
            p.pose.position.x = float(k)
            p.pose.position.z = 1000.0 - k
            p.pose.orientation.w = 1.0
            msg.poses.append(p)
        return msg
    if topic == '/line/wrench':
        msg = WrenchStamped()
        msg.header.stamp = stamp(t_ns)
        msg.header.frame_id = 'cargo'
        msg.wrench.force.z = 981.0 + x
        return msg
    if topic == '/cargo/twist':
        msg = TwistStamped()
        msg.header.stamp = stamp(t_ns)
        msg.header.frame_id = 'map'
        msg.twist.linear.z = -7.5 - x
        return msg
    if topic == '/release':
        return Empty()
    raise KeyError(topic)


def check_ros2msg_schema(schema):
    """
    Assert that an MCAP schema is rosbag2's ``ros2msg`` text of an installed type.

    Named ``pkg/msg/Type``; the text is the installed definition with every dependency once,
    each after a line of 80 ``=`` and ``MSG: pkg/Type`` (no ``/msg/``: Foxglove rejects it).

    :returns: ``(text, names)``: the schema text and its dependency names.
    """
    assert re.fullmatch(r'[a-z_]+/msg/[A-Za-z0-9]+', schema.name)
    assert schema.encoding == 'ros2msg'
    text = schema.data.decode()
    assert text == message_definition(schema.name).text
    names = re.findall(r'^MSG: (.*)$', text, flags=re.MULTILINE)
    assert all('/msg/' not in n and re.fullmatch(r'\w+/\w+', n) for n in names)
    assert len(names) == len(set(names)), f'a dependency is repeated in {schema.name}'
    assert len(re.findall(r'^={80}$', text, flags=re.MULTILINE)) == len(names)
    return text, names
