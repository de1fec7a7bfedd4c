<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ham_agent</name>
  <version>0.1.0</version>
  <description>The Haptic Attention Model on the graph: the agent node (identification, training and refinement actions), the dataset collector, the identify / refine / online-evaluation clients and the live environment.</description>
  <maintainer email="dev@haptic-glance.org">haptic-glance developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>haptic_msgs</exec_depend>
  <exec_depend>haptic_common</exec_depend>
  <exec_depend>haptic_dataset</exec_depend>
  <exec_depend>ham_learning</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-h5py</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- torch (pip): installed from PyPI by requirements.txt / the Dockerfile (no rosdep key). -->
  <!-- gymnasium (pip), ap_gym (pip), sb3_contrib (pip), stable_baselines3 (pip): the task as an environment (ham_agent.envs) (the cached one from ham_learning); requirements-python.txt. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
