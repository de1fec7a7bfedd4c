graph_monitor:
  ros__parameters:
    settle_time: 2.0    # [s] wait for discovery before the first report
    duration: 0.0       # [s] exit 0 after this long; 0 = run until stopped
    period: 5.0         # [s] between reports when duration is 0
