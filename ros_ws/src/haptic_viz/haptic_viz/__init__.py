"""Viewer support for haptic-glance: TF, robot description, tactile views, live bridge."""
