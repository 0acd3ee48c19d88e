"""
The ROS 2 face of para2body_ros: every ``rclpy`` and ``*_msgs`` import lives in this package.

:mod:`.sim_node` is the simulator node; :mod:`.parameters`, :mod:`.conversions` and :mod:`.qos`
hold its parameter table, its message builders and its QoS profiles.
"""
