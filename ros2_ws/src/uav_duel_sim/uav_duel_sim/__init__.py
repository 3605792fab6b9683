"""The uav-duel 3v3 arena: pure simulator core, arena node, MCAP recorder, replay and analysis."""
