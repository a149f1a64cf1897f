"""The constrained dynamics core (core/constrained) against independent constructions.

Oracles: a direct numpy solve of the KKT system (the definition of the multiplier), the RP
arm's closed forms (rp_dynamics), Pinocchio's own KKT forward dynamics (a different
algorithm from our A_B^# elimination, on terms built here from Pinocchio's frame functions),
and MuJoCo's model of the same URDF (its mass matrix, bias forces, body Jacobians and Jdot,
body masses and centres of mass: no Pinocchio at all).
"""

import math
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pinocchio as pin
import pytest

from robotics2_ros.core.constrained.constraints import line, make_constraint, plane
from robotics2_ros.core.constrained.dynamics import (
    constrained_acceleration, ConstraintSingularError, projected_velocity, solve_constrained,
    weighted_pseudoinverse)
from robotics2_ros.core.constrained.integration import ConstrainedIntegrator, ProjectionError
from robotics2_ros.core.constrained.models import RPLineModel, SerialArmModel
from robotics2_ros.core.rp_dynamics import RPArm, RPArmParams
from robotics2_ros.ros.urdf_model import load_chain
from urdf_oracles import MujocoArm, PANDA

REPO = Path(__file__).resolve().parents[1]
TCP = 'panda_hand_tcp'
#: A Panda pose with the hand 0.41 m above the base, pointing down.
PANDA_Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])

finite = st.floats(-3.0, 3.0, allow_nan=False)


def kkt(mass, bias, effort, jacobian, drift):
    """Solve [[M, -A^T], [A, 0]] [qdd; lam] = [u - n; -drift]: the definition, by numpy."""
    n, m = mass.shape[0], jacobian.shape[0]
    system = np.block([[mass, -jacobian.T], [jacobian, np.zeros((m, m))]])
    solution = np.linalg.solve(system, np.concatenate((effort - bias, -drift)))
    return solution[:n], solution[n:]


@pytest.fixture(scope='module')
def panda():
    xml = PANDA.read_text()
    chain = load_chain(xml, 'panda_link0', TCP)
    return chain, MujocoArm(xml, chain.joint_names)


# -------------------------------------------------------------------- the formula itself

@settings(max_examples=60, deadline=None)
@given(st.integers(2, 7), st.integers(1, 2), st.integers(0, 2**31 - 1))
def test_the_elimination_solves_the_kkt_system(n, m, seed):
    rng = np.random.default_rng(seed)
    root = rng.standard_normal((n, n))
    mass = root @ root.T + 0.1 * np.eye(n)
    jacobian = rng.standard_normal((m, n))
    force, target = rng.standard_normal(n), rng.standard_normal(m)
    v, lam = solve_constrained(np.linalg.inv(mass), force, jacobian, target)
    v_ref, lam_ref = kkt(mass, np.zeros(n), force, jacobian, -target)
    scale = 1.0 + np.abs(v_ref).max() + np.abs(lam_ref).max()
    assert np.abs(v - v_ref).max() < 1e-9 * scale
    assert np.abs(lam - lam_ref).max() < 1e-9 * scale
    # A_B^# is a right inverse of A, and the projection lands in A's null space.
    pinv = weighted_pseudoinverse(np.linalg.inv(mass), jacobian)
    assert np.abs(jacobian @ pinv - np.eye(m)).max() < 1e-9
    assert np.allclose(pinv, np.linalg.solve(mass, jacobian.T) @ np.linalg.inv(
        jacobian @ np.linalg.solve(mass, jacobian.T)), atol=1e-9)


def test_a_zero_or_dependent_constraint_is_refused():
    inverse = np.eye(3)
    with pytest.raises(ConstraintSingularError):
        solve_constrained(inverse, np.ones(3), np.zeros((1, 3)), np.zeros(1))
    with pytest.raises(ConstraintSingularError):
        solve_constrained(inverse, np.ones(3), np.array([[1.0, 2, 3], [2, 4, 6]]), np.zeros(2))


