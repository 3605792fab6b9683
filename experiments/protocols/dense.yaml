# Update-ratio check (beyond the paper's list): is the budget protocol's 1/64 the reason the learners do not
# beat the idle baseline? Same as budget.yaml but 4x the updates (1/16 per joint transition, ~12,200 updates
# per 2,000 episodes; still 16x fewer than the paper), MADDPG and CM-MADDPG, seeds 0 and 1, 1,000 episodes
# (what fit the session: compare with the first 1,000 episodes of the budget runs).
name: dense
description: "1,000 episodes, update ratio 1/16 (paper: 1), K_meta 100, seeds 0-1"
algorithms: [maddpg, cm-maddpg]
seeds: [0, 1]
train:
  episodes: 1000
  n_envs: 16
  opponent: random
  checkpoint_every: 400
  keep_buffer_in_checkpoint: true
  tensorboard: false
learner:
  updates_per_step: 0.0625
  k_meta: 100
  warmup_steps: 5000
arena: {}
