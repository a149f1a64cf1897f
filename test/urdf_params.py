"""Params files that start the URDF-only nodes: constrained_arm_simulator, hybrid_force_controller.

They start on a robot_description and nothing else.  The arm is the Panda of example-robot-data
(hybrid_force_controller needs six joints or more: its stack has six rows), its hand held on a
table 0.40 m up (normal +z) from PANDA_START, the hand 0.41 m up pointing down, which the
simulator projects onto the table (as test_hybrid_force_in_the_loop.py).
"""

from pathlib import Path

import yaml

from urdf_oracles import PANDA

PANDA_START = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]  # rad
PANDA_PARAMETERS = {'base_link': 'panda_link0', 'tip_link': 'panda_hand_tcp',
                    'constraint.type': 'plane', 'constraint.point': [0.0, 0.0, 0.40],
                    'constraint.normal': [0.0, 0.0, 1.0]}


def panda_section(node: str = '**', **values) -> str:
    """Return a params-file section ``/<node>:`` with the Panda's URDF (a block scalar).

    ``values`` (dotted names) go over PANDA_PARAMETERS; ``initial_positions=PANDA_START`` is
    the simulator's (hybrid_force_controller refuses it in its own section, not under /**).
    """
    params = {**PANDA_PARAMETERS, **values}
    body = '\n'.join('    ' + line
                     for line in yaml.safe_dump(params, default_flow_style=None).splitlines())
    xml = '\n'.join('      ' + line for line in PANDA.read_text().splitlines())
    return f'/{node}:\n  ros__parameters:\n    robot_description: |\n{xml}\n{body}\n'


def panda_params_file(path, node: str = '**', **values) -> Path:
    """Write ``panda_section(node, **values)`` at ``path``; return ``path``."""
    path = Path(path)
    path.write_text(panda_section(node, **values))
    return path
