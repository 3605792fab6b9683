# The protocol every committed figure and table of docs/RESULTS.md uses (unless a section says otherwise).
#
# 2,000 episodes per run (the issue's minimum), 4 algorithms x 6 seeds (seeds 3-5 added at the end of the
# session), red trained against the random blue team. Everything is Table 3 of the paper except the two
# lines marked DEVIATION, which are what it takes for 12 runs to finish in about an hour on 2 shared CPU
# cores (measured in docs/RESULTS.md):
#  - updates_per_step 1/64: one batch-1024 update per 64 collected joint transitions (the paper: one per
#    transition, i.e. 64x more updates; ~3,050 updates per run instead of ~195,000);
#  - k_meta 100: a Reptile meta-update every 100 episodes (the paper: 1,000 of 30,000 episodes, i.e. 30
#    meta-updates per run; 1,000 would give only 2 in 2,000 episodes; 100 gives 20).
name: budget
description: "2,000 episodes, Table 3 hyperparameters, update ratio 1/64 (paper: 1), K_meta 100 (paper: 1,000)"
algorithms: [maddpg, critic-maddpg, meta-maddpg, cm-maddpg]
seeds: [0, 1, 2, 3, 4, 5]
train:                      # TrainConfig fields (algo and seed come from the lists above)
  episodes: 2000
  n_envs: 16
  opponent: random
  checkpoint_every: 400     # episodes; a checkpoint holds the replay buffer so a resume is exact
  keep_buffer_in_checkpoint: true
  tensorboard: false
learner:                    # LearnerConfig fields on top of the defaults (Table 3)
  updates_per_step: 0.015625  # DEVIATION: 1/64 (paper: 1.0)
  k_meta: 100                 # DEVIATION: 100 (paper: 1000 in 30,000 episodes)
  warmup_steps: 5000
arena: {}
