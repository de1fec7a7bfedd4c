<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>haptic_glance_controller</name>
  <version>0.1.0</version>
  <description>Cartesian-impedance controller and haptic-glance state machine nodes.</description>
  <maintainer email="dev@haptic-glance.org">haptic-glance developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>haptic_msgs</exec_depend>
  <exec_depend>haptic_common</exec_depend>
  <exec_depend>haptic_description</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- mujoco (pip, through haptic_description): requirements.txt / the Dockerfile (no rosdep key). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
