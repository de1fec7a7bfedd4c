"""rosbag2 (MCAP) recording, playback and inspection for the haptic-glance graph."""
