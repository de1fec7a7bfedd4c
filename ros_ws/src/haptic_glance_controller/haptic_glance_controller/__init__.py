"""Cartesian-impedance controller and haptic-glance state machine."""
