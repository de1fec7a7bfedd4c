# haptic_sim world: everything the simulator needs besides the robot description (MJCF).
# Units: metres, kilograms, seconds, radians. World frame REP-103: x forward, y left, z up,
# origin on the floor below the robot base (the base sits on its stand at z = 0.75).

robot:
  description: lwr4_myrmex.xml          # relative to the package's description/ directory
  joint_prefix: lwr_joint_              # lwr_joint_1 .. lwr_joint_7
  actuator_prefix: lwr_motor_
  n_joints: 7
  tool_site: myrmex_sensor              # sensor frame: pad face centre, z out of the face
  ft_site: ft_site
  ft_body: ft_sensor
  pad_body: myrmex
  base_body: lwr_base                   # gravity compensation for everything below it
  # Home pose: elbow up, pad face down 0.25 m above the table between the zones (x = 0.5 m),
  # sensor axes aligned with the zone frames (sensor x = world -y).
  home: [0.0, -0.57022, 0.0, 1.7554, 0.0, -0.81597, -1.5708]

physics:
  # 1 ms matches the robot's 1 kHz joint-impedance loop (a 2 ms step was also measured stable).
  timestep: 0.001
  # implicitfast integrates joint damping implicitly: stable on the light wrist links.
  integrator: implicitfast
  # Elliptic cone + impratio 10 cut friction creep of the soft pad from ~23 mm to ~4 mm at 45 N;
  # noslip iterations halve the remaining creep.
  cone: elliptic
  impratio: 10
  noslip_iterations: 5
  solver: Newton
  iterations: 50
  tolerance: 1.0e-10
  gravity: [0.0, 0.0, -9.81]

table:
  center: [0.62, 0.0]                   # x, y of the table top centre
  size: [0.70, 1.10]                    # extent along x, y
  top_height: 0.75
  thickness: 0.04
  leg_size: 0.04
  rgba: [0.62, 0.48, 0.34, 1.0]
  friction: [0.8, 0.005, 0.0001]

floor:
  size: [3.0, 3.0]

# Exploration zones: a local frame on the table top (origin on the surface, z up, yaw about z).
# Glance coordinate x in [-1, 1] maps to +-half_width along the zone's x axis; the pad is tilted by
# phi in [-0.3 pi, 0.3 pi] about the zone's y axis. Zone x runs left-right (yaw = pi/2: zone x =
# world +y): then every (x, phi, height <= 0.15) glance is reachable with >= 0.3 rad joint-limit
# margin; with zone x pointing forward, x = -1 / phi = -0.3 pi near the robot needs more elbow
# bend than the LWR4's 120 deg and x = +1 / phi = +0.3 pi is beyond reach.
zones:
  zone_1:                               # left of the robot's centre line
    origin: [0.50, 0.20]
    yaw: 1.5707963267948966
    half_width: 0.10
  zone_2:                               # right
    origin: [0.50, -0.20]
    yaw: 1.5707963267948966
    half_width: 0.10

glance_limits:
  x: [-1.0, 1.0]
  phi: [-0.9424777960769379, 0.9424777960769379]   # +-0.3 pi

# Objects: ~10 cm footprint, 5-5.5 cm tall, sharing local features (flat faces, 90 deg edges,
# ridges, curvature) so that one glance is often ambiguous. Each object's frame is its bottom
# centre; width is along the zone x axis (the glance line), length along zone y; ridges and the
# cylinder axis run along y. Objects are static mocap bodies: placing one is instant; unplaced
# ones are parked below the floor (park_z) where nothing can touch them.
objects:
  cuboid:
    shape: box
    width: 0.10
    length: 0.10
    height: 0.05
    rgba: [0.20, 0.45, 0.80, 1.0]
  prism:                                # triangular prism, 45 deg faces, ridge along y
    shape: prism
    width: 0.10
    length: 0.10
    height: 0.05                        # faces meet at 5 cm; the rounded ridge tops at 4.88 cm
    ridge_radius: 0.003
    rgba: [0.85, 0.30, 0.25, 1.0]
  half_cylinder:                        # radius 5 cm, flat side down, axis along y
    shape: half_cylinder
    width: 0.10
    length: 0.10
    height: 0.05
    segments: 48
    rgba: [0.30, 0.70, 0.35, 1.0]
  house:                                # cuboid walls 3 cm + prism roof 2.5 cm (26.6 deg)
    shape: house
    width: 0.10
    length: 0.10
    height: 0.055
    wall_height: 0.03
    ridge_radius: 0.003
    rgba: [0.85, 0.70, 0.20, 1.0]
