# Fly the shipped red team against a blue team (docs/agents.md for the format):
#   make swarm                                             (this file: 100 episodes vs the scripted pursuit pilot)
#   make swarm SWARM_ARGS="--blue random --episodes 50"
#   python -m uav_duel_agents.fly [THIS] [--policy my.safetensors] [--blue random|scripted|idle] [--episodes N]
# `uav_duel_agents.fly` adds a recorder to every arena (runs/fly-<timestamp>/bag) and prints the red win
# rate and the hits from the bag; `python -m uav_duel_agents.swarm THIS` runs it without recording.
# The policy is the hunting MAPPO team of issue 24 (policies/hunter_red.train.yaml says how, from the
# protocol experiments/protocols/hunt.yaml; the file's "provenance" metadata records the command, seed,
# episodes, warm start and commit, its "panel" metadata the panel result `make swarm` prints). No learner,
# fixed weights, flown the way the file says (its "flight" metadata: greedy). The earlier MAPPO team, a wall
# turret that beats only pursuers, is policies/mappo_red.safetensors (--policy). The paper's learners' shipped team,
# policies/cm_maddpg_red.safetensors, flies with --policy (it has not learned to hit: docs/RESULTS.md).
episodes: 100
on_failure: restart     # a dead agent comes back (its own keyring; backoff 1, 2, 4 s; 3 restarts, then stop)
grace_s: 5.0

arenas:
  - namespace: arena1
    seed: 1000            # not the training seeds: fresh spawns
    n_red: 3
    n_blue: 3
    red: {policy: actor, policy_file: ../policies/hunter_red.safetensors, live_weights: false}
    blue: {policy: scripted}    # the scripted pursuit pilot; or random (the paper's blue team), idle
