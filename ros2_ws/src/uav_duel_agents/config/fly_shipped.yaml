# Fly the shipped CM-MADDPG red team against a blue team (docs/agents.md for the format):
#   make swarm                                             (this file, 100 episodes vs random blue)
#   make swarm SWARM_ARGS="--blue scripted --episodes 50"
#   python -m uav_duel_agents.fly [THIS] [--policy my.safetensors] [--blue random|scripted|idle] [--episodes N]
# `uav_duel_agents.fly` adds a recorder to every arena (runs/fly-<timestamp>/bag) and prints the red win
# rate and the hits from the bag; `python -m uav_duel_agents.swarm THIS` runs it without recording.
# The policy was trained by the headless trainer (policies/cm_maddpg_red.train.yaml says how; the file's
# "provenance" metadata records the command, seed, episodes and commit). No learner: greedy, fixed weights.
episodes: 100
on_failure: stop
grace_s: 5.0

arenas:
  - namespace: arena1
    seed: 1000            # not the training seeds: fresh spawns
    n_red: 3
    n_blue: 3
    red: {policy: actor, policy_file: ../policies/cm_maddpg_red.safetensors, live_weights: false}
    blue: {policy: random}    # the paper's blue team; or scripted (pursuit), idle
