# The physics-free mock driver alone, free-running at 125 Hz of wall time, for
# `driver_conformance driver_mock --allow-motion`.
description: the mock driver (real time, no controllers)
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: mock_driver
    package: haptic_drivers
    executable: mock_driver
    params: [pkg://haptic_drivers/config/mock_driver.yaml]
    parameters: {lockstep: false}
