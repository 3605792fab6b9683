# How the shipped fighting red team (mappo_red.safetensors, next to this file) was trained: seed 2 of the
# MAPPO recipe (experiments/protocols/mappo_fight.yaml; docs/RESULTS.md "Learners that fight"), 40,960
# episodes (4.1 M arena-steps), 256 arenas, random blue until 4 red hits per episode, then scripted + random.
#   python -m uav_duel_learner.train --config ros2_ws/src/uav_duel_agents/policies/mappo_red.train.yaml \
#       --out runs/mappo_red                                   # ~5-9 min on 2 cores
#   cp runs/mappo_red/policy.safetensors ros2_ws/src/uav_duel_agents/policies/mappo_red.safetensors
# The file's metadata: "flight" (greedy: chosen at the end of training, 1.00 vs 0.99 sampled against scripted
# blue over 200 games) and "provenance" (command, seed, episodes, updates, commit).
algo: mappo
seed: 2
episodes: 40960
n_envs: 256
rollout_steps: 100
curriculum:
- episodes: 25600
  until_red_hits: 4.0
  opponents: random
- episodes: null
  opponents:
    scripted: 1
    random: 1
eval_every: 2560
eval_episodes: 200
checkpoint_every: 5120
tensorboard: false
torch_threads: 1
learner: {}
arena: {}
