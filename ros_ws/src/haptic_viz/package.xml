<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>haptic_viz</name>
  <version>0.1.0</version>
  <description>What viewers need to draw the haptic-glance robot: /tf from the measured joint
    states and /tf_static of the fixed frames and zones (the robot_state_publisher role),
    /robot_description (URDF generated from the one MJCF), the tactile image in viewer-friendly
    encodings and as markers on the pad, and a Foxglove WebSocket bridge (foxglove_bridge role).</description>
  <maintainer email="dev@haptic-glance.org">haptic-glance developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>haptic_common</exec_depend>
  <exec_depend>haptic_description</exec_depend>
  <exec_depend>haptic_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- foxglove (pip: foxglove-sdk, the live bridge): requirements-python.txt (no rosdep key). -->
  <!-- mujoco (pip, tactile_views reads the pad from the MJCF): requirements.txt (no rosdep key). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
