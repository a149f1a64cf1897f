"""The control law under joint limits: each saturation against a box computed by hand.

Oracles: eq. (4) written with ``numpy.linalg.pinv``, and the position-limit box of the next
period, (min - q) / T <= qdot <= (max - q) / T intersected with the speed limit, by hand.  For
``sns`` the law clips nothing, so its box checks see the solver's command as it is.
"""

import math

from hypothesis import assume, given, settings, strategies as st
import numpy as np
import pytest

from robotics2_ros.core.control_law import (
    ControlSettings, HELD, OK, SATURATED, TaskPriorityControlLaw)
from robotics2_ros.core.joint_limits import JointLimits
from robotics2_ros.core.arms.planar import PlanarArm
from robotics2_ros.core.tasks.planar import ee_and_height_tasks, make_task, TaskStack

ARM = PlanarArm()
STACK = TaskStack(ARM, ee_and_height_tasks(ARM), 'relative')
LOW, HIGH, SPEED, T = -0.5, 0.9, 2.0, 0.1
LIMITS = (JointLimits(), JointLimits(True, LOW, HIGH), JointLimits())


def eq4(q, v, ydot):
    j1, j2 = STACK.jacobians(q)
    j1p = np.linalg.pinv(j1)
    p1 = np.eye(3) - j1p @ j1
    # pinv's relative cut-off inverts rounding noise at an exact singularity: stay away.
    assume(np.linalg.svd(j1, compute_uv=False).min() > 1e-3)
    assume(np.linalg.norm(j2 @ p1) > 1e-3)
    return j1p @ v + np.linalg.pinv(j2 @ p1) @ (np.atleast_1d(ydot) - j2 @ j1p @ v)


def hand_box(q):
    lower, upper = np.full(3, -SPEED), np.full(3, SPEED)
    lower[1] = max(lower[1], (LOW - q[1]) / T)
    upper[1] = min(upper[1], (HIGH - q[1]) / T)
    return lower, upper


def law(method, saturation='uniform', recover=False):
    return TaskPriorityControlLaw(STACK, ControlSettings(
        method=method, saturation=saturation, joint_velocity_limit=SPEED, joint_limits=LIMITS,
        command_lifetime=T, recover_into_limits=recover))


configurations = st.tuples(st.floats(-math.pi, math.pi), st.floats(LOW + 1e-3, HIGH - 1e-3),
                           st.floats(-math.pi, math.pi)).map(np.array)
velocities = st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)).map(np.array)


