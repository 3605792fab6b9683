# How the shipped hunting red team (hunter_red.safetensors, next to this file) was trained: seed 0 of the
# protocol experiments/protocols/hunt.yaml (issue 24), the run's own config as run_paper wrote it. Retrain:
#   python -m uav_duel_learner.train --config ros2_ws/src/uav_duel_agents/policies/hunter_red.train.yaml \
#       --out runs/hunter_red        # ~47 min of training on 2 busy cores (3 seeds at once), less alone
#   cp runs/hunter_red/policy.safetensors ros2_ws/src/uav_duel_agents/policies/hunter_red.safetensors
algo: mappo
seed: 0
episodes: 30720
n_envs: 256
rollout_steps: 100
warm_start_pilot: scripted
warm_start_rounds: 4
warm_start_episodes: 512
warm_start_epochs: 8
curriculum:
- episodes: null
  opponents: self-play
pool_fixed:
- scripted
- random
- idle
- flee
- circle
- turret
- evader
- policy-mirrored:ros2_ws/src/uav_duel_agents/policies/mappo_red.safetensors
- policy-mirrored:ros2_ws/src/uav_duel_agents/policies/cm_maddpg_red.safetensors
pool_draws: 8
pool_every: 20
pool_size: 4
hunt_starts: 0.25
eval_every: 10240
eval_episodes: 200
checkpoint_every: 10240
tensorboard: false
torch_threads: 1
learner:
  actor_features: ego-v1
arena: {}
