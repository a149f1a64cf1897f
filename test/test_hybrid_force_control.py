"""The hybrid force/motion law of a URDF arm held on a plane or a line (core, no ROS).

Oracles, none of them the law's own code path:
* the plant: Pinocchio's KKT ``forwardDynamics(model, data, q, v, tau, J, gamma, 0)`` with the
  constraint rows ``J`` and drift ``gamma`` built here from the frame Jacobian and classical
  acceleration (``lambda`` and ``qdd`` of the plant under the law's effort);
* the task accelerations: the link's pose from the numpy forward kinematics of the URDF
  (``urdf_oracles``, no Pinocchio), differentiated along ``q + t qdot + t^2 qdd / 2`` by
  central differences with Richardson's extrapolation;
* the posture in the dynamically consistent null space: the textbook
  ``J_B^# r + (I - J_B^# J) qdd_p`` with ``numpy.linalg.inv``, on CRBA's ``B``.
"""

import math
import re

from hypothesis import given, settings, strategies as st
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from executables import REPO
from robotics2_ros.core.constrained.constraints import line, plane
from robotics2_ros.core.constrained.hybrid_control import (
    ForceControlSettings, HELD, HybridForceLaw, OK, SATURATED, SINGULAR)
from robotics2_ros.core.constrained.models import SerialArmModel
from robotics2_ros.ros.urdf_model import load_chain
from robotics2_ros.tools.force_mismatch_study import mismatch_study, study_table
from urdf_oracles import PANDA, UrdfForwardKinematics

XML = PANDA.read_text()
CHAIN = load_chain(XML, '', 'panda_hand')
JOINTS = CHAIN.joint_names
FK = UrdfForwardKinematics(XML)
LINK = 'panda_hand'
#: The hand pointing down over the table, elbow up: the study's and the tests' home.
HOME = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785])
GAINS = dict(velocity_gain=20.0, orientation_gain=100.0, angular_velocity_gain=20.0,
             posture_gain=25.0, posture_damping=10.0)
WIDE = ForceControlSettings(force_integral_gain=0.0, **GAINS)


def hand_pose(q):
    pose = FK.relative('panda_link0', LINK, dict(zip(JOINTS, q)))
    return pose[:3, 3], pose[:3, :3]


def constrained_model(q, kind='plane', vector=(0.0, 0.0, 1.0)):
    """Return the Panda with its hand held on a plane or line through the hand's origin at q."""
    point = hand_pose(q)[0]
    constraint = plane(point, vector) if kind == 'plane' else line(point, vector)
    return SerialArmModel(CHAIN.arm, LINK, constraint)


def rows_and_drift(model, q, qdot):
    """Return the constraint rows (m, n), their drift and J (Pinocchio's frame algorithms)."""
    pmodel = model.model
    data = pmodel.createData()
    frame = pmodel.getFrameId(LINK, pin.BODY)
    jac = pin.computeFrameJacobian(pmodel, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
    pin.forwardKinematics(pmodel, data, q, qdot, np.zeros(7))
    acc = pin.getFrameClassicalAcceleration(pmodel, data, frame, pin.LOCAL_WORLD_ALIGNED)
    rows = model.constraint.rows
    return rows @ jac[:3], rows @ acc.linear, jac


def kkt_plant(model, q, qdot, tau):
    """(qdd, lambda) of the plant: Pinocchio's KKT forward dynamics."""
    a, gamma, _ = rows_and_drift(model, q, qdot)
    data = model.model.createData()
    qdd = pin.forwardDynamics(model.model, data, q, qdot, np.asarray(tau), a, gamma, 0.0)
    return np.array(qdd), np.array(data.lambda_c)


def on_constraint_velocity(model, q, z):
    """Return a joint velocity with A qdot = 0: z projected on the null space of A (numpy SVD)."""
    a = rows_and_drift(model, q, np.zeros(7))[0]
    _, _, vt = np.linalg.svd(a)
    basis = vt[a.shape[0]:].T
    return basis @ (basis.T @ z)


def _rotvec(rotation):
    return Rotation.from_matrix(rotation).as_rotvec()


def link_rates(q, qdot, qdd):
    """(v, w, a, wdot) of the hand along q(t) = q + t qdot + t^2 qdd / 2, by differences."""
    def pose(t):
        return hand_pose(q + t * qdot + 0.5 * t * t * qdd)

    p0, r0 = pose(0.0)

    def odd_even(eps):
        (pp, rp), (pm, rm) = pose(eps), pose(-eps)
        phi_p, phi_m = _rotvec(rp @ r0.T), _rotvec(rm @ r0.T)
        # phi(t) = w t + wdot t^2 / 2 + O(t^3): the rotation vector of R(t) R(0)^T.
        return ((pp - pm) / (2 * eps), (pp - 2 * p0 + pm) / eps ** 2,
                (phi_p - phi_m) / (2 * eps), (phi_p + phi_m) / eps ** 2)

    small, large = odd_even(1e-3), odd_even(2e-3)
    v, a, w, wdot = ((4 * s - b) / 3 for s, b in zip(small, large))
    return v, w, a, wdot


states = st.tuples(
    st.lists(st.floats(-0.3, 0.3), min_size=7, max_size=7),
    st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7),
    st.lists(st.floats(-0.4, 0.4), min_size=3, max_size=3),
    st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3))


