"""task_priority_controller on real arms' URDFs, started as the installed executable.

Oracles: ``urdf_oracles``' numpy forward kinematics of the same URDF text (its own XML reading,
transforms composed by hand, Jacobians by central differences: no Pinocchio) and the textbook
recursion with ``numpy.linalg.pinv``.  Arms: the Panda (7 joints, a hand with two fingers, one
of them a mimic joint), the Kinova Jaco2 (6 joints, 3 of them continuous) and the SO-100 (5
joints to its wrist: a position-only task).
"""

import time

from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from executables import exit_code_and_log
from urdf_oracles import (
    KINOVA, PANDA, SO100, textbook_task_priority, UR5, UrdfForwardKinematics)

pytestmark = pytest.mark.integration

PANDA_JOINTS = [f'panda_joint{i}' for i in range(1, 8)]
KINOVA_JOINTS = [f'j2s6s200_joint_{i}' for i in range(1, 7)]
SO100_JOINTS = ['shoulder_pan', 'shoulder_lift', 'elbow_flex', 'wrist_flex', 'wrist_roll']
#: Central differences of the oracle are good to ~1e-10 m/rad; the solve amplifies that by the
#: Jacobian's conditioning at these poses (< 100).
ATOL = 1e-7
DESCRIPTION_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _yaml(text: str, indent: int = 6) -> str:
    pad = ' ' * indent
    return '|\n' + '\n'.join(pad + line for line in text.splitlines())


def params_file(tmp_path, body: str, description: str = None):
    """Write a /** params file with ``body`` (YAML lines) and, if given, robot_description."""
    lines = ['/**:', '  ros__parameters:', '    arm_model: urdf', '    command_timeout: 5.0',
             '    watchdog_rate_hz: 0.01']
    if description is not None:
        lines.append('    robot_description: ' + _yaml(description))
    lines += ['    ' + line for line in body.strip().splitlines()]
    path = tmp_path / 'arm.yaml'
    path.write_text('\n'.join(lines) + '\n')
    return path


def joint_state(names, positions, stamp=None):
    msg = JointState(name=list(names), position=[float(v) for v in positions])
    if stamp is not None:
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp), int(stamp % 1 * 1e9)
    return msg


def twist(linear, angular=(0.0, 0.0, 0.0), frame_id=''):
    msg = TwistStamped()
    msg.header.frame_id = frame_id
    (msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z) = linear
    (msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z) = angular
    return msg


def settle_on(probe, js_pub, js_msg, expected, timeout=15.0, inputs=()):
    """Publish joint_states until the command equals ``expected``; return the last command.

    ``inputs``: (publisher, message) pairs published again before each joint_states, as a
    stream would: one message sent as a description arrives can come before the node's new
    model serves it, or go stale on a loaded machine while the model loads.
    """
    deadline = time.monotonic() + timeout
    command = None
    while time.monotonic() < deadline:
        probe.clear('joint_velocity_commands')
        for pub, message in inputs:
            pub.publish(message)
        js_pub.publish(js_msg)
        if probe.wait_for(lambda: probe.received('joint_velocity_commands'), 0.5):
            command = np.array(probe.received('joint_velocity_commands')[-1].data)
            if command.shape == expected.shape and np.allclose(command, expected, atol=ATOL):
                return command
        time.sleep(0.05)
    return command


def pose_jacobian(fk, base, link, joints, q):
    return fk.jacobian(base, link, joints, q)


PANDA_STACK = """
tip_link: panda_hand_tcp
tasks: [tool, rest]
tool:
  type: pose
  link: panda_hand_tcp
  desired_topic: tool_twist
rest:
  type: posture
  reference_positions: {reference}
  gain: 2.0
"""


