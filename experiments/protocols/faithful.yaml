# The paper's schedule as far as the trainer's config expresses it: Table 3 unchanged and one update per
# collected joint transition (the paper's "for each step: sample a mini-batch ... update"), K_meta 1000,
# 2,000 episodes (the issue's minimum; the paper ran 30,000).
#
# Cost on this machine (docs/RESULTS.md, "Budget"): ~195,000 batch-1024 updates per run at 17-140 ms each
# on 2 shared cores, i.e. 1-8 hours per run and 14 h to 2 days for the 12 runs. Which runs are done:
# docs/RESULTS.md, "The faithful protocol" (each has a done.json); the runner skips finished runs and
# resumes the rest run by run on a machine that has the time:
#     python experiments/run_paper.py --protocol experiments/protocols/faithful.yaml
name: faithful
description: "2,000 episodes, Table 3 hyperparameters, update ratio 1 (the paper's), K_meta 1000"
algorithms: [maddpg, critic-maddpg, meta-maddpg, cm-maddpg]
seeds: [0, 1, 2]
train:
  episodes: 2000
  n_envs: 16
  opponent: random
  checkpoint_every: 100
  keep_buffer_in_checkpoint: true
  tensorboard: false
learner:
  updates_per_step: 1.0
  k_meta: 1000
  warmup_steps: 5000
arena: {}
