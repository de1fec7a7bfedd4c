# `make demo`: the haptic-glance graph, as far as it exists, identifying objects by touch.
description: haptic-glance demo graph
params: [pkg://haptic_bringup/config/common.yaml]
nodes:
  - name: graph_monitor
    package: haptic_bringup
    executable: graph_monitor
    params: [pkg://haptic_bringup/config/graph_monitor.yaml]
    parameters: {duration: 4.0}
    on_exit: shutdown
