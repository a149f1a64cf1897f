#!/usr/bin/env bash
# The README's main command: set up (venv, requirements, colcon build), then run the demo.
# Extra arguments go to the demo (try --help).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
bash scripts/setup.sh
# shellcheck disable=SC1091
source scripts/env.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
exec python scripts/ros2run robotics2_ros demo "$@"
