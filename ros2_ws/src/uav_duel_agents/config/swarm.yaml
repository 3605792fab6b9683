# The default uav-duel swarm: one arena, three red agents, three blue agents (docs/agents.md).
#   ros2 run uav_duel_agents swarm                 (this file, as installed)
#   ros2 run uav_duel_agents swarm my_swarm.yaml   (yours; relative paths are taken from its folder)
#   ros2 launch uav_duel_agents swarm.launch.py swarm_file:=my_swarm.yaml   (full ROS installs)
episodes: 10            # episodes each arena plays; the swarm exits when every arena has finished
on_failure: restart     # a node that dies unexpectedly: stop (stop the swarm) | continue (both exit 1) |
                        # restart (an agent: started again, restart_delay_s doubling, restart_limit times; else stop)
restart_limit: 3
restart_delay_s: 1.0
grace_s: 5.0            # Ctrl-C / SIGTERM: SIGINT to every node, SIGKILL after this many seconds
learner_prefix: /learner

arenas:
  - namespace: arena1
    seed: 0
    n_red: 3
    n_blue: 3
    red: {policy: scripted}   # or: {policy: actor, policy_file: policies/cm-maddpg.safetensors, live_weights: false}
    blue: {policy: random}    # the paper's blue team
    # agents:                 # per-UAV overrides of the team settings
    #   adv1: {policy: actor, policy_file: policies/cm-maddpg.safetensors}
    # recorder: {params: {}}  # record this arena (ros2 run uav_duel_sim recorder)

# learner:                    # train live: ros2 run uav_duel_learner learner (red agents: policy actor, explore)
#   params: {}
