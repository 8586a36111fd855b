#!/usr/bin/env bash
# Set everything up from nothing, then start planner_node on the shipped default graph.
# Arguments go to the node, e.g.: scripts/run.sh --ros-args -p lower_leaves:=report
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
venv="$("$here/scripts/setup_venv.sh")"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
exec "$venv/bin/planner_node" "$@"
