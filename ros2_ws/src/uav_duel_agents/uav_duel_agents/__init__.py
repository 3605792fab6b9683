"""Decentralised uav-duel actors: one agent node per UAV, policy files, swarm launcher."""
