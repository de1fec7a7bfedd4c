# haptic_emulator parameters (haptic_emulators/emulator_node.py DEFAULTS; a test keeps them
# equal). `haptic_launch GRAPH --emulate` overrides the address, ports and link per ROS domain
# (haptic_bringup/emulation.py). Faults are parameters too (krc.*, netft.*, myrmex.*: see
# docs/hardware.md), settable at run time.
haptic_emulator:
  ros__parameters:
    world_file: ""              # empty: the installed haptic_sim/config/world.yaml
    seed: 0                     # sensor-noise and fault seed
    address: 127.0.0.1          # every emulated device listens and sends here only
    fri_remote_port: 49938      # the KRC sends its measurement packets to this port (friOpen)
    fri_period: 0.0             # [s] the friOpen period; 0: robot.yaml's cycle_time (8 ms)
    netft_rdt_port: 49152       # the box's RDT port (UDP)
    netft_http_port: 8080       # the box's web server (netftapi2.xml); a real box serves on 80
    netft_rate: 125.0           # [Hz] RDT records per second (the box's comrdtrate)
    counts_per_force: 1000000   # the box's calibration (cfgcpf, cfgcpt in netftapi2.xml)
    counts_per_torque: 1000000
    myrmex_link: /tmp/haptic_myrmex   # symlink to the pty (a udev rule's stable name)
    myrmex_frame_rate: 125.0    # [Hz] frames per second while streaming
    max_lag: 0.05               # [s] behind wall time by more than this: skip ahead, count it
