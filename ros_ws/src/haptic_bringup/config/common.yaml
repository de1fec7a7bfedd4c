# Parameters every node of a graph gets (first; node files and overrides come after).
/**:
  ros__parameters:
    use_sim_time: false
