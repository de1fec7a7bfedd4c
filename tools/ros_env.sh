#!/usr/bin/env bash
# Run a command in the project's environment: .venv + the built ros_ws + safe ROS defaults.
#   tools/ros_env.sh sim_node --ros-args --params-file ros_ws/install/haptic_sim/share/...
# Defaults (override by exporting them first): discovery limited to this host, Fast DDS,
# domain 0.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ ! -f "$root/ros_ws/install/setup.sh" ]; then
  echo "error: ros_ws is not built; run 'make build' (or 'make test' / 'make demo')." >&2
  exit 1
fi
# shellcheck disable=SC1091
source "$root/.venv/bin/activate"
export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:-$VIRTUAL_ENV}"
set +u
# shellcheck disable=SC1091
COLCON_CURRENT_PREFIX="$root/ros_ws/install" . "$root/ros_ws/install/setup.sh"
set -u
# Console scripts land in install/<pkg>/lib/<pkg>/ (there is no `ros2 run`): put them on PATH.
for d in "$root"/ros_ws/install/*/lib/*/; do
  case "$d" in */lib/python*) continue ;; esac
  PATH="${d%/}:$PATH"
done
export PATH
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-0}"
exec "$@"