def test_panda_pose_with_a_posture_below_follows_the_oracle_in_base_and_tool_axes(
        probe, suite, tmp_path):
    xml = PANDA.read_text()
    q = np.array([0.1, -0.4, 0.2, -2.0, 0.3, 1.6, 0.5])
    reference = q + np.array([0.05, -0.03, 0.04, 0.02, -0.05, 0.03, 0.01])
    path = params_file(tmp_path, PANDA_STACK.format(reference=reference.tolist()), xml)
    suite.start('task_priority_controller', params_file=path)
    probe.subscribe('joint_velocity_commands', Float64MultiArray, depth=100)
    js = probe.publisher('joint_states', JointState)
    tool = probe.publisher('tool_twist', TwistStamped)
    for pub in (js, tool):
        probe.wait_for_subscribers(pub, timeout=20.0)
    fk = UrdfForwardKinematics(xml)
    jac = fk.jacobian('panda_link0', 'panda_hand_tcp', PANDA_JOINTS, q)
    v = np.array([0.02, -0.01, 0.015, 0.05, -0.03, 0.04])
    posture = 2.0 * (reference - q)
    # The hand's fingers are extra joints: in joint_states, not controlled.
    names = PANDA_JOINTS + ['panda_finger_joint1', 'panda_finger_joint2']
    msg = joint_state(names, list(q) + [0.02, 0.02])

    tool.publish(twist(v[:3], v[3:]))
    expected = textbook_task_priority([jac, np.eye(7)], [v, posture])
    command = settle_on(probe, js, msg, expected)
    np.testing.assert_allclose(command, expected, atol=ATOL)
    # The posture moved something: the null space is used, not left idle.
    pose_only = textbook_task_priority([jac], [v])
    assert np.abs(expected - pose_only).max() > 1e-3

    # The same twist in the hand's own axes: rotated into the base at the current state.
    rotation = fk.relative('panda_link0', 'panda_hand_tcp', dict(zip(PANDA_JOINTS, q)))[:3, :3]
    tool.publish(twist(v[:3], v[3:], frame_id='panda_hand_tcp'))
    in_base = np.concatenate((rotation @ v[:3], rotation @ v[3:]))
    expected_tool = textbook_task_priority([jac, np.eye(7)], [in_base, posture])
    assert np.abs(expected_tool - expected).max() > 1e-3  # the frame matters here
    command = settle_on(probe, js, msg, expected_tool)
    np.testing.assert_allclose(command, expected_tool, atol=ATOL)

    # A frame that is not a link of the chain: refused, named, and the last twist is kept.
    tool.publish(twist((1.0, 0.0, 0.0), frame_id='camera_optical'))
    assert probe.wait_for(lambda: 'camera_optical' in suite.log('task_priority_controller'),
                          10.0), suite.log('task_priority_controller')
    np.testing.assert_allclose(settle_on(probe, js, msg, expected_tool), expected_tool,
                               atol=ATOL)
    # Non-finite and huge twists: the first dropped, the second saturated into the limits:
    # scaled uniformly, so the fastest joint is at its URDF velocity limit exactly.
    tool.publish(twist((float('nan'), 0.0, 0.0)))
    tool.publish(twist((1e150, 0.0, 0.0)))
    velocity_limits = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])  # the URDF's
    saturated = textbook_task_priority([jac, np.eye(7)], [np.array([1e150, 0, 0, 0, 0, 0]),
                                                          posture])
    saturated = saturated * np.min(velocity_limits / np.abs(saturated))
    got = settle_on(probe, js, msg, saturated)
    np.testing.assert_allclose(got, saturated, rtol=1e-6, atol=1e-9)
    assert np.abs(got / velocity_limits).max() == pytest.approx(1.0, abs=1e-12)
    # 1e308 overflows inside the solve: the command is held (zero), never non-finite.
    tool.publish(twist((1e308, 1e308, 1e308), (1e308, 1e308, 1e308)))
    probe.clear('joint_velocity_commands')
    js.publish(msg)
    got = probe.wait_for_messages('joint_velocity_commands')[-1].data
    assert np.all(np.isfinite(got)) and np.all(np.abs(got) <= velocity_limits + 1e-12), got

    # A run-time change the URDF stack cannot take is refused, and the node runs on.
    results = probe.set_parameters('task_priority_controller', {'feedback_gains': [1.0, 2.0]})
    assert not results[0].successful and 'feedback_gains has 2 entries' in results[0].reason
    tool.publish(twist(v[:3], v[3:]))
    np.testing.assert_allclose(settle_on(probe, js, msg, expected), expected, atol=ATOL)
    # joint_states missing a controlled joint: no command, a warning naming it.
    probe.clear('joint_velocity_commands')
    js.publish(joint_state(PANDA_JOINTS[:6], q[:6]))
    assert probe.wait_for(lambda: 'panda_joint7' in suite.log('task_priority_controller'), 10.0)
    assert probe.received('joint_velocity_commands') == []


KINOVA_STACK = """
tasks: [hand]
hand:
  type: pose
  desired_topic: hand_twist
"""


