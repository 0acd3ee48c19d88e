"""
The ROS 2 face of para2body_ros: every ``rclpy`` and ``*_msgs`` import lives in this package.

:mod:`.sim_node` is the simulator node, over :mod:`.parameters` (its parameter table),
:mod:`.conversions` (message builders) and :mod:`.session` (its recording session);
:mod:`.replay` publishes a recorded log back.
"""
