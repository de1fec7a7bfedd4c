# Exploration zones: a local frame on the table top (origin on the surface, z up, yaw about the
# world z axis), in the world frame (REP-103: x forward, y left, z up; metres, radians).
# Read by the glance controller (where to glance), the simulator (where objects are placed) and
# any driver-side tool; on a real robot, measure these on the table.
# Glance coordinate x in [-1, 1] maps to +-half_width along the zone's x axis; the pad is tilted
# by phi in [-0.3 pi, 0.3 pi] about the zone's y axis (haptic_common.zones). Zone x runs
# left-right (yaw = pi/2: zone x = world +y): then every (x, phi, height <= 0.15) glance is
# reachable with >= 0.3 rad joint-limit margin; with zone x pointing forward, x = -1 /
# phi = -0.3 pi near the robot needs more elbow bend than the LWR4's 120 deg and x = +1 /
# phi = +0.3 pi is beyond reach.
table_top_height: 0.75                  # m: z of the zone origins (the table surface)
zones:
  zone_1:                               # left of the robot's centre line
    origin: [0.50, 0.20]
    yaw: 1.5707963267948966
    half_width: 0.10
  zone_2:                               # right
    origin: [0.50, -0.20]
    yaw: 1.5707963267948966
    half_width: 0.10
