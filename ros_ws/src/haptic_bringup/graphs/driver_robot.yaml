# The paper's devices through the repo's real drivers, as one contract driver (no controllers):
# the LWR4 over FRI, the Net F/T over RDT and the Myrmex over serial, with the two sensor
# adapters that turn their raw readings into the contract's ft_sensor/wrench and tactile/image.
# `driver_conformance driver_robot` on the robot (read-only first), or
# `driver_conformance driver_robot --emulate --allow-motion` against the emulators.
description: the real drivers (FRI, Net F/T, Myrmex) and the sensor adapters (no controllers)
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: fri_driver
    role: device
    package: haptic_drivers
    executable: fri_driver
    params: [pkg://haptic_drivers/config/fri_driver.yaml]
  - name: netft_driver
    role: device
    package: haptic_drivers
    executable: netft_driver
    params: [pkg://haptic_drivers/config/netft_driver.yaml]
    remappings: {ft_sensor/wrench: /ft_sensor/raw}
  - name: myrmex_driver
    role: device
    package: haptic_drivers
    executable: myrmex_driver
    params: [pkg://haptic_drivers/config/myrmex_driver.yaml]
  - name: myrmex_adapter
    package: haptic_drivers
    executable: myrmex_adapter
    params: [pkg://haptic_drivers/config/adapters.yaml]
  - name: ft_adapter
    package: haptic_drivers
    executable: ft_adapter
    params: [pkg://haptic_drivers/config/adapters.yaml]
