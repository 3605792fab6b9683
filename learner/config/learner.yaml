# Default parameters of the learner node: ros2 run uav_duel_learner learner --ros-args --params-file THIS
# (installed as share/uav_duel_learner/config/learner.yaml). docs/learner-node.md.
/**:
  ros__parameters:
    # The algorithm: a LearnerConfig YAML (or the headless trainer's config with a learner: section, so the
    # distributed run follows the same schedule) and/or one of maddpg | critic-maddpg | meta-maddpg | cm-maddpg.
    config_file: ""
    algorithm: ""                   # "" = the config file's algo, else cm-maddpg
    updates_per_step: -1.0          # < 0: the config's updates_per_step (gradient updates per stored transition)
    # Where the data comes from: one entry per arena namespace ("" = the root namespace).
    arena_namespaces: [""]
    n_red: 3
    n_blue: 3
    t_max: 100                      # mappo: the arenas' steps per episode (the critic's clock)
    t_cool: 5                       # mappo: the arenas' weapon cooldown (the critic's weapon state)
    min_rollout_steps: 25600        # mappo: arena-steps of rollouts gathered for one PPO update
    # What goes out.
    learner_prefix: /learner
    publish_every_updates: 50       # every red actor's weights, latched, with a rising version
    status_period: 1.0
    # Data rules.
    max_policy_lag: 0               # 0: keep every valid transition (MADDPG is off-policy)
    max_update_backlog: 1000        # update credit kept when the CPU cannot keep up (0: unbounded lag)
    max_feed_bytes: 268435456       # 256 MiB: a feed message with more bytes of arrays and strings is refused
    # Keys (docs/faults.md): this run's keyring ("" = $UAV_DUEL_KEYRING); fail closed without it.
    keyring: ""
    require_auth: true              # false only on purpose (--insecure / UAV_DUEL_INSECURE=1)
    # Checkpoints: resumed from at start, versions keep rising across restarts.
    checkpoint_dir: ""              # "" = no checkpoints
    checkpoint_every_updates: 5000
    checkpoint_every_s: 300.0
    checkpoint_buffer: false
    # Stopping (0 = run until stopped): final checkpoint + policy file export, exit 0.
    max_updates: 0
    max_episodes: 0
    export_path: ""
    # CPU: the arena and the agents need the same cores.
    torch_threads: 1
    seed: 0
