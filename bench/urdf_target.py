"""A URDF arm as a target of the ROS figures: the installed controller on the Panda.

The controller runs ``arm_model: urdf`` on the Panda of example-robot-data (tip
panda_hand_tcp) with a pose task and a posture below it, its description given as the
``robot_description`` parameter in a params file.  The driver sends it a cycle of 7-joint
configurations; every answer is matched by value to what the core's law
(``TaskPriorityControlLaw`` on a ``SpatialTaskStack``, the URDF's limits) commands for that
configuration, the twist and the posture.  The cycle stays far inside the joint ranges and the
twist is small, so neither limit binds.
"""

import math
from pathlib import Path

from geometry_msgs.msg import TwistStamped
import numpy as np
from sensor_msgs.msg import JointState

from common import project_process

PANDA_JOINTS = tuple(f'panda_joint{i}' for i in range(1, 8))
TIP = 'panda_hand_tcp'
#: Around the Panda's ready pose [rad].
READY = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785])
TWIST = (0.02, -0.01, 0.015, 0.05, -0.03, 0.04)   # m/s, rad/s, base axes
POSTURE_GAIN = 1.0                                # 1/s, towards READY


def panda_urdf() -> str:
    """Return the Panda's URDF text from the example-robot-data wheel."""
    root = Path(np.__file__).parents[1] / 'cmeel.prefix/share/example-robot-data/robots'
    return (root / 'panda_description/urdf/panda.urdf').read_text()


def panda_cycle(count: int = 2000) -> np.ndarray:
    """Return ``count`` distinct configurations [rad] on a loop around ``READY``."""
    theta = 2.0 * math.pi * np.arange(count) / count
    phases = np.arange(7)[None, :]
    return READY + 0.2 * np.sin(theta[:, None] + phases)


def panda_answers(cycle: np.ndarray) -> np.ndarray:
    """Return the core law's command for every configuration (the controller's expected answer)."""
    from robotics2_ros.core.control_law import ControlSettings, TaskPriorityControlLaw
    from robotics2_ros.core.tasks.spatial import LinkTask, PostureTask, SpatialTaskStack
    from robotics2_ros.ros.urdf_model import load_chain
    chain = load_chain(panda_urdf(), '', TIP)
    stack = SpatialTaskStack(chain.arm, [
        LinkTask('tool', 'pose', TIP),
        PostureTask('rest', chain.joint_names, tuple(READY), POSTURE_GAIN)])
    law = TaskPriorityControlLaw(stack, ControlSettings(joint_limits=chain.limits))
    twist = np.array(TWIST)
    return np.array([law.compute(q, [twist, stack.own_velocities(q)[1]], [None, None]).qdot
                     for q in cycle])


def panda_message() -> JointState:
    """Return the joint_states message the Panda target is sent (positions of 7 joints)."""
    return JointState(name=list(PANDA_JOINTS), position=[0.0] * 7)


def panda_fill(msg, row):
    """Put one configuration into the joint_states message."""
    msg.position = row


def panda_desired(node, namespace):
    """Return the Panda controller's twist publisher and its sender, unstamped (add_target)."""
    pub = node.create_publisher(TwistStamped, f'{namespace}/tool_twist', 10)
    msg = TwistStamped()
    t = msg.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = TWIST

    def publish(target):
        target.desired[0].publish(msg)
    return (pub,), publish


def add_panda_target(driver, label, namespace, cycle, expected):
    """Add the Panda controller to ``driver``: message s is configuration s mod len(cycle)."""
    return driver.add_target(label, namespace, expected, True, cycle=cycle,
                             msg=panda_message(), fill=panda_fill, desired=panda_desired)


def panda_process(log_dir: Path, namespace: str, label: str = 'controller_panda'):
    """Start the installed task_priority_controller on the Panda (params file in ``log_dir``)."""
    from robotics2_ros.tools.urdf_demo import write_params_file
    params = write_params_file({
        'arm_model': 'urdf', 'tip_link': TIP, 'tasks': ['tool', 'rest'],
        'tool.type': 'pose', 'tool.desired_topic': 'tool_twist',
        'rest.type': 'posture', 'rest.gain': POSTURE_GAIN,
        'rest.reference_positions': READY.tolist(), 'robot_description': panda_urdf(),
    }, log_dir / 'controller_panda.yaml')
    return project_process('task_priority_controller', log_dir, namespace=namespace,
                           args=['--ros-args', '--params-file', str(params)], label=label)
