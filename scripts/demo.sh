#!/usr/bin/env bash
# The demo: set up .venv (quick when nothing changed), then play a generated three-finger
# grasp recording (lift, shake, tilt) live into the running node, record its outputs,
# print a summary and write a plot.
#
# Usage: scripts/demo.sh [grasp-friction demo options]   e.g. -o DIR, --duration S
# Outputs: ./demo_output/ (in the current directory) unless -o says otherwise.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup_venv.sh"

# Keep the demo's ROS traffic on this host unless the caller chose otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
exec "$root/.venv/bin/python" -m grasp_friction_node.cli demo "$@"
