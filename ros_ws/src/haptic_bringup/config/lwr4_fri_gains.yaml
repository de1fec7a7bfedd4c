# Joint damping the LWR4 can take over FRI. FRI's joint impedance takes a normalised damping
# (a damping ratio D / (2 sqrt(K M_ii)) in [0, 1]); the sim's gains (robot.yaml, the glance
# controller's move_/probe_ gains) damp the wrist above critical (ratios up to 2.4 at the
# wrist's 0.02-0.03 kg m^2), which fri_driver refuses rather than clamps. Here every damping is
# at most 0.9 x critical over the glance workspace (M_ii at its smallest within +-0.6 rad of
# the home pose); stiffnesses are the sim's. Used by graphs/robot.yaml after each node's own
# file.
cartesian_impedance_controller:
  ros__parameters:
    damping: [17.0, 20.0, 10.0, 10.0, 2.2, 1.9, 1.15]           # N m s / rad
glance_controller:
  ros__parameters:
    move_damping: [17.0, 27.5, 11.4, 15.0, 2.2, 1.9, 1.15]      # N m s / rad
    probe_damping: [10.8, 12.6, 6.3, 6.3, 1.4, 1.2, 0.73]       # N m s / rad
