"""Parameters of a task stack and of joint limits, shared by kinematics_node and the controller.

The names are the ones users write, so one YAML file serves both nodes::

    tasks: [ee, height]                 # highest priority first
    ee.type: position                   # position | position_x | position_y | orientation
    ee.link: 3                          # 1..n: the link whose tip (or angle) is the task
    ee.desired_topic: ee_velocity_desired          # controller: TwistStamped or Float64
    ee.reference_topic: ee_position_reference      # kinematics: PointStamped or Float64
    joint_limits.joint1.has_position_limits: true  # ros2_control's joint_limits names
    joint_limits.joint1.min_position: -1.5         # in joint_states coordinates

The per-task and per-joint parameters exist only once ``tasks`` and ``joint_names`` are known,
so a node reads those two first (``start_up_value``, which refuses a wrong type such as
``tasks: tip``) and then declares the whole table in one go.  A stack that cannot work
(unknown type, link out of range, duplicate task name, a topic given twice) is refused at
start-up with ``ConfigurationError`` naming the parameter, which ``main_for`` turns into exit
code 2.  A limit switched on (``has_position_limits: true``) needs its values given: a bound
is never taken from its default of 0.
"""

from dataclasses import dataclass
import math
import re
from typing import Optional, Sequence

from robotics2_ros.core.arms.planar import PlanarArm
from robotics2_ros.core.joint_limits import JointLimits
from robotics2_ros.core.tasks.planar import make_task, TASK_TYPES, TaskStack
from robotics2_ros.core.tasks.spatial import (
    make_spatial_task, SPATIAL_TASK_TYPES, SpatialTaskStack)
from robotics2_ros.ros.arm_model import arm_model_spec, PLANAR, URDF, urdf_specs
from robotics2_ros.ros.arm_parameters import arm_geometry_specs
from robotics2_ros.ros.parameters import (
    ConfigurationError, given_names, ParameterSpec, start_up_value)
from robotics2_ros.ros.urdf_model import load_chain, UrdfError

DEFAULT_TASKS = ['ee', 'height']
#: The exercise's stack, so that every topic of the two-task suite keeps its name.
_DEFAULTS = {
    'ee': {'type': 'position', 'link': None, 'desired_topic': 'ee_velocity_desired',
           'reference_topic': 'ee_position_reference'},
    'height': {'type': 'position_y', 'link': 2,
               'desired_topic': 'second_link_height_rate_desired',
               'reference_topic': 'second_link_height_reference'},
}
_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
MAX_LINKS = 20
TASK_FIELDS = ('type', 'link', 'desired_topic', 'reference_topic', 'reference_positions',
               'gain')
LIMIT_FIELDS = ('has_position_limits', 'min_position', 'max_position', 'has_velocity_limits',
                'max_velocity', 'has_acceleration_limits', 'max_acceleration')


def _check_task_names(names) -> Optional[str]:
    bad = [n for n in names if not _NAME.match(n)]
    if bad:
        return (f'task name(s) {bad} must start with a letter and hold only letters, digits '
                'and _ (they become parameter and label prefixes)')
    if len(set(names)) != len(names):
        return f'names a task twice: {names}'
    return None


def tasks_spec() -> ParameterSpec:
    """Return the ``tasks`` parameter: task names, highest priority first."""
    return ParameterSpec('tasks', list(DEFAULT_TASKS),
                         'task names, highest priority first; each has <task>.type, .link and '
                         'its topics', read_only=True, item_type=str, check_fn=_check_task_names)


