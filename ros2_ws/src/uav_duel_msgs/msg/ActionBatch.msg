# One agent's actions for the N arenas of one ArenaStateBatch: the batched lockstep's answer (one message
# per agent per step instead of N UavActions). ~5 bytes per arena plus ~60: 1.3 KB at N = 256.

std_msgs/Header header        # stamp: the agent's clock when it acted
uint32 episode                # ArenaStateBatch.episode of the state this answers
uint32 step                   # its step (the actions take the arenas from step to step + 1)
string name                   # the acting UAV (adv1..advN, agt1..agtN)
uint32 policy_version         # version of the weights that chose all N actions (0: not a learned policy)
uint32[] env_ids              # [N] arena index of each action; empty = the state's rows (agents leave it
                              # empty; a recorder that keeps a subset of arenas fills it)
uint8[] actions               # [N] one per arena, in the state's row order; each a UavAction constant (< 6)
float32[] log_probs           # [N] behaviour log-probability (natural log, <= 0) of each action under the
                              # distribution it was drawn from: softmax(logits / tau_exp) when exploring,
                              # 0 (probability 1) when greedy; empty when not from a learned policy (pilots)
uint8[] auth                  # HMAC-SHA256 (32 bytes) of uav_duel_sim.auth.action_batch_payload under this
                              # UAV's per-run action key (its keyring); empty from an agent without keys
