# All UAVs of one arena at one step, in arena order (red first). Same content as the per-UAV topics,
# packed so that an agent needs one message per step to build its observation.

std_msgs/Header header        # stamp: sim time of this step; frame_id: "arena"
uint32 episode
uint32 step
uint32 t_max                  # steps per episode
UavState[] uavs
uint8[] auth                  # 16 bytes of freshness (the arena's incarnation and counter, uint64 LE each),
                              # then one GMAC tag (16 bytes) per UAV, in arena order: UAV k's tag is bytes
                              # 16+16k..16+16k+16 (uav_duel_sim.auth.state_tags) under UAV k's per-run state
                              # key (zeros for a UAV flown by the arena's own pilot); empty without keys. Each
                              # agent checks only its own, and cannot forge the others' (it holds only its own key)
