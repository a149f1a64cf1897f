"""Task stacks of any depth on any planar arm: task types, the recursive solver, level flags.

Oracles: the tasks' definitions written out with trigonometry, central finite differences,
and the recursive task-priority formula built directly from ``numpy.linalg.pinv`` with the
augmented Jacobians (Siciliano-Slotine), never the code under test.
"""

import math

from hypothesis import assume, event, given, settings, strategies as st
import numpy as np
import pytest

from finite_differences import central_difference
from stack_oracles import direct_recursive
from robotics2_ros.core.arms.planar import PlanarArm, relative_to_absolute
from robotics2_ros.core.singularity import analyze, analyze_levels, levels_with_authority
from robotics2_ros.core.tasks.planar import (
    ee_and_height_tasks, is_exercise_stack, make_task, TASK_TYPES, TaskStack)
from robotics2_ros.core.solvers.velocity_ik import RecursiveTaskPrioritySolver, robust_solver

DIMS = {'position': 2, 'position_x': 1, 'position_y': 1, 'orientation': 1}


def definition(task_type, link, lengths, q_abs):
    """Return the task's value by definition: sums of l_i (cos q_i, sin q_i), or q_link."""
    x = sum(lengths[i] * math.cos(q_abs[i]) for i in range(link))
    y = sum(lengths[i] * math.sin(q_abs[i]) for i in range(link))
    return {'position': [x, y], 'position_x': [x], 'position_y': [y],
            'orientation': [q_abs[link - 1]]}[task_type]



@st.composite
def stacks(draw, max_links=10, max_levels=4):
    n = draw(st.integers(2, max_links))
    lengths = draw(st.lists(st.floats(0.2, 2.0), min_size=n, max_size=n))
    levels = draw(st.integers(1, max_levels))
    kinds = draw(st.lists(st.sampled_from(TASK_TYPES), min_size=levels, max_size=levels))
    links = draw(st.lists(st.integers(1, n), min_size=levels, max_size=levels))
    q = draw(st.lists(st.floats(-math.pi, math.pi), min_size=n, max_size=n))
    convention = draw(st.sampled_from(('absolute', 'relative')))
    arm = PlanarArm(tuple(lengths))
    tasks = [make_task(arm, f't{k}', kind, link) for k, (kind, link) in
             enumerate(zip(kinds, links))]
    velocities = [np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=DIMS[kind],
                                         max_size=DIMS[kind]))) for kind in kinds]
    return TaskStack(arm, tasks, convention), np.array(q), velocities


@pytest.mark.parametrize('task_type', TASK_TYPES)
@pytest.mark.parametrize('convention', ('absolute', 'relative'))
def test_every_task_type_is_its_definition_and_its_jacobian_its_derivative(
        task_type, convention):
    rng = np.random.default_rng(3)
    lengths = (0.7, 1.3, 0.4, 1.1, 0.9)
    arm = PlanarArm(lengths)
    for link in range(1, 6):
        stack = TaskStack(arm, [make_task(arm, 'task', task_type, link)], convention)
        for _ in range(5):
            q = rng.uniform(-math.pi, math.pi, 5)
            q_abs = q if convention == 'absolute' else relative_to_absolute(q)
            (value,) = stack.values(q)
            np.testing.assert_allclose(value, definition(task_type, link, lengths, q_abs),
                                       atol=1e-12)
            (jac,) = stack.jacobians(q)
            numeric = central_difference(lambda x, s=stack: s.values(x)[0], q)
            np.testing.assert_allclose(jac, numeric, atol=1e-8)


def test_labels_are_task_dot_component_and_names_must_be_unique():
    arm = PlanarArm((1.0,) * 4)
    stack = TaskStack(arm, [make_task(arm, 'tip', 'position', 4),
                            make_task(arm, 'elbow', 'position_y', 2),
                            make_task(arm, 'tool', 'orientation', 4),
                            make_task(arm, 'reach', 'position_x', 3)])
    assert stack.labels == ('tip.x', 'tip.y', 'elbow.y', 'tool.angle', 'reach.x')
    assert stack.dims == (2, 1, 1, 1)
    with pytest.raises(ValueError, match='duplicates'):
        TaskStack(arm, [make_task(arm, 'a', 'position', 4), make_task(arm, 'a', 'position_x', 2)])
    with pytest.raises(ValueError, match='not one of'):
        make_task(arm, 'a', 'y', 2)
    with pytest.raises(ValueError, match='between 1 and 4'):
        make_task(arm, 'a', 'position', 5)


def test_the_default_stack_is_the_exercise_and_other_stacks_are_not():
    arm = PlanarArm()
    assert is_exercise_stack(ee_and_height_tasks(arm))
    assert TaskStack(arm, ee_and_height_tasks(arm)).labels == ('ee.x', 'ee.y', 'height.y')
    assert not is_exercise_stack([make_task(arm, 'ee', 'position', 2),
                                  make_task(arm, 'h', 'position_y', 2)])
    assert not is_exercise_stack([make_task(arm, 'ee', 'position', 3),
                                  make_task(arm, 'h', 'position_x', 2)])


def singular_values_by_level(jacobians):
    """Every singular value of each J_k P_{k-1} and of each augmented J_A,k (numpy, by pinv)."""
    n = jacobians[0].shape[1]
    projector, values = np.eye(n), []
    for k, jac in enumerate(jacobians):
        values.extend(np.linalg.svd(jac @ projector, compute_uv=False))
        augmented = np.vstack(jacobians[:k + 1])
        values.extend(np.linalg.svd(augmented, compute_uv=False))
        projector = np.eye(n) - np.linalg.pinv(augmented) @ augmented
    return values


