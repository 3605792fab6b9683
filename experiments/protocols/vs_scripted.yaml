# Beyond the paper: the same learners trained against the scripted pursuit pilot instead of the random
# team (the paper's "future work: stronger opponent policies"). Budget settings (update ratio 1/64,
# K_meta 100), MADDPG and CM-MADDPG, seeds 0-1, 2,000 episodes: what fit the end of the session.
name: vs_scripted
description: "trained against scripted pursuit blue, 2,000 episodes, update ratio 1/64, K_meta 100, seeds 0-1"
algorithms: [maddpg, cm-maddpg]
seeds: [0, 1]
train:
  episodes: 2000
  n_envs: 16
  opponent: scripted
  checkpoint_every: 400
  keep_buffer_in_checkpoint: true
  tensorboard: false
learner:
  updates_per_step: 0.015625
  k_meta: 100
  warmup_steps: 5000
arena: {}
