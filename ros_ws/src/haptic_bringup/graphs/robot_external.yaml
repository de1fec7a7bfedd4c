# A real KUKA LWR4+ with a Myrmex and an F/T sensor, driven by drivers of your own: everything
# but the drivers (graphs/robot.yaml runs the repo's FRI, Net F/T and Myrmex drivers). Run your
# robot driver (a joint-impedance driver that meets docs/driver_contract.md, publishing
# /lwr/joint_states and taking /lwr/joint_impedance_command), your Myrmex driver (raw 16x16
# 12-bit frames as mono16 Image on /myrmex/raw) and your F/T driver (WrenchStamped on
# /ft_sensor/raw); then `haptic_launch robot_external`. Check the driver first:
# `driver_conformance <its graph> --allow-motion` (small motions; keep the e-stop at hand).
# Remaps wire the drivers' names in; change them here for yours. There is no sim/place_object:
# place the object yourself (identify_cli --operator asks you to).
description: the haptic-glance stack for a real LWR4+ with drivers of your own (adapters + controllers + agent)
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: wait_for_driver       # fails the graph, naming the silent topic, if a driver is missing
    package: haptic_bringup
    executable: wait_for_driver
    remappings: {joint_states: /lwr/joint_states,
                 joint_impedance_command: /lwr/joint_impedance_command}
    on_exit: done
  - name: myrmex_adapter        # /myrmex/raw (12-bit, inverted) -> tactile/image (32FC1, [0, 1])
    package: haptic_drivers
    executable: myrmex_adapter
    params: [pkg://haptic_drivers/config/adapters.yaml]
    remappings: {myrmex/raw: /myrmex/raw}
  - name: ft_adapter            # /ft_sensor/raw -> ft_sensor/wrench (frame, sign, low-pass, tare)
    package: haptic_drivers
    executable: ft_adapter
    params: [pkg://haptic_drivers/config/adapters.yaml]
    remappings: {ft_sensor/raw: /ft_sensor/raw}
  - name: cartesian_impedance_controller
    package: haptic_glance_controller
    executable: cartesian_controller_node
    params: [pkg://haptic_glance_controller/config/cartesian_impedance_controller.yaml]
    remappings: {joint_states: /lwr/joint_states,
                 joint_impedance_command: /lwr/joint_impedance_command}
  - name: glance_controller
    package: haptic_glance_controller
    executable: glance_node
    params: [pkg://haptic_glance_controller/config/glance_controller.yaml]
  - name: ham_agent
    package: ham_agent
    executable: ham_agent_node
    params: [pkg://ham_agent/config/ham_agent.yaml]
