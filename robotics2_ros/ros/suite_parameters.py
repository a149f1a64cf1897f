"""The nodes of the suite and the parameters each declares, for the unknown-parameter rule.

A wildcard section (``/**:``) in a params file reaches every node of a process, so one file can
serve the whole suite: ``kinematics`` reads ``tip.reference_topic`` from it, the controller
``tip.desired_topic``.  A node refuses a name it does not declare only when no node of the suite
declares it either (a typo, a joint that is not in ``joint_names``); a name given to the node
itself (its own section, ``-p``) must be one it declares.  This module says which node
declares what, and which node names are the suite's, for the errors' hints.

Nodes may not import one another (test/test_package.py), so the nodes' own parameter names are
listed here; ``test/test_suite_parameters.py`` keeps the list equal to each node's table.
"""

from dataclasses import dataclass
import difflib
from typing import Dict, List, Optional, Sequence, Tuple

from robotics2_ros.ros.arm_parameters import arm_geometry_specs
from robotics2_ros.ros.constraint_parameters import constraint_specs
from robotics2_ros.ros.parameter_sources import (
    base_name, Section, stray_sections, wildcard_only_names)
from robotics2_ros.ros.rp_parameters import rp_model_specs
from robotics2_ros.ros.arm_model import arm_model_spec, PLANAR, URDF, urdf_specs
from robotics2_ros.ros.stack_parameters import DEFAULT_TASKS, limit_scope, scope_hint, stack_specs
from robotics2_ros.ros.visualization import marker_specs


@dataclass(frozen=True)
class SuiteNode:
    """One node of the suite: its executable and the names it declares.

    Attributes:
        executable: ``ros2 run robotics2_ros <executable>``.
        own: the names of its own table (those no ros/ table gives it).
        shared: which shared tables it declares: ``arm`` (joint_names, joint_convention,
            link_lengths), ``urdf`` (arm_model, robot_description, base_link, tip_link; the
            stack nodes get it with their stack), ``urdf_chain`` (the same without
            arm_model), ``constraint`` (constraint.*, gravity), ``rp_model``, ``markers``.
        stack_topics: for a stack node, the task topics it declares (``desired``,
            ``reference``); None for the others.
        joint_limits: it declares ``joint_limits.<joint>.*``.

    """

    executable: str
    own: Tuple[str, ...]
    shared: Tuple[str, ...] = ()
    stack_topics: Optional[Tuple[str, ...]] = None
    joint_limits: bool = False


#: By node name (``Node.__init__``'s, which params-file sections name).
SUITE_NODES: Dict[str, SuiteNode] = {
    'kinematics': SuiteNode(
        'kinematics_node',
        ('singular_threshold', 'warn_threshold', 'hysteresis_factor', 'diagnostics_rate_hz',
         'frame_id', 'executor'),
        shared=('markers',), stack_topics=('reference',)),
    'task_priority_controller': SuiteNode(
        'task_priority_controller',
        ('method', 'feedback_gains', 'joint_velocity_limit', 'saturation', 'command_lifetime',
         'recover_into_limits', 'command_timeout', 'stale_input', 'robust_threshold',
         'watchdog_rate_hz', 'diagnostics_rate_hz', 'command_interface', 'executor'),
        stack_topics=('desired',), joint_limits=True),
    'arm_simulator': SuiteNode(
        'arm_simulator', ('rate_hz', 'command_timeout', 'initial_positions', 'executor'),
        shared=('arm', 'urdf', 'markers')),
    'rp_simulator': SuiteNode(
        'rp_simulator',
        ('dt', 'integrator', 'stabilization', 'baumgarte_alpha', 'baumgarte_beta', 'initial_q1',
         'initial_q1_rate', 'publish_rate_hz', 'real_time_factor', 'command_timeout',
         'publish_clock', 'start_paused', 'frame_id', 'executor'),
        shared=('rp_model', 'markers')),
    'rp_hybrid_controller': SuiteNode(
        'rp_hybrid_controller',
        ('velocity_gain', 'position_gain', 'force_integral_gain', 'force_integral_limit',
         'effort_limits', 'command_timeout', 'stale_input', 'watchdog_rate_hz', 'predict_state',
         'diagnostics_rate_hz', 'executor'),
        shared=('rp_model',)),
    'hybrid_force_controller': SuiteNode(
        'hybrid_force_controller',
        ('velocity_gain', 'orientation_gain', 'angular_velocity_gain', 'posture_gain',
         'posture_damping', 'hold_start_posture', 'posture', 'force_integral_gain',
         'force_integral_limit', 'effort_limit_scale', 'command_timeout', 'stale_input',
         'predict_state', 'watchdog_rate_hz', 'diagnostics_rate_hz', 'executor'),
        shared=('urdf_chain', 'constraint')),
    'constrained_arm_simulator': SuiteNode(
        'constrained_arm_simulator',
        ('initial_positions', 'initial_velocities', 'dt', 'stabilization', 'baumgarte_alpha',
         'baumgarte_beta', 'publish_rate_hz', 'real_time_factor', 'command_timeout',
         'publish_clock', 'start_paused', 'frame_id', 'executor'),
        shared=('urdf_chain', 'constraint', 'markers')),
    'command_watchdog': SuiteNode(
        'command_watchdog', ('command_timeout', 'rate_hz', 'num_joints', 'executor')),
}

