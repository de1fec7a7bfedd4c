# An event that ends (or aborts) a motion towards contact, as in the paper's safety design:
# tactile pressure over threshold (a successful glance), F/T force over threshold (contact of the
# non-sensitive housing or too hard a press) or joint/pose deviation (contact of other robot parts).

uint8 TACTILE = 1       # value: max normalised taxel pressure [0, 1]
uint8 HIGH_FORCE = 2    # value: F/T force magnitude [N]
uint8 DEVIATION = 3     # value: desired-vs-actual tool position deviation [m]

std_msgs/Header header              # stamp: time the event was detected; frame_id: robot base frame
uint8 type
string source                       # name of the node that detected it
float64 value                       # monitored quantity at the event (unit: see the type)
float64 threshold                   # the threshold it crossed (same unit as value)
geometry_msgs/Pose sensor_pose      # tool frame (sensing face) pose in header.frame_id [m]
geometry_msgs/Wrench wrench         # F/T reading at the event, in the F/T sensor frame [N, N m]
