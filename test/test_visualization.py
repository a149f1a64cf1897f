"""Integration: robot_description and markers of the running nodes, checked independently.

A subscriber that joins late gets ``robot_description`` (transient local) and Pinocchio
loads it: the model matches the node's (non-default) parameters.  The markers' points are
compared with the forward kinematics written out here, at 1e-9 m, for the stamp they carry.
The RP arm's force arrow starts at the end-effector and ends at ``ee + 0.05 m/N * (lambda, 0)``
(README, ``markers``), with lambda the force of the line on the end-effector along +x0
(docs/hybrid-control.md: pressing is lambda < 0): lambda = -F exactly for an arm at rest
pushed into the line by a Cartesian force (F, 0), and the core's multiplier at the drawn state
for an arm in motion.
"""

import math
import time

import numpy as np
import pinocchio as pin
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from visualization_msgs.msg import Marker, MarkerArray

from robotics2_ros.core.rp_dynamics import RPArm, RPArmParams

pytestmark = pytest.mark.integration
TOLERANCE = 1e-9   # m
#: Arrow length per newton of the line's force [m/N], as the README's markers row says.
FORCE_ARROW_SCALE = 0.05
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
LINKS = (0.5, 1.2, 0.8)
RP = dict(link1_inertia=0.3, link2_inertia=0.05, link2_mass=3.5, link2_com_offset=-0.2,
          line_x=0.8, link1_mass=1.2, link1_com_distance=0.1)


def planar_tips(lengths, theta):
    """Return base, joints and tip of the planar arm at relative angles ``theta`` [m]."""
    points, x, y, angle = [(0.0, 0.0)], 0.0, 0.0, 0.0
    for length, t in zip(lengths, theta):
        angle += t
        x, y = x + length * math.cos(angle), y + length * math.sin(angle)
        points.append((x, y))
    return np.array(points)


def xy(points):
    return np.array([(p.x, p.y) for p in points])


def stamp_key(stamp):
    return (stamp.sec, stamp.nanosec)


def late_description(probe, timeout=10.0):
    """Subscribe now (after the node published) and return the one latched description."""
    got = []
    probe.node.create_subscription(String, 'robot_description', got.append, LATCHED)
    assert probe.wait_for(lambda: got, timeout), 'no robot_description for a late subscriber'
    time.sleep(0.3)
    assert len(got) == 1
    return got[0].data


def assert_latched_qos(probe):
    infos = probe.node.get_publishers_info_by_topic(f'{probe.namespace}/robot_description')
    assert len(infos) == 1
    qos = infos[0].qos_profile
    assert qos.reliability == ReliabilityPolicy.RELIABLE
    assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert infos[0].topic_type == 'std_msgs/msg/String'


def test_arm_simulator_description_for_a_late_subscriber_is_its_arm(probe, suite):
    suite.start('arm_simulator', params={'link_lengths': str(list(LINKS)),
                                         'initial_positions': '[0.0, 0.0, 0.0]'})
    probe.subscribe('joint_states', JointState)
    probe.wait_for_messages('joint_states', 5)
    time.sleep(0.5)
    urdf = late_description(probe)
    assert_latched_qos(probe)
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    frames = [model.getFrameId(n) for n in ('link1_tip', 'link2_tip', 'end_effector')]
    rng = np.random.default_rng(10)
    for _ in range(20):
        theta = rng.uniform(-math.pi, math.pi, 3)
        pin.framesForwardKinematics(model, data, theta)
        tips = np.array([data.oMf[f].translation[:2] for f in frames])
        np.testing.assert_allclose(tips, planar_tips(LINKS, theta)[1:], rtol=0, atol=TOLERANCE)


def test_rp_simulator_description_for_a_late_subscriber_is_its_arm(probe, suite):
    suite.start('rp_simulator', params=RP)
    probe.subscribe('joint_states', JointState)
    probe.wait_for_messages('joint_states', 5)
    time.sleep(0.5)
    urdf = late_description(probe)
    assert_latched_qos(probe)
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    core = RPArm(RPArmParams(**RP))
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = np.array([rng.uniform(-1.3, 1.3), rng.uniform(0.05, 3.0)])
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        np.testing.assert_allclose(mass, core.inertia_matrix(q), rtol=1e-12, atol=1e-12)


