# One UAV's discrete action for one step (published by its agent, consumed by the arena in lockstep).

uint8 HOLD = 0
uint8 TURN_LEFT = 1
uint8 TURN_RIGHT = 2
uint8 ACCELERATE = 3
uint8 DECELERATE = 4
uint8 FIRE = 5

std_msgs/Header header        # stamp: the agent's clock when it acted
uint32 episode                # episode of the state this action answers
uint32 step                   # step of the state this action answers (applied to go from step to step + 1)
string name                   # the acting UAV (adv1..advN, agt1..agtN)
uint8 action                  # one of the constants above
uint32 policy_version         # version of the weights that chose it (0: not a learned policy)
uint8[] auth                  # HMAC-SHA256 (32 bytes) of uav_duel_sim.auth.action_payload under this UAV's
                              # per-run action key (its keyring); empty from an agent without keys
