# ham_agent node (ham_agent_node --ros-args --params-file .../config/ham_agent.yaml).
ham_agent:
  ros__parameters:
    models_dir: ""          # empty: the installed ham_agent/models (ham_gNN.pt)
    default_glances: 8      # identify_object with num_glances = 0 uses this model
    default_confidence: 0.0 # ... and stops once the top probability reaches this (0 = off)
    policy: greedy          # greedy: the location net's mean pose | sample: as in training
    glance_timeout: 60.0    # [s wall] per execute_glance call
    seed: 0                 # policy: sample
    train_dir: ""           # train_ham's checkpoints; empty: $ROS_HOME/ham_agent/models