def test_kinematics_markers_are_the_forward_kinematics_with_the_input_stamp(probe, suite):
    suite.start('kinematics_node', params={'link_lengths': str(list(LINKS)),
                                           'markers_rate_hz': 1000.0})
    probe.subscribe('markers', MarkerArray)
    pub = probe.publisher('joint_states', JointState)
    probe.wait_for_subscribers(pub)
    rng = np.random.default_rng(12)
    for k in range(25):
        theta = rng.uniform(-math.pi, math.pi, 3)
        msg = JointState(name=['joint1', 'joint2', 'joint3'], position=theta.tolist())
        msg.header.stamp.sec, msg.header.stamp.nanosec = 100 + k, 1000 * k + 7
        msg.header.frame_id = 'ignored'
        probe.clear()
        time.sleep(0.002)   # more than one markers period since the last array
        pub.publish(msg)
        array = probe.wait_for_messages('markers')[0]
        links, joints, reference = array.markers
        assert links.type == Marker.LINE_STRIP and joints.type == Marker.SPHERE_LIST
        for marker in array.markers:
            assert stamp_key(marker.header.stamp) == (100 + k, 1000 * k + 7)
            assert marker.header.frame_id == 'base_link'
        np.testing.assert_allclose(xy(links.points), planar_tips(LINKS, theta), rtol=0,
                                   atol=TOLERANCE)
        np.testing.assert_allclose(xy(joints.points), planar_tips(LINKS, theta), rtol=0,
                                   atol=TOLERANCE)
        assert reference.action == Marker.DELETE   # no reference given


def test_markers_rate_zero_publishes_none(probe, suite):
    suite.start('kinematics_node', params={'markers_rate_hz': 0.0})
    probe.subscribe('markers', MarkerArray)
    probe.subscribe('singularity_margins', Float64MultiArray)
    pub = probe.publisher('joint_states', JointState)
    probe.wait_for_subscribers(pub)
    for k in range(20):
        pub.publish(JointState(name=['joint1', 'joint2', 'joint3'], position=[0.1 * k, 0.3, 0.2]))
        time.sleep(0.01)
    probe.wait_for_messages('singularity_margins', 20)
    time.sleep(0.3)
    assert probe.received('markers') == []
    (result,) = probe.set_parameters(f'{probe.namespace}/kinematics', {'markers_rate_hz': 50.0})
    assert result.successful
    pub.publish(JointState(name=['joint1', 'joint2', 'joint3'], position=[0.0, 0.0, 0.0]))
    array = probe.wait_for_messages('markers')[0]
    np.testing.assert_allclose(xy(array.markers[0].points), planar_tips((1, 1, 1), [0, 0, 0]),
                               rtol=0, atol=TOLERANCE)


