#!/usr/bin/env bash
# The README's test command: set up (venv, requirements, colcon build), then lint + all tests in
# an isolated DDS domain. Extra arguments go to pytest (e.g. -k kinematics, --run-soak).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
bash scripts/setup.sh
# shellcheck disable=SC1091
source scripts/env.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MPLBACKEND=Agg
exec python -m pytest "$@"
