"""Which arm model a node runs on (``arm_model``), and where a URDF arm's description comes from.

``arm_model: planar`` (the default) is the exercises' planar arm from ``link_lengths``.
``arm_model: urdf`` is any serial arm from its URDF: the ``robot_description`` parameter when
it is set, else the ``robot_description`` topic (std_msgs/String, reliable, transient local:
robot_state_publisher's), with ``base_link`` and ``tip_link`` picking the chain
(``robotics2_ros.ros.urdf_model``).

``DescriptionSource`` gives the node each valid model: at start-up from the parameter (a bad one
stops the node, naming the cause), or whenever the topic brings one.  Until the first model
the node answers nothing, and says once that it waits.  A later description replaces the
model only if it loads and the node accepts it; otherwise it is logged and the old one kept.
Joint limits: the URDF's, with ros2_control's ``joint_limits.<joint>.*`` parameters overriding
a kind of limit wherever its ``has_*_limits`` flag was given at start-up.
"""

import dataclasses
from typing import Callable, Optional

from std_msgs.msg import String

from robotics2_ros.core.joint_limits import JointLimits
from robotics2_ros.ros.parameters import ConfigurationError, ParameterSpec
from robotics2_ros.ros.urdf_model import load_chain, UrdfChain, UrdfError
from robotics2_ros.ros.visualization import ROBOT_DESCRIPTION_QOS

PLANAR, URDF = 'planar', 'urdf'
ARM_MODELS = (PLANAR, URDF)


def arm_model_spec() -> ParameterSpec:
    """Return ``arm_model``: planar (the exercises' arm) or urdf (any serial arm)."""
    return ParameterSpec('arm_model', PLANAR,
                         'planar: the n-link planar arm of link_lengths; urdf: any serial arm '
                         'from robot_description (parameter, else topic)', choices=ARM_MODELS,
                         read_only=True)


def urdf_specs() -> list:
    """Return the parameters of a URDF arm: its description and the chain's ends."""
    return [
        ParameterSpec('robot_description', '',
                      "urdf: the arm's URDF text; empty: read from the robot_description topic "
                      '(transient local)', read_only=True),
        ParameterSpec('base_link', '',
                      'urdf: the chain base, whose axes tasks and twists are in; empty: the '
                      'root link', read_only=True),
        ParameterSpec('tip_link', '',
                      'urdf: the chain tip; empty: the end of the only movable chain '
                      '(required where the tree branches)', read_only=True),
    ]


def merged_limits(chain: UrdfChain, values: dict, given: set) -> tuple:
    """Return one ``JointLimits`` per controlled joint: the URDF's, overridden by parameters.

    A kind of limit (position, velocity, acceleration) is taken from the
    ``joint_limits.<joint>.*`` parameters when its ``has_*_limits`` flag is in ``given`` (the
    names set at start-up), as ros2_control's joint_limits does; acceleration limits come from
    parameters only.
    """
    merged = []
    for joint, urdf in zip(chain.joint_names, chain.limits):
        fields = dataclasses.asdict(urdf)
        prefix = f'joint_limits.{joint}'
        for kind, keys in (('position', ('min_position', 'max_position')),
                           ('velocity', ('max_velocity',)),
                           ('acceleration', ('max_acceleration',))):
            flag = f'{prefix}.has_{kind}_limits'
            if flag in given and flag in values:
                fields[f'has_{kind}_limits'] = values[flag]
                for key in keys:
                    fields[key] = values[f'{prefix}.{key}']
        if not fields['has_position_limits']:
            fields['min_position'], fields['max_position'] = float('-inf'), float('inf')
        if not fields['has_velocity_limits']:
            fields['max_velocity'] = float('inf')
        if not fields['has_acceleration_limits']:
            fields['max_acceleration'] = float('inf')
        merged.append(JointLimits(**fields))
    return tuple(merged)


class DescriptionSource:
    """Hands ``on_model`` every valid model of a URDF arm (see the module docstring).

    Args:
        node: the rclpy node.
        values: its parameters (``robot_description``, ``base_link``, ``tip_link``).
        on_model: called with each ``UrdfChain``; it raises ValueError to refuse one (a task
            link the new description lacks), which keeps the old model.

    Raises:
        ConfigurationError: the ``robot_description`` parameter is set and refused.

    """

    def __init__(self, node, values: dict, on_model: Callable[[UrdfChain], None]):
        self.node = node
        self.values = values
        self.on_model = on_model
        self.chain: Optional[UrdfChain] = None
        self.subscription = None
        if values['robot_description']:
            try:
                chain = self.load(values['robot_description'])
                on_model(chain)
            except ValueError as err:
                raise ConfigurationError(f'robot_description parameter refused: {err}') from None
            self.chain = chain
            return
        self.subscription = node.create_subscription(
            String, 'robot_description', self._on_description, ROBOT_DESCRIPTION_QOS)
        node.get_logger().info(
            f'waiting for robot_description on {self.subscription.topic_name} (transient '
            'local): nothing is answered until a valid description arrives')

    def load(self, xml: str) -> UrdfChain:
        """Return the chain of ``xml`` with this node's base_link and tip_link (UrdfError)."""
        return load_chain(xml, self.values['base_link'], self.values['tip_link'])

    def _on_description(self, msg):
        try:
            chain = self.load(msg.data)
            self.on_model(chain)
        except (UrdfError, ValueError) as err:
            kept = ('the previous model is kept' if self.chain is not None
                    else 'still waiting for a valid one')
            self.node.get_logger().error(f'robot_description refused: {err}; {kept}')
            return
        replaced = self.chain is not None
        self.chain = chain
        self.node.get_logger().info(
            f'{"new " if replaced else ""}robot_description accepted: chain {chain.base_link} '
            f'-> {chain.tip_link}, joints {", ".join(chain.joint_names)}')
