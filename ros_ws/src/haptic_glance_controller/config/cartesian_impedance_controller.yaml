# Every value, its unit and why: the DEFAULTS dict in haptic_glance_controller/impedance_control.py
# (tests/foundation/test_constants.py keeps the two equal). The default joint gains and their
# limits are the robot's: haptic_description/config/robot.yaml (override here per deployment).
# Node-only: world_frame/base_frame (poses are accepted in either), state_rate (Hz wall: the
# stale-joint-state check and a controller/state heartbeat; a change of state is published at
# once, current_pose every control cycle).
cartesian_impedance_controller:
  ros__parameters:
    max_linear_velocity: 0.25
    max_linear_acceleration: 1.0
    max_angular_velocity: 1.0
    max_angular_acceleration: 4.0
    deviation_threshold: 0.03
    joint_deviation_threshold: 0.0
    reach_tolerance: 0.001
    reach_orientation_tolerance: 0.01
    restart_orientation_tolerance: 0.05
    reach_velocity_tolerance: 0.01
    state_timeout: 0.5
    velocity_feedforward: true
    posture_gain: 1.0
    ik_damping: 0.05
    ik_max_iter: 50
    ik_tol_pos: 1.0e-05
    ik_tol_rot: 0.0001
    world_frame: world
    base_frame: lwr_base
    state_rate: 20.0