def task_specs(names: Sequence[str], num_links: int, topics: Sequence[str],
               arm_model: str = PLANAR) -> list:
    """Return the per-task specs for tasks ``names`` on an arm of ``num_links`` links.

    Args:
        names: the task names (the ``tasks`` parameter).
        num_links: n, for the default link of a planar position task (the end effector).
        topics: the kinds of topic this node uses: ``desired`` (controller), ``reference``
            (kinematics node), or both.
        arm_model: ``planar`` (links by number) or ``urdf`` (links by name, spatial types,
            and a posture's reference_positions and gain).

    """
    if arm_model == URDF:
        return _urdf_task_specs(names, topics)
    specs = []
    for name in names:
        default = _DEFAULTS.get(name, {})
        specs.append(ParameterSpec(
            f'{name}.type', default.get('type', ''),
            f'what task {name} controls: position (tip x, y of the link), position_x, '
            'position_y (one coordinate of that tip), orientation (absolute angle of the link)'
            + ('' if default else '; required'), choices=TASK_TYPES, read_only=True))
        specs.append(ParameterSpec(
            f'{name}.link', default.get('link') or num_links,
            f'link of task {name}, 1 (base) .. n (end effector)', low=1, high=MAX_LINKS,
            read_only=True))
        if 'desired' in topics:
            specs.append(ParameterSpec(
                f'{name}.desired_topic', default.get('desired_topic', f'{name}_desired'),
                f'desired velocity of task {name}: geometry_msgs/TwistStamped (linear.x, '
                'linear.y) [m/s] for position, std_msgs/Float64 [m/s or rad/s] otherwise',
                read_only=True, check_fn=_check_topic))
        if 'reference' in topics:
            specs.append(ParameterSpec(
                f'{name}.reference_topic', default.get('reference_topic', f'{name}_reference'),
                f'reference of task {name} for task_errors: geometry_msgs/PointStamped [m] '
                'for position, std_msgs/Float64 [m or rad] otherwise', read_only=True,
                check_fn=_check_topic))
    return specs


def _urdf_task_specs(names: Sequence[str], topics: Sequence[str]) -> list:
    specs = []
    for name in names:
        specs += [
            ParameterSpec(
                f'{name}.type', '',
                f'what task {name} controls on its link: pose (6), position (3), orientation '
                '(3), position_x, position_y, position_z (1), or posture (every joint towards '
                'reference_positions); required', choices=SPATIAL_TASK_TYPES, read_only=True),
            ParameterSpec(f'{name}.link', '',
                          f'link of task {name}, on the chain; empty: tip_link', read_only=True),
            ParameterSpec(f'{name}.reference_positions', [0.0],
                          f'posture: the joint positions task {name} goes towards, joint_names '
                          'order; [0.0]: the middle of each joint range (0 where unlimited)',
                          unit='rad or m', read_only=True),
            ParameterSpec(f'{name}.gain', 1.0,
                          f'posture: task {name} velocity = gain (reference - q)', unit='1/s',
                          low=0.0, high=1000.0, read_only=True),
        ]
        if 'desired' in topics:
            specs.append(ParameterSpec(
                f'{name}.desired_topic', f'{name}_desired',
                f'desired velocity of task {name}: geometry_msgs/TwistStamped (linear [m/s], '
                'angular [rad/s]; frame_id empty or base_link: base axes, another link of the '
                'chain: its axes) for pose, position, orientation; std_msgs/Float64 [m/s] for '
                'position_x/y/z; unused by posture', read_only=True, check_fn=_check_topic))
        if 'reference' in topics:
            specs.append(ParameterSpec(
                f'{name}.reference_topic', f'{name}_reference',
                f'reference of task {name} for task_errors: geometry_msgs/PoseStamped (same '
                'frame rule) for pose, position, orientation; std_msgs/Float64 [m] for '
                'position_x/y/z; unused by posture', read_only=True, check_fn=_check_topic))
    return specs


def _check_topic(topic) -> Optional[str]:
    if not re.match(r'^~?/?[A-Za-z][A-Za-z0-9_/]*$', topic) or topic.endswith('/') \
            or '//' in topic:
        return 'not a valid ROS topic name'
    return None


def joint_limit_specs(joint_names: Sequence[str]) -> list:
    """Return ros2_control joint_limits parameters for each joint, all off by default.

    A value is required (never defaulted) when its ``has_*_limits`` flag is true.
    """
    specs = []
    for joint in joint_names:
        prefix = f'joint_limits.{joint}'
        position, velocity, acceleration = (f'{prefix}.has_{kind}_limits' for kind in (
            'position', 'velocity', 'acceleration'))
        specs += [
            ParameterSpec(position, False, f'{joint} has min_position/max_position',
                          read_only=True),
            ParameterSpec(f'{prefix}.min_position', 0.0,
                          f'{joint} lower position limit, joint_states coordinates',
                          unit='rad', read_only=True, required_with=position),
            ParameterSpec(f'{prefix}.max_position', 0.0,
                          f'{joint} upper position limit, joint_states coordinates',
                          unit='rad', read_only=True, required_with=position),
            ParameterSpec(velocity, False,
                          f'{joint} has max_velocity (else joint_velocity_limit applies)',
                          read_only=True),
            ParameterSpec(f'{prefix}.max_velocity', 0.0, f'{joint} max |velocity|',
                          unit='rad/s', low=0.0, read_only=True, required_with=velocity),
            ParameterSpec(acceleration, False, f'{joint} has max_acceleration',
                          read_only=True),
            ParameterSpec(f'{prefix}.max_acceleration', 0.0, f'{joint} max |acceleration|',
                          unit='rad/s^2', low=0.0, read_only=True, required_with=acceleration),
        ]
    return specs


