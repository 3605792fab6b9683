"""uav-duel learners (MADDPG, Critic-, Meta-, CM-MADDPG), headless trainer and the central learner node."""
