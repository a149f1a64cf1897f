"""kinematics_node with ``arm_model: urdf``, as installed, on real arms' URDFs.

Oracle: ``urdf_oracles.UrdfForwardKinematics`` (numpy, its own URDF parsing, central
differences for the Jacobian) and scipy's rotation vectors; never Pinocchio.
"""

import json
import time

from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String, UInt8MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from executables import exit_code_and_log, wait_until
from robotics2_ros.ros.visualization import ROBOT_DESCRIPTION_QOS
from urdf_oracles import PANDA, UR5, UrdfForwardKinematics

pytestmark = pytest.mark.integration

PANDA_XML = PANDA.read_text()
PANDA_JOINTS = [f'panda_joint{i}' for i in range(1, 8)]
PANDA_BASE, PANDA_TIP = 'panda_link0', 'panda_hand_tcp'
PANDA_LINKS = [f'panda_link{i}' for i in range(9)] + ['panda_hand', PANDA_TIP]
#: A generic Panda configuration (inside its limits, no axis aligned).
PANDA_Q = np.array([0.3, -0.4, 0.2, -1.9, 0.25, 1.6, 0.5])
REST = [0.1, -0.2, 0.3, -1.5, 0.0, 1.2, 0.4]
UR5_JOINTS = ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
              'wrist_2_joint', 'wrist_3_joint']


def params_file(tmp_path, values, name='params.yaml'):
    """Write a params file for every node (JSON is YAML, and keeps the URDF text intact)."""
    path = tmp_path / name
    path.write_text(json.dumps({'/**': {'ros__parameters': values}}))
    return path


def panda_values(**extra):
    values = {'arm_model': 'urdf', 'tip_link': PANDA_TIP, 'tasks': ['tool', 'rest'],
              'tool.type': 'pose', 'tool.reference_topic': 'tool_reference',
              'rest.type': 'posture', 'rest.reference_positions': REST,
              'markers_rate_hz': 50.0}
    values.update(extra)
    return values


def joint_state(names, positions):
    return JointState(name=list(names), position=[float(v) for v in positions])


def pose_message(frame_id, position, rotation):
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    msg.pose.orientation.x, msg.pose.orientation.y = float(x), float(y)
    msg.pose.orientation.z, msg.pose.orientation.w = float(z), float(w)
    return msg


def oracle_pose(fk, base, link, joints, q):
    """(position, rotation vector) of ``link`` in ``base`` by the numpy oracle."""
    pose = fk.relative(base, link, dict(zip(joints, q)))
    return pose[:3, 3], Rotation.from_matrix(pose[:3, :3]).as_rotvec()


def oracle_error(fk, base, link, joints, q, ref_position, ref_rotation):
    """Return reference minus actual: position difference, rotvec of R_ref R^T, base axes."""
    pose = fk.relative(base, link, dict(zip(joints, q)))
    return np.concatenate((ref_position - pose[:3, 3],
                           Rotation.from_matrix(ref_rotation @ pose[:3, :3].T).as_rotvec()))


def labels(msg):
    return msg.layout.dim[0].label if msg.layout.dim else ''


def subscribe_outputs(probe):
    probe.subscribe('task_values', Float64MultiArray)
    probe.subscribe('task_errors', Float64MultiArray)
    probe.subscribe('singularity_flags', UInt8MultiArray)
    probe.subscribe('singularity_margins', Float64MultiArray)
    probe.subscribe('ee_position', PointStamped)


