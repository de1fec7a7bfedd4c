# The agent's belief about the object in a zone after each haptic glance.

std_msgs/Header header          # stamp: time of the update; frame_id: unused
string zone                     # exploration zone being identified
uint32 glances_done             # glances integrated so far
uint32 glances_planned          # glances the model was trained for
string[] class_names            # object classes, same order as probabilities
float32[] probabilities         # posterior per class, sums to 1
float64 next_x                  # pose the location net asks for next, [-1, 1]
float64 next_phi                # [rad]
