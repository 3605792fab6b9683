# Consecutive steps of N arenas (an arena node with n_envs = N > 1), for the central learner: on-policy
# learners (the behaviour log-probabilities) and off-policy ones (the replay buffer) alike. Packed states
# instead of observations: every UAV's 14-D local observation is a gather of `states`
# (uav_duel_sim.convert.RolloutArrays.observations), 3.5x smaller than sending them.
# Sizes: S = n_steps, N = n_envs, A = n_agents, R = n_red. Arrays are row-major (C order), arena axis after
# the step axis. About 24 bytes per UAV, arena and step: 3.7 MB for S = 100, N = 256 (docs/arena-node.md).
# The N arenas step in lockstep and start and end their episodes together, so the per-step flags and the
# per-agent versions and defaults are shared by all N.

std_msgs/Header header        # stamp: sim time of the last state (states[S])
string arena                  # the arena node's fully qualified name (tells arena nodes apart)
uint64 seq                    # per-arena-node sequence number of this rollout, from 0 (gaps = lost rollouts)
uint32 episode                # episode id of arena 0 in this round; arena k plays (episode + k) mod 2^32
uint32 first_step             # step index t of the first step; step s of this rollout is t = first_step + s
uint16 n_steps                # S
uint32 n_envs                 # N
uint32[] env_ids              # [N] arena index of each row; empty = 0..N-1
uint16 n_agents               # A
uint16 n_red                  # R: the first R UAVs are red
float32[] states              # [S + 1, N, A, 4] x, y, yaw, speed at steps first_step .. first_step + S:
                              # the core's state rounded to float32; states[S] is the state after the last
                              # step (for bootstrapping)
uint8[] cooldowns             # [S + 1, N, A] weapon cooldown at the same steps
uint8[] actions               # [S, N, A] the actions applied (lockstep defaults included)
float32[] rewards             # [S, N, A] reward of each UAV for step s
float32[] log_probs           # [S, N, R] behaviour log-probability of each red action (ActionBatch.log_probs);
                              # 0 where the agent sent none (a pilot) or the action was defaulted
uint32[] policy_versions      # [S, A] weights version that chose each agent's N actions (0 = pilot/default)
bool[] defaulted              # [S, A] the agent's ActionBatch was missing at the lockstep timeout: all N of
                              # its actions were replaced by HOLD
bool[] terminated             # [S] true terminal state after step s (no bootstrapping; never in this game)
bool[] truncated              # [S] time limit (t_max) reached after step s: the learner bootstraps through it
uint8[] auth                  # 16 bytes of freshness (the arena's incarnation and counter), then the
                              # GMAC tag (16 bytes, uav_duel_sim.auth.feed_tag) under the arena's per-run
                              # feed key (arena -> learner); empty without keys
