"""python -m uav_duel_agents.swarm FILE.yaml (the same command as `ros2 run uav_duel_agents swarm`)."""

import sys

from .cli import main

sys.exit(main())
