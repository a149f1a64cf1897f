"""The controller's control law (core): CLIK feedback, saturation once, totality.

Oracles: eq. (4) and damped least squares written here with numpy.linalg (pinv, svd, solve),
the exercise's J1 and J2 written out by hand, and linearity of eq. (4) in the task velocities.
"""

import math

from hypothesis import given, strategies as st
from hypothesis.extra.numpy import arrays
import numpy as np
import pytest

from arm3r_oracles import eq4, jacobians
from robotics2_ros.core.control_law import (
    ControlSettings, HELD, OK, SATURATED, TaskPriorityControlLaw)
from robotics2_ros.core.arms.planar import PlanarArm
from robotics2_ros.core.tasks.planar import ee_and_height_tasks, TaskStack

angles = arrays(np.float64, 3, elements=st.floats(-math.pi, math.pi))
small = arrays(np.float64, 3, elements=st.floats(-0.5, 0.5))






def well_conditioned(q, margin=0.2):
    j1, j2 = jacobians(q)
    return (np.linalg.svd(j1, compute_uv=False).min() > margin
            and abs(np.linalg.det(np.vstack((j1, j2)))) > margin)


def law(**settings):
    arm = PlanarArm((1.0, 1.0, 1.0))
    stack = TaskStack(arm, ee_and_height_tasks(arm, 2), 'absolute')
    return TaskPriorityControlLaw(stack, ControlSettings(**settings))


@given(angles, small)
def test_feed_forward_is_eq4_when_it_fits_the_limit(q, x):
    if not well_conditioned(q):
        return
    v, ydot = x[:2], x[2:]
    expected = eq4(q, v, ydot)
    if np.max(np.abs(expected)) > 100.0:
        return
    command = law(joint_velocity_limit=100.0).compute(q, [v, ydot], [None, None])
    assert command.status == OK
    np.testing.assert_allclose(command.qdot, expected, atol=1e-9)


@given(angles, small, small)
def test_feedback_adds_k_e_component_by_component(q, x, e):
    # Distinct gains per component: a swapped index or a sign error changes the answer.
    if not well_conditioned(q):
        return
    gains = (1.0, 2.0, 3.0)
    v, ydot = x[:2], x[2:]
    expected = eq4(q, v + np.array(gains[:2]) * e[:2], ydot + gains[2] * e[2:])
    if np.max(np.abs(expected)) > 100.0:
        return
    command = law(joint_velocity_limit=100.0, feedback_gains=gains).compute(
        q, [v, ydot], [e[:2], e[2:]])
    np.testing.assert_allclose(command.qdot, expected, atol=1e-9)
    np.testing.assert_allclose(command.task_velocities[0], v + np.array(gains[:2]) * e[:2])


def test_feedback_only_where_a_reference_exists():
    q = np.array([0.2, 0.9, -0.6])
    e_height = np.array([0.05])
    command = law(feedback_gains=(4.0, 4.0, 4.0)).compute(q, [None, None], [None, e_height])
    np.testing.assert_allclose(command.qdot, eq4(q, np.zeros(2), 4.0 * e_height), atol=1e-12)
    # No desired velocity and no reference: the arm is told to stand still.
    still = law(feedback_gains=(4.0, 4.0, 4.0)).compute(q, [None, None], [None, None])
    assert still.status == OK and not still.qdot.any()


@pytest.mark.parametrize('method', ['task_priority', 'task_priority_alpha', 'robust',
                                    'extended'])
@pytest.mark.parametrize('error, gain', [(1e306, 1000.0), (math.inf, 1.0), (math.nan, 1.0),
                                         (-1e308, 10.0)])
def test_overflowing_or_non_finite_feedback_holds_a_zero_command_and_says_why(method, error,
                                                                               gain):
    command = law(method=method, feedback_gains=(gain, gain, gain)).compute(
        np.array([0.2, 0.9, -0.6]), [np.array([0.1, 0.0]), np.array([0.0])],
        [np.array([error, 0.0]), np.array([0.0])])
    assert command.status == HELD
    assert np.array_equal(command.qdot, np.zeros(3))
    assert 'task 1 velocity' in command.message and 'not a finite' in command.message
    assert command.scale == 0.0


@pytest.mark.parametrize('method', ['task_priority', 'task_priority_alpha', 'robust',
                                    'extended'])
def test_a_solution_that_overflows_holds_zero(method):
    command = law(method=method).compute(np.array([0.2, 0.9, -0.6]),
                                         [np.array([1e308, -1e308]), np.array([1e308])],
                                         [None, None])
    assert command.status == HELD
    assert np.array_equal(command.qdot, np.zeros(3))
    assert method in command.message


@pytest.mark.parametrize('q', [[math.nan, 0.0, 0.0], [0.0, math.inf, 0.0], [0.0, 0.0]])
def test_a_configuration_that_is_not_one_holds_zero(q):
    command = law().compute(np.array(q), [np.zeros(2), np.zeros(1)], [None, None])
    assert command.status == HELD and command.qdot.shape == (3,) and not command.qdot.any()
    assert 'joint state refused' in command.message


