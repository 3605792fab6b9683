# Published by the learner after every episode it learns from and on a timer.
std_msgs/Header header
string algorithm
uint64 episodes               # episodes seen
uint64 env_steps              # transitions received
uint64 updates                # gradient updates done
float32 win_rate              # red win rate over the last win_window episodes
uint32 win_window             # 200 by default (the paper's sliding window)
float32 tau_exp               # current exploration temperature
string[] agents               # learned UAVs
uint32[] policy_versions      # last weights version published for each of them
uint64 batches_received
uint64 batches_lost           # sequence gaps
uint64 batches_rejected       # malformed batches
uint64 transitions_stale      # transitions older than the staleness limit (dropped, see docs)
uint64 update_backlog          # update credit earned but not yet spent: how far the learner is behind the data (arenas with max_learner_backlog wait on it)
uint64 sequence               # rises with every publication, across learner restarts (it starts from the
                              # wall clock in microseconds): an arena refuses one not above the last it took
uint8[] signature             # Ed25519 signature (64 bytes) of uav_duel_sim.auth.training_status_payload by the
                              # learner's per-run key; empty without a keyring
