<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ham_learning</name>
  <version>0.1.0</version>
  <description>The Haptic Attention Model (glimpse net, LSTM, classification and location nets) and its learning without ROS: REINFORCE training, evaluation, refinement, augmentation, the cached environment; the shipped models.</description>
  <maintainer email="dev@haptic-glance.org">haptic-glance developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>haptic_common</exec_depend>
  <exec_depend>haptic_dataset</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- torch (pip): installed from PyPI by requirements.txt / the Dockerfile (no rosdep key). -->
  <!-- ray (pip): ham_train with a Ray address (ham_learning.train_ray), one Ray task per model; requirements-python.txt; local training needs none. -->
  <!-- gymnasium (pip), ap_gym (pip), sb3_contrib (pip), stable_baselines3 (pip): the task as an environment (ham_learning.envs) and a second learner; requirements-python.txt. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
