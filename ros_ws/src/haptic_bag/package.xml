<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>haptic_bag</name>
  <version>0.1.0</version>
  <description>Session recording for haptic-glance (the rosbag2 role where no rosbag2 wheel
    exists): a recorder writing rosbag2 v9 bags (MCAP, zstd chunks, rotating segments, offered
    QoS, embedded message definitions) from raw subscriptions, a player with the original
    timing and /clock, bag_info and bag_export.</description>
  <maintainer email="dev@haptic-glance.org">haptic-glance developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>haptic_common</exec_depend>
  <exec_depend>haptic_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <!-- rosbags (pip, bags), mcap (pip, cut-segment recovery): requirements-python.txt. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
