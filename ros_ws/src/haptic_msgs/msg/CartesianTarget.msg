# A Cartesian motion request for the Cartesian-impedance controller: a target pose of the
# tool frame (the tactile sensor's sensing face) plus the limits and stiffness for this motion.
# A bare geometry_msgs/PoseStamped on the controller's target topic means "this pose, defaults".
# Zero or empty fields mean "use the controller's configured default".

geometry_msgs/PoseStamped pose      # target pose of the tool frame; header.frame_id: robot base frame
                                    # (REP-103: x forward, y left, z up; metres; unit quaternion)
float64 max_linear_velocity         # [m/s], > 0, or 0 for the default
float64 max_linear_acceleration     # [m/s^2], > 0, or 0 for the default
float64 max_angular_velocity        # [rad/s], > 0, or 0 for the default
float64 max_angular_acceleration    # [rad/s^2], > 0, or 0 for the default
float64[] joint_stiffness           # [N m / rad] per joint for this motion ("soft" while probing)
float64[] joint_damping             # [N m s / rad] per joint for this motion
float64 deviation_threshold         # stop with a DEVIATION event when |desired - actual| tool
                                    # position exceeds this [m]; 0 for the default
float64 max_contact_force           # stop with a HIGH_FORCE ContactEvent when the F/T force differs
                                    # from its value at the start of this motion by more than
                                    # this [N]; checked in the control loop; 0 = off
