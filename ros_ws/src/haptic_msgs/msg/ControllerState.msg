# State of the Cartesian-impedance controller, published at its state rate.

uint8 IDLE = 0       # no motion requested since start or since the last stop was cleared
uint8 MOVING = 1     # interpolating towards the current target
uint8 REACHED = 2    # the interpolator finished and the tool is within tolerance
uint8 STOPPED = 3    # motion stopped by a request or a DEVIATION event; holding the actual pose
uint8 ERROR = 4      # no fresh joint states (driver silent past its timeout) or IK failure

std_msgs/Header header                # stamp: controller time; frame_id: robot base frame
uint8 state
geometry_msgs/Pose actual_pose        # tool frame pose from forward kinematics of measured joints
geometry_msgs/Pose desired_pose       # tool frame pose the interpolator commands now
geometry_msgs/Pose target_pose        # final target of the current motion
float64 position_deviation            # |desired - actual| tool position [m]
float64 orientation_deviation         # angle of desired^-1 * actual [rad]
float64 max_joint_deviation           # max_i |q_cmd_i - q_i| [rad]
string message                        # human-readable reason for STOPPED / ERROR