def test_kinova_with_continuous_joints_takes_its_description_from_the_topic(
        probe, suite, tmp_path):
    xml = KINOVA.read_text()
    suite.start('task_priority_controller', params_file=params_file(tmp_path, KINOVA_STACK))
    probe.subscribe('joint_velocity_commands', Float64MultiArray, depth=100)
    js = probe.publisher('joint_states', JointState)
    hand = probe.publisher('hand_twist', TwistStamped)
    for pub in (js, hand):
        probe.wait_for_subscribers(pub, timeout=20.0)
    # Unwrapped angles beyond 2 pi on the continuous joints 1, 4 and 6.
    q = np.array([7.0, 2.9, 1.3, -8.1, 2.5, 6.6])
    msg = joint_state(KINOVA_JOINTS, q)
    # No description yet: nothing is answered, and the node says it waits.
    for _ in range(5):
        js.publish(msg)
        time.sleep(0.1)
    assert probe.received('joint_velocity_commands') == []
    assert 'waiting for robot_description' in suite.log('task_priority_controller')

    description = probe.node.create_publisher(String, 'robot_description', DESCRIPTION_QOS)
    description.publish(String(data=xml))
    v = np.array([0.01, 0.02, -0.01, 0.03, 0.0, -0.02])
    hand_twist = twist(v[:3], v[3:])
    fk = UrdfForwardKinematics(xml)
    jac = fk.jacobian('base', 'j2s6s200_link_6', KINOVA_JOINTS, q)
    expected = textbook_task_priority([jac], [v])
    np.testing.assert_allclose(settle_on(probe, js, msg, expected, inputs=[(hand, hand_twist)]),
                               expected, atol=ATOL)

    # A malformed description later: refused, named, and the arm keeps its model.
    description.publish(String(data='<robot name="broken"><link name="a"></robot>'))
    assert probe.wait_for(
        lambda: 'robot_description refused' in suite.log('task_priority_controller'), 10.0)
    assert 'previous model is kept' in suite.log('task_priority_controller')
    np.testing.assert_allclose(settle_on(probe, js, msg, expected, inputs=[(hand, hand_twist)]),
                               expected, atol=ATOL)

    # A valid description of another arm: the controller moves over to it (its joints, its
    # kinematics), task errors and all; the Kinova's joint_states are then not its own.
    ur5 = UR5.read_text()
    description.publish(String(data=ur5))
    assert probe.wait_for(
        lambda: 'new robot_description accepted' in suite.log('task_priority_controller'), 10.0)
    ur5_joints = ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
                  'wrist_2_joint', 'wrist_3_joint']
    q5 = np.array([0.3, -1.2, 1.5, -0.8, 1.1, 0.4])
    jac5 = UrdfForwardKinematics(ur5).jacobian('world', 'wrist_3_link', ur5_joints, q5)
    expected5 = textbook_task_priority([jac5], [v])
    hand.publish(twist(v[:3], v[3:]))
    np.testing.assert_allclose(settle_on(probe, js, joint_state(ur5_joints, q5), expected5),
                               expected5, atol=ATOL)
    log = suite.log('task_priority_controller')
    probe.clear('joint_velocity_commands')
    js.publish(msg)
    assert probe.wait_for(lambda: 'shoulder_pan_joint' in suite.log('task_priority_controller')
                          [len(log):], 10.0)
    assert probe.received('joint_velocity_commands') == []


SO100_STACK = """
tip_link: gripper
tasks: [wrist]
wrist:
  type: position
  desired_topic: wrist_velocity
"""


def test_a_five_joint_arm_follows_a_position_task_and_can_command_positions(
        probe, suite, tmp_path):
    xml = SO100.read_text()
    path = params_file(tmp_path, SO100_STACK + 'command_interface: position\n', xml)
    suite.start('task_priority_controller', params_file=path)
    probe.subscribe('joint_velocity_commands', Float64MultiArray, depth=100)
    js = probe.publisher('joint_states', JointState)
    wrist = probe.publisher('wrist_velocity', TwistStamped)
    for pub in (js, wrist):
        probe.wait_for_subscribers(pub, timeout=20.0)
    q = np.array([0.2, 1.2, -1.0, 0.3, 0.1])  # inside the URDF limits
    v = np.array([0.01, -0.005, 0.008])
    wrist.publish(twist(v))
    fk = UrdfForwardKinematics(xml)
    jac = fk.jacobian('base', 'gripper', SO100_JOINTS, q)[:3]
    qdot = textbook_task_priority([jac], [v])
    # joint_states 20 ms apart by their stamps: the plant's period, the dt of q + qdot dt.
    period = 0.02
    stamp = [1000.0]

    def next_state():
        stamp[0] += period
        return joint_state(SO100_JOINTS + ['gripper'], list(q) + [0.0], stamp[0])
    deadline = time.monotonic() + 15.0
    command = None
    while time.monotonic() < deadline:
        probe.clear('joint_velocity_commands')
        wrist.publish(twist(v))
        js.publish(next_state())
        if probe.wait_for(lambda: probe.received('joint_velocity_commands'), 0.5):
            command = np.array(probe.received('joint_velocity_commands')[-1].data)
            if np.allclose(command, q + qdot * period, atol=ATOL * period):
                break
    np.testing.assert_allclose(command, q + qdot * period, atol=ATOL * period)


