"""The installed nodes on a user's own arm: a task stack from one YAML, extra joints, limits.

Oracles: the tasks' Jacobians written out by hand (absolute-angle columns, then the relative
map), the recursive task-priority formula from ``numpy.linalg.pinv`` and the augmented
Jacobians, and the joint limits themselves.
"""

import itertools
import time

from geometry_msgs.msg import PointStamped, TwistStamped
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from executables import exit_code_and_log, wait_until
from stack_oracles import direct_recursive

pytestmark = pytest.mark.integration

JOINTS = ['a1', 'a2', 'a3', 'a4', 'a5']
LENGTHS = [0.5, 0.6, 0.7, 0.4, 0.3]
#: One file for both nodes: the controller reads the desired topics, kinematics the references.
STACK_YAML = f"""
/**:
  ros__parameters:
    joint_names: {JOINTS}
    link_lengths: {LENGTHS}
    joint_convention: relative
    tasks: [tip, tool, elbow]
    tip:
      type: position
      link: 5
      desired_topic: tip_velocity
      reference_topic: tip_reference
    tool:
      type: orientation
      link: 5
      desired_topic: tool_rate
      reference_topic: tool_reference
    elbow:
      type: position_y
      link: 2
      desired_topic: elbow_rate
      reference_topic: elbow_reference
"""


def absolute_jacobians(q):
    """J of tip (x, y of link 5), tool (angle of link 5), elbow (y of link 2), absolute angles."""
    lengths = np.array(LENGTHS)
    tip = np.vstack((-lengths * np.sin(q), lengths * np.cos(q)))
    tool = np.zeros((1, 5))
    tool[0, 4] = 1.0  # the angle of link 5 is q5
    elbow = np.zeros((1, 5))
    elbow[0, :2] = lengths[:2] * np.cos(q[:2])
    return [tip, tool, elbow]


def hand_jacobians(theta):
    """Return them in relative angles theta: q = T theta, so J_theta = J_q T."""
    to_relative = np.tril(np.ones((5, 5)))
    return [j @ to_relative for j in absolute_jacobians(np.cumsum(theta))]



def joint_state(names, positions):
    return JointState(name=list(names), position=[float(v) for v in positions])


@pytest.fixture
def stack_file(tmp_path):
    path = tmp_path / 'stack.yaml'
    path.write_text(STACK_YAML)
    return path


