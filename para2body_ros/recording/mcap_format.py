"""The MCAP and rosbag2 names and constants the recorder and ``recover`` share."""

from mcap.writer import LIBRARY_IDENTIFIER

#: The 8 bytes that open and close every MCAP file.
MAGIC = b'\x89MCAP0\r\n'
#: The MCAP header library string of the files the recorder writes.
LIBRARY = f'para2body_ros.recording; {LIBRARY_IDENTIFIER}'
#: The MCAP header profile of ROS 2 bags.
PROFILE = 'ros2'
#: Name of the MCAP metadata record rosbag2 reads its bag metadata from.
ROSBAG2_METADATA_NAME = 'rosbag2'
#: Disk space the recorder holds in the bag directory while it records, freed to finish the
#: file on a full disk (a crash leaves it behind: ``recover`` removes it).
RESERVE_NAME = '.recording-reserve'
