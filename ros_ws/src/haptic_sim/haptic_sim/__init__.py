"""MuJoCo simulator node of the haptic-glance stack."""
