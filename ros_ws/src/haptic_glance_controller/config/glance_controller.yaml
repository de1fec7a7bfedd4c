# Every value, its unit and why: the DEFAULTS dict in haptic_glance_controller/glance_machine.py
# (tests/foundation/test_constants.py keeps the two equal). move_stiffness defaults to the robot's
# stiffness (haptic_description/config/robot.yaml); the pose space (x, phi limits) and the zones
# are haptic_common's (zones.py, config/zones.yaml).
# Node-only: sensor_watchdog_timeout (s wall without tactile/F-T data during a glance -> ERROR).
glance_controller:
  ros__parameters:
    approach_height: 0.1
    settle_time: 0.1
    fast_speed: 0.15
    slow_speed: 0.025
    descent_acceleration: 1.5
    slow_clearance: 0.015
    max_object_height: 0.06
    pad_half_extent: 0.048
    min_height: -0.01
    pressure_threshold: 0.25
    max_force: 15.0
    housing_force: 5.0
    move_deviation_threshold: 0.03
    probe_deviation_threshold: 0.03
    move_linear_velocity: 0.25
    move_linear_acceleration: 1.0
    move_angular_velocity: 2.0
    move_angular_acceleration: 8.0
    lift_linear_velocity: 0.1
    lift_linear_acceleration: 0.5
    move_damping: [30.0, 30.0, 15.0, 15.0, 6.0, 4.5, 2.25]
    probe_stiffness: [120.0, 120.0, 60.0, 60.0, 24.0, 16.0, 8.0]
    probe_damping: [12.6, 12.6, 6.3, 6.3, 2.5, 1.9, 0.95]
    to_pos_timeout: 6.0
    go_down_timeout: 10.0
    go_up_timeout: 4.0
    stall_time: 1.0
    state_latency_guard: 0.1
    world_frame: world
    zones_file: ""              # empty: the installed haptic_common/config/zones.yaml
    sensor_watchdog_timeout: 1.0
