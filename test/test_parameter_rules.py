"""Unit: where start-up parameters come from, which node knows which, what a spec refuses.

Oracles: rclpy itself for the section matching (the same files and rules given to real rclpy
nodes in this process), the nodes' own parameter tables for the suite's list, and hand-written
expectations for the messages.
"""

import importlib
import re

import pytest

from executables import declared_executables, REPO
from robotics2_ros.ros.parameter_sources import (
    command_line_sections, file_sections, node_key_matches, ros_arguments, rule_section,
    Section, stray_sections, wildcard_only_names)
from robotics2_ros.ros.parameters import missing_required, ParameterSpec
from robotics2_ros.ros.stack_parameters import joint_limit_specs, scope_hint
from robotics2_ros.ros.suite_parameters import (
    nearest, node_parameter_names, SUITE_NODES, unknown_parameter_problems)

KNOWN_CONTROLLER = set(node_parameter_names('task_priority_controller',
                                            joints=['joint1', 'joint2', 'joint3']))
KNOWN_ARM_SIMULATOR = set(node_parameter_names('arm_simulator'))


# Sources --------------------------------------------------------------------------------

@pytest.mark.parametrize('key, fqn, matches', [
    ('/**', '/kinematics', True),
    ('/**', '/arm3r/kinematics', True),
    ('kinematics', '/kinematics', True),
    ('/kinematics', '/kinematics', True),
    ('kinematics', '/arm3r/kinematics', False),
    ('/*/kinematics', '/arm3r/kinematics', True),
    ('/*/kinematics', '/kinematics', False),
    ('/**/kinematics', '/a/b/kinematics', True),
    ('arm3r/kinematics', '/arm3r/kinematics', True),
    ('kinematic', '/kinematics', False),
])
def test_node_keys_select_nodes_as_rclpy_does(ros, tmp_path, key, fqn, matches):
    from rclpy.node import Node
    params = tmp_path / 'p.yaml'
    params.write_text(f'"{key}":\n  ros__parameters:\n    marker: 1\n')
    namespace, name = fqn.rsplit('/', 1)
    node = Node(name, namespace=namespace or '/',
                cli_args=['--ros-args', '--params-file', str(params)],
                use_global_arguments=False, start_parameter_services=False)
    try:
        assert ('marker' in node._parameter_overrides) is matches  # rclpy's own answer
    finally:
        node.destroy_node()
    assert node_key_matches(key, fqn) is matches


def test_ros_arguments_are_read_in_their_scopes_only():
    argv = ['prog', '-p', 'not_ros:=1', '--ros-args', '-p', 'a:=1', '--params-file', 'f.yaml',
            '-r', '__ns:=/x', '--', '-p', 'b:=2', '--ros-args', '--param', 'n:c:=3']
    assert ros_arguments(argv) == (['f.yaml'], ['a:=1', 'n:c:=3'])


@pytest.mark.parametrize('rule, key, name', [
    ('rate_hz:=50', None, 'rate_hz'),
    ('arm_simulator:rate_hz:=50', 'arm_simulator', 'rate_hz'),
    ('/arm3r/arm_simulator:rate_hz:=50', '/arm3r/arm_simulator', 'rate_hz'),
    ('ee.type:=position', None, 'ee.type'),
])
def test_a_parameter_rule_names_its_node_and_parameter(rule, key, name):
    assert rule_section(rule) == Section('-p', key, (name,))


def test_a_params_file_gives_one_section_per_node_key_with_dotted_names(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    tasks: [tip]\n'
                    '    tip: {type: position, link: 2}\n'
                    'arm3r:\n  kinematics:\n    ros__parameters:\n      on: 1\n'
                    '      joint_limits:\n        j1: {has_position_limits: true}\n')
    assert file_sections(str(path)) == [
        Section(str(path), '/**', ('tasks', 'tip.type', 'tip.link')),
        # Nested keys are a namespace; 'on' stays a name (no YAML 1.1 bool).
        Section(str(path), 'arm3r/kinematics', ('on', 'joint_limits.j1.has_position_limits')),
    ]


