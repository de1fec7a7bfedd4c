# The haptic-glance stack on the paper's hardware, as a lab runs it: the KUKA LWR4+ over FRI 1.x
# (fri_driver; load krl/haptic_glance_fri.src on the KRC2), the ATI Net F/T over RDT
# (netft_driver) and the Myrmex over USB serial (myrmex_driver), the sensor adapters, the
# controllers and the agent. Set the addresses in the drivers' config files (docs/hardware.md).
# Check the drivers first: `driver_conformance driver_robot` (read-only), then with
# --allow-motion (small motions; keep the e-stop at hand). There is no sim/place_object on a real
# robot: identify_cli asks the operator to place each object.
# `haptic_launch robot --emulate` runs the same graph against the wire-level emulators.
description: the haptic-glance stack on a real LWR4+ (FRI), Net F/T (RDT) and Myrmex (serial)
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: fri_driver            # joint_states, joint_impedance_command, driver/info <-> FRI UDP
    role: device                # `--emulate` points it at the emulated KRC
    package: haptic_drivers
    executable: fri_driver
    params: [pkg://haptic_drivers/config/fri_driver.yaml]
  - name: netft_driver          # RDT records -> /ft_sensor/raw (WrenchStamped, N and N m)
    role: device
    package: haptic_drivers
    executable: netft_driver
    params: [pkg://haptic_drivers/config/netft_driver.yaml]
    remappings: {ft_sensor/wrench: /ft_sensor/raw}
  - name: myrmex_driver         # serial frames -> /myrmex/raw (mono16, 12-bit, inverted)
    role: device
    package: haptic_drivers
    executable: myrmex_driver
    params: [pkg://haptic_drivers/config/myrmex_driver.yaml]
  - name: myrmex_adapter        # /myrmex/raw -> tactile/image (32FC1, [0, 1])
    package: haptic_drivers
    executable: myrmex_adapter
    params: [pkg://haptic_drivers/config/adapters.yaml]
  - name: ft_adapter            # /ft_sensor/raw -> ft_sensor/wrench (frame, sign, low-pass, tare)
    package: haptic_drivers
    executable: ft_adapter
    params: [pkg://haptic_drivers/config/adapters.yaml]
  - name: cartesian_impedance_controller
    package: haptic_glance_controller
    executable: cartesian_controller_node
    params: [pkg://haptic_glance_controller/config/cartesian_impedance_controller.yaml,
             pkg://haptic_bringup/config/lwr4_fri_gains.yaml]
  - name: glance_controller
    package: haptic_glance_controller
    executable: glance_node
    params: [pkg://haptic_glance_controller/config/glance_controller.yaml,
             pkg://haptic_bringup/config/lwr4_fri_gains.yaml]
  - name: ham_agent
    package: ham_agent
    executable: ham_agent_node
    params: [pkg://ham_agent/config/ham_agent.yaml]
