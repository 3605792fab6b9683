"""The uav-duel 3v3 arena: pure simulator core, arena node, MCAP recorder, replay and analysis."""

from uav_duel_sim.threads import pinned_main

# The node executables (setup.py): one BLAS/OpenMP thread per process, set before numpy loads (threads.py).
arena_main = pinned_main("uav_duel_sim.arena_node")
recorder_main = pinned_main("uav_duel_sim.bag.recorder_node")
replay_main = pinned_main("uav_duel_sim.bag.replay_node")
