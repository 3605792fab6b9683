# Published by the arena when an episode ends (t = t_max). Per-UAV arrays are in arena order.

uint8 WINNER_RED = 0
uint8 WINNER_BLUE = 1
uint8 DRAW = 2

std_msgs/Header header
string arena                  # the arena's fully qualified node name
uint32 episode
uint32 steps
string[] names
float32[] returns             # summed reward of each UAV over the episode
uint16[] hits                 # valid shots that hit
uint16[] misses               # shots that missed (cooldown shots included)
uint16[] times_hit
uint16[] defaulted_actions    # actions replaced by the default after the lockstep timeout
float32 red_return            # team returns: sums of the UAV returns
float32 blue_return
uint8 winner                  # WINNER_RED if red_return > blue_return, WINNER_BLUE if lower, else DRAW
uint8[] auth                  # 16 bytes of freshness (the arena's incarnation and counter), then the
                              # GMAC tag (16 bytes, uav_duel_sim.auth.feed_tag) under the arena's per-run
                              # feed key (arena -> learner); empty without keys
