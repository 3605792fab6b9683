# The MADDPG family at the paper's experience: 30,720 episodes = 3.07 M arena-steps per run (the paper:
# 30,000), collected by 256 arenas in lockstep (one block of 256 episodes at a time).
#
# Update schedule: 1/64 update (batch 1,024) per collected joint transition, i.e. 400 updates per block and
# ~48,000 per run (the paper: one per transition, ~3 M; at the measured 17-27 ms per update that would be
# 14-23 h per run here). K_meta 1,000 as Table 3 (30 Reptile steps in 30,720 episodes). Buffer 200,000
# (the last ~8 blocks). Everything else Table 3.
#
# Diagnostics: episodes.csv has the fire diagnostics of behaviour play (opportunities, FIRE at an
# opportunity, shots, hits); evals.csv the greedy and sampled play against scripted blue every 2,560 episodes.
#     python experiments/run_paper.py --protocol experiments/protocols/paper_3m.yaml
name: paper_3m
description: "30,720 episodes (3.07 M arena-steps), 256 arenas, update ratio 1/64, K_meta 1000, Table 3"
algorithms: [maddpg, cm-maddpg, critic-maddpg, meta-maddpg]
seeds: [0, 1, 2]
train:
  episodes: 30720
  n_envs: 256
  opponent: random
  checkpoint_every: 5120
  keep_buffer_in_checkpoint: true
  eval_every: 2560
  eval_episodes: 200
  tensorboard: false
learner:
  updates_per_step: 0.015625
  k_meta: 1000
  warmup_steps: 5000
arena: {}
