# The robot stack on the physics-free mock driver: a driver that meets docs/driver_contract.md.
description: haptic-glance stack on the mock driver (no physics: tactile and F/T from the cached dataset)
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
