# Source this file (bash) to use the uav-duel workspace: the project venv, the built workspace and the
# default middleware settings. setup/setup.sh must have run first (the Makefile targets do that).
_uav_duel_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_uav_duel_venv="${UAV_DUEL_VENV:-$_uav_duel_root/.venv}"
export VIRTUAL_ENV="$_uav_duel_venv"
export PATH="$_uav_duel_venv/bin:$_uav_duel_root/bin:$PATH"
export AMENT_PREFIX_PATH="$_uav_duel_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# shellcheck disable=SC1091
COLCON_TRACE= . "$_uav_duel_root/ros2_ws/install/setup.bash" 2>/dev/null
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Discovery stays on this host unless the user opens it up (docs/faults.md, "multi-host").
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export PYTHONUNBUFFERED=1
unset _uav_duel_root _uav_duel_venv
