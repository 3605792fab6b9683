# The recipe of issue 16: MAPPO from scratch to a red team that beats the scripted pursuit pilot, on either
# side. 30,720 episodes = 3.07 M arena-steps, 256 arenas in lockstep, one PPO update per rollout of 100 steps
# (one episode of every arena: 25,600 arena-steps, 32 minibatches of 800 x 4 epochs). PPOConfig defaults
# (learner/uav_duel_learner/config.py, docs/learner.md "MAPPO").
#
# Curriculum (docs/learner.md "Opponents as a schedule"): random blue for the first 12,288 episodes
# (1.23 M arena-steps: the "stop firing" phase passes and the team learns to hit), then half the arenas
# against the scripted pilot and half against random. Trained against scripted blue from the start, or
# against the same half-half mix from the start, the team learns to evade and hits almost never
# (docs/RESULTS.md "Learners that fight").
#     python experiments/run_paper.py --protocol experiments/protocols/mappo_fight.yaml [--jobs 2]
name: mappo_fight
description: "MAPPO, 30,720 episodes (3.07 M arena-steps), 256 arenas, random then scripted+random"
algorithms: [mappo]
seeds: [0, 1, 2]
train:
  episodes: 30720
  n_envs: 256
  rollout_steps: 100
  curriculum:
    - {episodes: 12288, opponents: random}
    - {episodes: null, opponents: {scripted: 1, random: 1}}
  eval_every: 2560
  eval_episodes: 200
  checkpoint_every: 5120
  tensorboard: false
  torch_threads: 1
learner: {}
arena: {}
