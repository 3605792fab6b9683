# The parameters of one decentralised actor, pushed by the learner on a reliable, transient-local topic.
# data is the concatenation of every tensor in `tensors` order, each flattened in row-major order.
# signature: the per-run Ed25519 signature (docs/faults.md, Security). auth_tag is retired: left empty and
# not read (kept so that the wire type, and bags recorded with it, stay as they were).

std_msgs/Header header
string agent                  # UAV these weights are for (adv1..)
uint32 version                # rises with every publication, across learner restarts
string algorithm              # maddpg | critic-maddpg | meta-maddpg | cm-maddpg
string architecture           # e.g. "mlp-relu"
uint32 obs_dim
uint32 n_actions
TensorInfo[] tensors
float32[] data
uint8[<=32] auth_tag
uint8[<=64] signature         # Ed25519 signature by the learner's per-run private key over the signed payload
                              # (uav_duel_agents.weights.signed_payload); empty when the learner has no keyring
