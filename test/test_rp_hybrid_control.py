"""The hybrid force/motion law of the constrained RP arm (core, no ROS).

Oracles: a KKT solve of the constrained dynamics written here from the textbook terms
(``docs/exercises.md``), the end-effector ordinate and its derivatives by finite differences,
and the plant model ``RPArm`` (itself checked against Pinocchio in test_rp_pinocchio.py).
"""

import math
import re

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from executables import REPO
from robotics2_ros.core.rp_dynamics import RPArm, RPArmParams
from robotics2_ros.core.rp_hybrid_control import (
    HELD, HybridForceMotionLaw, HybridSettings, ideal_effort, line_coordinates, OK,
    predicted_state, SATURATED)
from robotics2_ros.core.rp_integration import consistent_initial_state, RPIntegrator
from robotics2_ros.tools.hybrid_mismatch_study import mismatch_study, study_table

PARAMS = RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0)
WIDE = HybridSettings(effort_limits=(1e9, 1e9), force_integral_gain=0.0)


def kkt_oracle(p, q, qdot, u):
    """Return (qdd, lambda) from the KKT system built from the exercise's formulas."""
    q1, q2 = q
    dq1, dq2 = qdot
    s, c = math.sin(q1), math.cos(q1)
    b11 = p.link1_inertia + p.link2_inertia + p.link2_mass * (q2 - p.link2_com_offset) ** 2
    b = np.diag([b11, p.link2_mass])
    cvec = np.array([2 * p.link2_mass * (q2 - p.link2_com_offset) * dq1 * dq2,
                     -p.link2_mass * (q2 - p.link2_com_offset) * dq1 ** 2])
    a = np.array([-q2 * s, c])
    adot = np.array([-dq2 * s - q2 * c * dq1, -s * dq1])
    kkt = np.zeros((3, 3))
    kkt[:2, :2] = b
    kkt[:2, 2] = -a
    kkt[2, :2] = a
    rhs = np.concatenate([np.asarray(u) - cvec, [-adot @ qdot]])
    sol = np.linalg.solve(kkt, rhs)
    return sol[:2], sol[2]


def ordinate(q):
    return q[1] * math.sin(q[0])


def line_acceleration_fd(q, qdot, qdd, eps=1e-6):
    """Return ydd = d^2/dt^2 y(q(t)) by central differences of y along q + t qdot + t^2 qdd/2."""
    q, qdot, qdd = (np.asarray(v, dtype=float) for v in (q, qdot, qdd))
    path = [ordinate(q + t * qdot + 0.5 * t * t * qdd) for t in (-eps, 0.0, eps)]
    return (path[0] - 2 * path[1] + path[2]) / eps ** 2


states = st.tuples(st.floats(-1.3, 1.3), st.floats(-2.0, 2.0))


@settings(max_examples=200)
@given(states, st.floats(-20.0, 20.0), st.floats(-50.0, 50.0))
def test_exact_model_delivers_lambda_desired_and_the_commanded_line_acceleration(
        state, ydd, lam):
    arm = RPArm(PARAMS)
    q, qdot = arm.consistent_state(*state)
    u = ideal_effort(arm, q, qdot, ydd, lam)
    qdd, lam_oracle = kkt_oracle(PARAMS, q, qdot, u)
    assert abs(lam_oracle - lam) < 1e-9
    assert abs(line_acceleration_fd(q, qdot, qdd) - ydd) < 1e-3 * (1.0 + abs(ydd))
    # The same through the law, whose line state is y = q2 sin q1 and its rate.
    y, ydot = line_coordinates(q, qdot)
    eps = 1e-7
    assert abs(y - ordinate(q)) < 1e-15
    assert abs(ydot - (ordinate(q + eps * qdot) - ordinate(q - eps * qdot)) / (2 * eps)) < 1e-6


