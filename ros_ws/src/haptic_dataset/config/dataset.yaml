# The cached haptic-glance dataset (paper section 3): grid, objects and where it is recorded.
# Read by `collect_dataset` (recording through the graph) and checked by the loader.
dataset:
  zone: zone_1
  objects: [cuboid, prism, half_cylinder, house]   # class order = label order
  # x in the zone frame, normalised; paper: from -1 in steps of 0.05, 41 values.
  x: {min: -1.0, max: 1.0, count: 41}
  # phi [rad]; paper: from -0.3 pi, 41 values. (Its "step 0.05 pi" cannot give 41 values in
  # [-0.3 pi, 0.3 pi]; 41 values over that range are 0.015 pi apart.)
  phi_over_pi: {min: -0.3, max: 0.3, count: 41}
  seed: 0
