# `make demo`: the haptic-glance graph, as far as it exists, identifying objects by touch.
description: haptic-glance demo graph (simulator; controllers and agent follow)
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: haptic_sim
    package: haptic_sim
    executable: sim_node
    params: [pkg://haptic_sim/config/sim.yaml]
    parameters: {real_time_factor: 1.0}
  - name: graph_monitor
    package: haptic_bringup
    executable: graph_monitor
    params: [pkg://haptic_bringup/config/graph_monitor.yaml]
    parameters: {duration: 5.0}
    on_exit: shutdown
