#!/usr/bin/env bash
# Source the distribution, the project venv (pure-Python pins) and the built workspace, then run the command.
set -e
source /opt/ros/jazzy/setup.bash
source /uav_duel/setup/env.sh
exec "$@"
