<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>haptic_description</name>
  <version>0.1.0</version>
  <description>The one robot description of haptic-glance: the KUKA LWR4+ with the F/T sensor
    and the Myrmex pad as MJCF (description/lwr4_myrmex.xml), the robot's joints, home pose,
    frames and joint-impedance gains and limits (config/robot.yaml), and the kinematics (FK,
    Jacobian, IK) on that description. Needed on the robot computer; no simulator.</description>
  <maintainer email="dev@haptic-glance.org">haptic-glance developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>haptic_common</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- mujoco (pip, for the MJCF kinematics): requirements.txt / the Dockerfile (no rosdep key). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