@settings(max_examples=200, deadline=None)
@given(configurations, velocities, st.floats(-0.5, 0.5))
def test_clamp_is_eq4_clipped_into_the_hand_box(q, v, ydot):
    command = law('task_priority', 'clamp').compute(q, [v, np.array([ydot])], [None, None])
    lower, upper = hand_box(q)
    np.testing.assert_allclose(command.qdot, np.clip(eq4(q, v, ydot), lower, upper),
                               atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(configurations, velocities, st.floats(-0.5, 0.5))
def test_uniform_is_eq4_scaled_by_the_largest_factor_that_fits(q, v, ydot):
    command = law('task_priority').compute(q, [v, np.array([ydot])], [None, None])
    lower, upper = hand_box(q)
    full = eq4(q, v, ydot)
    factors = [1.0] + [b / x for x, b in zip(full, upper) if x > b] + [
        b / x for x, b in zip(full, lower) if x < b]
    np.testing.assert_allclose(command.qdot, min(factors) * full, atol=1e-9)
    assert command.status == (OK if min(factors) >= 1.0 else SATURATED)


# Joint 2 inside its range (the box holds 0) or up to 0.15 rad past either limit: its box then
# excludes 0 ((HIGH - q) / T < 0 <= ... or the mirror), and stays within the speed limit.
any_configurations = st.tuples(
    st.floats(-math.pi, math.pi),
    st.one_of(st.floats(LOW + 1e-3, HIGH - 1e-3), st.floats(HIGH + 1e-3, HIGH + 0.15),
              st.floats(LOW - 0.15, LOW - 1e-3)),
    st.floats(-math.pi, math.pi)).map(np.array)


@settings(max_examples=200, deadline=None)
@given(any_configurations, velocities, st.floats(-0.5, 0.5))
def test_sns_stays_in_the_hand_box_and_meets_each_level_as_a_nonnegative_multiple(q, v, ydot):
    full = eq4(q, v, ydot)  # away from singularities
    # recover_into_limits: past a limit the box is the hand box's return within one period
    # (it excludes 0).
    command = law('sns', recover=True).compute(q, [v, np.array([ydot])], [None, None])
    # A held (zero) command would pass the box checks wherever the box holds 0.
    assert command.status != HELD, command.message
    lower, upper = hand_box(q)
    # Exactly: the law clips nothing for sns, the solver only its own rounding.
    assert np.all(command.qdot >= lower) and np.all(command.qdot <= upper)
    # Each level is s_k times its task (s_k >= 0; strict priority), unless no s >= 0 fits.
    fallback = command.solution.least_squares
    for k, (jac, x) in enumerate(zip(STACK.jacobians(q), (v, np.array([ydot])))):
        scale = command.level_scales[k]
        if fallback[k]:
            assert scale == 0.0
        else:
            assert 0.0 <= scale <= 1.0
            np.testing.assert_allclose(jac @ command.qdot, scale * x, atol=1e-9)
    if np.all(full <= upper) and np.all(full >= lower):
        np.testing.assert_allclose(command.qdot, full, atol=1e-9)
        assert command.level_scales == (1.0, 1.0) and command.status == OK


def test_position_bounds_use_the_command_lifetime_whatever_the_control_step():
    q = np.array([0.2, HIGH - 0.01, -0.3])
    # Push joint 2 up through a link-2 angle task alone: the bound (max - q) / T decides.
    settings_ = ControlSettings(method='task_priority', saturation='clamp',
                                joint_limits=LIMITS, command_lifetime=T)
    stack = TaskStack(ARM, [make_task(ARM, 'j2', 'orientation', 2)], 'relative')
    one = TaskPriorityControlLaw(stack, settings_)
    # The control step bounds accelerations only: the command may live T whatever it is.
    for step in (None, 0.001, 0.5):
        command = one.compute(q, [np.array([1.0])], [None], np.zeros(3), step)
        assert command.qdot[1] == pytest.approx(0.01 / T)


def test_a_joint_past_its_limit_is_only_brought_back():
    q = np.array([0.2, HIGH + 0.05, -0.3])
    for method, saturation in (('sns', 'uniform'), ('task_priority', 'clamp'),
                               ('task_priority', 'uniform'), ('task_priority', 'priority')):
        command = law(method, saturation).compute(q, [np.array([0.3, 0.3]), np.array([0.2])],
                                                  [None, None])
        assert np.isfinite(command.qdot).all()
        assert command.qdot[1] <= 0.0, (method, saturation, command.qdot)


def test_methods_that_cannot_serve_a_stack_are_refused_at_construction():
    arm = PlanarArm((1.0,) * 4)
    stack = TaskStack(arm, [make_task(arm, 'a', 'position', 4), make_task(arm, 'b', 'position', 2),
                            make_task(arm, 'c', 'orientation', 1)])
    with pytest.raises(ValueError, match='task_priority_alpha'):
        TaskPriorityControlLaw(stack, ControlSettings(method='task_priority_alpha'))
    with pytest.raises(ValueError, match='joint_limits has 3 entries for 4 joints'):
        TaskPriorityControlLaw(stack, ControlSettings(joint_limits=LIMITS))
    # task_priority on three levels is the recursive formula.
    law3 = TaskPriorityControlLaw(stack, ControlSettings(method='task_priority'))
    q = np.array([0.3, 0.5, -0.2, 0.9])
    command = law3.compute(q, [np.array([0.1, 0.0]), np.array([0.0, 0.05]),
                               np.array([0.1])], [None, None, None])
    jacs = stack.jacobians(q)
    np.testing.assert_allclose(jacs[0] @ command.qdot, [0.1, 0.0], atol=1e-9)


def test_the_box_is_taken_where_the_plant_is_when_the_command_goes_out():
    # joint 2 at 0.05 rad from its limit, moving up at 0.2 rad/s, its state 0.1 s old: the
    # plant is at 0.02 rad from the limit now, and the box must say so.
    q = np.array([0.2, HIGH - 0.05, -0.3])
    velocity = np.array([0.0, 0.2, 0.0])
    stack = TaskStack(ARM, [make_task(ARM, 'j2', 'orientation', 2)], 'relative')
    one = TaskPriorityControlLaw(stack, ControlSettings(
        method='task_priority', saturation='clamp', joint_limits=LIMITS, command_lifetime=T))
    fresh = one.compute(q, [np.array([5.0])], [None], velocity)
    aged = one.compute(q, [np.array([5.0])], [None], velocity, state_age=0.1)
    assert fresh.qdot[1] == pytest.approx(0.05 / T)
    assert aged.qdot[1] == pytest.approx((0.05 - 0.2 * 0.1) / T)


def test_without_a_desired_input_a_joint_past_its_limit_moves_only_if_recovery_is_asked():
    # joint2 0.05 rad past max, nothing desired: no motion unless recover_into_limits.
    q = np.array([0.2, HIGH + 0.05, -0.3])
    for method in ('sns', 'task_priority'):
        still = law(method).compute(q, [None, None], [None, None])
        assert not still.qdot.any(), (method, still.qdot)
        back = law(method, 'clamp', recover=True).compute(q, [None, None], [None, None])
        # Back within one lifetime at least: (0.9 - 0.95) / 0.1 = -0.5 rad/s.
        assert back.qdot[1] <= -0.5 + 1e-12, (method, back.qdot)
