# The budget protocol (budget.yaml: 2,000 episodes, Table 3 but update ratio 1/64 and K_meta 100) with one
# change: shots judged on the state the shooter observed (`fire_timing: before_move`, the literal reading of
# a_i(t); docs/arena-spec.md section 12.2, choice 2) instead of the state after the move. Issue 16 asked
# whether that choice decides how hard "learning to hit" is: judged before the move, two scripted pilots
# land ~7 hits each per episode instead of ~1-2.
#     python experiments/run_paper.py --protocol experiments/protocols/budget_before_move.yaml --jobs 2
name: budget_before_move
description: "budget protocol with fire_timing before_move (shots judged on the observed state)"
algorithms: [maddpg, cm-maddpg]
seeds: [0, 1, 2]
train:
  episodes: 2000
  n_envs: 16
  opponent: random
  checkpoint_every: 400
  keep_buffer_in_checkpoint: true
  tensorboard: false
learner:
  updates_per_step: 0.015625
  k_meta: 100
  warmup_steps: 5000
arena:
  fire_timing: before_move
