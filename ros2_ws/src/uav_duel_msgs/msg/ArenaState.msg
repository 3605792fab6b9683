# All UAVs of one arena at one step, in arena order (red first). Same content as the per-UAV topics,
# packed so that an agent needs one message per step to build its observation.

std_msgs/Header header        # stamp: sim time of this step; frame_id: "arena"
uint32 episode
uint32 step
uint32 t_max                  # steps per episode
UavState[] uavs