def test_names_only_from_wildcards_and_sections_for_other_nodes(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    shared: 1\n    both: 1\n'
                    '/**/kinematics:\n  ros__parameters:\n    both: 2\n    mine: 1\n'
                    'kinematic:\n  ros__parameters:\n    typo: 1\n'
                    '"/*":\n  ros__parameters:\n    star: 1\n')
    sections, unreadable = command_line_sections(
        ['x', '--ros-args', '--params-file', str(path), '-p', 'cli:=1',
         '-p', 'arm_simulator:other:=1', '--params-file', str(tmp_path / 'gone.yaml')])
    assert unreadable == [str(tmp_path / 'gone.yaml')]
    assert wildcard_only_names(sections, '/kinematics') == {'shared', 'star'}
    assert wildcard_only_names(sections, '/arm3r/kinematics') == {'shared'}  # '/*': one level
    stray = stray_sections(sections, '/kinematics')
    assert [(s.source, s.node_key) for s in stray] == [(str(path), 'kinematic'),
                                                       ('-p', 'arm_simulator')]


# Specs ----------------------------------------------------------------------------------

@pytest.mark.parametrize('spec, value, text', [
    (ParameterSpec('tasks', ['ee'], '', item_type=str), 'tip',
     "tasks = 'tip' is not a string array"),
    (ParameterSpec('link_lengths', [1.0], ''), 1.0, 'link_lengths = 1.0 is not a double array'),
    (ParameterSpec('rate_hz', 1.0, ''), [1.0, 2.0], 'rate_hz = [1.0, 2.0] is not a double'),
    (ParameterSpec('frame_id', 'base', ''), True, 'frame_id = True is not a string'),
    (ParameterSpec('strict', False, ''), 'yes', "strict = 'yes' is not a bool"),
    (ParameterSpec('count', [1], ''), 3, 'count = 3 is not an integer array'),
])
def test_a_value_of_the_wrong_shape_or_type_is_refused_naming_the_expected_type(spec, value,
                                                                                 text):
    assert spec.check(value) == text


def test_a_limit_switched_on_needs_its_values_given():
    specs = joint_limit_specs(['j1'])
    on = {s.name: s.default for s in specs}
    on['joint_limits.j1.has_position_limits'] = True
    on['joint_limits.j1.has_velocity_limits'] = True
    given = {'joint_limits.j1.has_position_limits', 'joint_limits.j1.max_position',
             'joint_limits.j1.has_velocity_limits'}
    text = missing_required(specs, on, given)
    assert text.split('; ') == [
        'joint_limits.j1.min_position must be given: joint_limits.j1.has_position_limits '
        'is true (its default 0.0 is not taken)',
        'joint_limits.j1.max_velocity must be given: joint_limits.j1.has_velocity_limits '
        'is true (its default 0.0 is not taken)']
    assert missing_required(specs, on, given | {'joint_limits.j1.min_position',
                                                'joint_limits.j1.max_velocity'}) is None
    off = {s.name: s.default for s in specs}
    assert missing_required(specs, off, set()) is None


# The suite ------------------------------------------------------------------------------

def _node_name(module_path):
    (name,) = re.findall(r"super\(\).__init__\('(\w+)'", module_path.read_text())
    return name


def test_the_suite_list_is_every_node_executable_with_its_own_table():
    nodes = {exe: target.split(':')[0] for exe, target in declared_executables().items()
             if target.startswith('robotics2_ros.nodes.')}
    assert {n.executable for n in SUITE_NODES.values()} == set(nodes)
    for node_name, entry in SUITE_NODES.items():
        module = importlib.import_module(nodes[entry.executable])
        path = REPO / (nodes[entry.executable].replace('.', '/') + '.py')
        assert _node_name(path) == node_name
        assert sorted(node_parameter_names(node_name)) == sorted(
            s.name for s in module.PARAMETERS), (
            f'{node_name}: update SUITE_NODES in robotics2_ros/ros/suite_parameters.py')


def test_scope_hints_say_which_task_or_joint_is_missing():
    tasks, joints = ['ee', 'height'], ['a1', 'a2']
    assert scope_hint('joint_limits.a9.has_position_limits', tasks, joints) == (
        "joint a9 is not in joint_names ['a1', 'a2']")
    assert scope_hint('wrist.type', tasks, joints) == "task wrist is not in tasks ['ee', 'height']"
    assert scope_hint('joint_limits.a1.has_position_limit', tasks, joints) is None
    assert scope_hint('metod', tasks, joints) is None


def test_nearest_is_the_closest_name():
    assert nearest('metod', KNOWN_CONTROLLER) == 'method'
    assert nearest('joint_limits.joint2.has_position_limit', KNOWN_CONTROLLER) == (
        'joint_limits.joint2.has_position_limits')


