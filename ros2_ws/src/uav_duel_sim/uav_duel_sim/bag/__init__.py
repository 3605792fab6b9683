"""Episodes to MCAP: recorder and replay nodes, re-simulation check, analysis."""
