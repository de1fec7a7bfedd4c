"""The driver side of haptic-glance: mock driver, sensor adapters, conformance suite."""
