<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>haptic_emulators</name>
  <version>0.1.0</version>
  <description>Wire-level emulators of the paper's devices on 127.0.0.1, served from one MuJoCo
    world in real time: a KRC2 speaking FRI 1.x over UDP, an ATI Net F/T speaking RDT (and its
    netftapi2.xml over HTTP), a Myrmex V2 on a pty pair. With faults on demand. For proving the
    real drivers on a machine without the hardware; never part of a robot computer.</description>
  <maintainer email="dev@haptic-glance.org">haptic-glance developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>haptic_msgs</exec_depend>
  <exec_depend>haptic_common</exec_depend>
  <exec_depend>haptic_description</exec_depend>
  <exec_depend>haptic_drivers</exec_depend>
  <exec_depend>haptic_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <!-- mujoco (pip): installed from PyPI by requirements.txt / the Dockerfile (no rosdep key). -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