def test_rp_markers_are_the_arm_the_line_and_the_force_with_the_state_stamp(probe, suite):
    suite.start('rp_simulator', params=dict(RP, initial_q1=0.3, initial_q1_rate=0.8,
                                            markers_rate_hz=1000.0, frame_id='rp_base'))
    probe.subscribe('joint_states', JointState)
    probe.subscribe('markers', MarkerArray)
    probe.wait_for_messages('markers', 30)
    states = {stamp_key(m.header.stamp): m for m in probe.received('joint_states')}
    arrays = probe.received('markers')
    matched = 0
    k = RP['line_x']
    core = RPArm(RPArmParams(**RP))
    forces = []
    for array in arrays:
        key = stamp_key(array.markers[0].header.stamp)
        assert all(stamp_key(m.header.stamp) == key for m in array.markers)
        assert all(m.header.frame_id == 'rp_base' for m in array.markers)
        state = states.get(key)
        if state is None:       # published before the probe's joint_states matched
            continue
        matched += 1
        q1, q2 = state.position
        ee = (q2 * math.cos(q1), q2 * math.sin(q1))
        arm, joints, line, arrow = array.markers
        np.testing.assert_allclose(xy(arm.points), [(0.0, 0.0), ee], rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(xy(joints.points), [(0.0, 0.0), ee], rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(xy(line.points), [(k, -2 * k), (k, 2 * k)], rtol=0, atol=0)
        assert arrow.type == Marker.ARROW
        start, end = xy(arrow.points)
        np.testing.assert_allclose(start, ee, rtol=0, atol=TOLERANCE)
        # The multiplier of the constrained dynamics at the drawn state under the applied
        # effort (the core's, itself checked against a KKT solve and Pinocchio).
        lam = core.acceleration(q1, q2, *state.velocity, *state.effort)[2]
        np.testing.assert_allclose(end - start, (FORCE_ARROW_SCALE * lam, 0.0), rtol=0,
                                   atol=TOLERANCE)
        forces.append(lam)
        assert abs(ee[0] - k) < 1e-6, 'the drawn end-effector is on the line'
    assert matched >= 20
    # Moving along the line, the arm needs a force from it (about 0.04 N here): the arrows
    # are far longer than the tolerance, so their length and sign are checked.
    assert FORCE_ARROW_SCALE * max(abs(f) for f in forces) > 1e3 * TOLERANCE, forces


def _markers_at_effort(probe, effort_pub, effort, count=10, timeout=10.0):
    """Push with ``effort`` [tau1 N m, f2 N] until ``count`` markers show it applied.

    Returns (joint_states, markers) pairs with one stamp, for the states whose effort (what
    the plant applied) is ``effort``.
    """
    pairs = []
    deadline = time.monotonic() + timeout
    while len(pairs) < count and time.monotonic() < deadline:
        effort_pub.publish(Float64MultiArray(data=[float(v) for v in effort]))
        time.sleep(0.02)
        states = {stamp_key(m.header.stamp): m for m in probe.received('joint_states')
                  if np.array_equal(m.effort, effort)}
        pairs = [(states[key], array) for array in probe.received('markers')
                 if (key := stamp_key(array.markers[0].header.stamp)) in states]
    assert len(pairs) >= count, f'only {len(pairs)} markers drawn under effort {effort}'
    return pairs


def test_rp_force_arrow_is_the_force_of_the_line_from_the_end_effector(probe, suite):
    # At rest on the line, an effort u = A(q)^T F is the Cartesian force (F, 0) on the
    # end-effector (A = dh/dq is the x row of its Jacobian): the line answers lambda = -F and
    # nothing moves (B qdd = A^T (F + lambda), A qdd = 0).
    q1 = 0.3
    k = RP['line_x']
    suite.start('rp_simulator', params=dict(RP, initial_q1=q1, initial_q1_rate=0.0,
                                            markers_rate_hz=1000.0))
    probe.subscribe('joint_states', JointState, depth=1000)
    probe.subscribe('markers', MarkerArray, depth=1000)
    effort_pub = probe.publisher('effort_commands', Float64MultiArray)
    probe.wait_for_subscribers(effort_pub)
    q2 = k / math.cos(q1)
    ee = np.array([k, q2 * math.sin(q1)])
    for push in (8.0, -4.0):    # into the line (the line pushes back towards -x), then pulling
        probe.clear()
        effort = [push * -q2 * math.sin(q1), push * math.cos(q1)]
        for state, array in _markers_at_effort(probe, effort_pub, effort):
            # The premise of lambda = -F: the arm stays at rest where it started.
            np.testing.assert_allclose(state.velocity, 0.0, rtol=0, atol=1e-9)
            start, end = xy(array.markers[3].points)
            np.testing.assert_allclose(start, ee, rtol=0, atol=1e-9)
            np.testing.assert_allclose(end, ee + FORCE_ARROW_SCALE * np.array([-push, 0.0]),
                                       rtol=0, atol=1e-7, err_msg=f'pushing with {push} N')
