# Exploration temperature set by the learner: agents sample actions from softmax(logits / tau_exp).
std_msgs/Header header
uint32 sequence               # rises with every publication
float32 tau_exp               # > 0
uint8[<=32] auth_tag          # retired: left empty and not read (kept: the wire type stays as it was)
uint8[<=64] signature         # Ed25519 signature by the learner's per-run private key, empty without a keyring
