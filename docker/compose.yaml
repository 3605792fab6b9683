# The multi-host shape: the arena, six agents and the learner as separate containers on one network.
# Each container is its own DDS participant; discovery crosses the bridge network (SUBNET range).
# `docker compose -f docker/compose.yaml up --build` from the repository root.
# Not run on the project's CI machines (no Docker engine there); the same topology is tested across
# network namespaces by tests/faults/test_netns.py.
x-uav: &uav
  build: {context: .., dockerfile: docker/Dockerfile}
  image: uav-duel:jazzy
  networks: [uav_net]
  environment:
    ROS_DOMAIN_ID: "42"
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
  volumes: ["../runs:/uav_duel/runs"]

services:
  arena:
    <<: *uav
    command: [ros2, run, uav_duel_sim, arena, --ros-args, -p, episodes:=0, -p, first_episode:=-1, -p, start_min_transition_subscribers:=2, -p, action_timeout_s:=1.0]
  learner:
    <<: *uav
    command: [ros2, run, uav_duel_learner, learner, --ros-args, -p, algorithm:=cm-maddpg, -p, checkpoint_dir:=/uav_duel/runs/compose]
  recorder:
    <<: *uav
    command: [ros2, run, uav_duel_sim, recorder, --ros-args, -p, output:=/uav_duel/runs/compose/bag]
  adv1: {<<: *uav, command: [ros2, run, uav_duel_agents, agent, --ros-args, -p, uav:=adv1, -p, policy:=actor, -p, explore:=true]}
  adv2: {<<: *uav, command: [ros2, run, uav_duel_agents, agent, --ros-args, -p, uav:=adv2, -p, policy:=actor, -p, explore:=true]}
  adv3: {<<: *uav, command: [ros2, run, uav_duel_agents, agent, --ros-args, -p, uav:=adv3, -p, policy:=actor, -p, explore:=true]}
  agt1: {<<: *uav, command: [ros2, run, uav_duel_agents, agent, --ros-args, -p, uav:=agt1, -p, policy:=random]}
  agt2: {<<: *uav, command: [ros2, run, uav_duel_agents, agent, --ros-args, -p, uav:=agt2, -p, policy:=random]}
  agt3: {<<: *uav, command: [ros2, run, uav_duel_agents, agent, --ros-args, -p, uav:=agt3, -p, policy:=random]}

networks:
  uav_net: {}
