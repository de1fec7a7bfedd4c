"""Shared, simulator-free pieces of the haptic-glance stack."""
