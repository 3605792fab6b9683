# The results of the N episodes an arena node with n_envs = N > 1 ends together (one message per round
# instead of N EpisodeResults). Fields as in EpisodeResult, per arena. Sizes: N = n_envs, A = len(names);
# arrays row-major, arena-major. ~12 bytes per UAV and arena: 21 KB at N = 256.

std_msgs/Header header
string arena                  # the arena node's fully qualified name
uint32 episode                # episode id of arena 0 in this round; arena k played (episode + k) mod 2^32
uint32 steps                  # steps of every episode of the round
uint32 n_envs                 # N
uint32[] env_ids              # [N] arena index of each row; empty = 0..N-1
string[] names                # A
float32[] returns             # [N, A] summed reward of each UAV over its episode
uint16[] hits                 # [N, A] valid shots that hit
uint16[] misses               # [N, A] shots that missed (cooldown shots included)
uint16[] times_hit            # [N, A]
uint16[] defaulted_actions    # [N, A] actions replaced by the default after the lockstep timeout
float32[] red_return          # [N] team returns: sums of the UAV returns
float32[] blue_return         # [N]
uint8[] winner                # [N] EpisodeResult.WINNER_RED / WINNER_BLUE / DRAW (the core's win rule)
uint8[] auth                  # 16 bytes of freshness (the arena's incarnation and counter), then the
                              # GMAC tag (16 bytes, uav_duel_sim.auth.feed_tag) under the arena's per-run
                              # feed key (arena -> learner); empty without keys
