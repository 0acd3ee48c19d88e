<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>para2body_ros</name>
  <version>0.1.0</version>
  <description>
    Two-body parachute-cargo airdrop simulator (Gionfriddo, TR 69-80-AD, 1969) for ROS 2 Jazzy:
    canopy inflation, elastic suspension line, Table I cases, sweeps and MCAP recording.
  </description>
  <maintainer email="maintainers@para2body-ros.invalid">para2body_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- numba compiles the flight kernel (physics/kernel.py); Debian/Ubuntu python3-numba. -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <!-- The mcap Python library (PyPI "mcap"), the rosbags reader (PyPI "rosbags", which the
       log reader behind `analyze` uses to decode messages) and the Foxglove SDK (PyPI
       "foxglove-sdk", sim_node's live Foxglove server) have no Debian/Ubuntu packages.
       "python3-mcap-pip", "python3-rosbags-pip" and "python3-foxglove-sdk-pip" follow rosdep's
       naming for pip-installed keys; if your rosdep sources lack them, install the pinned
       versions from requirements.txt with pip (see doc/install.md). -->
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <!-- Dask, for the Monte Carlo command on a cluster: Debian/Ubuntu python3-distributed. -->
  <exec_depend>python3-distributed</exec_depend>
  <!-- Apache Arrow, for the Parquet output of montecarlo: Debian/Ubuntu python3-pyarrow. -->
  <exec_depend>python3-pyarrow</exec_depend>

  <!-- The standard ament_python lint tests (test/test_flake8.py, test/test_pep257.py). -->
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- The Foxglove WebSocket client of the tests (test/helpers/foxglove_client.py). -->
  <test_depend>python3-websockets</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
