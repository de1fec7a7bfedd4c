# haptic_sim world: everything the simulator needs besides the robot description (MJCF).
# Units: metres, kilograms, seconds, radians. World frame REP-103: x forward, y left, z up,
# origin on the floor below the robot base (the base sits on its stand at z = 0.75).

# The robot (joints, home, gains) is haptic_description's config/robot.yaml and the exploration
# zones are haptic_common's config/zones.yaml: the robot computer needs those without the sim.
robot_file: ""                          # empty: the installed haptic_description/config/robot.yaml
zones_file: ""                          # empty: the installed haptic_common/config/zones.yaml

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

table:                                  # its top height is zones.yaml's table_top_height
  center: [0.62, 0.0]                   # x, y of the table top centre
  size: [0.70, 1.10]                    # extent along x, y
  thickness: 0.04
  leg_size: 0.04
  rgba: [0.62, 0.48, 0.34, 1.0]
  friction: [0.8, 0.005, 0.0001]

floor:
  size: [3.0, 3.0]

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

render:
  width: 640
  height: 480
  camera:
    lookat: [0.45, 0.0, 0.85]
    distance: 1.6
    azimuth: 150.0
    elevation: -25.0
