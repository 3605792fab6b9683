"""uav-duel learners (MADDPG, Critic-, Meta-, CM-MADDPG), headless trainer and the central learner node."""

from uav_duel_sim.threads import pinned_main

# The learner node executable (setup.py): one BLAS/OpenMP thread (torch's are `torch_threads`), set before
# numpy and torch load. The headless trainer is not pinned: it is one process that owns the machine.
learner_main = pinned_main("uav_duel_learner.learner_node")
