# Parameters of netft_driver (ATI Net F/T over RDT); every value restates the code default
# exactly (DEFAULTS in haptic_drivers/netft_driver_node.py). Types matter to ROS: write floats
# with a decimal point.
netft_driver:
  ros__parameters:
    # the box's address: ATI's factory default is 192.168.1.1
    address: "192.168.1.1"
    # UDP port of the box's RDT server (ATI: 49152)
    rdt_port: 49152
    # TCP port of the box's web server, which serves netftapi2.xml (the calibration)
    http_port: 80
    # s: the longest wait for netftapi2.xml at start, asked again every 0.25 s while the box
    # does not answer (no calibration by then: exit 2)
    http_timeout: 10.0
    # counts per N and per N m; both > 0 override the box's calibration and skip HTTP, both 0
    # read cfgcpf / cfgcpt and their units from netftapi2.xml
    counts_per_force: 0.0
    counts_per_torque: 0.0
    # frame id of ft_sensor/wrench: the contract's F/T measuring frame
    ft_frame: ft_sensor
    # s without a record: the stream is stale (warning, diagnostics WARN, start re-sent)
    timeout: 0.25
    # s between start requests while no record comes (a UDP start request can be lost)
    start_period: 0.1
    # quick start requests per outage before an error is logged (then one per second, until
    # the box answers)
    start_retries: 10
    # s between diagnostics (diagnostic_msgs/DiagnosticArray on `diagnostics`)
    diagnostics_period: 1.0
    # local UDP port the driver sends from and receives on; 0 = any free one
    local_port: 0
    # bytes of the socket's kernel receive buffer (0 = the OS default): small, so a reader
    # that falls behind drops old records (counted as lost) instead of lagging
    receive_buffer: 65536
