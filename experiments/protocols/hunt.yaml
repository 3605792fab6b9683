# The hunting recipe of issue 24: a MAPPO red team that no style of opponent beats.
#     python experiments/run_paper.py --protocol experiments/protocols/hunt.yaml --jobs 3
# - actor inputs a UAV computes itself (actor_features: ego-v1, uav_duel_sim.core.features; the policy file is
#   format version 2 and names it);
# - a warm start from the scripted pursuit pilot: DAgger, 4 rounds of 512 episodes (204,800 arena-steps, counted
#   apart in the file's provenance), so the team starts as a hunter and learns what the pilot cannot;
# - a league: one open phase whose every arena is drawn by PFSP (8 draws per block of 256 arenas) from a pool of
#   fixed members - all seven pilots of the core (scripted, random, idle, flee, circle, turret, evader) and the
#   two shipped teams of the earlier recipes (the MAPPO wall turret and CM-MADDPG), mirrored - and 4 snapshots of
#   the learner itself (one every 20 blocks). Teams of other seeds and recipes are held out for the panel
#   (uav_duel_learner.panel's held-out group): no run trains against them;
# - a quarter of the training arenas start from a hunting start (merge, enemy behind, enemy at a wall).
name: hunt
description: "MAPPO ego-v1 + DAgger warm start + PFSP league of pilots and frozen teams + hunting starts, 3.1 M arena-steps (+ 0.2 M of warm start)"
algorithms: [mappo]
seeds: [0, 1, 2]
train:
  episodes: 30720
  n_envs: 256
  rollout_steps: 100
  warm_start_pilot: scripted
  warm_start_rounds: 4
  warm_start_episodes: 512
  warm_start_epochs: 8
  curriculum:
    - {episodes: null, opponents: self-play}
  pool_fixed: [scripted, random, idle, flee, circle, turret, evader,
               "policy-mirrored:ros2_ws/src/uav_duel_agents/policies/mappo_red.safetensors",
               "policy-mirrored:ros2_ws/src/uav_duel_agents/policies/cm_maddpg_red.safetensors"]
  pool_draws: 8
  pool_every: 20
  pool_size: 4
  hunt_starts: 0.25
  eval_every: 10240
  eval_episodes: 200
  checkpoint_every: 10240
  tensorboard: false
  torch_threads: 1
learner:
  actor_features: ego-v1
arena: {}
