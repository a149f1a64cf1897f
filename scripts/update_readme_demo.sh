#!/usr/bin/env bash
# Regenerate the README's demo figures and summary table from a fresh demo run:
# docs/images/*.png and the block between <!-- demo-summary --> and <!-- /demo-summary -->.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
bash scripts/setup.sh
# shellcheck disable=SC1091
source scripts/env.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
out="$(mktemp -d)/run"
python scripts/ros2run robotics2_ros demo --output "$out"
mkdir -p docs/images
cp "$out/plots/joint_velocity_commands.png" "$out/plots/singularity_margins.png" \
   "$out/plots/rp_arm.png" "$out/plots/rp_hybrid.png" "$out/plots/joint_limits.png" \
   "$out/plots/urdf_arms.png" "$out/plots/wipe.png" docs/images/
python - "$out/summary.md" <<'PY'
import re
import sys
table = open(sys.argv[1]).read().split('\n', 2)[2].strip()
readme = open('README.md').read()
readme = re.sub(r'(<!-- demo-summary -->\n).*?(<!-- /demo-summary -->)',
                lambda m: m.group(1) + table + '\n' + m.group(2), readme, flags=re.S)
open('README.md', 'w').write(readme)
PY
echo "updated docs/images and the README summary from $out"
