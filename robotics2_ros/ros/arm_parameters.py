"""Parameters that every 3R node shares: the arm's geometry, joint names and convention.

``arm_geometry_specs`` is what every node that knows the arm needs (the simulator too); the
task stack on top of it is ``robotics2_ros.ros.stack_parameters``.  One table, so a YAML file
can serve every node with the same values.
"""

from robotics2_ros.core.arms.planar import CONVENTIONS
from robotics2_ros.ros.parameters import ParameterSpec


def arm_geometry_specs():
    """Joint names, joint convention and link lengths of the planar arm."""
    return [
        ParameterSpec('joint_names', ['joint1', 'joint2', 'joint3'],
                      'joints matched by name in joint_states, base to tip', read_only=True,
                      check_fn=_check_distinct),
        ParameterSpec('joint_convention', 'relative',
                      'relative: DH joint angles, the URDF joint positions (ROS); absolute: '
                      'link angles from x0 (the exercise)',
                      choices=CONVENTIONS, read_only=True),
        ParameterSpec('link_lengths', [1.0, 1.0, 1.0], 'link lengths, base to tip', unit='m',
                      low=0.0, low_open=True, read_only=True),
    ]


def _check_distinct(names):
    # Checked on the value alone: each name scopes joint_limits.<joint>.* parameters, which
    # cannot be declared twice.
    if len(set(names)) != len(names):
        return 'names a joint twice'
    return None


def check_arm_geometry(values: dict):
    """Cross-check the geometry: one distinct name per link. Returns an error text or None."""
    n = len(values['link_lengths'])
    if len(values['joint_names']) != n:
        return (f'joint_names has {len(values["joint_names"])} entries but link_lengths has '
                f'{n}: give one name per link')
    if len(set(values['joint_names'])) != n:
        return f'joint_names {values["joint_names"]} has duplicates'
    return None
