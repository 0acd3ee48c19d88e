"""
Run logs: rosbag2 bag directories holding one ROS 2 MCAP file, written without rclpy.

Public API:

* :class:`RunRecorder` (:mod:`.recorder`): record one run.
* :class:`QosProfile` and the presets :data:`~.qos.DEFAULT`, :data:`~.qos.LATCHED`,
  :data:`~.qos.SENSOR_DATA` (:mod:`.qos`): the offered QoS recorded per topic.
* :func:`message_definition` (:mod:`.schemas`): the ``ros2msg`` schema of an installed type.
* :func:`.recover.recover` (:mod:`.recover`, also ``python -m``): make a truncated log
  valid again.
* :class:`RecordingError` (:mod:`.errors`).
"""

from para2body_ros.recording.errors import RecordingError
from para2body_ros.recording.qos import DEFAULT, LATCHED, QosProfile, SENSOR_DATA
from para2body_ros.recording.recorder import RecorderStats, RunRecorder
from para2body_ros.recording.schemas import message_definition, MessageDefinition

__all__ = [
    'DEFAULT', 'LATCHED', 'MessageDefinition', 'QosProfile', 'RecorderStats', 'RecordingError',
    'RunRecorder', 'SENSOR_DATA', 'message_definition',
]
