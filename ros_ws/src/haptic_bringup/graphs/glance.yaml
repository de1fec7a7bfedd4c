# The robot stack without the agent: simulator, Cartesian-impedance controller, glance controller.
description: haptic-glance stack (sim + controllers), serving execute_glance
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: haptic_sim
    role: driver                # `haptic_launch GRAPH --driver mock|external` swaps it
    package: haptic_sim
    executable: sim_node
    params: [pkg://haptic_sim/config/sim.yaml]
    # Lockstep: one physics period per controller command, so the Python controller is never
    # outrun by a faster-than-real-time sim (as the real robot's FRI cycle never outruns it),
    # and runs are reproducible; the graph then runs as fast as its slowest node. Lag 1: the
    # command answering state k applies from k+1 (FRI's latency), so the controller computes
    # while the physics steps (1.4x the glances/s of lag 0 on 2 cores).
    parameters: {lockstep: true, lockstep_lag: 1}
  - name: cartesian_impedance_controller
    package: haptic_glance_controller
    executable: cartesian_controller_node
    params: [pkg://haptic_glance_controller/config/cartesian_impedance_controller.yaml]
  - name: glance_controller
    package: haptic_glance_controller
    executable: glance_node
    params: [pkg://haptic_glance_controller/config/glance_controller.yaml]
