"""Integration: parameters that cannot mislead, through the installed executables.

A typo, a joint that is not in joint_names, a misspelled node key, a limit switched on without
its values or a value of the wrong type stops the node at start-up (exit 2, one error naming
the parameter and the nearest known name, no traceback); a wildcard section shared by the
suite starts every node; ``allow_unknown_parameters: true`` turns the refusal into a warning.
"""

import pytest

from executables import exit_code_and_log, wait_until
from urdf_params import PANDA_START, panda_section

pytestmark = pytest.mark.integration

READY = {'kinematics_node': 'kinematics ready', 'task_priority_controller': 'controller ready',
         'arm_simulator': 'arm simulator ready', 'rp_simulator': 'rp simulator ready',
         'rp_hybrid_controller': 'rp hybrid controller ready',
         'constrained_arm_simulator': 'constrained arm simulator ready',
         'hybrid_force_controller': 'hybrid force controller ready',
         'command_watchdog': 'command watchdog ready'}
#: The nodes that need an arm's URDF to get ready (given the Panda's, panda_section).
URDF_NODES = ('constrained_arm_simulator', 'hybrid_force_controller')
NODE_NAMES = {'kinematics_node': 'kinematics'}


def refusal(tmp_path, namespace, executable, ros_args):
    """Start ``executable``, expect exit 2 with one error line and no traceback; return it."""
    log = tmp_path / f'{executable}.log'
    code, text = exit_code_and_log(executable, ['-r', f'__ns:={namespace}', *ros_args], log)
    assert code == 2, text
    assert 'Traceback' not in text, text
    (line,) = [t for t in text.splitlines() if 'invalid configuration' in t]
    return line.split('invalid configuration: ', 1)[1]


def params(**values):
    args = []
    for key, value in values.items():
        args += ['-p', f'{key}:={value}']
    return args