def test_ros2_control_joint_limits_override_the_urdf_ones(probe, suite, tmp_path):
    xml = PANDA.read_text()
    body = ('tip_link: panda_hand_tcp\ntasks: [tool]\ntool:\n  type: pose\n'
            '  desired_topic: tool_twist\njoint_limits:\n  panda_joint1:\n'
            '    has_velocity_limits: true\n    max_velocity: 0.05\n')
    suite.start('task_priority_controller', params_file=params_file(tmp_path, body, xml))
    probe.subscribe('joint_velocity_commands', Float64MultiArray, depth=100)
    js = probe.publisher('joint_states', JointState)
    tool = probe.publisher('tool_twist', TwistStamped)
    for pub in (js, tool):
        probe.wait_for_subscribers(pub, timeout=20.0)
    q = np.array([0.1, -0.4, 0.2, -2.0, 0.3, 1.6, 0.5])
    # Turning the hand about the vertical asks joint 1 for far more than 0.05 rad/s.
    v = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5])
    tool.publish(twist(v[:3], v[3:]))
    fk = UrdfForwardKinematics(xml)
    wanted = textbook_task_priority(
        [fk.jacobian('panda_link0', 'panda_hand_tcp', PANDA_JOINTS, q)], [v])
    # The URDF's own velocity limits (2.175 and 2.61 rad/s) and joint 1's new one, 0.05:
    # saturation uniform scales the whole command into the box, its direction kept.
    limits = np.array([0.05, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
    assert abs(wanted[0]) > 0.05
    expected = wanted * np.min(limits / np.abs(wanted))
    command = settle_on(probe, js, joint_state(PANDA_JOINTS, q), expected)
    np.testing.assert_allclose(command, expected, atol=ATOL)
    assert abs(command[0]) <= 0.05 + 1e-12


MIMIC_ARM = """<robot name="mimic_arm">
  <link name="base"/><link name="l1"/><link name="l2"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 0 1"/><mimic joint="j1"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>"""


@pytest.mark.parametrize('case, body, description, named', [
    ('malformed XML', 'tasks: [t]\nt:\n  type: position', '<robot><link name="a">',
     'not well-formed XML'),
    ('unknown tip', 'tip_link: no_such_link\ntasks: [t]\nt:\n  type: position', 'PANDA',
     "tip_link 'no_such_link'"),
    ('task link off the chain', 'tip_link: panda_hand_tcp\ntasks: [t]\nt:\n  type: position\n'
     '  link: panda_leftfinger', 'PANDA', "'panda_leftfinger' is not on the chain"),
    ('branching tree without tip_link', 'tasks: [t]\nt:\n  type: position', 'PANDA',
     "branches at link 'panda_hand'"),
    ('mimic joint on the chain', 'tasks: [t]\nt:\n  type: position', MIMIC_ARM,
     "joint 'j2' on the chain mimics 'j1'"),
    ('limits of a joint off the chain', 'tip_link: panda_hand_tcp\ntasks: [t]\nt:\n'
     '  type: position\njoint_limits:\n  panda_finger_joint1:\n    has_velocity_limits: '
     'true\n    max_velocity: 0.1', 'PANDA', "off the chain: ['panda_finger_joint1']"),
])
def test_a_description_the_controller_cannot_use_stops_it_naming_the_cause(
        tmp_path, namespace, case, body, description, named):
    xml = PANDA.read_text() if description == 'PANDA' else description
    path = params_file(tmp_path, body, xml)
    code, log = exit_code_and_log(
        'task_priority_controller', ['-r', f'__ns:={namespace}', '--params-file', str(path)],
        tmp_path / 'controller.log', timeout=30.0)
    assert code == 2, log
    assert named in log, log
    assert 'Traceback' not in log, log
