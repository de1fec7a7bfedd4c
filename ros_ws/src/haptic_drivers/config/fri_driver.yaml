# fri_driver parameters (haptic_drivers/fri_backend.py DEFAULTS; a test keeps them equal).
fri_driver:
  ros__parameters:
    address: 0.0.0.0            # bind address: on the robot PC the robot network's NIC
                                # (0.0.0.0: every interface); 127.0.0.1 for the emulated KRC
    port: 49938                 # UDP port the KRC sends its measurement packets to
    krc_address: ""             # the only sender accepted; empty: the first one (again after
                                # a lost link)
    cycle_time: 0.008           # [s] friOpen's period (robot.yaml cycle_time; the KRL program
                                # krl/haptic_glance_fri.src opens FRI with 8 ms)
    min_quality: ok             # bad | ok | perfect: commands reach the arm at this FRI quality
                                # or better, else the measured position is held (PERFECT alone
                                # stalls: the quality flaps between OK and PERFECT)
    link_timeout: 0.1           # [s] no measurement this long: link lost, command forgotten
    connect_timeout: 10.0       # [s] wait for the KRC's first measurement at start, then fail
    stop_timeout: 0.5           # [s] on shutdown, ask the KRC for monitor mode this long
    max_damping_ratio: 1.0      # FRI's normalised damping range is [0, 1]; commands whose
                                # D / (2 sqrt(K M_ii)) exceeds this are refused, never clamped
    rt_priority: 0              # 1-99: the thread answering the KRC runs SCHED_FIFO at this
                                # priority (needs an rtprio limit or CAP_SYS_NICE; refused:
                                # a warning, normal priority); 0: the OS default
    tactile_rate: 125.0         # [Hz] the Myrmex's frame rate (myrmex_driver period_us):
                                # driver/info reports it; FRI itself carries no tactile image
