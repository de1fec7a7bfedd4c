<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>haptic_sim</name>
  <version>0.1.0</version>
  <description>MuJoCo simulator of the KUKA LWR4+ arm with an F/T sensor and a Myrmex 16x16 tactile array; stands where the robot driver stands.</description>
  <maintainer email="dev@haptic-glance.org">haptic-glance developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>haptic_msgs</exec_depend>
  <exec_depend>haptic_common</exec_depend>
  <exec_depend>haptic_description</exec_depend>
  <exec_depend>haptic_drivers</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- mujoco (pip): installed from PyPI by requirements.txt / the Dockerfile (no rosdep key). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
