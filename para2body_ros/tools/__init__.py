"""
Command-line tools working on run logs: ``replay`` and ``analyze``.

* :mod:`.runlog`: open a run log (a rosbag2 bag directory or a bare ROS 2 ``.mcap``), list its
  topics with their recorded QoS, iterate its messages in log-time order, decode them without
  ROS (``rosbags`` type system, from the schema texts in the file).
* :mod:`.replay`: publish a log back onto its topics with the original timing (rclpy, imported
  only when playing).
* :mod:`.analyze` and :mod:`.plots`: the run summary, CSV export and PNG plots, from the log
  alone (no ROS, no physics core; matplotlib imported only when plotting).
"""
