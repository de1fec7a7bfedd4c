# Joint-impedance command, modelled on KUKA FRI's joint-impedance control mode.
# The robot (or the simulator standing in for it) applies, in its own 1 kHz loop:
#   tau = stiffness * (position - q) - damping * qdot + torque + gravity/bias compensation
# and holds the last command when commands stop arriving.
# All arrays are either empty (use the robot's current/default value) or have one entry per
# joint named in `name`, in the same order.

std_msgs/Header header      # stamp: time the command was computed; frame_id: unused

string[] name               # joint names (e.g. lwr_joint_1 .. lwr_joint_7)
float64[] position          # joint position targets q_cmd [rad]
float64[] stiffness         # joint stiffness K [N m / rad], >= 0
float64[] damping           # joint damping D [N m s / rad], >= 0 (absolute, not FRI's ratio)
float64[] torque            # feed-forward joint torque added to the law [N m]; empty = zero
