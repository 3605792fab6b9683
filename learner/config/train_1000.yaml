# The headless learning-target run of issue 5: 1,000 episodes against the random blue team within
# ~15 minutes on the 2-core machine (docs/learner.md, "Learning results").
#   python -m uav_duel_learner.train --algo cm-maddpg --config learner/config/train_1000.yaml --out runs/cm1000
# Everything is Table 3 except the short-run settings below.
episodes: 1000            # rounded up to whole blocks of n_envs: 1008
n_envs: 16                # 16 arenas per BatchArena step (the core steps them in one call)
opponent: random
checkpoint_every: 500
learner:
  updates_per_step: 0.1   # one batch-1024 update per 10 joint transitions: ~9,500 updates in 1,000 episodes
  k_meta: 100             # Reptile every 100 episodes (Table 3's 1,000 would fire once)
  warmup_steps: 5000      # 50 episodes of data before the first update
