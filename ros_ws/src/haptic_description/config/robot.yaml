# The robot of haptic-glance: KUKA LWR4+ with an ATI-like F/T sensor and a Myrmex 16x16 pad.
# One source for every robot constant; the MJCF (description/) holds geometry, masses, joint
# ranges and drive torque limits. Units: metres, kilograms, seconds, radians.
robot:
  description: lwr4_myrmex.xml          # relative to this package's description/ directory
  # Joint order of every joint_states / JointImpedanceCommand of the stack (base to wrist).
  joints: [lwr_joint_1, lwr_joint_2, lwr_joint_3, lwr_joint_4, lwr_joint_5, lwr_joint_6,
           lwr_joint_7]
  actuators: [lwr_motor_1, lwr_motor_2, lwr_motor_3, lwr_motor_4, lwr_motor_5, lwr_motor_6,
              lwr_motor_7]
  # s: one joint_states / JointImpedanceCommand cycle (FRI allows 1-100 ms; 8 ms because each
  # cycle costs ~2 ms of CPU across the graph's Python nodes). The sim's state_rate is 1 / this.
  cycle_time: 0.008
  # rad: the most a joint target may move from the last accepted command (the first: from the
  # measured position) in one cycle; a larger jump is rejected, never clamped (the stack's
  # glances step at most 0.063 rad, at a force stop; 0.15 rad/cycle = 19 rad/s).
  max_command_step: 0.15
  # rad: targets closer than this to a joint's range (the MJCF's) are rejected by every driver
  # and never sent by the controller (the glance workspace keeps >= 0.35 rad from every limit:
  # zone_2, x = 1, phi = 0.12 pi, joint 4, over both zones' 11 x 11 x 2 pose grid).
  joint_limit_margin: 0.05
  # s (wall): a driver that gets no command for this long holds the measured position
  command_timeout: 0.5
  base_body: lwr_base                   # robot base frame (REP-105 style: lwr_base)
  tool_site: myrmex_sensor              # sensor frame: pad face centre, z out of the face
  ft_site: ft_site
  ft_body: ft_sensor
  pad_body: myrmex
  # Home pose: elbow up, pad face down 0.25 m above the table between the zones (x = 0.5 m),
  # sensor axes aligned with the zone frames (sensor x = world -y).
  home: [0.0, -0.57022, 0.0, 1.7554, 0.0, -0.81597, -1.5708]

impedance:
  # KUKA-FRI-like joint impedance; held a pose to 0.09 mm, ~700 N/m Cartesian stiffness at the
  # pad. The default gains of the robot and of every motion that names none.
  stiffness: [300.0, 300.0, 150.0, 150.0, 60.0, 40.0, 20.0]     # N m / rad
  damping: [20.0, 20.0, 10.0, 10.0, 4.0, 3.0, 1.5]             # N m s / rad
  # Upper bounds a driver accepts (and the controller checks first): keep the 1 kHz law stable
  # (like FRI's limits); a command above them is rejected, not clamped.
  max_stiffness: [5000.0, 5000.0, 5000.0, 5000.0, 2000.0, 2000.0, 2000.0]
  max_damping: [100.0, 100.0, 50.0, 50.0, 10.0, 10.0, 5.0]