def latest_after(probe, js, state, topic, accept, timeout=10.0):
    """Publish ``state`` until a message on ``topic`` satisfies ``accept``; return it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        probe.clear(topic)
        js.publish(state)
        if probe.wait_for(lambda: probe.received(topic), 0.5):
            msg = probe.received(topic)[-1]
            if accept(msg):
                return msg
    raise AssertionError(f'no accepted {topic}: {probe.received(topic)[-1:]}')


POSE_LABELS = 'tool.x,tool.y,tool.z,tool.rx,tool.ry,tool.rz'
REST_LABELS = ','.join(f'rest.{j}' for j in PANDA_JOINTS)


def check_panda_values(probe, js, fk, q):
    """Check the task values at q against the oracle's pose (and the posture's q)."""
    # By name: the fingers (extra joints) and the chain's joints in another order.
    state = joint_state(['panda_finger_joint1'] + PANDA_JOINTS[::-1] + ['panda_finger_joint2'],
                        [0.02] + list(q[::-1]) + [0.02])
    msg = latest_after(probe, js, state, 'task_values', lambda m: True)
    assert labels(msg) == f'{POSE_LABELS},{REST_LABELS}'
    position, rotvec = oracle_pose(fk, PANDA_BASE, PANDA_TIP, PANDA_JOINTS, q)
    np.testing.assert_allclose(msg.data[:6], np.concatenate((position, rotvec)), atol=1e-9)
    np.testing.assert_allclose(msg.data[6:], q, atol=1e-12)
    return state


def test_panda_pose_values_errors_in_base_and_link_axes_and_margins_match_the_oracle(
        probe, suite, tmp_path):
    fk = UrdfForwardKinematics(PANDA_XML)
    suite.start('kinematics_node', params_file=params_file(
        tmp_path, panda_values(robot_description=PANDA_XML)))
    subscribe_outputs(probe)
    js = probe.publisher('joint_states', JointState)
    ref = probe.publisher('tool_reference', PoseStamped)
    for pub in (js, ref):
        probe.wait_for_subscribers(pub)
    state = check_panda_values(probe, js, fk, PANDA_Q)
    tip = probe.received('ee_position')[-1]
    assert tip.header.frame_id == PANDA_BASE
    np.testing.assert_allclose([tip.point.x, tip.point.y, tip.point.z],
                               oracle_pose(fk, PANDA_BASE, PANDA_TIP, PANDA_JOINTS, PANDA_Q)[0],
                               atol=1e-9)
    # Markers: the chain through every link origin, the tool frame's axes at the tip.
    probe.subscribe('markers', MarkerArray)
    markers = latest_after(probe, js, state, 'markers', lambda m: True).markers
    assert [m.header.frame_id for m in markers] == [PANDA_BASE] * 2
    assert [m.type for m in markers] == [Marker.LINE_STRIP, Marker.LINE_LIST]
    poses = [fk.relative(PANDA_BASE, link, dict(zip(PANDA_JOINTS, PANDA_Q)))
             for link in PANDA_LINKS]
    np.testing.assert_allclose([[p.x, p.y, p.z] for p in markers[0].points],
                               [pose[:3, 3] for pose in poses], atol=1e-9)
    tcp = poses[-1]
    axes = np.array([[p.x, p.y, p.z] for p in markers[1].points])
    np.testing.assert_allclose(axes, [tcp[:3, 3] + d for k in range(3)
                                      for d in (np.zeros(3), 0.1 * tcp[:3, k])], atol=1e-9)
    # Before any reference only the posture has errors (the pose is left out, never NaN).
    errors = probe.received('task_errors')[-1]
    assert labels(errors) == REST_LABELS
    np.testing.assert_allclose(errors.data, np.array(REST) - PANDA_Q, atol=1e-12)

    # A reference in base axes.
    ref_position = np.array([0.45, -0.1, 0.5])
    ref_rotation = Rotation.from_rotvec([0.4, -2.2, 0.3]).as_matrix()
    ref.publish(pose_message('', ref_position, ref_rotation))
    expected = oracle_error(fk, PANDA_BASE, PANDA_TIP, PANDA_JOINTS, PANDA_Q, ref_position,
                            ref_rotation)
    assert np.linalg.norm(expected[3:]) > 0.3  # a rotation error the test can see
    errors = latest_after(probe, js, state, 'task_errors',
                          lambda m: labels(m) == f'{POSE_LABELS},{REST_LABELS}')
    np.testing.assert_allclose(errors.data[:6], expected, atol=1e-9)

    # The same kind of reference in panda_link3's frame, placed at the current state.
    link = 'panda_link3'
    local_position = np.array([0.2, 0.05, -0.1])
    local_rotation = Rotation.from_rotvec([-0.3, 0.5, 0.8]).as_matrix()
    link_pose = fk.relative(PANDA_BASE, link, dict(zip(PANDA_JOINTS, PANDA_Q)))
    in_base = link_pose @ np.block([[local_rotation, local_position[:, None]],
                                    [np.zeros((1, 3)), np.ones((1, 1))]])
    expected_link = oracle_error(fk, PANDA_BASE, PANDA_TIP, PANDA_JOINTS, PANDA_Q,
                                 in_base[:3, 3], in_base[:3, :3])
    # Had the node read the pose in base axes, the error would be this far off.
    naive = oracle_error(fk, PANDA_BASE, PANDA_TIP, PANDA_JOINTS, PANDA_Q, local_position,
                         local_rotation)
    assert np.abs(naive - expected_link).max() > 0.1
    ref.publish(pose_message(link, local_position, local_rotation))
    errors = latest_after(probe, js, state, 'task_errors',
                          lambda m: np.allclose(m.data[:6], expected_link, atol=1e-6))
    np.testing.assert_allclose(errors.data[:6], expected_link, atol=1e-9)

    # Flags and margins per level: the pose alone (and projected, the same at level 1) from
    # the oracle's Jacobian; the posture has no authority under a 6-row task on 7 joints.
    flags = probe.received('singularity_flags')[-1]
    assert labels(flags) == ('tool.singular,tool.algorithmic,rest.singular,'
                             'rest.algorithmic')
    assert list(flags.data) == [0, 0, 0, 0]
    jac = fk.jacobian(PANDA_BASE, PANDA_TIP, PANDA_JOINTS, PANDA_Q)
    sigma = np.linalg.svd(jac, compute_uv=False).min()
    margins = probe.received('singularity_margins')[-1]
    assert labels(margins) == ('tool.sigma,tool.sigma_projected,rest.sigma,'
                               'rest.sigma_projected')
    np.testing.assert_allclose(margins.data[:2], [sigma, sigma], atol=1e-6)
    assert margins.data[2] == pytest.approx(1.0)  # the posture's identity


def test_ur5_wrist_singularity_flags_the_pose_level_and_a_generic_pose_does_not(
        probe, suite, tmp_path):
    xml = UR5.read_text()
    fk = UrdfForwardKinematics(xml)
    base, tip = 'world', 'wrist_3_link'
    singular_q = np.array([0.3, -1.0, 1.2, -0.5, 0.0, 0.7])   # wrist_2 = 0: wrists 1, 3 aligned
    generic_q = np.array([0.3, -1.0, 1.2, -0.5, 0.8, 0.7])
    s_singular = np.linalg.svd(fk.jacobian(base, tip, UR5_JOINTS, singular_q),
                               compute_uv=False)
    s_generic = np.linalg.svd(fk.jacobian(base, tip, UR5_JOINTS, generic_q), compute_uv=False)
    assert np.linalg.matrix_rank(fk.jacobian(base, tip, UR5_JOINTS, singular_q), 1e-6) == 5
    assert s_singular.min() < 1e-8 and s_generic.min() > 0.1
    suite.start('kinematics_node', params_file=params_file(tmp_path, {
        'arm_model': 'urdf', 'robot_description': xml, 'tasks': ['tool'],
        'tool.type': 'pose', 'singular_threshold': 1e-3}))
    subscribe_outputs(probe)
    js = probe.publisher('joint_states', JointState)
    probe.wait_for_subscribers(js)
    for q, singular, sigma in ((generic_q, 0, s_generic.min()),
                               (singular_q, 1, s_singular.min()),
                               (generic_q, 0, s_generic.min())):
        state = joint_state(UR5_JOINTS, q)
        flags = latest_after(probe, js, state, 'singularity_flags',
                             lambda m, s=singular: list(m.data) == [s, 0])
        assert labels(flags) == 'tool.singular,tool.algorithmic'
        margins = probe.received('singularity_margins')[-1]
        np.testing.assert_allclose(margins.data[0], sigma, atol=1e-6)


def test_the_description_comes_on_the_topic_and_a_malformed_one_later_keeps_the_model(
        probe, suite, tmp_path):
    fk = UrdfForwardKinematics(PANDA_XML)
    suite.start('kinematics_node', params_file=params_file(tmp_path, panda_values()))
    subscribe_outputs(probe)
    js = probe.publisher('joint_states', JointState)
    probe.wait_for_subscribers(js)
    assert wait_until(lambda: 'waiting for robot_description' in suite.log('kinematics_node'),
                      10), suite.log('kinematics_node')
    # No model, no answer: joint_states for a second bring nothing.
    state = joint_state(PANDA_JOINTS, PANDA_Q)
    for _ in range(10):
        js.publish(state)
        time.sleep(0.1)
    assert probe.received('task_values') == []
    description = probe.node.create_publisher(String, 'robot_description',
                                              ROBOT_DESCRIPTION_QOS)
    description.publish(String(data=PANDA_XML))
    check_panda_values(probe, js, fk, PANDA_Q)
    description.publish(String(data=PANDA_XML[:len(PANDA_XML) // 2]))
    assert wait_until(lambda: 'robot_description refused' in suite.log('kinematics_node'),
                      10), suite.log('kinematics_node')
    assert 'previous model is kept' in suite.log('kinematics_node')
    # The old model answers, at a new state too.
    check_panda_values(probe, js, fk, PANDA_Q + 0.1)


def test_a_position_task_on_a_five_joint_arm_refuses_a_reference_in_an_unknown_frame(
        probe, suite, tmp_path):
    # The Panda cut at panda_link5: five joints, the others extra (test_urdf_controller.py
    # takes the SO-100 for its five-joint arm).
    xml = PANDA_XML
    fk = UrdfForwardKinematics(xml)
    joints = PANDA_JOINTS[:5]
    base, tip = PANDA_BASE, 'panda_link5'
    q = PANDA_Q[:5]
    suite.start('kinematics_node', params_file=params_file(tmp_path, {
        'arm_model': 'urdf', 'robot_description': xml, 'tip_link': tip, 'tasks': ['tip'],
        'tip.type': 'position', 'tip.reference_topic': 'tip_reference'}))
    subscribe_outputs(probe)
    js = probe.publisher('joint_states', JointState)
    ref = probe.publisher('tip_reference', PoseStamped)
    for pub in (js, ref):
        probe.wait_for_subscribers(pub)
    state = joint_state(PANDA_JOINTS, PANDA_Q)
    values = latest_after(probe, js, state, 'task_values', lambda m: True)
    assert labels(values) == 'tip.x,tip.y,tip.z'
    position = oracle_pose(fk, base, tip, joints, q)[0]
    np.testing.assert_allclose(values.data, position, atol=1e-9)
    ref.publish(pose_message('camera_link', [0.1, 0.2, 0.3], np.eye(3)))
    assert wait_until(lambda: (js.publish(state) or True) and "'camera_link'" in suite.log(
        'kinematics_node'), 10), suite.log('kinematics_node')
    log = suite.log('kinematics_node')
    assert 'tip_reference dropped' in log and 'neither base_link' in log, log
    # Refused: still no reference, so no error is published for the task.
    errors = latest_after(probe, js, state, 'task_errors', lambda m: True)
    assert labels(errors) == '' and list(errors.data) == []
    # The same reference in base_link axes is taken.
    ref.publish(pose_message(base, [0.1, 0.2, 0.3], np.eye(3)))
    errors = latest_after(probe, js, state, 'task_errors',
                          lambda m: labels(m) == 'tip.x,tip.y,tip.z')
    np.testing.assert_allclose(errors.data, np.array([0.1, 0.2, 0.3]) - position, atol=1e-9)


@pytest.mark.parametrize('values, named', [
    ({'robot_description': PANDA_XML[:2000], 'tip_link': PANDA_TIP}, 'not well-formed XML'),
    ({'robot_description': PANDA_XML, 'tip_link': 'panda_nowhere'}, "'panda_nowhere'"),
    ({'robot_description': PANDA_XML, 'tip_link': PANDA_TIP, 'tool.link': 'panda_leftfinger'},
     "tool.link = 'panda_leftfinger'"),
    ({'robot_description': PANDA_XML}, 'set tip_link'),
])
def test_a_description_that_cannot_serve_stops_the_node_with_exit_2_naming_it(
        tmp_path, namespace, values, named):
    path = params_file(tmp_path, {'arm_model': 'urdf', 'tasks': ['tool'], 'tool.type': 'pose',
                                  **values})
    code, text = exit_code_and_log('kinematics_node',
                                   ['-r', f'__ns:={namespace}', '--params-file', str(path)],
                                   tmp_path / 'kinematics.log')
    assert code == 2, text
    assert named in text, text
    assert 'Traceback' not in text, text