def _problems(node_name, fqn, known, overrides, argv):
    sections, _ = command_line_sections(argv)
    return unknown_parameter_problems(node_name, fqn, known, overrides, sections)


def test_a_name_given_to_the_node_itself_must_be_its_own(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('task_priority_controller:\n  ros__parameters:\n'
                    '    ee.reference_topic: x\n    joint_limits.a9.max_velocity: 1.0\n')
    overrides = {'metod': 'sns', 'ee.reference_topic': 'x', 'method': 'sns',
                 'joint_limits.a9.max_velocity': 1.0}
    refused, notes = _problems('task_priority_controller', '/task_priority_controller',
                               KNOWN_CONTROLLER, overrides,
                               ['x', '--ros-args', '--params-file', str(path), '-p',
                                'metod:=sns', '-p', 'method:=sns'])
    assert notes == []
    assert refused == [
        'ee.reference_topic is not a parameter of task_priority_controller: kinematics '
        "declares it (give it in that node's section or under /**)",
        "unknown parameter joint_limits.a9.max_velocity (joint a9 is not in joint_names "
        "['joint1', 'joint2', 'joint3']), nearest known name: joint_limits.joint3.max_velocity",
        'unknown parameter metod, nearest known name: method',
    ]


def test_a_wildcard_name_is_refused_only_when_no_node_of_the_suite_declares_it(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    tasks: [tip]\n    tip.desired_topic: t\n'
                    '    tip.type: position\n    method: sns\n    metod: sns\n'
                    '    joint_limits.joint1.max_velocity: 1.0\n'
                    '    joint_limits.a9.max_velocity: 1.0\n')
    overrides = {'tasks': ['tip'], 'tip.desired_topic': 't', 'tip.type': 'position',
                 'method': 'sns', 'metod': 'sns', 'joint_limits.joint1.max_velocity': 1.0,
                 'joint_limits.a9.max_velocity': 1.0}
    refused, notes = _problems('arm_simulator', '/arm3r/arm_simulator', KNOWN_ARM_SIMULATOR,
                               overrides, ['x', '--ros-args', '--params-file', str(path)])
    assert notes == []
    assert refused == [
        "unknown parameter joint_limits.a9.max_velocity (joint a9 is not in joint_names "
        "['joint1', 'joint2', 'joint3']), nearest known name: joint_limits.joint3.max_velocity",
        'unknown parameter metod, nearest known name: method',
    ]


def test_a_section_naming_no_node_is_refused_by_the_node_it_misspells_and_noted_by_others(
        tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('task_priority_controler:\n  ros__parameters:\n    method: sns\n'
                    'kinematics:\n  ros__parameters:\n    frame_id: x\n'
                    'joint_state_broadcaster:\n  ros__parameters:\n    rate: 1\n')
    argv = ['x', '--ros-args', '--params-file', str(path)]
    refused, notes = _problems('task_priority_controller', '/arm3r/task_priority_controller',
                               KNOWN_CONTROLLER, {}, argv)
    assert refused == [f"{path}: section 'task_priority_controler' names no node of the suite, "
                       'nearest node name: task_priority_controller (this node, '
                       '/arm3r/task_priority_controller: its parameters there are not read)']
    assert notes == [f"{path}: section 'joint_state_broadcaster' names no node of the suite"]
    refused, notes = _problems('arm_simulator', '/arm_simulator', KNOWN_ARM_SIMULATOR, {},
                               argv)
    assert refused == []
    assert notes == [f"{path}: section 'task_priority_controler' names no node of the suite, "
                     'nearest node name: task_priority_controller',
                     f"{path}: section 'joint_state_broadcaster' names no node of the suite"]


def test_a_section_for_this_node_in_another_namespace_is_noted(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('kinematics:\n  ros__parameters:\n    frame_id: x\n'
                    '/**/kinematics:\n  ros__parameters:\n    frame_id: y\n')
    argv = ['x', '--ros-args', '--params-file', str(path)]
    known = set(node_parameter_names('kinematics'))
    assert _problems('kinematics', '/kinematics', known, {'frame_id': 'y'}, argv) == ([], [])
    refused, notes = _problems('kinematics', '/arm3r/kinematics', known, {'frame_id': 'y'},
                               argv)
    assert refused == []
    assert notes == [f"{path}: section 'kinematics' does not apply to /arm3r/kinematics "
                     "(another namespace): its parameters are not read here; "
                     "'/**/kinematics' names this node in any namespace"]
