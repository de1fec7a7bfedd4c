"""The driver side of haptic-glance: mock driver and sensor adapters."""