@settings(max_examples=300, deadline=None)
@given(stacks())
def test_recursive_solution_equals_the_direct_construction_feasible_or_not(problem):
    stack, q, velocities = problem
    jacobians = stack.jacobians(q)
    n = stack.arm.num_joints
    # Any stack: more task rows than joints, conflicting or repeated levels.  Left out only
    # where a singular value is neither clearly kept nor clearly cut (1e-12 .. 1e-2), where
    # the rank decision is rounding (the two sides cut at the same 1e-9 but see different
    # rounding there).
    assume(all(s > 1e-2 or s < 1e-12 for s in singular_values_by_level(jacobians)))
    expected = direct_recursive(jacobians, velocities, tol=1e-9)
    got = RecursiveTaskPrioritySolver().solve(jacobians, velocities)
    size = 1.0 + float(np.max(np.abs(expected)))
    np.testing.assert_allclose(got.qdot, expected, atol=1e-9 * size)
    projector = np.eye(n)
    for k, (jac, vel) in enumerate(zip(jacobians, velocities)):
        projected = jac @ projector
        residual = jac @ got.qdot - vel
        if np.linalg.svd(projected, compute_uv=False).min() > 1e-2 and jac.shape[0] <= n:
            event('level met exactly')
            # A level with the freedom for it is met exactly whatever the others ask.
            np.testing.assert_allclose(residual, 0.0, atol=1e-9 * size)
        else:
            event('level in least squares')
            # One without: its error is the least the levels above leave possible (normal
            # equations of min |J_k qdot - xdot_k| over the motions that keep them).
            np.testing.assert_allclose(projected.T @ residual, 0.0, atol=1e-9 * size)
        augmented = np.vstack(jacobians[:k + 1])
        projector = np.eye(n) - np.linalg.pinv(augmented) @ augmented


@settings(max_examples=100, deadline=None)
@given(stacks())
def test_the_robust_variant_never_disturbs_the_primary_task_away_from_its_singularity(problem):
    stack, q, velocities = problem
    jacobians = stack.jacobians(q)
    assume(np.linalg.svd(jacobians[0], compute_uv=False).min() > 0.05)
    got = robust_solver().solve(jacobians, velocities)
    np.testing.assert_allclose(jacobians[0] @ got.qdot, velocities[0], atol=1e-9)


def test_level_margins_are_the_exercise_margins_on_the_exercise_stack():
    arm = PlanarArm((0.8, 1.1, 0.6))
    ee, height = ee_and_height_tasks(arm)
    rng = np.random.default_rng(5)
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 3)
        j1, j2 = ee.jacobian(q), height.jacobian(q)
        exercise = analyze(j1, j2)
        levels = analyze_levels([j1, j2])
        assert levels.sigma[0] == pytest.approx(exercise.sigma_min_j1, abs=1e-12)
        assert levels.sigma_projected[0] == pytest.approx(exercise.sigma_min_j1, abs=1e-12)
        assert levels.sigma[1] == pytest.approx(exercise.norm_j2, abs=1e-12)
        assert levels.sigma_projected[1] == pytest.approx(exercise.sigma_j2p1, abs=1e-12)


def test_a_level_is_algorithmic_when_alone_regular_but_projected_singular():
    arm = PlanarArm()
    tasks = ee_and_height_tasks(arm)
    # The exercise's algorithmic case: the third link vertical.
    q = np.array([0.3, 1.1, math.pi / 2])
    report = analyze_levels([t.jacobian(q) for t in tasks], 1e-6)
    assert report.singular == (False, False)
    assert report.algorithmic == (False, True)
    assert report.flags() == (0, 0, 0, 1)
    # Three levels on a 4R arm: a tool angle, then the tip of link 2, then the tip of link 4.
    arm4 = PlanarArm((1.0,) * 4)
    stack = [make_task(arm4, 'tool', 'orientation', 4), make_task(arm4, 'elbow', 'position', 2),
             make_task(arm4, 'tip', 'position_x', 4)]
    q = np.array([0.2, 0.9, -0.4, 1.3])
    jacs = [t.jacobian(q) for t in stack]
    report = analyze_levels(jacs, 1e-6)
    assert not any(report.singular) and not any(report.algorithmic)
    # Direct oracle of each projected margin.
    projector = np.eye(4)
    for k, jac in enumerate(jacs):
        sigma = np.linalg.svd(jac @ projector, compute_uv=False).min()
        assert report.sigma_projected[k] == pytest.approx(sigma, abs=1e-12)
        augmented = np.vstack(jacs[:k + 1])
        projector = np.eye(4) - np.linalg.pinv(augmented) @ augmented


def test_a_level_without_authority_anywhere_is_found_and_never_flagged():
    arm = PlanarArm()
    # The height of the end effector's own tip under the end-effector task: no authority.
    tasks = [make_task(arm, 'ee', 'position', 3), make_task(arm, 'h', 'position_y', 3),
             make_task(arm, 'tool', 'orientation', 3)]
    authority = levels_with_authority(lambda q: [t.jacobian(q) for t in tasks], 3)
    assert authority == (True, False, True)
    q = np.array([0.3, 0.8, -0.2])
    report = analyze_levels([t.jacobian(q) for t in tasks], 1e-6, authority)
    assert report.algorithmic == (False, False, False)
