# How the shipped red-team policy (cm_maddpg_red.safetensors, next to this file) was trained:
#   python -m uav_duel_learner.train --config ros2_ws/src/uav_duel_agents/policies/cm_maddpg_red.train.yaml \
#       --algo cm-maddpg --episodes 1000 --seed 0 --out runs/cm_maddpg_red
#   cp runs/cm_maddpg_red/policy.safetensors ros2_ws/src/uav_duel_agents/policies/cm_maddpg_red.safetensors
# The file records the command, seed, episodes, updates and git commit (its "provenance" metadata).
# Table 3 of the paper except the two budget lines (as experiments/protocols/budget.yaml, for the same
# reason: the paper's one update per transition and K_meta 1,000 do not fit 1,000 episodes on 2 cores).
algo: cm-maddpg
episodes: 1000
seed: 0
n_envs: 16
opponent: random            # the paper's blue team
checkpoint_every: 0         # only the final checkpoint
tensorboard: false
learner:
  updates_per_step: 0.03125   # DEVIATION: 1/32 (paper: 1.0)
  k_meta: 100                 # DEVIATION: 100 (paper: 1,000 in 30,000 episodes)
  warmup_steps: 5000
arena: {}
