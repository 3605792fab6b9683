# Consecutive transitions of one arena episode, for the central learner. Arrays are row-major (C order)
# and hold all UAVs of the arena in arena order (red first): the learner takes the joint view (CTDE).
# Sizes: S = n_steps, A = n_agents, O = obs_dim.

std_msgs/Header header
string arena                  # the arena's fully qualified node name (tells arenas apart)
uint64 seq                    # per-arena sequence number of this batch, from 0 (gaps = lost batches)
uint32 episode
uint32 first_step             # step index of the first transition
uint16 n_steps                # S
uint16 n_agents               # A
uint16 obs_dim                # O
float32[] obs                 # [S, A, O] local observations at step t
uint8[] actions               # [S, A]
float32[] rewards             # [S, A]
float32[] next_obs            # [S, A, O] local observations at step t + 1
bool[] terminated             # [S] true terminal state (no bootstrapping)
bool[] truncated              # [S] time limit reached (t_max): the learner bootstraps through it
uint32[] policy_versions      # [S, A] weights version that chose each action (0 = scripted/random)
bool[] defaulted              # [S, A] action missing at the lockstep timeout and replaced by the default
uint8[] auth                  # 16 bytes of freshness (the arena's incarnation and counter), then the
                              # GMAC tag (16 bytes, uav_duel_sim.auth.feed_tag) under the arena's per-run
                              # feed key (arena -> learner); empty without keys
