"""
Run logs: rosbag2 bag directories holding one ROS 2 MCAP file, written without rclpy.

Public API:

* :class:`RunRecorder` (:mod:`.recorder`): record one run.
* :class:`QosProfile` and the presets :data:`~.qos.DEFAULT`, :data:`~.qos.LATCHED`,
  :data:`~.qos.SENSOR_DATA` (:mod:`.qos`): the offered QoS recorded per topic.
* :func:`message_definition` (:mod:`.schemas`): the ``ros2msg`` schema of an installed type.
* :func:`.recover.recover` (:mod:`.recover`, also ``python -m``): make a truncated or
  damaged log valid again.
* :class:`RecordingError` (:mod:`.errors`).
* :mod:`.mcap_format`: the MCAP and rosbag2 constants (magic, library, reserve file name).
* :data:`CONFIG_METADATA_NAME`: the metadata record that carries a run's configuration, which
  ``sim_node`` writes and ``analyze`` reads.
"""

from para2body_ros.recording.errors import RecordingError
from para2body_ros.recording.qos import DEFAULT, LATCHED, QosProfile, SENSOR_DATA
from para2body_ros.recording.recorder import RecorderStats, RunRecorder
from para2body_ros.recording.schemas import message_definition, MessageDefinition

CONFIG_METADATA_NAME = 'para2body_ros/config'
"""Name of the MCAP metadata record holding a run's configuration (keys: ``ros.run_log``)."""

__all__ = [
    'CONFIG_METADATA_NAME', 'DEFAULT', 'LATCHED', 'MessageDefinition', 'QosProfile',
    'RecorderStats', 'RecordingError', 'RunRecorder', 'SENSOR_DATA', 'message_definition',
]