def _check_law_on(kind, vector, lambda_d, state):
    offset, z, v_d, rot = (np.array(v) for v in state)
    q = HOME + offset
    model = constrained_model(q, kind, vector)
    qdot = on_constraint_velocity(model, q, z)
    posture = HOME + 0.2
    law = HybridForceLaw(model, WIDE, posture)
    r_d = Rotation.from_rotvec(rot).as_matrix() @ hand_pose(q)[1]
    cmd = law.compute(q, qdot, lambda_d, v_d, r_d)
    assert cmd.status == OK, cmd.message
    qdd, lam = kkt_plant(model, q, qdot, cmd.effort)
    # The plant's force is lambda_d, its acceleration the law's, exactly.
    assert np.max(np.abs(lam - lambda_d)) < 1e-9
    assert np.max(np.abs(qdd - cmd.acceleration)) < 1e-9 * (1 + np.max(np.abs(qdd)))
    # The tasks, from the numpy forward kinematics along the plant's motion.
    v, w, a, wdot = link_rates(q, qdot, qdd)
    rows = model.constraint.rows
    tangent = np.eye(3) - rows.T @ rows
    assert np.max(np.abs(rows @ v)) < 1e-7  # on the constraint
    assert np.max(np.abs(rows @ a)) < 1e-5  # stays on it: A qdd = -Adot qdot
    expected_a = tangent @ (GAINS['velocity_gain'] * (v_d - v))
    assert np.max(np.abs(tangent @ a - expected_a)) < 1e-5 * (1 + np.max(np.abs(expected_a)))
    error = _rotvec(r_d @ hand_pose(q)[1].T)
    expected_wdot = GAINS['orientation_gain'] * error - GAINS['angular_velocity_gain'] * w
    assert np.max(np.abs(wdot - expected_wdot)) < 1e-5 * (1 + np.max(np.abs(expected_wdot)))
    return model, q, qdot, cmd, qdd, posture


@given(states, st.floats(-50.0, 50.0))
@settings(max_examples=25)
def test_on_a_plane_the_plant_gives_lambda_d_and_the_tasks_exactly(state, lambda_d):
    _check_law_on('plane', (0.0, 0.0, 1.0), np.array([lambda_d]), state)


@given(states, st.floats(-30.0, 30.0), st.floats(-30.0, 30.0))
@settings(max_examples=25)
def test_on_a_line_the_plant_gives_lambda_d_and_the_tasks_exactly(state, lam1, lam2):
    _check_law_on('line', (1.0, 0.5, 0.0), np.array([lam1, lam2]), state)


@pytest.mark.parametrize('kind,vector,lam', [('plane', (0.0, 0.0, 1.0), [-10.0]),
                                             ('plane', (0.3, -0.2, 1.0), [5.0]),
                                             ('line', (0.0, 1.0, 0.0), [-4.0, 7.0])])
def test_the_posture_acts_in_the_dynamically_consistent_null_space(kind, vector, lam):
    rng = np.random.default_rng(3)
    state = (rng.uniform(-0.3, 0.3, 7), rng.uniform(-1, 1, 7), rng.uniform(-0.3, 0.3, 3),
             rng.uniform(-0.2, 0.2, 3))
    model, q, qdot, cmd, qdd, posture = _check_law_on(kind, vector, np.array(lam), state)
    # The textbook: J_B^# = B^-1 J^T (J B^-1 J^T)^-1, qdd = J_B^# r + (I - J_B^# J) qdd_p.
    a, gamma, jac = rows_and_drift(model, q, qdot)
    b = pin.crba(model.model, model.model.createData(), q)
    b = np.triu(b) + np.triu(b, 1).T
    binv = np.linalg.inv(b)
    rows = model.constraint.rows
    tangent_rows = np.linalg.svd(np.eye(3) - rows.T @ rows)[2][:3 - rows.shape[0]]
    stack = np.vstack((a, tangent_rows @ jac[:3], jac[3:]))
    jbs = binv @ stack.T @ np.linalg.inv(stack @ binv @ stack.T)
    particular = qdd - (np.eye(7) - jbs @ stack) @ (
        GAINS['posture_gain'] * (posture - q) - GAINS['posture_damping'] * qdot)
    # What remains is J_B^# r: the least-B-norm solution of the stacked rows, which is
    # B-orthogonal to their null space.
    null = np.linalg.svd(stack)[2][stack.shape[0]:].T
    assert np.max(np.abs(null.T @ b @ particular)) < 1e-8 * (1 + np.max(np.abs(qdd)))
    assert stack.shape[0] == 6


