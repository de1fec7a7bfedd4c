# robot_state_publisher parameters (haptic_viz/robot_state_publisher_node.py DEFAULTS; a test
# keeps them equal). The URDF is generated from the MJCF at start (haptic_description.urdf).
robot_state_publisher:
  ros__parameters:
    description_file: ""        # MJCF; empty: the installed robot.yaml's lwr4_myrmex.xml
    zones_file: ""              # empty: the installed haptic_common/config/zones.yaml
    zone_frame_prefix: zone/    # /tf_static frame of zone Z: <prefix>Z (zone/zone_1, ...)
