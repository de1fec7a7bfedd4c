"""The Haptic Attention Model and its learning, without ROS."""
