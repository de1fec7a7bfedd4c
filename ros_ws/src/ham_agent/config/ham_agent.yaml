# ham_agent node (ham_agent_node --ros-args --params-file .../config/ham_agent.yaml).
ham_agent:
  ros__parameters:
    models_dir: ""          # empty: the installed ham_learning/models (ham_gNN.pt)
    # identify_object with num_glances = 0: this model, stopping once the top probability
    # reaches default_confidence (0 = all its glances). Chosen by `ham_eval --stop-when-sure`
    # on the shipped models: offline 99.66 % with 1.73 glances (the 3-glance model at 0.99,
    # the rule before the placement augmentation: now 98.75 % with 1.67); measured live in
    # docs/results.md
    default_glances: 4
    default_confidence: 0.95
    policy: greedy          # greedy: the location net's mean pose | sample: as in training
    glance_timeout: 60.0    # [s wall] per execute_glance call
    seed: 0                 # policy: sample
    # dtype of the model's matmuls in identify_object and refine_ham: auto (bfloat16 where
    # the CPU has native bf16 matrix units, float32 elsewhere; ham_learning.arithmetic) |
    # float32 | bfloat16. train_ham follows ham.yaml's training.matmul
    matmul: auto
    train_dir: ""           # train_ham's checkpoints; empty: $ROS_HOME/ham_agent/models