@pytest.mark.parametrize('seed', range(5))
def test_law_at_every_step_keeps_lambda_at_lambda_d_and_tracks_the_line_reference(seed):
    # Zero-order hold at the integration step: the law reads the state at the start of each
    # 1 ms RK4 step and its effort is held over the step; lambda is the plant's exact
    # multiplier at that state under that effort.
    rng = np.random.default_rng(seed)
    arm = RPArm(PARAMS)
    law = HybridForceMotionLaw(arm, WIDE)
    dt = 1e-3
    integrator = RPIntegrator(arm, dt)
    state = consistent_initial_state(arm, rng.uniform(-0.8, 0.8), rng.uniform(-1.0, 1.0))
    y0 = state[1] * math.sin(state[0])
    amplitude, omega = 0.2, 2.0
    worst_force, worst_position = 0.0, 0.0
    for k in range(3000):
        t = k * dt
        y_r = y0 + amplitude * math.sin(omega * t)
        v_r = amplitude * omega * math.cos(omega * t)
        a_r = -amplitude * omega ** 2 * math.sin(omega * t)
        lam_d = -5.0 + 3.0 * math.sin(3.0 * t)
        cmd = law.compute(state[:2], state[2:], v_r, lam_d, position_reference=y_r,
                          acceleration_desired=a_r)
        assert cmd.status == OK
        lam = kkt_oracle(PARAMS, state[:2], state[2:], cmd.effort)[1]
        worst_force = max(worst_force, abs(lam - lam_d))
        if t >= 1.0:
            worst_position = max(worst_position, abs(ordinate(state[:2]) - y_r))
        state = integrator.step(state, cmd.effort)
    assert worst_force < 1e-9
    assert worst_position < 1e-4


def _doc_table():
    text = (REPO / 'docs/hybrid-control.md').read_text()
    match = re.search(r'<!-- mismatch-table -->\n(.*?)\n<!-- /mismatch-table -->', text, re.S)
    assert match, 'docs/hybrid-control.md has no mismatch-table block'
    return match.group(1)


def test_mismatch_table_in_the_docs_is_what_the_study_computes():
    rows = mismatch_study(PARAMS)
    assert _doc_table() == study_table(rows)
    by_key = {(r.mismatch, r.force_integral_gain > 0): r for r in rows}
    for fraction in (0.1, 0.2, 0.5):
        without, with_ = by_key[(fraction, False)], by_key[(fraction, True)]
        # The docs' reading: the integral divides the force error by more than 5 and leaves
        # the motion as it is; errors grow with the mismatch.
        assert with_.max_force_error * 5 < without.max_force_error
        assert with_.max_velocity_error == pytest.approx(without.max_velocity_error, rel=0.05)
    assert (by_key[(0.1, False)].max_force_error < by_key[(0.2, False)].max_force_error
            < by_key[(0.5, False)].max_force_error)
    assert all(r.saturated_periods == 0 for r in rows)


BAD_STATES = [
    ((math.nan, 1.0), (0.0, 0.0)),
    ((0.0, 1.0), (math.inf, 0.0)),
    ((1.6, 1.0), (0.0, 0.0)),
    ((-math.pi / 2, 1.0), (0.0, 0.0)),
    ((0.0, -0.5), (0.0, 0.0)),
]


@pytest.mark.parametrize('q, qdot', BAD_STATES)
def test_non_finite_or_out_of_domain_states_give_zero_effort_with_a_reason(q, qdot):
    law = HybridForceMotionLaw(RPArm(PARAMS))
    cmd = law.compute(q, qdot, 0.1, -5.0, force_error=0.2, force_integral=1.5, dt=0.01)
    assert cmd.status == HELD
    assert cmd.effort == (0.0, 0.0)
    assert ('domain' in cmd.message) or ('finite' in cmd.message)
    assert cmd.force_integral == 1.5


@pytest.mark.parametrize('v, lam, y_r', [
    (1e300, -5.0, None), (0.1, -1e300, None), (0.1, -5.0, 1e308), (math.nan, -5.0, None),
    (0.1, math.inf, None), (-1e308, 1e308, -1e308)])