def scope_hint(name: str, tasks: Sequence[str], joints: Sequence[str]) -> Optional[str]:
    """Say why a task- or joint-scoped name is unknown (its task or joint is not there)."""
    parts = name.split('.')
    if len(parts) == 3 and parts[0] == 'joint_limits' and parts[1] not in joints:
        return f'joint {parts[1]} is not in joint_names {list(joints)}'
    if len(parts) == 2 and parts[1] in TASK_FIELDS and parts[0] not in tasks:
        return f'task {parts[0]} is not in tasks {list(tasks)}'
    return None


@dataclass(frozen=True)
class TaskTopics:
    """The topic names of one task (None where this node does not use that kind)."""

    desired: Optional[str]
    reference: Optional[str]


def stack_parameter_specs(node, base_specs: Sequence[ParameterSpec], topics: Sequence[str],
                          with_limits: bool) -> list:
    """Return the whole parameter table of a stack node, from its start-up tasks and joints.

    Args:
        node: the rclpy node, whose overrides (YAML, -p) are read for the structure.
        base_specs: the node's own specs; the arm geometry and the stack are added here.
        topics: which task topics the node declares (see ``task_specs``).
        with_limits: declare ``joint_limits.<joint>.*`` (the controller).

    Raises:
        ConfigurationError: ``tasks``, ``link_lengths`` or ``joint_names`` is refused (a wrong
            type, an empty list), naming it; with ``arm_model: urdf``, a ``robot_description``
            parameter that does not load.

    """
    by_name = {s.name: s for s in arm_geometry_specs()}
    names = start_up_value(node, tasks_spec())
    links = start_up_value(node, by_name['link_lengths'])
    joints = start_up_value(node, by_name['joint_names'])
    model = start_up_value(node, arm_model_spec())
    if model == URDF:
        joints = urdf_joint_scope(node)
    return stack_specs(names, len(links), joints, topics, with_limits, model) + list(base_specs)


def urdf_joint_scope(node) -> list:
    """Return the joints whose ``joint_limits.<joint>.*`` a URDF-arm node declares at start-up.

    The chain's, when the ``robot_description`` parameter gives it; else (the description will
    come on the topic) ``joint_names`` if given, and every joint named by a start-up
    ``joint_limits.<joint>.*`` (checked against the chain when it arrives).
    """
    given = given_names(node)
    specs = {s.name: s for s in urdf_specs()}
    description = start_up_value(node, specs['robot_description'])
    if description:
        try:
            return list(load_chain(description, start_up_value(node, specs['base_link']),
                                   start_up_value(node, specs['tip_link'])).joint_names)
        except UrdfError as err:
            raise ConfigurationError(f'robot_description parameter refused: {err}') from None
    joints = []
    if 'joint_names' in given:
        joints = list(start_up_value(node, arm_geometry_specs()[0]))
    return joints + [j for j in limit_scope(given) if j not in joints]


def limit_scope(names) -> list:
    """Return the joints that the ``joint_limits.<joint>.<field>`` among ``names`` name."""
    joints = []
    for name in names:
        parts = name.split('.')
        if len(parts) == 3 and parts[0] == 'joint_limits' and parts[1] not in joints:
            joints.append(parts[1])
    return joints


def stack_specs(tasks: Sequence[str], num_links: int, joints: Sequence[str],
                topics: Sequence[str], with_limits: bool, arm_model: str = PLANAR) -> list:
    """Return the geometry, stack and (``with_limits``) joint-limit specs for these values."""
    specs = arm_geometry_specs() + [arm_model_spec()] + urdf_specs() + [
        tasks_spec(), strict_joint_names_spec()]
    specs += task_specs([t for t in tasks if _NAME.match(t)], num_links, topics, arm_model)
    if with_limits:
        specs += joint_limit_specs(joints)
    return specs


