learner:
  batch_size: 256
  buffer_size: 100000
  k_meta: 100
  updates_per_step: 0.125
  warmup_steps: 5000
opponent: random
