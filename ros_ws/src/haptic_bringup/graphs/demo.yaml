# `make demo`: the shipped HAM identifies each of the four objects by touch, choosing its own
# glance poses, through the whole graph (agent -> glance controller -> controller -> sim).
description: haptic-glance demo (sim + controllers + HAM agent; identifies the four objects)
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: haptic_sim
    role: driver                # `haptic_launch GRAPH --driver mock|external` swaps it
    package: haptic_sim
    executable: sim_node
    params: [pkg://haptic_sim/config/sim.yaml]
    parameters: {lockstep: true, lockstep_lag: 1}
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
  - name: robot_state_publisher   # /tf, /tf_static, robot_description for RViz / Foxglove
    package: haptic_viz
    executable: robot_state_publisher
    params: [pkg://haptic_viz/config/robot_state_publisher.yaml]
  - name: tactile_viz             # tactile/image_mono8, tactile/markers
    package: haptic_viz
    executable: tactile_viz
    params: [pkg://haptic_viz/config/tactile_viz.yaml]
  - name: identify_cli
    package: ham_agent
    executable: identify_cli
    args: [--objects, cuboid, prism, half_cylinder, house, --glances, "4"]
    on_exit: shutdown
