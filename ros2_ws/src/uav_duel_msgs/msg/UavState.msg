# The state of one UAV at one arena step (published by the arena, one topic per UAV and packed in ArenaState).
# Frame "arena": the 2-D square [-S, S]^2 of the paper (S = 1.0 by default), x right, y up, unitless
# arena lengths; time in seconds of sim time (dt = 0.1 s per step by default).

uint8 TEAM_RED = 0
uint8 TEAM_BLUE = 1

std_msgs/Header header        # stamp: sim time of this step; frame_id: "arena"
uint32 episode                # episode id, rising within one arena run (a restarted arena starts a new range)
uint32 step                   # step index t: 0 after reset, t_max at the end of the episode
string name                   # UAV name: adv1..advN (red), agt1..agtN (blue), as in the paper
uint8 team                    # TEAM_RED or TEAM_BLUE
uint8 index                   # position in the arena's UAV order (red first, then blue)
geometry_msgs/Pose2D pose     # x, y in arena lengths; theta = yaw in rad, wrapped to [-pi, pi)
float32 speed                 # arena lengths per second, in [v_min, v_max]
uint8 cooldown                # steps left before this UAV may fire again (0 = ready)
float32 episode_return        # this UAV's summed reward so far in the episode
uint16 hits                   # valid shots that hit, so far in the episode
uint16 times_hit              # times this UAV was hit, so far in the episode
