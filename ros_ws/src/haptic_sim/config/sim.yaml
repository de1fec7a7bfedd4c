# haptic_sim node parameters (sim_node --ros-args --params-file .../config/sim.yaml).
# The world itself (robot, zones, objects, physics) is in world.yaml.
haptic_sim:
  ros__parameters:
    world_file: ""              # empty: the installed haptic_sim/config/world.yaml
    seed: 0                     # sensor-noise seed (noise is off in world.yaml by default)
    real_time_factor: 0.0       # 0: as fast as possible; 1.0: the real robot's pace
    lockstep: false             # true: physics advances one state period per joint command
                                # (reproducible: same seed + commands -> same data)
    lockstep_lag: 0             # lockstep: 0 = the command answering state k moves k -> k+1;
                                # 1 = it moves k+1 -> k+2 (one step ahead: the controller
                                # computes while the physics steps, as in a real FRI cycle)
    lockstep_republish_period: 0.1   # [s wall] re-publish the held state while waiting
    state_rate: 125.0           # [Hz sim time] /clock, joint_states, ft_sensor/wrench (FRI 8 ms)
    tactile_rate: 125.0         # [Hz sim time] tactile/image; a divisor of state_rate
    world_frame: world
    ft_frame: ft_sensor
    tactile_frame: myrmex_sensor