def test_huge_or_non_finite_desired_values_give_finite_efforts_within_the_limits(v, lam, y_r):
    settings_ = HybridSettings(effort_limits=(7.0, 9.0))
    law = HybridForceMotionLaw(RPArm(PARAMS), settings_)
    q, qdot = RPArm(PARAMS).consistent_state(0.3, 0.2)
    cmd = law.compute(q, qdot, v, lam, position_reference=y_r, force_error=0.3,
                      force_integral=0.5, dt=0.005)
    assert all(math.isfinite(e) for e in cmd.effort)
    assert abs(cmd.effort[0]) <= 7.0 and abs(cmd.effort[1]) <= 9.0
    assert cmd.status in (SATURATED, HELD)
    assert cmd.message
    assert cmd.force_integral == 0.5  # no windup on a command that was not delivered


def test_force_feedback_settles_on_minus_the_model_error_and_is_bounded():
    arm = RPArm(PARAMS)
    law = HybridForceMotionLaw(arm, HybridSettings(force_integral_gain=10.0,
                                                   force_integral_limit=2.0))
    q, qdot = arm.consistent_state(0.1, 0.3)
    u = (0.4, -3.0)
    lam = kkt_oracle(PARAMS, q, qdot, u)[1]
    assert law.force_error(q, qdot, u, lam) == pytest.approx(0.0, abs=1e-12)
    # The plant presses 0.5 N less than the model says: the command asks 0.5 N more.
    assert law.force_error(q, qdot, u, lam + 0.5) == pytest.approx(0.5)
    cmd = law.compute(q, qdot, 0.0, -5.0, force_error=0.5, force_integral=0.0, dt=0.01)
    assert cmd.force_integral == pytest.approx(-0.05)
    assert cmd.lambda_command == pytest.approx(-5.05)
    integral = 0.0
    for _ in range(500):
        integral = law.compute(q, qdot, 0.0, -5.0, force_error=0.5, force_integral=integral,
                               dt=0.01).force_integral
    assert integral == pytest.approx(-0.5)
    far = law.compute(q, qdot, 0.0, -5.0, force_error=100.0, force_integral=0.0, dt=1.0)
    assert far.force_integral == -2.0
    held = law.compute(q, qdot, 0.0, -5.0, force_error=None, force_integral=0.7, dt=0.01)
    assert held.force_integral == 0.7
    assert law.force_error((2.0, 1.0), qdot, u, lam) is None


@pytest.mark.parametrize('bad', [
    dict(velocity_gain=-1.0), dict(position_gain=math.nan), dict(effort_limits=(1.0,)),
    dict(effort_limits=(0.0, 1.0)), dict(force_integral_limit=-0.1)])
def test_settings_refuse_bad_values_naming_them(bad):
    with pytest.raises(ValueError, match=next(iter(bad)).split('_')[0]):
        HybridSettings(**bad)


@pytest.mark.parametrize('horizon', [0.005, 0.01, 0.02])
def test_predicted_state_is_the_plants_a_step_later_to_third_order(horizon):
    # Oracle: the plant integrated (RK4, 1e-4 s steps, projection) under the same effort.
    arm = RPArm(PARAMS)
    start = consistent_initial_state(arm, 0.3, 0.4)
    effort = (1.5, -3.0)
    q, qdot = predicted_state(arm, start[:2], start[2:], effort, horizon)
    steps = int(round(horizon / 1e-4))
    plant = RPIntegrator(arm, 1e-4).run(start, effort, steps)
    assert abs(q[1] * math.cos(q[0]) - PARAMS.line_x) < 1e-12  # on the line
    assert abs(-q[1] * math.sin(q[0]) * qdot[0] + math.cos(q[0]) * qdot[1]) < 1e-12
    # O(h^3) in position, O(h^2) in velocity (the jerk left out), 0.14 h^3 and 0.41 h^2 here.
    assert np.abs(np.array(q) - plant[:2]).max() < 0.5 * horizon ** 3
    assert np.abs(np.array(qdot) - plant[2:]).max() < 1.0 * horizon ** 2
    # Without the effort's acceleration the position is only first-order right: can fail.
    q0, _ = predicted_state(arm, start[:2], start[2:], None, horizon)
    assert np.abs(np.array(q0) - plant[:2]).max() > 0.5 * horizon ** 3
