# The multi-host shape: the arena, six agents and the learner as separate containers on one network.
# Each container is its own DDS participant; discovery crosses the bridge network (SUBNET range).
# `docker compose -f docker/compose.yaml up --build` from the repository root.
# Not run on the project's CI machines (no Docker engine there); the same topology is tested across
# network namespaces by tests/faults/test_netns.py, and this file's mounts, users and keyrings against
# uav_duel_agents.swarm.key_needs by tests/agents/test_swarm_spec.py (no engine needed).
#
# Keys (docs/faults.md, Security): the one-shot `keys` service makes a fresh key set for every `up`
# (`swarm --make-keys` over docker/swarm.yaml, the same topology) and moves each keyring into a volume of
# its own (keys_<service>); each node container mounts only its own volume, read-only, at /keys, and reads
# /keys/keyring.json: the learner's signing key is in the learner's container only, an agent holds only its
# own links' keys, the recorder no key at all. Every container runs as the unprivileged user 1000 (the
# Dockerfile's `uav`, owner of the keyrings: load_keyring refuses a keyring another user owns) with a
# read-only root file system (writable: /tmp, a tmpfs, and ../runs for bags and checkpoints).
x-env: &env
  ROS_DOMAIN_ID: "42"
  ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
  ROS_LOG_DIR: /tmp/ros_log
  HOME: /tmp
x-keyed-env: &keyed_env
  <<: *env
  UAV_DUEL_KEYRING: /keys/keyring.json
x-runs: &runs "../runs:/uav_duel/runs"
x-uav: &uav
  build: {context: .., dockerfile: docker/Dockerfile}
  image: uav-duel:jazzy
  user: "1000:1000"
  read_only: true
  tmpfs: [/tmp]
  networks: [uav_net]
  environment: *env
  volumes: [*runs]
  depends_on: {keys: {condition: service_completed_successfully}}

services:
  keys:
    build: {context: .., dockerfile: docker/Dockerfile}
    image: uav-duel:jazzy
    user: "1000:1000"
    read_only: true
    tmpfs: [/tmp]
    network_mode: none
    environment: {HOME: /tmp, ROS_LOG_DIR: /tmp/ros_log}
    volumes: ["keys_arena:/keys/arena", "keys_learner:/keys/learner", "keys_adv1:/keys/adv1", "keys_adv2:/keys/adv2", "keys_adv3:/keys/adv3", "keys_agt1:/keys/agt1", "keys_agt2:/keys/agt2", "keys_agt3:/keys/agt3"]
    command:
    - bash
    - -ec
    - |
      umask 077
      ros2 run uav_duel_agents swarm /uav_duel/docker/swarm.yaml --make-keys /tmp/keys
      mv /tmp/keys/arena1_arena.keyring.json /keys/arena/keyring.json
      mv /tmp/keys/learner.keyring.json /keys/learner/keyring.json
      mv /tmp/keys/arena1_adv1.keyring.json /keys/adv1/keyring.json
      mv /tmp/keys/arena1_adv2.keyring.json /keys/adv2/keyring.json
      mv /tmp/keys/arena1_adv3.keyring.json /keys/adv3/keyring.json
      mv /tmp/keys/arena1_agt1.keyring.json /keys/agt1/keyring.json
      mv /tmp/keys/arena1_agt2.keyring.json /keys/agt2/keyring.json
      mv /tmp/keys/arena1_agt3.keyring.json /keys/agt3/keyring.json
  arena:
    <<: *uav
    volumes: [*runs, "keys_arena:/keys:ro"]
    environment: *keyed_env
    command: [ros2, run, uav_duel_sim, arena, --ros-args, -r, __ns:=/arena1, -p, episodes:=0, -p, first_episode:=-1, -p, start_min_transition_subscribers:=2, -p, action_timeout_s:=1.0]
  learner:
    <<: *uav
    volumes: [*runs, "keys_learner:/keys:ro"]
    environment: *keyed_env
    command: [ros2, run, uav_duel_learner, learner, --ros-args, -p, algorithm:=cm-maddpg, -p, "arena_namespaces:=[arena1]", -p, checkpoint_dir:=/uav_duel/runs/compose]
  recorder:
    <<: *uav
    command: [ros2, run, uav_duel_sim, recorder, --ros-args, -r, __ns:=/arena1, -p, output:=/uav_duel/runs/compose/bag]
  adv1: {<<: *uav, volumes: [*runs, "keys_adv1:/keys:ro"], environment: *keyed_env, command: [ros2, run, uav_duel_agents, agent, --ros-args, -r, __ns:=/arena1, -p, uav:=adv1, -p, policy:=actor, -p, explore:=true]}
  adv2: {<<: *uav, volumes: [*runs, "keys_adv2:/keys:ro"], environment: *keyed_env, command: [ros2, run, uav_duel_agents, agent, --ros-args, -r, __ns:=/arena1, -p, uav:=adv2, -p, policy:=actor, -p, explore:=true]}
  adv3: {<<: *uav, volumes: [*runs, "keys_adv3:/keys:ro"], environment: *keyed_env, command: [ros2, run, uav_duel_agents, agent, --ros-args, -r, __ns:=/arena1, -p, uav:=adv3, -p, policy:=actor, -p, explore:=true]}
  agt1: {<<: *uav, volumes: [*runs, "keys_agt1:/keys:ro"], environment: *keyed_env, command: [ros2, run, uav_duel_agents, agent, --ros-args, -r, __ns:=/arena1, -p, uav:=agt1, -p, policy:=random]}
  agt2: {<<: *uav, volumes: [*runs, "keys_agt2:/keys:ro"], environment: *keyed_env, command: [ros2, run, uav_duel_agents, agent, --ros-args, -r, __ns:=/arena1, -p, uav:=agt2, -p, policy:=random]}
  agt3: {<<: *uav, volumes: [*runs, "keys_agt3:/keys:ro"], environment: *keyed_env, command: [ros2, run, uav_duel_agents, agent, --ros-args, -r, __ns:=/arena1, -p, uav:=agt3, -p, policy:=random]}

networks:
  uav_net: {}
volumes:
  keys_arena: {}
  keys_learner: {}
  keys_adv1: {}
  keys_adv2: {}
  keys_adv3: {}
  keys_agt1: {}
  keys_agt2: {}
  keys_agt3: {}
