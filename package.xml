<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>arm2dof</name>
  <version>0.1.0</version>
  <description>
    SMC, NISMC and HNISMC sliding-mode control of a 2-DoF arm (maxon EC45 + harmonic
    drive + Hall sensors), a simulator of the rig, an MCAP recorder and a bag analysis tool.
  </description>
  <maintainer email="arm2dof@example.org">arm2dof developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every name below exists in ros/rosdistro (jazzy/distribution.yaml, rosdep/python.yaml);
       test/rosdistro_keys.txt lists them with the rosdistro commit they were checked at.
       zstandard, lz4 and foxglove-sdk have no rosdep key: pip-install them (README,
       "On a ROS 2 install"). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- a pip key: rosdep runs pip (on Ubuntu 24.04 only with PIP_BREAK_SYSTEM_PACKAGES=1) -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- drive_node / drive_emulator also need canopen and python-can:
       pip install -c constraints.txt '.[hardware]' (setup.py's hardware extra) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-yaml</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-scipy</test_depend>
  <test_depend>python3-websockets</test_depend>
  <test_depend>python3-protobuf</test_depend>
  <!-- a pip key; installs the mcap library too -->
  <test_depend>mcap-ros2-support</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
