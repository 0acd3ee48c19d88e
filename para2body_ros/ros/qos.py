"""
The QoS profiles of ``sim_node``, one per kind of topic (turtlesim's ``qos.hpp``, extended).

* :data:`STATE_QOS`: state outputs (poses, twists, tension, markers, path): reliable, volatile,
  keep last 10, so rosbag2, Foxglove and any default subscriber connect.
* :data:`COMMAND_QOS`: ``release`` and ``reefing_cut``: reliable and **volatile**, so a late
  joining simulator never replays an old command.
* :data:`EVENTS_QOS`: ``events``: reliable, volatile, a deeper history so a burst of events
  (release and cut in one step) is not overwritten.
* :data:`LATCHED_QOS`: ``phase``: reliable, transient local, depth 1: a late subscriber gets the
  latest phase at once.
* :data:`CLOCK_QOS`: ``/clock``: best effort, keep last 1, as ``rclcpp::ClockQoS`` and rclpy's
  own ``/clock`` subscription.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE)

COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE)

EVENTS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE)

LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)

CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE)
