# `make demo`: the robot stack performs haptic glances on the objects (the HAM agent, which will
# choose the glances and name the object, joins with its issue).
description: haptic-glance demo (sim + controllers; glances on each object)
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: haptic_sim
    package: haptic_sim
    executable: sim_node
    params: [pkg://haptic_sim/config/sim.yaml]
    parameters: {lockstep: true}
  - name: cartesian_impedance_controller
    package: haptic_glance_controller
    executable: cartesian_controller_node
    params: [pkg://haptic_glance_controller/config/cartesian_impedance_controller.yaml]
  - name: glance_controller
    package: haptic_glance_controller
    executable: glance_node
    params: [pkg://haptic_glance_controller/config/glance_controller.yaml]
  - name: glance_cli
    package: haptic_glance_controller
    executable: glance_cli
    args: [--object, house, --x, "0.0", "0.5", "-0.4", --phi, "0.0", "0.0", "0.3"]
    on_exit: shutdown