object_friction: [0.8, 0.005, 0.0001]
park_z: -1.0
park_spacing: 0.3

tactile:
  rows: 16
  cols: 16
  pitch: 0.005                          # 80 x 80 mm sensing area
  # The MuJoCo plate is supersample x finer (64 x 64 vertices, 1.25 mm apart) and reduced to
  # 16 x 16, so a thin edge gives a continuous line instead of aliased dots. The sensor samples
  # penetration at vertices: a 90 deg edge pressed 0.6 mm into the tilted pad indents a wedge
  # only ~1.3 mm wide, which at 3x (1.67 mm) fell between two vertex rows in 1 of 12 presses
  # (contact, zero image); at 4x none of 12 did. Cost: ~130 us per evaluation, done only when the
  # node publishes (every 8 ms), not every 1 ms step.
  supersample: 4
  # Each taxel reports the peak indentation of the pad over its 5 x 5 mm cell (block max): a
  # line contact then reads as deep as a face pressed equally hard, and glances on edges, ridges
  # and faces all trigger at a few N ("mean" would dilute a 2 mm wide line by ~3x).
  reduction: max
  # Pressure = clip(depth / full_scale_depth, 0, 1); the paper normalises pressure to [0, 1].
  # Pressed flat, 0.5 mm (0.25) is reached at ~2.5 N, 2 mm (1.0) at ~10 N.
  full_scale_depth: 0.002

impedance:
  # KUKA-FRI-like joint impedance; held a pose to 0.09 mm, ~700 N/m Cartesian stiffness at the pad.
  stiffness: [300.0, 300.0, 150.0, 150.0, 60.0, 40.0, 20.0]     # N m / rad
  damping: [20.0, 20.0, 10.0, 10.0, 4.0, 3.0, 1.5]             # N m s / rad
  # Runs inside mj_step as affine actuators + actuator-routed gravity compensation (world.py).
  # Upper bounds accepted by set_command: keep the 1 kHz law stable (like FRI's limits).
  max_stiffness: [5000.0, 5000.0, 5000.0, 5000.0, 2000.0, 2000.0, 2000.0]
  max_damping: [100.0, 100.0, 50.0, 50.0, 10.0, 10.0, 5.0]

# Bare-MuJoCo glance probe (haptic_sim.glance_probe) defaults, used by the atlas, tests and the
# benchmark baseline. Heights are of the pad face centre above the zone surface.
glance:
  approach_height: 0.10                 # "To Pos" height (paper: predefined level)
  move_time: 1.0                        # min-jerk joint move to the approach pose
  settle_time: 0.2
  fast_speed: 0.05                      # descent speed far from any object
  slow_speed: 0.03                      # descent speed near contact
  slow_clearance: 0.015                 # switch to slow this far above the tallest object
  max_object_height: 0.06
  min_height: -0.01                     # give up below this (nothing touched)
  pressure_threshold: 0.25              # any taxel >= this -> tactile event (0.5 mm depth)
  max_force: 15.0                       # F/T event (N), higher than the tactile trigger force
  max_deviation: 0.03                   # deviation event: sensor this far from its target (m)
  lift_time: 0.5                        # min-jerk move back to the approach pose
  control_period: 0.001                 # Cartesian target / IK update period

render:
  width: 640
  height: 480
  camera:
    lookat: [0.45, 0.0, 0.85]
    distance: 1.6
    azimuth: 150.0
    elevation: -25.0
