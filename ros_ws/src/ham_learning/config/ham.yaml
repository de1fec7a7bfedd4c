# Haptic Attention Model: architecture, policy and training (defaults: the predecessor's,
# fleer/Haptic-Attention-Model, and the paper). Read by ham_train / ham_eval / the agent node.
model:
  pressure_hidden: 64        # glimpse net: pressure (256, L1-normalised) -> 64 ReLU
  pose_hidden: 64            # glimpse net: pose (x, phi / 0.3 pi) -> 64 ReLU
  glimpse_hidden: 256        # concatenated -> 256 ReLU -> 256 ReLU
  core_hidden: 256           # LSTM hidden state
  classes: 4
policy:
  std: 0.15                  # fixed std of the Gaussian location policy (normalised units);
                             # "learned": a sigmoid head as in the predecessor
  out_of_range: clip         # clip | resample: sampled poses outside [-1, 1]
  resample_tries: 10         # resample: then clip what is still outside
training:
  glances: 10
  steps: 10000               # 5000 before the placement augmentation below (1 glance: 5000
                             # steps 82.8 %, 10000 92.2 % under +-1 cm +-5 deg in the plain loop)
  batch_size: 64
  # The predecessor's SGD (Nesterov 0.9, lr 8e-4) is selectable, but measured here it stayed
  # near chance (0.25-0.66, oscillating) on the synthetic set after 800-1600 steps at lr
  # 5e-5..4e-3, while Adam reached 98 % in 100 steps: the L1-normalised pressure input is
  # ~1/256 per taxel, a scale a single SGD step size cannot serve next to the pose input.
  optimizer: adam            # adam | sgd (Nesterov momentum) | rmsprop
  lr: 1.0e-3                 # sgd: the predecessor's 8e-4
  momentum: 0.9
  lr_decay: 0.97             # x this every lr_decay_steps
  lr_decay_steps: 200
  lr_min: 1.0e-6
  reinforce_weight: 1.0      # weight of the REINFORCE term (predecessor: location_weight)
  baseline_weight: 1.0       # weight of the baseline MSE
  loss_reduction: sum        # sum over the batch's episodes (the predecessor accumulated
                             # per-episode gradients; lr 8e-4 is for that) | mean
  random_policy: false       # true: uniform random poses, classifier trained by NLL only
  eval_every: 250            # steps between evaluations
  eval_batches: 100          # each with every object equally often (paper)
  threads: 1                 # torch CPU threads (small matrices: 1 is fastest here)
  # Which glances the classification gradient flows back through: full (every glance) |
  # last_glance (the predecessor's: the last glance only, the LSTM state from earlier glances
  # an input; earlier glances run without autograd). REINFORCE and the baseline cover every
  # glance in both (their heads read detached states). Measured (benchmarks/train_speed.py):
  # last_glance is ~2x faster (82 vs 168 s) and reaches the same 99.9 % at 8 and 10 glances.
  gradient: last_glance
  # dtype of the big matmuls (glimpse fc_2, LSTM gates): auto | float32 | bfloat16. auto:
  # bfloat16 where the CPU has native bf16 matrix units (AMX), float32 elsewhere (on AVX2 the
  # bf16 step is ~6x slower), decided per process from torch's CPU report
  # (ham_learning.arithmetic). Weights, LSTM state, gradients and Adam stay float32; the final
  # evaluation is float32; not part of a model's fingerprint.
  matmul: auto
  seed: 0
  # Placement augmentation (ham_learning.augment): a lab places objects by hand, a few mm and
  # degrees off. Each episode's object lies off-centre along the zone's x axis by
  # U(-jitter_x, jitter_x) (x units: 0.1 = 1 cm) and is turned by U(-jitter_yaw_deg,
  # jitter_yaw_deg). Measured in the plain loop on zone_2, +-1 cm +-5 deg placements, 64
  # glances: the 1-glance model trained without it 64.1 % (32 placements turned only: 56 %;
  # shifted only: 100 %), with it 92.2 %; on the unmoved grid 94.8 vs 95.1 %.
  jitter_x: 0.1
  jitter_yaw_deg: 5.0
  # tactile defects (the simulator's noise option; off: 0): noise_tactile_std,
  # noise_dead_taxels, noise_gain_std (`ham_train --noise`)
# Training keys that differ for one model (its name as in models/: ham_gNN, random_gNN); the
# command line's options still win. Why each:
per_model:
  # Seed 0's 8-glance model named a house shifted ~1 cm along the zone's x a half-cylinder
  # (zone_2, +-1 cm +-5 deg, 80 houses per placement set in the plain loop: 77/80 and 76/80 on
  # two sets, all misses at dx > 8.6 mm); seed 1's named 80/80 on both and every other object
  # too, and through the graph 320 of 320 where seed 0's named 316 (docs/results.md, the online table).
  # The offline table cannot tell them apart (99.9 % both): it has no shifted objects.
  ham_g08: {seed: 1}
