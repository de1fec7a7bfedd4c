<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>haptic_bringup</name>
  <version>0.1.0</version>
  <description>Graphs, parameters, launcher and launch files that start the haptic-glance node graph.</description>
  <maintainer email="dev@haptic-glance.org">haptic-glance developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>haptic_msgs</exec_depend>
  <exec_depend>haptic_common</exec_depend>
  <exec_depend>haptic_description</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-pytest</exec_depend>
  <exec_depend>haptic_sim</exec_depend>
  <exec_depend>haptic_glance_controller</exec_depend>
  <exec_depend>ham_agent</exec_depend>
  <exec_depend>ham_learning</exec_depend>
  <exec_depend>haptic_dataset</exec_depend>
  <exec_depend>haptic_drivers</exec_depend>
  <exec_depend>haptic_bag</exec_depend>
  <exec_depend>haptic_viz</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <!-- mujoco (pip): collect_dataset records its version. The graphs run haptic_sim, haptic_glance_controller and ham_agent nodes; haptic_sim_render (render.py) runs the sim with the glance machine in the plain loop. -->
  <!-- ray (pip): the cluster runs (a Ray address option, haptic_bringup.cluster); local runs need none. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
