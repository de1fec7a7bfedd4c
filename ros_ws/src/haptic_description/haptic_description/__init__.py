"""The robot description of haptic-glance (MJCF, robot YAML, kinematics)."""
