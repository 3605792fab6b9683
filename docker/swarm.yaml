# The topology docker/compose.yaml runs, for its one-shot `keys` service only (`swarm --make-keys`): the
# runner's rule (uav_duel_agents.swarm.key_needs) gives every container its own keyring of this run. The
# containers take their parameters from compose.yaml; keep the two topologies the same
# (tests/agents/test_swarm_spec.py checks that every node service gets the keyring of its role).
arenas:
  - namespace: arena1
    red: {policy: actor, explore: true}
    blue: {policy: random}
    recorder: {}
learner: {}
