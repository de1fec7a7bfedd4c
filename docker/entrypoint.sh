#!/usr/bin/env bash
# Source ROS and the workspace, keep discovery on this host unless told otherwise, run CMD.
set -e
source /opt/ros/jazzy/setup.bash
source /ws/install/setup.bash
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
exec "$@"
