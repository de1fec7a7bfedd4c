# `haptic_launch refine`: refine the shipped 1-glance HAM on live glances in the other zone,
# objects placed with jitter (the paper's transfer-learning future work; the refine_ham
# action). The refined checkpoint goes to the agent's train_dir ($ROS_HOME/ham_agent/models):
# the snapshot that scores best on 15 fixed validation placements per object (scored every 25
# updates). refine_cli prints the greedy accuracy before and after. Other settings: run
# `refine_cli --help` against a graph with ham_agent in it, or copy this file.
description: haptic-glance refinement (sim + controllers + HAM agent; refine_ham on zone_2)
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: haptic_sim
    role: driver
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
  - name: refine_cli
    package: ham_agent
    executable: refine_cli
    args: [--zone, zone_2, --glances, "1", --budget, "2000", --jitter, "0.01,5", --eval, "10",
           --validate, "15"]
    on_exit: shutdown