_SHARED = {
    'arm': lambda: arm_geometry_specs(),
    'rp_model': lambda: rp_model_specs(),
    'markers': lambda: marker_specs(),
    'urdf': lambda: [arm_model_spec()] + urdf_specs(),
    # A node that runs on a URDF arm only: no arm_model choice.
    'urdf_chain': lambda: urdf_specs(),
    'constraint': lambda: constraint_specs(),
}


def node_parameter_names(node_name: str, tasks: Sequence[str] = tuple(DEFAULT_TASKS),
                         joints: Sequence[str] = ('<joint>',), arm_model: str = PLANAR) -> list:
    """Return the names node ``node_name`` declares for a stack ``tasks`` on ``joints``.

    The same names as the node's own table (common parameters such as
    ``allow_unknown_parameters`` aside), in its order for the stack nodes' shared part.
    """
    entry = SUITE_NODES[node_name]
    names = []
    if entry.stack_topics is not None:
        names += [s.name for s in stack_specs(list(tasks), 1, list(joints), entry.stack_topics,
                                              entry.joint_limits, arm_model)]
    for table in entry.shared:
        names += [s.name for s in _SHARED[table]()]
    return names + list(entry.own)


def suite_declarations(tasks: Sequence[str], joints: Sequence[str],
                       arm_model: str = PLANAR) -> Dict[str, list]:
    """Return {parameter name: the suite's node names that declare it} for this stack."""
    declared = {}
    for node_name in SUITE_NODES:
        for name in node_parameter_names(node_name, tasks, joints, arm_model):
            declared.setdefault(name, [])
            if node_name not in declared[name]:
                declared[name].append(node_name)
    return declared


def unknown_parameter_problems(node_name: str, node_fqn: str, known: set, overrides: dict,
                               sections: Sequence[Section]) -> Tuple[List[str], List[str]]:
    """Return (refused, notes): the start-up names and sections this node cannot take.

    Args:
        node_name: this node's name (``get_name()``).
        node_fqn: its fully qualified name, which sections are matched against.
        known: every name the node declares (its table, the common and rclpy's own).
        overrides: its start-up values by name, as rclpy merged them (files and ``-p``).
        sections: where they came from (``parameter_sources.command_line_sections``).

    Returns:
        refused: one text per unknown name or per section that names this node misspelled;
            the node stops on them unless ``allow_unknown_parameters`` is true.
        notes: sections naming no node of the suite (maybe another program's): warnings.

    """
    tasks = _strings(overrides.get('tasks'), DEFAULT_TASKS)
    joints = _strings(overrides.get('joint_names'), arm_geometry_specs()[0].default)
    arm_model = overrides.get('arm_model', PLANAR)
    if arm_model == URDF:
        # The chain may arrive later, on the topic: the joints the limits name are taken as
        # its joints, and checked against it then.
        joints = list(dict.fromkeys(_strings(overrides.get('joint_names'), [])
                                    + limit_scope(overrides)))
    else:
        arm_model = PLANAR
    suite = suite_declarations(tasks, joints, arm_model)
    wildcard = wildcard_only_names(sections, node_fqn)
    refused = []
    for name in sorted(set(overrides) - set(known)):
        if name in wildcard and name in suite:
            continue  # another node's, in a section shared with it
        others = [n for n in suite.get(name, ()) if n != node_name]
        if others:
            refused.append(f'{name} is not a parameter of {node_name}: {", ".join(others)} '
                           "declares it (give it in that node's section or under /**)")
            continue
        hint = scope_hint(name, tasks, joints)
        candidates = set(known) | (set(suite) if name in wildcard else set())
        refused.append(f'unknown parameter {name}' + (f' ({hint})' if hint else '')
                       + f', nearest known name: {nearest(name, candidates)}')
    notes = []
    for section in stray_sections(sections, node_fqn):
        name = base_name(section.node_key)
        if name == node_name:
            # A bare 'kinematics:' is /kinematics only: under a namespace it is not read.
            notes.append(f"{section.source}: section '{section.node_key}' does not apply to "
                         f'{node_fqn} (another namespace): its parameters are not read here; '
                         f"'/**/{node_name}' names this node in any namespace")
            continue
        if name in SUITE_NODES:
            continue  # another node of the suite's
        close = difflib.get_close_matches(name, sorted(set(SUITE_NODES) | {node_name}), n=1)
        text = (f"{section.source}: section '{section.node_key}' names no node of the suite"
                + (f', nearest node name: {close[0]}' if close else ''))
        if close and close[0] == node_name:
            refused.append(f'{text} (this node, {node_fqn}: its parameters there are not read)')
        else:
            notes.append(text)
    return refused, notes


def nearest(name: str, candidates) -> Optional[str]:
    """Return the candidate closest to ``name`` (difflib's ratio), None if there is none."""
    match = difflib.get_close_matches(name, sorted(candidates), n=1, cutoff=0.0)
    return match[0] if match else None


def _strings(value, default) -> list:
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return value
    return list(default)
