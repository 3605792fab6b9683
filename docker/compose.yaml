# The multi-host shape: the arena, six agents and the learner as separate containers on one network.
# Each container is its own DDS participant; discovery crosses the bridge network (SUBNET range).
# `docker compose -f docker/compose.yaml up --build` from the repository root.
# Not run on the project's CI machines (no Docker engine there); the same topology is tested across
# network namespaces by tests/faults/test_netns.py.
#
# Keys (docs/faults.md, Security): the one-shot `keys` service makes a fresh key set for every `up`
# (`swarm --make-keys` over docker/swarm.yaml, the same topology) in the `keys` volume, and every node
# container starts after it with its own keyring in UAV_DUEL_KEYRING: actions, states and the arena's feed
# tagged per link, the learner's weights, exploration and status signed. The volume holds every keyring
# of the run: mount it only into this project's containers.
x-env: &env
  ROS_DOMAIN_ID: "42"
  ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
x-uav: &uav
  build: {context: .., dockerfile: docker/Dockerfile}
  image: uav-duel:jazzy
  networks: [uav_net]
  environment: *env
  volumes: ["../runs:/uav_duel/runs", "keys:/keys"]
  depends_on: {keys: {condition: service_completed_successfully}}

services:
  keys:
    build: {context: .., dockerfile: docker/Dockerfile}
    image: uav-duel:jazzy
    network_mode: none
    volumes: ["keys:/keys"]
    command: [ros2, run, uav_duel_agents, swarm, /uav_duel/docker/swarm.yaml, --make-keys, /keys]
  arena:
    <<: *uav
    environment: {<<: *env, UAV_DUEL_KEYRING: /keys/arena1_arena.keyring.json}
    command: [ros2, run, uav_duel_sim, arena, --ros-args, -r, __ns:=/arena1, -p, episodes:=0, -p, first_episode:=-1, -p, start_min_transition_subscribers:=2, -p, action_timeout_s:=1.0]
  learner:
    <<: *uav
    environment: {<<: *env, UAV_DUEL_KEYRING: /keys/learner.keyring.json}
    command: [ros2, run, uav_duel_learner, learner, --ros-args, -p, algorithm:=cm-maddpg, -p, "arena_namespaces:=[arena1]", -p, checkpoint_dir:=/uav_duel/runs/compose]
  recorder:
    <<: *uav
    command: [ros2, run, uav_duel_sim, recorder, --ros-args, -r, __ns:=/arena1, -p, output:=/uav_duel/runs/compose/bag]
  adv1: {<<: *uav, environment: {<<: *env, UAV_DUEL_KEYRING: /keys/arena1_adv1.keyring.json}, command: [ros2, run, uav_duel_agents, agent, --ros-args, -r, __ns:=/arena1, -p, uav:=adv1, -p, policy:=actor, -p, explore:=true]}
  adv2: {<<: *uav, environment: {<<: *env, UAV_DUEL_KEYRING: /keys/arena1_adv2.keyring.json}, command: [ros2, run, uav_duel_agents, agent, --ros-args, -r, __ns:=/arena1, -p, uav:=adv2, -p, policy:=actor, -p, explore:=true]}
  adv3: {<<: *uav, environment: {<<: *env, UAV_DUEL_KEYRING: /keys/arena1_adv3.keyring.json}, command: [ros2, run, uav_duel_agents, agent, --ros-args, -r, __ns:=/arena1, -p, uav:=adv3, -p, policy:=actor, -p, explore:=true]}
  agt1: {<<: *uav, environment: {<<: *env, UAV_DUEL_KEYRING: /keys/arena1_agt1.keyring.json}, command: [ros2, run, uav_duel_agents, agent, --ros-args, -r, __ns:=/arena1, -p, uav:=agt1, -p, policy:=random]}
  agt2: {<<: *uav, environment: {<<: *env, UAV_DUEL_KEYRING: /keys/arena1_agt2.keyring.json}, command: [ros2, run, uav_duel_agents, agent, --ros-args, -r, __ns:=/arena1, -p, uav:=agt2, -p, policy:=random]}
  agt3: {<<: *uav, environment: {<<: *env, UAV_DUEL_KEYRING: /keys/arena1_agt3.keyring.json}, command: [ros2, run, uav_duel_agents, agent, --ros-args, -r, __ns:=/arena1, -p, uav:=agt3, -p, policy:=random]}

networks:
  uav_net: {}
volumes:
  keys: {}
