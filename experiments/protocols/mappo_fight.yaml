# The recipe of issue 16: MAPPO from scratch to a red team that beats the scripted pursuit pilot, on either
# side. 40,960 episodes = 4.1 M arena-steps, 256 arenas in lockstep, one PPO update per rollout of 100 steps
# (one episode of every arena: 25,600 arena-steps, 32 minibatches of 800 x 4 epochs). PPOConfig defaults
# (learner/uav_duel_learner/config.py, docs/learner.md "MAPPO").
#
# Curriculum (docs/learner.md "Opponents as a schedule"): random blue until the team has learned to hit (the
# first block of 256 episodes with >= 4 red hits per episode; at most 25,600 episodes), then half the arenas
# against the scripted pilot and half against random. When the team leaves "stop firing" varies with the
# seed (0.4 M to 2 M arena-steps seen); a fixed switch at 1.23 M failed one seed in two (it learned to evade
# and hit almost never), as did training against scripted blue, or the half-half mix, from the start
# (docs/RESULTS.md "Learners that fight").
#     python experiments/run_paper.py --protocol experiments/protocols/mappo_fight.yaml [--jobs 2]
name: mappo_fight
description: "MAPPO, 40,960 episodes (4.1 M arena-steps), 256 arenas, random until 4 hits/episode, then scripted+random"
algorithms: [mappo]
seeds: [0, 1, 2]
train:
  episodes: 40960
  n_envs: 256
  rollout_steps: 100
  curriculum:
    - {episodes: 25600, until_red_hits: 4.0, opponents: random}
    - {episodes: null, opponents: {scripted: 1, random: 1}}
  eval_every: 2560
  eval_episodes: 200
  checkpoint_every: 5120
  tensorboard: false
  torch_threads: 1
learner: {}
arena: {}
