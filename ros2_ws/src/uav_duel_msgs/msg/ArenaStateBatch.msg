# Every UAV of N arenas at one step, from an arena node with n_envs = N > 1: what batched agents act on
# (one message per step instead of N ArenaStates). The N arenas step in lockstep and start and end their
# episodes together (fixed t_max), so one step index and one episode base serve them all.
# Sizes: N = n_envs, A = len(names). Arrays are row-major (C order), arena-major: row n is arena
# env_ids[n] (or n when env_ids is empty). 33 bytes per UAV and arena plus ~100 bytes: 50.8 KB at N = 256,
# 101 KB at N = 512 for 3v3 (serialized CDR; docs/arena-node.md).

std_msgs/Header header        # stamp: sim time of this step; frame_id: "arena"
uint32 episode                # episode id of arena 0 in this round; arena k plays (episode + k) mod 2^32
uint32 step                   # step index t of every arena: 0 after reset, t_max at the end of the episode
uint32 t_max                  # steps per episode
uint32 n_envs                 # N: arenas (rows) in this message
uint32 opponent_phase         # the phase of the arena's opponent schedule (arena parameter opponent_schedule)
                              # this round is played in; 0 without a schedule. Agents flying a pilot schedule
                              # fly this phase's pilots (uav_duel_agents.schedule, docs/agents.md)
uint32[] env_ids              # [N] arena index of each row; empty = 0..N-1 (a recorder's subset is not)
string[] names                # A UAV names in arena order: adv1..advR (red) first, then agt1..agtB (blue)
uint16 n_red                  # R: the first R names are red
float64[] state               # [N, A, 4] x, y (arena lengths), yaw (rad, wrapped to [-pi, pi)),
                              # speed (arena lengths per second): the core's state, exactly (float64)
uint8[] cooldown              # [N, A] steps left before the UAV may fire again (0 = ready)
uint8[] auth                  # [16 + A * 16] freshness, then per-UAV GMAC tags as in ArenaState.auth
                              # (uav_duel_sim.auth.state_tags, batched); empty without keys