def test_plane_and_line_rows():
    p = plane((0, 0, 0.3), (0, 0, 2.0))
    assert p.rows.tolist() == [[0.0, 0.0, 1.0]]
    assert p.residual((1.0, 2.0, 0.5)) == pytest.approx([0.2])
    d = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    ln = line((1.0, 0.0, 0.0), (3.0, 3.0, 0.0))
    assert np.allclose(ln.rows @ ln.rows.T, np.eye(2))
    assert np.abs(ln.rows @ d).max() < 1e-15
    # A point off the line by w normal to it: |h| = |w|; along it: h = 0.
    w = np.array([0.0, 0.0, 0.7])
    assert np.linalg.norm(ln.residual(np.array([1.0, 0, 0]) + 2.0 * d + w)) == pytest.approx(0.7)
    assert np.abs(ln.residual(np.array([1.0, 0, 0]) - 5.0 * d)).max() < 1e-15
    for kind, vector in (('plane', (0, 0, 0)), ('line', (1e-12, 0, 0))):
        with pytest.raises(ValueError, match='zero length'):
            make_constraint(kind, (0, 0, 0), vector)


# ---------------------------------------------------------------------- the RP provider

RP = RPArm(RPArmParams(link1_inertia=0.5, link2_inertia=0.2, link2_mass=2.0,
                       link2_com_offset=0.3, line_x=1.0, gravity=(0.0, -9.81)))


@settings(max_examples=100, deadline=None)
@given(st.floats(-1.4, 1.4), st.floats(0.3, 3.0), finite, finite, finite, finite)
def test_rp_terms_through_the_one_formula_equal_the_closed_forms(q1, q2, dq1, dq2, u1, u2):
    q, qdot, u = np.array([q1, q2]), np.array([dq1, dq2]), np.array([u1, u2])
    qdd, lam = constrained_acceleration(RPLineModel(RP).terms(q, qdot), u)
    closed = RP.constrained_dynamics(q, qdot, u)
    scale = 1.0 + np.abs(closed.qddot).max() + abs(closed.multiplier)
    assert np.abs(qdd - closed.qddot).max() < 1e-12 * scale
    assert abs(lam[0] - closed.multiplier) < 1e-12 * scale


@settings(max_examples=60, deadline=None)
@given(st.floats(-1.3, 1.3), st.floats(0.4, 2.5), finite, finite, finite, finite)
def test_the_rp_arm_urdf_on_its_line_is_the_rp_arm(q1, q2, dq1, dq2, u1, u2):
    # The shipped URDF of the RP arm, held on the plane x = 1 m through its end-effector, is
    # Exercise 2's arm: Pinocchio's terms give the closed forms' qdd and lambda.
    chain = load_chain((REPO / 'urdf/rp_arm.urdf').read_text(), 'base_link', 'rp_end_effector')
    urdf = SerialArmModel(chain.arm, 'rp_end_effector', plane((1.0, 0, 0), (1.0, 0, 0)),
                          gravity=(0.0, -9.81, 0.0))
    q, qdot, u = np.array([q1, q2]), np.array([dq1, dq2]), np.array([u1, u2])
    terms, closed = urdf.terms(q, qdot), RPLineModel(RP).terms(q, qdot)
    for name in ('inverse_inertia', 'bias', 'jacobian', 'drift', 'residual', 'rate'):
        a, b = getattr(terms, name), getattr(closed, name)
        assert np.abs(a - b).max() < 1e-9 * (1.0 + np.abs(b).max()), name
    qdd, lam = constrained_acceleration(terms, u)
    exact = RP.constrained_dynamics(q, qdot, u)
    scale = 1.0 + np.abs(exact.qddot).max() + abs(exact.multiplier)
    assert np.abs(qdd - exact.qddot).max() < 1e-9 * scale
    assert abs(lam[0] - exact.multiplier) < 1e-9 * scale


def test_the_general_integrator_on_the_rp_provider_follows_rp_integration():
    # Two integrators of one arm: rp_integration's generated kernel (its projection keeps q1
    # and sets q2 = k / cos q1) and the general RK4 with the B-weighted Newton projection.
    from robotics2_ros.core.rp_integration import consistent_initial_state, RPIntegrator
    start = consistent_initial_state(RP, 0.3, 0.5)
    effort = (0.4, -1.5)
    expected = np.array(RPIntegrator(RP, 1e-3).run(start, effort, 1000))
    q, v = ConstrainedIntegrator(RPLineModel(RP), 1e-3).run(
        np.array(start[:2]), np.array(start[2:]), np.array(effort), 1000)
    # 1.1e-12 at q2dot = 7.4 m/s after the arm swung 1.6 rad under gravity and the effort.
    assert np.abs(np.concatenate((q, v)) - expected).max() < 1e-12 * np.abs(expected).max()
    assert abs(expected[0] - start[0]) > 0.1  # it moved