def test_force_feedback_integrates_the_model_error_and_is_bounded():
    q = HOME.copy()
    model = constrained_model(q)
    law = HybridForceLaw(model, ForceControlSettings(force_integral_gain=20.0,
                                                     force_integral_limit=3.0))
    r = law.link_rotation(q)
    qdot = np.zeros(7)
    cmd = law.compute(q, qdot, [-10.0], np.zeros(3), r)
    # An exact measurement: no error, nothing integrated.
    assert np.max(np.abs(law.force_error(q, qdot, cmd.effort, [-10.0]))) < 1e-9
    # The plant pressed 1 N less than the model says: e_I moves towards +1 N... by ki dt.
    error = law.force_error(q, qdot, cmd.effort, [-9.0])
    assert error == pytest.approx([1.0], abs=1e-9)
    step = law.compute(q, qdot, [-10.0], np.zeros(3), r, force_error=error,
                       force_integral=[0.0], dt=0.01)
    assert step.force_integral == pytest.approx([-0.2], abs=1e-12)
    assert step.lambda_command == pytest.approx([-10.2], abs=1e-12)
    big = law.compute(q, qdot, [-10.0], np.zeros(3), r, force_error=[100.0],
                      force_integral=[0.0], dt=1.0)
    assert big.force_integral == pytest.approx([-3.0])
    assert law.force_error(q, qdot, cmd.effort, [math.nan]) is None
    assert law.force_error(q, qdot, cmd.effort[:3], [-9.0]) is None


LIMITS = tuple(float(v) for v in CHAIN.arm.model.effortLimit)
BAD = [
    dict(lambda_desired=[math.nan]), dict(lambda_desired=[math.inf]),
    dict(lambda_desired=[1.0, 2.0]), dict(velocity_desired=[math.nan, 0.0, 0.0]),
    dict(velocity_desired=[0.0, 0.0]), dict(rotation_desired=np.full((3, 3), math.inf)),
    dict(q=HOME[:6]), dict(q=np.full(7, math.nan)), dict(qdot=np.full(7, -math.inf)),
    dict(lambda_desired='ten'), dict(force_integral=[math.nan], force_error=[math.inf]),
]


@pytest.mark.parametrize('bad', BAD)
def test_bad_input_never_raises_and_gives_a_finite_effort_within_the_limits(bad):
    model = constrained_model(HOME)
    law = HybridForceLaw(model, ForceControlSettings(effort_limits=LIMITS))
    args = dict(q=HOME, qdot=np.zeros(7), lambda_desired=[-10.0],
                velocity_desired=[0.1, 0.0, 0.0], rotation_desired=law.link_rotation(HOME))
    args.update(bad)
    cmd = law.compute(**args)
    assert len(cmd.effort) == 7
    assert all(math.isfinite(v) and abs(v) <= m for v, m in zip(cmd.effort, LIMITS))
    expect_ok = 'force_integral' in bad  # a bad integral is dropped, the rest served
    assert cmd.status == (OK if expect_ok else HELD), cmd.message
    if not expect_ok:
        assert cmd.message and cmd.effort == (0.0,) * 7


@pytest.mark.parametrize('huge', [dict(lambda_desired=[1e308]),
                                  dict(lambda_desired=[-1e6]),
                                  dict(velocity_desired=[1e308, 0.0, 0.0])])
def test_huge_references_are_clamped_or_held_never_sent(huge):
    model = constrained_model(HOME)
    law = HybridForceLaw(model, ForceControlSettings(effort_limits=LIMITS))
    args = dict(q=HOME, qdot=np.zeros(7), lambda_desired=[-10.0],
                velocity_desired=[0.1, 0.0, 0.0], rotation_desired=law.link_rotation(HOME),
                force_integral=[0.5], force_error=[1.0], dt=0.01)
    args.update(huge)
    cmd = law.compute(**args)
    assert cmd.status in (SATURATED, HELD), cmd.message
    assert all(math.isfinite(v) and abs(v) <= m for v, m in zip(cmd.effort, LIMITS))
    assert cmd.force_integral == pytest.approx([0.5])  # held: anti-windup
    if cmd.status == SATURATED:
        assert 'panda_joint' in cmd.message
        assert max(abs(v) / m for v, m in zip(cmd.effort, LIMITS)) == pytest.approx(1.0)


