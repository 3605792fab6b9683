# Beyond the paper: 5v5, CM-MADDPG against MADDPG (does the attention critic's advantage grow with more
# UAVs?). SHORTER than the 3v3 protocol (1,000 episodes, seeds 0-2) because a 5v5 update costs more and
# it had to fit the same session; otherwise the same deviations as budget.yaml (update ratio 1/64,
# K_meta 100).
name: budget_5v5
description: "5v5, 1,000 episodes, update ratio 1/64 (paper: 1), K_meta 100"
algorithms: [maddpg, cm-maddpg]
seeds: [0, 1, 2]
train:
  episodes: 1000
  n_envs: 16
  opponent: random
  checkpoint_every: 200
  keep_buffer_in_checkpoint: true
  tensorboard: false
learner:
  updates_per_step: 0.015625
  k_meta: 100
  warmup_steps: 5000
arena:
  n_red: 5
  n_blue: 5
