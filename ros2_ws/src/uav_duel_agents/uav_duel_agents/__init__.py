"""Decentralised uav-duel actors: one agent node per UAV, policy files, swarm launcher."""

from uav_duel_sim.threads import pinned_main

# The agent executable (setup.py): one BLAS/OpenMP thread per process, set before numpy loads.
agent_main = pinned_main("uav_duel_agents.agent_node")
