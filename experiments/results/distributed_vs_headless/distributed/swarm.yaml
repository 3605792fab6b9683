# The demo's swarm: python -m uav_duel_agents.swarm THIS (docs/agents.md); written by the demo
episodes: 1000
on_failure: stop
grace_s: 20.0
learner_prefix: /learner
arenas:
- namespace: arena1
  seed: 0
  params:
    start_min_subscribers: 8
    start_wait_s: 3600.0
    max_learner_backlog: 200
    learner_prefix: /learner
  red:
    policy: actor
    live_weights: true
    explore: true
  blue:
    policy: random
  recorder:
    params:
      output: /work/main/experiments/results/distributed_vs_headless/distributed/bag
learner:
  params:
    algorithm: cm-maddpg
    config_file: /work/main/experiments/results/distributed_vs_headless/distributed/learner.yaml
    checkpoint_dir: /work/main/experiments/results/distributed_vs_headless/distributed/checkpoints
    publish_every_updates: 25
    checkpoint_every_s: 60.0
    status_period: 0.25
    seed: 0
