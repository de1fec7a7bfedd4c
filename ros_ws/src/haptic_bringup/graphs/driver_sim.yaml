# The MuJoCo sim alone, as a real driver runs: free-running at the robot's pace (not lockstep),
# for `driver_conformance driver_sim --allow-motion`.
description: the MuJoCo sim as a driver (real time, no controllers)
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: haptic_sim
    package: haptic_sim
    executable: sim_node
    params: [pkg://haptic_sim/config/sim.yaml]
    parameters: {lockstep: false, real_time_factor: 1.0}