# ----------------------------------------------------------------------- the Panda

def random_states(count, seed=7):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (PANDA_Q0 + 0.4 * rng.standard_normal(7), rng.standard_normal(7),
               20.0 * rng.standard_normal(7))


@pytest.mark.parametrize('kind', ['plane', 'line'])
def test_panda_matches_pinocchio_kkt_forward_dynamics(panda, kind):
    chain, _ = panda
    constraint = make_constraint(kind, (0.5, 0.0, 0.4), (0.3, -0.2, 1.0))
    model = SerialArmModel(chain.arm, TCP, constraint)
    # The oracle's terms: Pinocchio's frame Jacobian and classical acceleration, rows taken
    # here; its solver: the KKT system by Pinocchio's own forwardDynamics (its Cholesky of M
    # and of the contact's Delassus matrix, not our elimination through B^-1).
    oracle = chain.arm.model.copy()
    oracle.gravity.linear = np.array([0.0, 0.0, -9.81])
    data = oracle.createData()
    frame = oracle.getFrameId(TCP, pin.BODY)
    for q, v, tau in random_states(20):
        jac = pin.computeFrameJacobian(oracle, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        pin.forwardKinematics(oracle, data, q, v, np.zeros(7))
        acc = pin.getFrameClassicalAcceleration(oracle, data, frame,
                                                pin.LOCAL_WORLD_ALIGNED).linear
        rows = constraint.rows
        expected = pin.forwardDynamics(oracle, data, q, v, tau, rows @ jac, rows @ acc, 0.0)
        qdd, lam = constrained_acceleration(model.terms(q, v), tau)
        scale = 1.0 + np.abs(expected).max()
        assert np.abs(qdd - expected).max() < 1e-9 * scale
        assert np.abs(lam - data.lambda_c).max() < 1e-9 * (1.0 + np.abs(lam).max())


@pytest.mark.parametrize('kind', ['plane', 'line'])
def test_panda_terms_and_solution_match_mujoco(panda, kind):
    chain, mujoco_arm = panda
    constraint = make_constraint(kind, (0.5, 0.0, 0.4), (0.3, -0.2, 1.0))
    model = SerialArmModel(chain.arm, TCP, constraint)
    for q, v, tau in random_states(20, seed=11):
        terms = model.terms(q, v)
        mass, bias = mujoco_arm.dynamics(q, v)
        position, jac, jdot_v = mujoco_arm.point(TCP, q, v)
        assert np.abs(terms.inverse_inertia @ mass - np.eye(7)).max() < 1e-9
        assert np.abs(terms.bias - bias).max() < 1e-9 * (1.0 + np.abs(bias).max())
        rows = constraint.rows
        assert np.abs(terms.jacobian - rows @ jac).max() < 1e-12
        assert np.abs(terms.drift - rows @ jdot_v).max() < 1e-9 * (1 + np.abs(jdot_v).max())
        assert np.abs(terms.residual - constraint.residual(position)).max() < 1e-12
        qdd_ref, lam_ref = kkt(mass, bias, tau, rows @ jac, rows @ jdot_v)
        qdd, lam = constrained_acceleration(terms, tau)
        assert np.abs(qdd - qdd_ref).max() < 1e-9 * (1.0 + np.abs(qdd_ref).max())
        assert np.abs(lam - lam_ref).max() < 1e-9 * (1.0 + np.abs(lam_ref).max())


def test_panda_energy_is_conserved_with_zero_effort_under_gravity(panda):
    # No effort, gravity, the hand on a plane: the constraint force does no work, so T + U
    # (MuJoCo's, from its bodies' masses and centres of mass) stays put over 10 s of a wild
    # motion (joint speeds past 40 rad/s).  RK4 at 0.25 ms; the projection removes the
    # normal velocity each step (what it takes out is the integration error, fourth order).
    chain, mujoco_arm = panda
    model = SerialArmModel(chain.arm, TCP, plane((0.5, 0.0, 0.3), (0.0, 0.0, 1.0)))
    integrator = ConstrainedIntegrator(model, 2.5e-4)
    q, v = integrator.project(PANDA_Q0, np.zeros(7))
    start = mujoco_arm.energy(q, v)
    peak_speed = 0.0
    for _ in range(10):
        q, v = integrator.run(q, v, np.zeros(7), 4000)
        peak_speed = max(peak_speed, float(np.abs(v).max()))
        assert abs(mujoco_arm.energy(q, v) - start) < 1e-9 * abs(start)
        assert abs(model.terms(q, v).residual[0]) <= 1e-12
    assert peak_speed > 5.0  # it did move


def test_projection_puts_the_state_on_the_constraint_least_in_kinetic_energy(panda):
    chain, mujoco_arm = panda
    model = SerialArmModel(chain.arm, TCP, line((0.45, 0.1, 0.35), (1.0, 0.0, 0.0)))
    integrator = ConstrainedIntegrator(model, 1e-3)
    rng = np.random.default_rng(3)
    v0 = rng.standard_normal(7)
    q, v = integrator.project(PANDA_Q0, v0)
    position, jac, _ = mujoco_arm.point(TCP, q, v)
    assert np.abs(model.constraint.residual(position)).max() < 1e-12
    assert np.abs(model.constraint.rows @ jac @ v).max() < 1e-12
    # The velocity kept is v0's M-orthogonal projection: v0 - v is M-orthogonal to every
    # admissible velocity (the null space of A), by MuJoCo's M.
    mass, _ = mujoco_arm.dynamics(q, v)
    a = model.constraint.rows @ jac
    null = np.linalg.svd(a)[2][a.shape[0]:].T
    assert np.abs(null.T @ mass @ (v0 - v)).max() < 1e-9
    assert np.allclose(projected_velocity(model.terms(q, v), v), v, atol=1e-12)


def test_a_plane_out_of_reach_cannot_be_projected_onto(panda):
    chain, _ = panda
    model = SerialArmModel(chain.arm, TCP, plane((0.0, 0.0, 3.0), (0.0, 0.0, 1.0)))
    with pytest.raises(ProjectionError, match='cannot be put on the constraint'):
        ConstrainedIntegrator(model, 1e-3).project(PANDA_Q0, np.zeros(7))


@pytest.mark.timeout(900)
def test_panda_stays_on_its_plane_within_1e_12_over_600_s_headless(panda):
    # Ten simulated minutes at 1 ms (600,000 RK4 steps and projections, about 2 minutes of
    # wall time): zero effort, gravity, the free motion of figure 14.  |h| by MuJoCo's body
    # position (the oracle) every 10 ms, and at the end by our model.
    chain, mujoco_arm = panda
    model = SerialArmModel(chain.arm, TCP, plane((0.5, 0.0, 0.3), (0.0, 0.0, 1.0)))
    integrator = ConstrainedIntegrator(model, 1e-3)
    q, v = integrator.project(PANDA_Q0, np.zeros(7))
    zero = np.zeros(7)
    worst = 0.0
    for k in range(600_000):
        q, v = integrator.step(q, v, zero)
        if k % 10 == 9:
            position, _, _ = mujoco_arm.point(TCP, q, v)
            worst = max(worst, abs(position[2] - 0.3))
    assert worst <= 1e-12, worst
    assert abs(model.position_terms(q).residual[0]) <= 1e-12


def test_a_chain_link_without_inertia_is_refused_naming_its_joint():
    # panda_link3 without <inertial>: B stays positive definite (the links further out span
    # joint 3's motion), yet the description forgot a body, and the model says which.
    from xml.etree import ElementTree
    root = ElementTree.fromstring(PANDA.read_text())
    for link in root.findall('link'):
        if link.get('name') == 'panda_link3':
            for inertial in link.findall('inertial'):
                link.remove(inertial)
    chain = load_chain(ElementTree.tostring(root, encoding='unicode'), 'panda_link0', TCP)
    model = SerialArmModel(chain.arm, TCP, plane((0, 0, 0.4), (0, 0, 1)))
    np.linalg.cholesky(model.inertia(PANDA_Q0))  # B is still invertible
    with pytest.raises(ValueError, match='panda_joint3 have no inertia'):
        model.check_inertia(PANDA_Q0)
    SerialArmModel(load_chain(PANDA.read_text(), 'panda_link0', TCP).arm, TCP,
                   plane((0, 0, 0.4), (0, 0, 1))).check_inertia(PANDA_Q0)  # the whole Panda
