"""Launcher, graphs and parameters of the haptic-glance stack."""
