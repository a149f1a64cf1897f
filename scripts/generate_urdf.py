#!/usr/bin/env python3
"""Write urdf/planar_3r.urdf and urdf/rp_arm.urdf for the nodes' default parameters.

    python scripts/generate_urdf.py          # rewrite the files
    python scripts/generate_urdf.py --check  # exit 1 if a file differs from the generator

The generator is ``robotics2_ros.ros.urdf_generator``; the defaults are the nodes' parameter
tables, so the installed files describe the arms the nodes run with unconfigured.
"""

from pathlib import Path
import sys

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from robotics2_ros.ros.urdf_generator import planar_arm_urdf, rp_arm_urdf  # noqa: E402
from robotics2_ros.nodes import arm_simulator, rp_simulator  # noqa: E402


def default_models() -> dict:
    """Return {file name: URDF text} for the nodes' default parameters."""
    arm = {s.name: s.default for s in arm_simulator.PARAMETERS}
    rp = {s.name: s.default for s in rp_simulator.PARAMETERS}
    return {'planar_3r.urdf': planar_arm_urdf(arm['link_lengths'], arm['joint_names']),
            'rp_arm.urdf': rp_arm_urdf(rp_simulator.build_model(rp).params)}


def main(argv):
    """Write (or with --check compare) the files; return the exit code."""
    stale = []
    for name, text in default_models().items():
        path = REPO / 'urdf' / name
        if '--check' in argv:
            if not path.is_file() or path.read_text() != text:
                stale.append(name)
        else:
            path.write_text(text)
    if stale:
        print(f'out of date (run scripts/generate_urdf.py): {", ".join(stale)}')
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
