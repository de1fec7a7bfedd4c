# `haptic_launch demo_mock`: the demo on the physics-free mock driver (tactile and F/T replayed
# from the cached dataset); the controllers, glance controller and agent are unchanged.
description: haptic-glance demo on the mock driver (identifies the four objects, no physics)
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: mock_driver
    package: haptic_drivers
    executable: mock_driver
    params: [pkg://haptic_drivers/config/mock_driver.yaml]
  - name: cartesian_impedance_controller
    package: haptic_glance_controller
    executable: cartesian_controller_node
    params: [pkg://haptic_glance_controller/config/cartesian_impedance_controller.yaml]
  - name: glance_controller
    package: haptic_glance_controller
    executable: glance_node
    params: [pkg://haptic_glance_controller/config/glance_controller.yaml]
  - name: ham_agent
    package: ham_agent
    executable: ham_agent_node
    params: [pkg://ham_agent/config/ham_agent.yaml]
  - name: identify_cli
    package: ham_agent
    executable: identify_cli
    args: [--objects, cuboid, prism, half_cylinder, house, --glances, "4"]
    on_exit: shutdown
