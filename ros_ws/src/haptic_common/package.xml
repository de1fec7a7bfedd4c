<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>haptic_common</name>
  <version>0.1.0</version>
  <description>What every haptic-glance node shares, on the robot computer too: numpy/message
    conversions, the exploration zones (config/zones.yaml) and the glance pose space, validation
    helpers, spinning and action-client helpers. No simulator, no MuJoCo.</description>
  <maintainer email="dev@haptic-glance.org">haptic-glance developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>haptic_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- rosbags (pip: the typestore behind message definitions and bag QoS): requirements-python.txt. -->
  <!-- ray (pip): joining a Ray cluster for the tools given a Ray address (haptic_common.ray_cluster); requirements-python.txt; imported only then. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