def write(tmp_path, text, name='params.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return path


def started(suite, executable, **kwargs):
    """Start ``executable`` with ``suite``; return its log once it is ready (or has exited)."""
    proc = suite.start(executable, **kwargs)
    assert wait_until(lambda: READY[executable] in suite.log(executable)
                      or proc.poll() is not None, 30)
    assert proc.poll() is None, suite.log(executable)
    return suite.log(executable)


# Unknown names ---------------------------------------------------------------------------

@pytest.mark.parametrize('executable, typo, nearest', [
    ('task_priority_controller', 'metod', 'method'),
    ('task_priority_controller', 'joint_limits.joint2.has_position_limit',
     'joint_limits.joint2.has_position_limits'),
    ('kinematics_node', 'singular_treshold', 'singular_threshold'),
    ('arm_simulator', 'rate_hx', 'rate_hz'),
    ('rp_simulator', 'integrater', 'integrator'),
    ('rp_hybrid_controller', 'velocity_gian', 'velocity_gain'),
    ('constrained_arm_simulator', 'stabilisation', 'stabilization'),
    ('hybrid_force_controller', 'force_integral_gian', 'force_integral_gain'),
])
def test_an_unknown_parameter_on_the_command_line_stops_the_node_naming_the_nearest(
        tmp_path, namespace, executable, typo, nearest):
    value = 'true' if typo.endswith('limit') else 'sns'
    text = refusal(tmp_path, namespace, executable, params(**{typo: value}))
    assert text.startswith(f'unknown parameter {typo}, nearest known name: {nearest} '), text


@pytest.mark.parametrize('executable', ['task_priority_controller', 'kinematics_node',
                                        'arm_simulator', 'rp_simulator'])
def test_an_unknown_parameter_in_the_nodes_own_section_stops_it(tmp_path, namespace,
                                                                executable):
    node = NODE_NAMES.get(executable, executable)
    path = write(tmp_path, f'{namespace}/{node}:\n  ros__parameters:\n'
                           '    diagnostics_rate: 2.0\n')
    text = refusal(tmp_path, namespace, executable, ['--params-file', str(path)])
    assert text.startswith('unknown parameter diagnostics_rate, nearest known name: '), text


def test_joint_limits_of_a_joint_not_in_joint_names_stop_the_controller(tmp_path, namespace):
    path = write(tmp_path, '/**/task_priority_controller:\n  ros__parameters:\n'
                           '    joint_names: [a1, a2, a3]\n'
                           '    joint_limits:\n      a9: {has_position_limits: true}\n')
    text = refusal(tmp_path, namespace, 'task_priority_controller', ['--params-file', str(path)])
    assert text.startswith("unknown parameter joint_limits.a9.has_position_limits (joint a9 is "
                           "not in joint_names ['a1', 'a2', 'a3']), nearest known name: "
                           'joint_limits.a'), text


def test_another_nodes_parameter_given_to_this_node_says_whose_it_is(tmp_path, namespace):
    text = refusal(tmp_path, namespace, 'task_priority_controller',
                   params(**{'ee.reference_topic': 'ref'}))
    assert text.startswith('ee.reference_topic is not a parameter of task_priority_controller: '
                           'kinematics declares it'), text


#: One file for the whole suite, as docs/task-stacks.md shows it: every node takes what it
#: declares and leaves the others' names alone.
SHARED = """
/**:
  ros__parameters:
    use_sim_time: false
    joint_names: [a1, a2, a3, a4, a5]
    link_lengths: [0.5, 0.6, 0.7, 0.4, 0.3]
    initial_positions: [0.1, 0.2, 0.3, 0.4, 0.5]
    tasks: [tip, elbow]
    tip: {type: position, link: 5, desired_topic: tip_velocity, reference_topic: tip_reference}
    elbow: {type: position_y, link: 2, desired_topic: elbow_rate, reference_topic: elbow_ref}
    joint_limits:
      a2: {has_position_limits: true, min_position: -1.0, max_position: 1.0}
    method: sns
    singular_threshold: 0.002
    integrator: rk4
    velocity_gain: 10.0
"""


@pytest.mark.parametrize('executable', sorted(READY))
def test_a_wildcard_section_for_the_whole_suite_starts_every_node(suite, tmp_path, executable):
    shared = SHARED
    if executable in URDF_NODES:
        # Its arm in its own section; there the simulator's initial_positions too: the planar
        # stack's five are not the Panda's seven (rightly refused).
        start = {'initial_positions': PANDA_START} if 'simulator' in executable else {}
        shared += panda_section(f'**/{executable}', **start)
    text = started(suite, executable, params_file=write(tmp_path, shared))
    assert 'unknown' not in text and 'WARN' not in text, text


@pytest.mark.parametrize('executable', ['task_priority_controller', 'kinematics_node',
                                        'arm_simulator', 'rp_simulator'])
def test_a_wildcard_name_no_node_of_the_suite_declares_stops_the_node(tmp_path, namespace,
                                                                      executable):
    path = write(tmp_path, SHARED + '    metod: sns\n')
    text = refusal(tmp_path, namespace, executable, ['--params-file', str(path)])
    assert text.startswith('unknown parameter metod, nearest known name: method '), text


@pytest.mark.parametrize('executable, typo', [
    ('task_priority_controller', 'metod'), ('kinematics_node', 'singular_treshold'),
    ('arm_simulator', 'rate_hx'), ('rp_simulator', 'integrater')])
def test_allow_unknown_parameters_turns_the_refusal_into_a_warning(suite, executable, typo):
    text = started(suite, executable,
                   params={typo: 'x', 'allow_unknown_parameters': 'true'})
    (line,) = [t for t in text.splitlines() if 'unknown parameter' in t]
    assert '[WARN]' in line and typo in line, text


# Misspelled node keys ----------------------------------------------------------------------

MISSPELLED = """
task_priority_controler:
  ros__parameters:
    method: sns
"""


def test_a_misspelled_node_key_stops_the_node_it_names_and_warns_the_others(
        suite, tmp_path, namespace):
    path = write(tmp_path, MISSPELLED)
    text = refusal(tmp_path, namespace, 'task_priority_controller', ['--params-file', str(path)])
    assert text.startswith(f"{path}: section 'task_priority_controler' names no node of the "
                           'suite, nearest node name: task_priority_controller (this node'), text
    log = started(suite, 'kinematics_node', params_file=path)
    (line,) = [t for t in log.splitlines() if 'task_priority_controler' in t]
    assert '[WARN]' in line and 'names no node of the suite' in line, log


# Limits switched on without their values -------------------------------------------------

@pytest.mark.parametrize('given, missing', [
    ({'has_position_limits': 'true', 'max_position': 1.0}, 'min_position'),
    ({'has_position_limits': 'true', 'min_position': -1.0}, 'max_position'),
    ({'has_velocity_limits': 'true'}, 'max_velocity'),
    ({'has_acceleration_limits': 'true'}, 'max_acceleration'),
])
def test_a_limit_switched_on_without_its_value_stops_the_controller(tmp_path, namespace, given,
                                                                     missing):
    text = refusal(tmp_path, namespace, 'task_priority_controller',
                   params(**{f'joint_limits.joint2.{k}': v for k, v in given.items()}))
    assert text.startswith(f'joint_limits.joint2.{missing} must be given: '), text
    assert text.count(f'joint_limits.joint2.{missing}') == 1, text


# Wrong types -----------------------------------------------------------------------------

@pytest.mark.parametrize('executable, name, value, expected', [
    ('task_priority_controller', 'tasks', 'tip', 'string array'),
    ('kinematics_node', 'tasks', 'tip', 'string array'),
    ('task_priority_controller', 'joint_names', 'joint1', 'string array'),
    ('kinematics_node', 'link_lengths', '1.0', 'double array'),
    ('kinematics_node', 'frame_id', 'true', 'string'),
    ('task_priority_controller', 'method', '[sns, robust]', 'string'),
    ('task_priority_controller', 'joint_limits.joint2.has_position_limits', '1.0', 'bool'),
    ('arm_simulator', 'initial_positions', '0.5', 'double array'),
    ('rp_simulator', 'gravity', 'down', 'double array'),
    ('constrained_arm_simulator', 'constraint.normal', 'up', 'double array'),
    ('hybrid_force_controller', 'hold_start_posture', '1.0', 'bool'),
])
def test_a_wrong_type_stops_the_node_naming_the_parameter_and_the_type(
        tmp_path, namespace, executable, name, value, expected):
    text = refusal(tmp_path, namespace, executable, params(**{name: value}))
    assert text.startswith(f'{name} = ') and text.endswith(f' is not a {expected}'), text
    assert text.count(name) == 1, text


@pytest.mark.parametrize('executable', ['task_priority_controller', 'kinematics_node'])
def test_a_string_for_the_task_list_in_a_params_file_stops_the_node(tmp_path, namespace,
                                                                    executable):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    tasks: tip\n')
    text = refusal(tmp_path, namespace, executable, ['--params-file', str(path)])
    assert text == "tasks = 'tip' is not a string array", text


def test_a_joint_named_twice_is_refused_as_joint_names_not_as_a_limit(tmp_path, namespace):
    # Each joint name scopes joint_limits.<joint>.*: declared twice, rclpy's refusal named a
    # limit parameter nobody gave.
    text = refusal(tmp_path, namespace, 'task_priority_controller',
                   params(joint_names='[a, a, b]'))
    assert text == "joint_names = ['a', 'a', 'b']: names a joint twice", text


# Each error names its own parameter, once -------------------------------------------------

@pytest.mark.parametrize('executable', ['task_priority_controller', 'kinematics_node'])
def test_a_cross_parameter_error_names_only_its_own_parameter(tmp_path, namespace, executable):
    # The last parameter declared (diagnostics_rate_hz, markers_rate_hz, ...) must not be
    # named: the error is ee.link's.
    text = refusal(tmp_path, namespace, executable, params(**{'ee.link': 4}))
    assert text == 'ee.link = 4 must be between 1 and 3 (the arm has 3 links)', text


# Run-time changes are logged as what changed ----------------------------------------------

def test_a_run_time_change_logs_the_parameter_that_changed(probe, suite):
    started(suite, 'task_priority_controller', params={'method': 'sns'})
    node = f'{probe.namespace}/task_priority_controller'
    (result,) = probe.set_parameters(node, {'joint_velocity_limit': 3.0})
    assert result.successful, result.reason
    assert wait_until(lambda: 'updated' in suite.log('task_priority_controller'), 10)
    (line,) = [t for t in suite.log('task_priority_controller').splitlines() if 'updated' in t]
    assert line.endswith('control law updated: joint_velocity_limit = 3.0'), line