def answer(probe, pub, msg, timeout=5.0):
    """Publish ``msg`` until a command answers it; return the command."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        probe.clear('joint_velocity_commands')
        pub.publish(msg)
        if probe.wait_for(lambda: probe.received('joint_velocity_commands'), 0.5):
            return np.array(probe.received('joint_velocity_commands')[-1].data)
    raise AssertionError('no command answered the joint_states')


def test_one_yaml_drives_a_three_level_stack_on_a_five_link_arm_with_extra_joints(
        probe, suite, stack_file):
    suite.start('task_priority_controller', params_file=stack_file,
                params={'command_timeout': 5.0, 'watchdog_rate_hz': 0.01})
    probe.subscribe('joint_velocity_commands', Float64MultiArray, depth=100)
    probe.subscribe('command_residuals', Float64MultiArray, depth=100)
    js = probe.publisher('joint_states', JointState)
    tip = probe.publisher('tip_velocity', TwistStamped)
    tool = probe.publisher('tool_rate', Float64)
    elbow = probe.publisher('elbow_rate', Float64)
    for pub in (js, tip, tool, elbow):
        probe.wait_for_subscribers(pub)
    theta = np.array([0.3, 0.5, -0.4, 0.8, 0.2])
    v_tip, w_tool, v_elbow = np.array([0.05, -0.08]), 0.1, 0.03
    twist = TwistStamped()
    twist.twist.linear.x, twist.twist.linear.y = v_tip
    tip.publish(twist)
    tool.publish(Float64(data=w_tool))
    elbow.publish(Float64(data=v_elbow))
    # A real robot's joint_states: other joints too (a gripper, a second arm), any order.
    order = [4, 'gripper', 1, 0, 'arm2_joint1', 3, 2]
    names = [JOINTS[i] if isinstance(i, int) else i for i in order]
    positions = [theta[i] if isinstance(i, int) else 0.7 for i in order]
    expected = direct_recursive(hand_jacobians(theta),
                                [v_tip, np.array([w_tool]), np.array([v_elbow])])
    # Inputs arrive in no set order: ask until all three are in (the answer stops changing).
    deadline = time.monotonic() + 10.0
    command = None
    while time.monotonic() < deadline:
        command = answer(probe, js, joint_state(names, positions))
        if np.allclose(command, expected, atol=1e-9):
            break
        time.sleep(0.1)
    # In joint_names order, for the configured joints only.
    np.testing.assert_allclose(command, expected, atol=1e-9)
    residuals = probe.wait_for_messages('command_residuals')[-1]
    assert residuals.layout.dim[0].label == ('tip.residual,tool.residual,elbow.residual,'
                                             'tip.scale,tool.scale,elbow.scale')
    assert list(residuals.data[3:]) == [1.0, 1.0, 1.0]


def test_kinematics_node_reports_the_stack_with_task_labels_and_level_flags(
        probe, suite, stack_file):
    suite.start('kinematics_node', params_file=stack_file)
    probe.subscribe('task_values', Float64MultiArray)
    probe.subscribe('task_errors', Float64MultiArray)
    probe.subscribe('singularity_flags', UInt8MultiArray)
    probe.subscribe('singularity_margins', Float64MultiArray)
    js = probe.publisher('joint_states', JointState)
    tip_ref = probe.publisher('tip_reference', PointStamped)
    tool_ref = probe.publisher('tool_reference', Float64)
    for pub in (js, tip_ref, tool_ref):
        probe.wait_for_subscribers(pub)
    theta = np.array([0.3, 0.5, -0.4, 0.8, 0.2])
    q = np.cumsum(theta)
    tip = np.array([np.dot(LENGTHS, np.cos(q)), np.dot(LENGTHS, np.sin(q))])
    values = np.concatenate((tip, [q[4]], [np.dot(LENGTHS[:2], np.sin(q[:2]))]))
    ref = PointStamped()
    ref.point.x, ref.point.y = 1.0, 1.5
    tip_ref.publish(ref)
    tool_ref.publish(Float64(data=0.5))

    def errors_with_both_references():
        js.publish(joint_state(JOINTS + ['gripper'], list(theta) + [0.0]))
        msgs = probe.received('task_errors')
        return msgs and msgs[-1].layout.dim and \
            msgs[-1].layout.dim[0].label == 'tip.x,tip.y,tool.angle'
    assert probe.wait_for(errors_with_both_references, 10), probe.received('task_errors')
    errors = probe.received('task_errors')[-1]
    # The elbow has no reference: left out, never sent as NaN.
    np.testing.assert_allclose(errors.data, [1.0 - tip[0], 1.5 - tip[1], 0.5 - q[4]],
                               atol=1e-12)
    got = probe.received('task_values')[-1]
    assert got.layout.dim[0].label == 'tip.x,tip.y,tool.angle,elbow.y'
    np.testing.assert_allclose(got.data, values, atol=1e-12)
    flags = probe.received('singularity_flags')[-1]
    assert flags.layout.dim[0].label == ('tip.singular,tip.algorithmic,tool.singular,'
                                         'tool.algorithmic,elbow.singular,elbow.algorithmic')
    assert list(flags.data) == [0, 0, 0, 0, 0, 0]
    margins = probe.received('singularity_margins')[-1]
    # Margins in absolute link angles, as the exercise's margins are, whatever the convention.
    jacs = absolute_jacobians(q)
    projector, oracle = np.eye(5), []
    for k, jac in enumerate(jacs):
        oracle += [np.linalg.svd(jac, compute_uv=False).min(),
                   np.linalg.svd(jac @ projector, compute_uv=False).min()]
        augmented = np.vstack(jacs[:k + 1])
        projector = np.eye(5) - np.linalg.pinv(augmented) @ augmented
    np.testing.assert_allclose(margins.data, oracle, atol=1e-9)


def exercise_command(theta, v, ydot):
    """Eq. (4) of the unit-link 3R arm in relative angles: tip position, then link-2 height."""
    q = np.cumsum(theta)
    tip = np.vstack((-np.sin(q), np.cos(q)))
    height = np.array([[np.cos(q[0]), np.cos(q[1]), 0.0]])
    to_relative = np.tril(np.ones((3, 3)))
    return direct_recursive([tip @ to_relative, height @ to_relative], [v, np.array([ydot])])


def test_strict_joint_names_refuses_joint_states_with_other_joints(probe, suite):
    suite.start('task_priority_controller', params={'strict_joint_names': True,
                                                    'watchdog_rate_hz': 0.01,
                                                    'command_timeout': 5.0})
    probe.subscribe('joint_velocity_commands', Float64MultiArray)
    js = probe.publisher('joint_states', JointState)
    vel = probe.publisher('ee_velocity_desired', TwistStamped)
    rate = probe.publisher('second_link_height_rate_desired', Float64)
    for pub in (js, vel, rate):
        probe.wait_for_subscribers(pub)
    v, ydot = np.array([0.1, -0.05]), 0.04

    def desire():
        twist = TwistStamped()
        twist.header.stamp = probe.node.get_clock().now().to_msg()
        twist.twist.linear.x, twist.twist.linear.y = v
        vel.publish(twist)
        rate.publish(Float64(data=ydot))

    def accepted(theta):    # the configured joints only, in another order
        return joint_state(['joint3', 'joint1', 'joint2'], np.asarray(theta)[[2, 0, 1]])
    # With desired velocities every answer is eq. (4) at the configuration it answers: three
    # configurations, three different answers, so no answer can pass for another's.
    before, refused, after = (np.array([0.2, 0.9, -0.6]), np.array([-0.4, 0.5, 1.1]),
                              np.array([0.6, -0.3, 0.8]))
    answers = [exercise_command(theta, v, ydot) for theta in (before, refused, after)]
    assert min(np.abs(a - b).max() for a, b in itertools.combinations(answers, 2)) > 1e-3
    deadline = time.monotonic() + 10.0
    while True:     # until the desired inputs are in (they arrive in no set order)
        desire()
        command = answer(probe, js, accepted(before))
        if np.allclose(command, answers[0], atol=1e-9) or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    np.testing.assert_allclose(command, answers[0], atol=1e-9)
    probe.clear()
    desire()
    js.publish(joint_state(['joint1', 'joint2', 'joint3', 'gripper'], list(refused) + [0.0]))
    assert wait_until(lambda: 'unknown joint(s) gripper' in suite.log(
        'task_priority_controller'), 5), suite.log('task_priority_controller')
    # The node answers joint_states one at a time in its callback, and the commands reach
    # us in the order sent (one reliable writer): any command sent on the refused message
    # (an answer to it, a repeat of the last one, a zero), however late it arrives, arrives
    # before the answer to the next accepted message.  So the answer to ``after`` must be
    # the only command since ``before`` was answered.
    desire()
    js.publish(accepted(after))

    def commands():
        return [np.array(m.data) for m in probe.received('joint_velocity_commands')]
    assert probe.wait_for(lambda: any(np.allclose(c, answers[2], atol=1e-9)
                                      for c in commands()), 5), commands()
    got = commands()
    assert len(got) == 1, f'{len(got)} commands for one accepted message: {got}'
    np.testing.assert_allclose(got[0], answers[2], atol=1e-9)
    # Only a command deferred to a timer could come later still; the watchdog's is 100 s
    # away (0.01 Hz).  A bounded wait of ten default command lifetimes (0.1 s) sees one.
    time.sleep(1.0)
    got = commands()
    assert len(got) == 1, f'a command came after the answer: {got}'


@pytest.mark.parametrize('executable, params, named', [
    ('task_priority_controller', {'tasks': '[ee, height, wrist]'}, 'wrist.type'),
    ('kinematics_node', {'tasks': '[ee, height, wrist]'}, 'wrist.type'),
    ('task_priority_controller', {'height.type': 'y'}, 'height.type'),
    ('task_priority_controller', {'height.type': 'angle'}, 'height.type'),
    ('kinematics_node', {'height.link': 4}, 'height.link'),
    ('task_priority_controller', {'tasks': '[ee, ee]'}, 'tasks'),
    ('task_priority_controller', {'height.desired_topic': 'ee_velocity_desired'},
     'height.desired_topic'),
    ('kinematics_node', {'ee.reference_topic': 'task_errors'}, 'ee.reference_topic'),
    ('task_priority_controller', {'joint_limits.joint2.has_position_limits': True,
                                  'joint_limits.joint2.min_position': 1.0,
                                  'joint_limits.joint2.max_position': -1.0},
     'joint_limits.joint2'),
    ('task_priority_controller', {'method': 'task_priority_alpha', 'tasks': '[ee]'},
     'task_priority_alpha'),
])
def test_a_stack_that_cannot_work_stops_the_node_with_exit_2_naming_the_parameter(
        tmp_path, namespace, executable, params, named):
    log = tmp_path / f'{executable}.log'
    ros_args = ['-r', f'__ns:={namespace}']
    for key, value in params.items():
        ros_args += ['-p', f'{key}:={value}']
    code, text = exit_code_and_log(executable, ros_args, log)
    assert code == 2, text
    assert named in text, text
    assert 'Traceback' not in text, text


LIMIT = 0.9  # rad, the upper position limit of joint2 (relative angle, joint_states)


@pytest.mark.parametrize('method, saturation', [('sns', 'uniform')])
def test_sns_in_closed_loop_holds_a_position_limit_and_keeps_the_end_effector_moving(
        probe, suite, method, saturation):
    # From the simulator's default start [0.2, 0.7, -1.5] (relative) this velocity drives
    # joint2 into its limit within a second; SNS gives up the height task, not the path.
    v = np.array([-0.15, 0.05])
    suite.start('arm_simulator', params={'rate_hz': 100.0})
    suite.start('task_priority_controller', params={
        'method': method, 'saturation': saturation,
        'joint_limits.joint2.has_position_limits': True,
        'joint_limits.joint2.min_position': -2.5,
        'joint_limits.joint2.max_position': LIMIT})
    probe.subscribe('joint_states', JointState, depth=2000)
    vel = probe.publisher('ee_velocity_desired', TwistStamped)
    rate = probe.publisher('second_link_height_rate_desired', Float64)
    probe.wait_for_subscribers(vel)
    probe.wait_for_subscribers(rate)
    probe.wait_for_messages('joint_states', 5)
    probe.clear()
    t_end = time.monotonic() + 4.0
    while time.monotonic() < t_end:
        twist = TwistStamped()
        twist.header.stamp = probe.node.get_clock().now().to_msg()
        twist.twist.linear.x, twist.twist.linear.y = v
        vel.publish(twist)
        rate.publish(Float64(data=0.0))
        time.sleep(0.02)
    states = probe.received('joint_states')
    theta = np.array([s.position for s in states])
    assert np.isfinite(theta).all()
    assert theta[:, 1].max() <= LIMIT + 1e-3, theta[:, 1].max()
    # The limit was reached (the test is not vacuous) ...
    at_limit = theta[:, 1] > LIMIT - 1e-3
    assert at_limit.sum() > 100, f'only {at_limit.sum()} samples at the limit'
    # ... and after it the end effector still moves along v.
    q = np.cumsum(theta, axis=1)
    tip = np.stack((np.cos(q).sum(axis=1), np.sin(q).sum(axis=1)), axis=1)
    first = int(np.argmax(at_limit))
    moved = tip[-1] - tip[first]
    along = float(moved @ v / np.linalg.norm(v))
    across = abs(float(moved @ np.array([-v[1], v[0]]) / np.linalg.norm(v)))
    assert along > 0.2, f'the end effector moved {along:.3f} m along v after the limit'
    assert across < 0.01 * max(along, 1e-9) + 2e-3, f'{across:.4f} m off the path'
