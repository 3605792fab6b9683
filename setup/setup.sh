#!/usr/bin/env bash
# One idempotent setup for uav-duel on a machine without a ROS distribution:
#   1. a project virtual environment (.venv) with the pins of setup/requirements.txt (ROS 2 Jazzy wheels,
#      colcon, numpy, torch CPU, mcap, rosbags, pytest, ...),
#   2. the CMake path fix the Jazzy wheels need (their export files name the wheel builder's Python),
#   3. `colcon build` of ros2_ws/src and learner/.
# Each step is skipped when its inputs did not change, so a second run on an up-to-date tree takes seconds.
# Any failure stops here with the name of the step that failed.
#
# UAV_DUEL_ROS=system (the docker image): use a sourced ROS 2 Jazzy distribution instead of the wheels;
# the ros-jazzy-*/colcon pins are skipped, the rest of setup/requirements.txt is installed the same way.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${UAV_DUEL_VENV:-$ROOT/.venv}"
WS="$ROOT/ros2_ws"
STAMPS="$VENV/.uav_duel"
# The build's stamp lives with the workspace it describes (checkouts may share one venv through
# UAV_DUEL_VENV: a stamp in the venv let one checkout's build stand for another's); the venv is hashed in.
BUILD_STAMP="$WS/install/.uav_duel_build"
STEP="start"
MODE="${UAV_DUEL_ROS:-pip}"

fail() { echo "setup: FAILED at step '$STEP'${1:+: $1}" >&2; exit 1; }
trap 'fail "command exited with status $? (see the output above)"' ERR
say() { echo "setup: $*"; }
# Drop known-harmless noise lines; the pipeline's status stays the producer's (pipefail).
quiet() { grep -v -- "$1" || true; }
hash_of() { cat "$@" | sha256sum | cut -c1-16; }

# --- 1. interpreter -----------------------------------------------------------------------------
STEP="find Python 3.10-3.13"
PY=""
for cand in ${UAV_DUEL_PYTHON:-} python3.11 python3.12 python3.10 python3.13 python3; do
  [ -n "$cand" ] || continue
  if command -v "$cand" >/dev/null 2>&1 && \
     "$cand" -c 'import sys; sys.exit(0 if (3, 10) <= sys.version_info[:2] <= (3, 13) else 1)' 2>/dev/null; then
    PY="$(command -v "$cand")"; break
  fi
done
[ -n "$PY" ] || fail "no Python 3.10-3.13 found (the ROS 2 Jazzy wheels exist for CPython 3.10-3.13 only)"
case "$MODE" in
  pip) ;;
  system)
    [ "${ROS_DISTRO:-}" = jazzy ] || fail "UAV_DUEL_ROS=system needs a sourced ROS 2 Jazzy (source /opt/ros/jazzy/setup.bash)"
    PY="$(command -v python3)" ;;  # the distribution's interpreter: its rclpy is built for it
  *) fail "UAV_DUEL_ROS must be 'pip' or 'system', not '$MODE'" ;;
esac
REQS="${UAV_DUEL_REQUIREMENTS:-$ROOT/setup/requirements.txt}"
[ -f "$REQS" ] || fail "no requirements file at $REQS"
if [ "$MODE" = system ]; then
  all_reqs="$REQS"; REQS="$(mktemp)"; trap 'rm -f "$REQS"' EXIT
  grep -vE '^(ros-jazzy-|colcon-)' "$all_reqs" > "$REQS"
fi

# --- 2. virtual environment ---------------------------------------------------------------------
STEP="create the virtual environment $VENV"
if [ ! -x "$VENV/bin/python" ]; then
  say "creating $VENV with $PY"
  if [ "$MODE" = system ]; then "$PY" -m venv --system-site-packages "$VENV"; else "$PY" -m venv "$VENV"; fi
fi
mkdir -p "$STAMPS"

STEP="install setup/requirements.txt into $VENV"
req_hash="$(hash_of "$REQS")"
if [ "$(cat "$STAMPS/requirements" 2>/dev/null)" != "$req_hash" ]; then
  say "installing pinned packages (about a minute on a fresh machine)"
  rm -f "$STAMPS/requirements" "$STAMPS/cmake-fix" "$BUILD_STAMP"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$REQS" 2>&1 \
    | quiet "is ignored: it is neither a file nor a directory" || fail "pip could not install the pins"
  "$VENV/bin/python" -m pip check >/dev/null || fail "pip check: $("$VENV/bin/python" -m pip check | head -3)"
  "$VENV/bin/python" -c 'import numpy, torch, mcap, rosbags, safetensors, yaml, foxglove, cryptography' \
    || fail "a pinned package does not import"
  if [ "$MODE" = pip ]; then "$VENV/bin/python" -c 'import rclpy, colcon_core' || fail "rclpy/colcon do not import"; fi
  echo "$req_hash" > "$STAMPS/requirements"
fi

# --- 3. CMake path fix --------------------------------------------------------------------------
STEP="rewrite the wheel builder's Python paths in the CMake export files"
if [ "$MODE" = pip ] && [ ! -f "$STAMPS/cmake-fix" ]; then
  "$VENV/bin/python" "$ROOT/setup/fix_cmake_paths.py" "$VENV"
  touch "$STAMPS/cmake-fix"
fi

# --- 4. colcon build ----------------------------------------------------------------------------
STEP="colcon build of the workspace"
# Python sources are installed as links (--symlink-install): editing them needs no rebuild. What does
# need one is a change to interfaces, package manifests, setup files, entry points or the set of files.
build_inputs() {
  (cd "$ROOT" && find ros2_ws/src learner -type f \
      \( -name '*.msg' -o -name 'package.xml' -o -name 'CMakeLists.txt' -o -name 'setup.py' \
         -o -name 'setup.cfg' -o -name '*.launch.py' -o -path '*/config/*' -o -path '*/resource/*' \) \
      -not -path '*/__pycache__/*' | LC_ALL=C sort)
}
build_hash="$( (echo "$VENV"; build_inputs; cd "$ROOT" && build_inputs | xargs cat) | sha256sum | cut -c1-16)"
if [ "$(cat "$BUILD_STAMP" 2>/dev/null)" != "$build_hash" ] || [ ! -f "$WS/install/setup.bash" ]; then
  say "colcon build"
  (
    set +u
    export VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH"
    if [ "$MODE" = pip ]; then export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"; fi
    cd "$WS"
    colcon --log-base "$WS/log" build --symlink-install --base-paths "$WS/src" "$ROOT/learner" \
      --build-base "$WS/build" --install-base "$WS/install" \
      --event-handlers console_cohesion- summary+ status- \
      --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF
  ) 2>&1 | quiet "doesn't contain any 'local_setup" || fail "colcon build failed (logs: $WS/log/latest_build)"
  echo "$build_hash" > "$BUILD_STAMP"
fi
say "ready: source setup/env.sh"
