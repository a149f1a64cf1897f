"""Exercise 1 kinematics: the seed's closed forms and our Jacobians against their definitions."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
import numpy as np
from numpy.testing import assert_allclose
import pytest

from finite_differences import central_difference

from robotics2_ros.core.arms.planar import (
    absolute_to_relative, check_convention, PlanarArm, relative_to_absolute,
    relative_to_absolute_map)
from robotics2_ros.core.singularity import det_extended_jacobian_3r
from robotics2_ros.core.tasks.planar import (
    ee_and_height_tasks, LinkTipHeight, LinkTipPosition, TaskStack)

angles = arrays(np.float64, 3, elements=st.floats(-math.pi, math.pi))
lengths = st.lists(st.floats(0.2, 2.0), min_size=2, max_size=6)


def numerical_jacobian(f, q, h=1e-6):
    """Central finite differences of f at q, shape (dim f, len q)."""
    return central_difference(lambda x: np.atleast_1d(f(x)), q, h)


def seed_f1(q):
    """Evaluate the seed's p = f1(q) for unit links."""
    return np.array([sum(math.cos(v) for v in q), sum(math.sin(v) for v in q)])


def seed_j1(q):
    """Evaluate the seed's printed J1."""
    return np.array([[-math.sin(q[0]), -math.sin(q[1]), -math.sin(q[2])],
                     [math.cos(q[0]), math.cos(q[1]), math.cos(q[2])]])


def seed_j2(q):
    """Evaluate the seed's printed J2 = (cos q1, cos q2, 0)."""
    return np.array([[math.cos(q[0]), math.cos(q[1]), 0.0]])


@given(angles)
def test_seed_forward_kinematics_match_the_geometry(q):
    p1, y_task = ee_and_height_tasks(PlanarArm())
    assert_allclose(p1.value(q), seed_f1(q), atol=1e-12)
    assert_allclose(y_task.value(q), [math.sin(q[0]) + math.sin(q[1])], atol=1e-12)


@given(angles)
def test_seed_printed_jacobians_are_the_derivatives_of_their_tasks(q):
    assert_allclose(seed_j1(q), numerical_jacobian(seed_f1, q), atol=1e-8)
    assert_allclose(seed_j2(q), numerical_jacobian(lambda x: math.sin(x[0]) + math.sin(x[1]), q),
                    atol=1e-8)


@given(angles)
def test_core_jacobians_equal_the_seed_printed_ones(q):
    p1, y_task = ee_and_height_tasks(PlanarArm())
    assert_allclose(p1.jacobian(q), seed_j1(q), atol=1e-14)
    assert_allclose(y_task.jacobian(q), seed_j2(q), atol=1e-14)


@given(angles)
def test_seed_det_extended_jacobian_eq3_matches_the_determinant(q):
    extended = np.vstack((seed_j1(q), seed_j2(q)))
    assert det_extended_jacobian_3r(q) == pytest.approx(np.linalg.det(extended), abs=1e-12)


@settings(max_examples=50)
@given(lengths, st.data())
def test_link_tip_jacobians_match_finite_differences_for_any_arm(link_lengths, data):
    arm = PlanarArm(tuple(link_lengths))
    n = arm.num_joints
    q = data.draw(arrays(np.float64, n, elements=st.floats(-math.pi, math.pi)))
    link = data.draw(st.integers(1, n))
    for task in (LinkTipPosition(arm, link), LinkTipHeight(arm, link)):
        assert_allclose(task.jacobian(q), numerical_jacobian(task.value, q), atol=1e-7)


@given(angles)
def test_relative_convention_jacobians_are_derivatives_wrt_dh_angles(theta):
    arm = PlanarArm()
    stack = TaskStack(arm, ee_and_height_tasks(arm), convention='relative')
    for k, jac in enumerate(stack.jacobians(theta)):
        numeric = numerical_jacobian(lambda t, k=k: stack.values(t)[k], theta)
        assert_allclose(jac, numeric, atol=1e-7)


@given(angles)
def test_absolute_relative_round_trip(q):
    theta = absolute_to_relative(q)
    assert_allclose(relative_to_absolute(theta), q, atol=1e-12)
    assert_allclose(theta[1:], np.diff(q), atol=1e-15)
    assert_allclose(relative_to_absolute_map(3) @ theta, q, atol=1e-12)


def test_stretched_arm_reaches_the_sum_of_link_lengths():
    arm = PlanarArm((0.5, 1.5, 2.0))
    assert_allclose(arm.link_tip_positions([0.0, 0.0, 0.0])[-1], [4.0, 0.0])
    assert_allclose(arm.joint_positions([math.pi / 2] * 3)[:, 1], [0.0, 0.5, 2.0, 4.0])


@pytest.mark.parametrize('lengths_, message', [((), 'at least one'), ((1.0, -1.0), r'\[1\]'),
                                               ((1.0, math.nan), r'\[1\]')])
def test_invalid_geometry_is_refused_with_the_bad_entry_named(lengths_, message):
    with pytest.raises(ValueError, match=message):
        PlanarArm(lengths_)


def test_invalid_configuration_and_convention_are_refused():
    arm = PlanarArm()
    with pytest.raises(ValueError, match='shape'):
        arm.check_configuration([0.0, 1.0])
    with pytest.raises(ValueError, match='not finite'):
        arm.check_configuration([0.0, math.inf, 1.0])
    with pytest.raises(ValueError, match='absolute, relative'):
        check_convention('dh')
    with pytest.raises(ValueError, match='between 1 and 3'):
        LinkTipHeight(arm, 4)
