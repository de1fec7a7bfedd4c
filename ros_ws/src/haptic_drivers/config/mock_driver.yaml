# mock_driver parameters (haptic_drivers/mock_driver_node.py DEFAULTS; a test keeps them equal).
mock_driver:
  ros__parameters:
    dataset_file: ""            # empty: the installed haptic_dataset/data/haptic_glances.h5
    zones_file: ""              # empty: the installed haptic_common/config/zones.yaml
    lockstep: true              # true: one cycle per command (as fast as the controllers go)
    state_rate: 125.0           # [Hz driver time] one cycle = the robot's 8 ms (robot.yaml)
    lockstep_republish_period: 0.1   # [s wall] re-publish the held state while waiting
    lag: 0.02                   # [s] joint time constant of the kinematic arm
    tool_weight: 3.8            # [N] F/T reading in free space (the sim's tool weighs 3.8 N)
    event_force: 2.0            # [N] contact force at a recorded tactile event (sim: 1.5-3 N)
    contact_stiffness: 500.0    # [N/m] contact force growth below the contact height
    pad_half_extent: 0.048      # [m] housing half-width: a tilted pad's corner reaches lower
    world_frame: world
    ft_frame: ft_sensor
    tactile_frame: myrmex_sensor