def test_singular_tasks_are_dropped_and_the_constraint_force_kept():
    # Stretched straight up: the hand's Jacobian loses rank, the stacked rows are singular.
    q = np.zeros(7)
    model = constrained_model(q)
    law = HybridForceLaw(model, WIDE)
    cmd = law.compute(q, np.zeros(7), [-10.0], [0.1, 0.0, 0.0], law.link_rotation(q))
    assert cmd.status == SINGULAR, cmd.message
    lam = kkt_plant(model, q, np.zeros(7), cmd.effort)[1]
    assert lam == pytest.approx([-10.0], abs=1e-9)


def _doc_table():
    text = (REPO / 'docs/hybrid-control.md').read_text()
    match = re.search(r'<!-- force-mismatch-table -->\n(.*?)\n<!-- /force-mismatch-table -->',
                      text, re.S)
    assert match, 'docs/hybrid-control.md has no force-mismatch-table block'
    return match.group(1)


def test_mismatch_table_in_the_docs_is_what_the_study_computes():
    rows = mismatch_study()
    assert _doc_table() == study_table(rows)
    by_key = {(r.mismatch, r.force_integral_gain > 0): r for r in rows}
    exact = by_key[(0.0, False)]
    assert exact.max_force_error < 1e-2
    for fraction in (0.1, 0.3):
        without, with_ = by_key[(fraction, False)], by_key[(fraction, True)]
        assert with_.max_force_error * 3 < without.max_force_error
    assert by_key[(0.1, False)].max_force_error < by_key[(0.3, False)].max_force_error


def test_the_predicted_state_is_on_the_constraint_and_one_step_of_the_plant_ahead():
    from robotics2_ros.core.constrained.hybrid_control import predicted_state
    from robotics2_ros.core.constrained.integration import ConstrainedIntegrator
    q = HOME + 0.1
    model = constrained_model(q)
    qdot = on_constraint_velocity(model, q, np.linspace(-1.0, 1.0, 7))
    law = HybridForceLaw(model, WIDE)
    effort = np.array(law.compute(q, qdot, [10.0], [0.1, 0.0, 0.0],
                                  law.link_rotation(q)).effort)
    for h in (1e-3, 2e-3):
        predicted = predicted_state(model, q, qdot, effort, h)
        stepped = ConstrainedIntegrator(model, h).step(q, qdot, effort)
        # Second order against RK4: O(h^3) in position, O(h^2) in velocity.
        assert np.max(np.abs(predicted[0] - stepped[0])) < 50 * h ** 3
        assert np.max(np.abs(predicted[1] - stepped[1])) < 50 * h ** 2
        terms = model.terms(*predicted)
        assert np.max(np.abs(terms.residual)) < 1e-12
        assert np.max(np.abs(terms.rate)) < 1e-12


anything = st.floats(allow_nan=True, allow_infinity=True)


@given(st.lists(anything, min_size=1, max_size=1), st.lists(anything, min_size=3, max_size=3),
       st.lists(st.floats(-3.0, 3.0) | anything, min_size=7, max_size=7),
       st.lists(st.floats(-5.0, 5.0) | anything, min_size=7, max_size=7))
@settings(max_examples=60)
def test_for_any_numbers_the_law_returns_a_finite_effort_within_the_limits(
        lambda_d, v_d, q, qdot):
    law = HybridForceLaw(constrained_model(HOME), ForceControlSettings(effort_limits=LIMITS))
    cmd = law.compute(q, qdot, lambda_d, v_d, law.link_rotation(HOME))
    assert len(cmd.effort) == 7
    assert all(math.isfinite(v) and abs(v) <= m for v, m in zip(cmd.effort, LIMITS))
    assert cmd.status in (OK, SATURATED, SINGULAR, HELD)
    if cmd.status == HELD:
        assert cmd.message and cmd.effort == (0.0,) * 7


def test_an_arm_with_fewer_joints_than_the_stacks_rows_is_refused():
    # Six rows (the constraint, the tangent, the orientation held) need six joints: the RP
    # arm's URDF on its line (2 joints) would answer 'singular' at every state; it is refused
    # with the reason instead (rp_hybrid_controller is that arm's law).
    chain = load_chain((REPO / 'urdf/rp_arm.urdf').read_text(), '', 'rp_end_effector')
    model = SerialArmModel(chain.arm, 'rp_end_effector', plane((1.0, 0, 0), (1.0, 0, 0)))
    with pytest.raises(ValueError, match='needs as many joints: this chain has 2'):
        HybridForceLaw(model)
