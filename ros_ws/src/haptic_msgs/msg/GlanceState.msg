# A state transition of the haptic-glance state machine (paper Fig. 3), for logs and bags.

uint8 IDLE = 0
uint8 TO_POS = 1        # moving to the pose above the zone at the predefined approach height
uint8 GO_DOWN = 2       # slow descent monitoring the tactile, high-force and deviation events
uint8 GO_UP = 3         # retreating to the approach height
uint8 DONE = 4          # glance finished; see outcome
uint8 FAILED = 5        # glance aborted (timeout, driver lost); see outcome and message

std_msgs/Header header          # stamp: time of the transition; frame_id: unused
uint32 glance_id                # increments with every accepted glance request
uint8 state                     # state entered
uint8 previous_state            # state left
string zone                     # exploration zone of the glance
float64 x                       # normalised position along the zone's x axis, [-1, 1]
float64 phi                     # tilt about the zone's y axis [rad], [-0.3 pi, 0.3 pi]
uint8 outcome                   # ExecuteGlance outcome code once DONE/FAILED, else 255
string message
