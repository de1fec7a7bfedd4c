# ham_agent node (ham_agent_node --ros-args --params-file .../config/ham_agent.yaml).
ham_agent:
  ros__parameters:
    models_dir: ""          # empty: the installed ham_agent/models (ham_gNN.pt)
    # identify_object with num_glances = 0: this model, stopping once the top probability
    # reaches default_confidence (0 = all its glances). Chosen by `ham_eval --stop-when-sure`
    # (offline 99.77 % with 1.71 glances) and measured live (README: 100 % with 1.50 glances
    # in zone_1; the fixed 8 glances before: 100 % with 8)
    default_glances: 3
    default_confidence: 0.99
    policy: greedy          # greedy: the location net's mean pose | sample: as in training
    glance_timeout: 60.0    # [s wall] per execute_glance call
    seed: 0                 # policy: sample
    train_dir: ""           # train_ham's checkpoints; empty: $ROS_HOME/ham_agent/models
