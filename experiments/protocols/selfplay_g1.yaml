# Beyond the paper: self-play as iterated best response, generation 1 of 3. Each (algorithm, seed) trains
# from scratch against generation 0 of the same algorithm and seed flying blue in the mirror-image game
# (--opponent policy-mirrored:FILE, docs/arena-spec.md §4 "Mirror"); generation 0 is the budget run, trained
# against the random team. Budget settings otherwise (update ratio 1/64, K_meta 100, 2,000 episodes).
# Run the generations in order (each needs the previous one's policy files):
#     for g in 1 2 3; do python experiments/run_paper.py --protocol experiments/protocols/selfplay_g$g.yaml; done
# The league (experiments/league.py --protocols ...,selfplay_g1,selfplay_g2,selfplay_g3) rates them.
name: selfplay_g1
description: "self-play generation 1: trained against generation 0 (mirrored), budget settings"
algorithms: [maddpg, cm-maddpg]
seeds: [0, 1]
train:
  episodes: 2000
  n_envs: 16
  opponent: "policy-mirrored:experiments/results/budget/{algo}/seed{seed}/policy.safetensors"
  checkpoint_every: 400
  keep_buffer_in_checkpoint: true
  tensorboard: false
learner:
  updates_per_step: 0.015625
  k_meta: 100
  warmup_steps: 5000
arena: {}