def strict_joint_names_spec() -> ParameterSpec:
    """Return ``strict_joint_names``: refuse joint_states naming joints not in joint_names."""
    return ParameterSpec('strict_joint_names', False,
                         'true: refuse joint_states naming joints outside joint_names (the '
                         'old behaviour); false: ignore them (a gripper, a second arm)',
                         read_only=True)


def check_stack(values: dict, topic_kinds: Sequence[str], fixed_topics: Sequence[str] = ()):
    """Cross-check a stack's values: links in range, no topic given twice. Error or None."""
    n = len(values['link_lengths'])
    seen = {t: 'this node' for t in fixed_topics}
    planar = values.get('arm_model', PLANAR) == PLANAR
    for name in values['tasks']:
        link = values[f'{name}.link']
        if planar and not 1 <= link <= n:
            return f'{name}.link = {link} must be between 1 and {n} (the arm has {n} links)'
        for kind in topic_kinds:
            key = f'{name}.{kind}_topic'
            topic = values[key]
            if topic in seen:
                return f'{key} = {topic!r} is already used by {seen[topic]}'
            seen[topic] = key
    return None


def check_joint_limits(values: dict) -> Optional[str]:
    """Cross-check joint_limits.<joint>.*: min < max, positive speeds. Error or None."""
    for joint in limit_scope(values):  # the joints declared (a URDF arm's need no names)
        try:
            limits_for(values, joint)
        except ValueError as err:
            return f'joint_limits.{joint}: {err}'
    return None


def limits_for(values: dict, joint: str) -> JointLimits:
    """Return the ``JointLimits`` of ``joint`` from the values (ValueError if inconsistent)."""
    prefix = f'joint_limits.{joint}'
    fields = {f: values[f'{prefix}.{f}'] for f in LIMIT_FIELDS}
    if not fields['has_position_limits']:
        fields['min_position'], fields['max_position'] = -math.inf, math.inf
    if not fields['has_velocity_limits']:
        fields['max_velocity'] = math.inf
    if not fields['has_acceleration_limits']:
        fields['max_acceleration'] = math.inf
    return JointLimits(**fields)


def joint_limits(values: dict) -> tuple:
    """Return one ``JointLimits`` per joint of ``joint_names``, or () if none has a limit."""
    limits = tuple(limits_for(values, j) for j in values['joint_names'])
    if not any(lim.has_position_limits or lim.has_velocity_limits
               or lim.has_acceleration_limits for lim in limits):
        return ()
    return limits


def build_stack(values: dict) -> TaskStack:
    """Return the task stack the values describe (arm, tasks by priority, convention)."""
    arm = PlanarArm(tuple(values['link_lengths']))
    tasks = [make_task(arm, name, values[f'{name}.type'], values[f'{name}.link'])
             for name in values['tasks']]
    return TaskStack(arm, tasks, values['joint_convention'])


def build_spatial_stack(values: dict, chain) -> SpatialTaskStack:
    """Return the task stack of a URDF arm's ``UrdfChain`` (ValueError naming a bad task)."""
    tasks = []
    for name in values['tasks']:
        kind = values[f'{name}.type']
        reference = values[f'{name}.reference_positions']
        if kind == 'posture' and list(reference) == [0.0]:
            reference = [0.5 * (lim.min_position + lim.max_position)
                         if lim.has_position_limits else 0.0 for lim in chain.limits]
        tasks.append(make_spatial_task(chain.arm, name, kind,
                                       values[f'{name}.link'] or chain.tip_link, reference,
                                       values[f'{name}.gain']))
    return SpatialTaskStack(chain.arm, tasks)


def task_topics(values: dict) -> list:
    """Return per task its ``TaskTopics`` (None for the kinds this node did not declare)."""
    return [TaskTopics(values.get(f'{name}.desired_topic'),
                       values.get(f'{name}.reference_topic')) for name in values['tasks']]


def documented_urdf_task_specs(topics: Sequence[str]) -> list:
    """Return the per-task table of ``arm_model: urdf`` for a task ``<task>`` (README)."""
    return _urdf_task_specs(['<task>'], topics)


def documented_specs(base_specs: Sequence[ParameterSpec], topics: Sequence[str],
                     with_limits: bool) -> list:
    """Return the table for the default stack and a joint named ``<joint>`` (README)."""
    return stack_specs(DEFAULT_TASKS, 3, ['<joint>'], topics, with_limits) + list(base_specs)
