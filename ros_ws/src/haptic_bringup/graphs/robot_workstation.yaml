# The workstation's half of graphs/robot.yaml when the drivers run on the robot PC: there
# `haptic_launch driver_robot` (fri_driver, netft_driver, myrmex_driver and the two adapters:
# one contract driver), here the controllers and the agent, in the same ROS domain
# (docs/deployment.md). wait_for_driver fails the graph, naming the silent topic, if the robot
# PC's half is not running.
description: controllers and agent for the robot drivers running on another machine (driver_robot)
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: wait_for_driver
    package: haptic_bringup
    executable: wait_for_driver
    on_exit: done
  - name: cartesian_impedance_controller
    package: haptic_glance_controller
    executable: cartesian_controller_node
    params: [pkg://haptic_glance_controller/config/cartesian_impedance_controller.yaml,
             pkg://haptic_bringup/config/lwr4_fri_gains.yaml]
  - name: glance_controller
    package: haptic_glance_controller
    executable: glance_node
    params: [pkg://haptic_glance_controller/config/glance_controller.yaml,
             pkg://haptic_bringup/config/lwr4_fri_gains.yaml]
  - name: ham_agent
    package: ham_agent
    executable: ham_agent_node
    params: [pkg://ham_agent/config/ham_agent.yaml]