def test_wrong_sized_desired_velocities_hold_zero():
    command = law().compute(np.array([0.2, 0.9, -0.6]), [np.zeros(3), np.zeros(1)],
                            [None, None])
    assert command.status == HELD and 'task 1 velocity' in command.message


@given(angles, arrays(np.float64, 3, elements=st.floats(-1.0, 1.0)),
       st.floats(1e2, 1e300))
def test_uniform_saturation_keeps_the_direction_of_eq4_for_any_magnitude(q, x, magnitude):
    # Eq. (4) is linear in (v, ydot): scaled up by any factor, its saturated command is the
    # limit times the direction of eq. (4) for the unscaled velocities.
    if not well_conditioned(q) or np.max(np.abs(x)) < 1e-3:
        return
    direction = eq4(q, x[:2], x[2:])
    limit = 2.0
    command = law(joint_velocity_limit=limit).compute(
        q, [magnitude * x[:2], magnitude * x[2:]], [None, None])
    peak = np.max(np.abs(direction))
    if magnitude * peak <= limit:
        return
    assert command.status == SATURATED
    assert np.max(np.abs(command.qdot)) <= limit
    np.testing.assert_allclose(command.qdot, limit * direction / peak, atol=1e-9)


def damped_two_level(q, v, ydot, threshold, primary_threshold=0.01):
    """Return the robust method's two levels, damped least squares with numpy (oracle)."""
    def damping(sigma, eps):
        return eps * math.sqrt(1.0 - (sigma / eps) ** 2) if sigma < eps else 0.0

    def dls(m, lam):
        return m.T @ np.linalg.inv(m @ m.T + lam * lam * np.eye(m.shape[0]))

    j1, j2 = jacobians(q)
    s1 = np.linalg.svd(j1, compute_uv=False).min()
    lam1 = damping(s1, primary_threshold)
    q1 = (dls(j1, lam1) if lam1 > 0 else np.linalg.pinv(j1)) @ v
    p1 = np.eye(3) - np.linalg.pinv(j1) @ j1
    m = j2 @ p1
    lam2 = damping(np.linalg.svd(m, compute_uv=False).min(), threshold)
    q2 = (dls(m, lam2) if lam2 > 0 else np.linalg.pinv(m)) @ (ydot - j2 @ q1)
    return q1, q2


def test_robust_saturates_once_uniformly_as_the_parameter_says():
    # Next to the algorithmic singularity (third link nearly vertical) the damped secondary
    # contribution is large; with saturation: uniform the whole command is scaled (its
    # direction kept), not the secondary shrunk first and the result scaled again.
    q = np.array([0.3, 1.1, math.pi / 2 - 0.05])
    v, ydot = np.array([0.4, -0.3]), np.array([0.5])
    q1, q2 = damped_two_level(q, v, ydot, threshold=0.1)
    unsaturated = q1 + q2
    limit = 0.5 * np.max(np.abs(unsaturated))
    assert np.max(np.abs(q1)) < limit  # the primary alone fits: priority would differ
    uniform = law(method='robust', joint_velocity_limit=limit).compute(q, [v, ydot],
                                                                       [None, None])
    np.testing.assert_allclose(uniform.qdot, unsaturated * limit / np.max(np.abs(unsaturated)),
                               atol=1e-9)
    assert uniform.level_scales == pytest.approx((0.5, 0.5))
    priority = law(method='robust', joint_velocity_limit=limit,
                   saturation='priority').compute(q, [v, ydot], [None, None])
    j1, _ = jacobians(q)
    np.testing.assert_allclose(j1 @ priority.qdot, v, atol=1e-9)  # primary kept exact
    assert priority.level_scales[0] == 1.0 and 0.0 <= priority.level_scales[1] < 1.0
    assert np.max(np.abs(priority.qdot)) <= limit * (1 + 1e-12)


def test_residuals_are_those_of_the_command_sent():
    q = np.array([0.3, 1.1, math.pi / 2 - 0.05])
    v, ydot = np.array([0.4, -0.3]), np.array([0.5])
    command = law(joint_velocity_limit=0.3, saturation='priority').compute(
        q, [v, ydot], [None, None])
    j1, j2 = jacobians(q)
    primary, secondary = command.residuals()
    assert primary == pytest.approx(np.linalg.norm(j1 @ command.qdot - v), abs=1e-12)
    assert secondary == pytest.approx(np.linalg.norm(j2 @ command.qdot - ydot), abs=1e-12)
    assert secondary > 1e-3  # saturated: the secondary gave way


def test_settings_are_checked_and_gains_must_fit_the_stack():
    for bad in ({'method': 'jacobian_transpose'}, {'saturation': 'clip'},
                {'joint_velocity_limit': 0.0}, {'joint_velocity_limit': math.inf},
                {'feedback_gains': (1.0, -1.0, 0.0)}, {'robust_threshold': math.nan}):
        with pytest.raises(ValueError):
            ControlSettings(**bad)
    with pytest.raises(ValueError, match='3 components'):
        law(feedback_gains=(1.0, 2.0))
