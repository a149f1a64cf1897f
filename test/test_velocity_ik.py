"""Exercise 1 velocity-level inverse kinematics: eq. (4), its alpha form and the relatives."""

import math

from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
import numpy as np
from numpy.testing import assert_allclose
import pytest

from robotics2_ros.core.arms.planar import PlanarArm, relative_to_absolute_map
from robotics2_ros.core.singularity import analyze
from robotics2_ros.core.tasks.planar import (
    ee_and_height_tasks, LinkTipHeight, LinkTipPosition, TaskStack)
from robotics2_ros.core.solvers.velocity_ik import (
    DampingSchedule, make_solver, pseudoinverse, RecursiveTaskPrioritySolver, robust_solver,
    scale_lowest_priority_first, scale_to_limit, SOLVER_NAMES)

PI = math.pi
ARM = PlanarArm()
STACK = TaskStack(ARM, ee_and_height_tasks(ARM))
angles = arrays(np.float64, 3, elements=st.floats(-PI, PI))
ee_velocity = arrays(np.float64, 2, elements=st.floats(-2.0, 2.0))
rate = st.floats(-2.0, 2.0)


def margins(q):
    j1, j2 = STACK.jacobians(q)
    return analyze(j1, j2, q)


def eq4_by_numpy(j1, j2, v, ydot):
    """Straight transcription of the seed's eq. (4) with numpy.linalg.pinv (the oracle)."""
    j1p = np.linalg.pinv(j1)
    p1 = np.eye(j1.shape[1]) - j1p @ j1
    return j1p @ v + np.linalg.pinv(j2 @ p1) @ (ydot - j2 @ j1p @ v)


@given(angles, ee_velocity, rate)
def test_all_solvers_execute_both_tasks_away_from_singularities(q, v, ydot):
    r = margins(q)
    assume(r.sigma_min_j1 > 0.2 and r.sigma_j2p1 > 0.2)
    j1, j2 = STACK.jacobians(q)
    for name in ('task_priority', 'task_priority_alpha', 'extended', 'recursive', 'robust'):
        qdot = make_solver(name).solve([j1, j2], [v, [ydot]]).qdot
        assert_allclose(j1 @ qdot, v, atol=1e-10, err_msg=name)
        assert_allclose(j2 @ qdot, [ydot], atol=1e-10, err_msg=name)


@given(angles, ee_velocity, rate)
def test_eq4_equals_numpy_transcription_and_alpha_form_and_recursive(q, v, ydot):
    r = margins(q)
    assume(r.sigma_min_j1 > 1e-3 and r.sigma_j2p1 > 1e-3)
    j1, j2 = STACK.jacobians(q)
    reference = eq4_by_numpy(j1, j2, v, [ydot])
    scale = 1.0 + np.max(np.abs(reference))
    for name in ('task_priority', 'task_priority_alpha', 'recursive'):
        qdot = make_solver(name).solve([j1, j2], [v, [ydot]]).qdot
        assert_allclose(qdot, reference, atol=1e-9 * scale, err_msg=name)


@given(angles, ee_velocity, rate)
def test_eq4_is_minimum_norm_among_solutions_of_both_tasks(q, v, ydot):
    r = margins(q)
    assume(r.sigma_min_j1 > 0.1 and r.sigma_j2p1 > 0.1)
    j1, j2 = STACK.jacobians(q)
    qdot = make_solver('task_priority').solve([j1, j2], [v, [ydot]]).qdot
    # With J_E square and invertible the solution is unique: it must be J_E^-1 x.
    assert_allclose(qdot, np.linalg.solve(np.vstack((j1, j2)), np.r_[v, ydot]), atol=1e-9)


@given(angles, ee_velocity, rate)
def test_secondary_contribution_never_disturbs_the_primary(q, v, ydot):
    r = margins(q)
    assume(r.sigma_min_j1 > 0.011)
    j1, j2 = STACK.jacobians(q)
    # Robust: exact everywhere J1 is undamped, however close to an algorithmic singularity.
    names = ['robust'] + (['task_priority', 'task_priority_alpha', 'recursive']
                          if r.sigma_j2p1 > 1e-3 else [])
    for name in names:
        sol = make_solver(name).solve([j1, j2], [v, [ydot]])
        assert_allclose(j1 @ sol.qdot, v, atol=1e-9, err_msg=name)


ALGORITHMIC = [(0.3, 1.1, PI / 2), (0.4, 0.4, 1.2), (0.0, 0.0, PI / 2), (-2.0, 0.7, -PI / 2)]


def leave_singularity(q, offset):
    """Move q off the algorithmic set: q3 off vertical and the second link off the first."""
    return np.asarray(q, dtype=float) + np.array([0.0, offset, offset])


@pytest.mark.parametrize('q', ALGORITHMIC)
def test_at_algorithmic_singularities_primary_exact_and_speeds_finite(q):
    j1, j2 = STACK.jacobians(np.asarray(q))
    v, ydot = np.array([0.3, -0.2]), np.array([0.5])
    limit = 2.0
    sols = {name: make_solver(name).solve([j1, j2], [v, ydot])
            for name in ('task_priority', 'task_priority_alpha', 'robust', 'recursive')}
    sols['robust_limited'] = robust_solver(max_joint_speed=limit).solve([j1, j2], [v, ydot])
    for name, sol in sols.items():
        assert np.all(np.isfinite(sol.qdot)), name
        assert np.max(np.abs(sol.qdot)) < 10.0, name
        assert_allclose(j1 @ sol.qdot, v, atol=1e-10, err_msg=name)
    assert np.max(np.abs(sols['robust_limited'].qdot)) <= limit + 1e-12


@pytest.mark.parametrize('q', ALGORITHMIC)
@pytest.mark.parametrize('offset', [1e-8, 1e-6, 1e-4, 1e-2])
def test_near_algorithmic_singularities_robust_exact_and_bounded_eq4_exact_relative(q, offset):
    j1, j2 = STACK.jacobians(leave_singularity(q, offset))
    v, ydot = np.array([0.3, -0.2]), np.array([0.5])
    robust = make_solver('robust').solve([j1, j2], [v, ydot])
    assert_allclose(j1 @ robust.qdot, v, atol=1e-10)
    # The damped gain never exceeds 1 / threshold, so the robust secondary step is bounded.
    primary = pseudoinverse(j1)[0] @ v
    bound = np.linalg.norm(primary) + abs(ydot[0] - j2[0] @ primary) / 0.1
    assert np.linalg.norm(robust.qdot) <= bound + 1e-9
    limited = robust_solver(max_joint_speed=2.0).solve([j1, j2], [v, ydot])
    assert np.max(np.abs(limited.qdot)) <= 2.0 + 1e-12
    assert_allclose(j1 @ limited.qdot, v, atol=1e-10)
    for name in ('task_priority', 'task_priority_alpha'):
        qdot = make_solver(name).solve([j1, j2], [v, ydot]).qdot
        # Rounding leaks into the primary task in proportion to the (huge) speed next to the
        # singularity: exact relative to it, which is the point of the robust variant.
        speed = np.max(np.abs(qdot))
        assert np.max(np.abs(j1 @ qdot - v)) <= 1e-14 * max(1.0, speed) + 1e-12, name


@pytest.mark.parametrize('q', [(0.3, 1.1, PI / 2 + 1e-6), (0.4, 0.4 + 1e-6, 1.2),
                               (0.0, 1e-3, PI / 2 + 1e-3), (-2.0, 0.7, -PI / 2 + 1e-6)])
def test_extended_and_eq4_blow_up_next_to_algorithmic_singularity_robust_does_not(q):
    j1, j2 = STACK.jacobians(np.asarray(q))
    v, ydot = np.array([0.3, -0.2]), np.array([0.5])
    speed = {name: np.max(np.abs(make_solver(name).solve([j1, j2], [v, ydot]).qdot))
             for name in ('extended', 'task_priority', 'robust')}
    assert speed['extended'] > 1e4 and speed['task_priority'] > 1e4
    assert speed['robust'] < 20.0


@settings(max_examples=50)
@given(angles, ee_velocity, rate)
def test_robust_primary_exact_wherever_j1_is_above_its_damping_threshold(q, v, ydot):
    assume(margins(q).sigma_min_j1 > 0.011)
    j1, j2 = STACK.jacobians(q)
    sol = make_solver('robust').solve([j1, j2], [v, [ydot]])
    assert sol.damping[0] == 0.0
    assert_allclose(j1 @ sol.qdot, v, atol=1e-10)


def stretched_by(sigma):
    """Return a configuration next to the stretched arm with sigma_min(J1) = ``sigma``.

    q = (0.3, 0.3 + d, 0.3 - d / 2) bends the stretched arm by d; sigma_min(J1) grows
    monotonically with d, so bisection on d finds the requested margin.
    """
    def sigma_of(d):
        q = np.array([0.3, 0.3 + d, 0.3 - 0.5 * d])
        return np.linalg.svd(STACK.jacobians(q)[0], compute_uv=False).min(), q
    low, high = 0.0, 0.1
    for _ in range(200):
        mid = 0.5 * (low + high)
        if sigma_of(mid)[0] < sigma:
            low = mid
        else:
            high = mid
    found, q = sigma_of(high)
    assert found == pytest.approx(sigma, rel=1e-6)
    return q


@pytest.mark.parametrize('sigma', [1e-3, 1e-4, 1e-6])
def test_robust_stays_bounded_next_to_a_kinematic_singularity(sigma):
    # Primary level: lambda^2 = 0.01^2 (1 - (sigma / 0.01)^2) below sigma = 0.01, so its gain
    # sigma / (sigma^2 + lambda^2) never exceeds 1 / 0.01; the secondary one never 1 / 0.1.
    primary_threshold, threshold = 0.01, 0.1
    q = stretched_by(sigma)
    j1, j2 = STACK.jacobians(q)
    v, ydot = np.array([1.0, 0.0]), np.array([0.2])
    undamped = np.linalg.pinv(j1) @ v
    assert np.linalg.norm(undamped) > 5.0 * np.linalg.norm(v) / primary_threshold, \
        'the undamped solution must be far above the bound here, or the bound proves nothing'
    sol = make_solver('robust').solve([j1, j2], [v, ydot])
    primary, secondary = sol.contributions
    assert np.linalg.norm(primary) <= np.linalg.norm(v) / primary_threshold * (1 + 1e-12)
    assert np.linalg.norm(secondary) <= (np.linalg.norm(ydot - j2 @ primary) / threshold
                                         * (1 + 1e-12))
    # The primary step is the damped least-squares solution with the documented schedule,
    # built here from its definition: J1^T (J1 J1^T + lambda^2 I)^-1 v.
    lam2 = primary_threshold ** 2 * (1.0 - (sigma / primary_threshold) ** 2)
    assert sol.damping[0] ** 2 == pytest.approx(lam2, rel=1e-6)
    dls = j1.T @ np.linalg.solve(j1 @ j1.T + lam2 * np.eye(2), v)
    assert_allclose(primary, dls, rtol=1e-6, atol=1e-12)
    assert np.all(np.isfinite(sol.qdot))


def test_robust_stays_bounded_at_a_kinematic_singularity():
    q = np.array([0.3, 0.3, 0.3])  # stretched: J1 loses rank
    j1, j2 = STACK.jacobians(q)
    v, ydot = np.array([1.0, 0.0]), np.array([0.2])
    sol = make_solver('robust').solve([j1, j2], [v, ydot])
    primary, secondary = sol.contributions
    assert sol.damping[0] == pytest.approx(0.01)  # fully damped at sigma = 0
    assert np.linalg.norm(primary) <= np.linalg.norm(v) / 0.01
    assert np.linalg.norm(secondary) <= np.linalg.norm(ydot - j2 @ primary) / 0.1 + 1e-12


def test_recursive_three_levels_on_a_four_link_arm():
    arm = PlanarArm((1.0, 0.8, 0.6, 0.4))
    tasks = [LinkTipPosition(arm, 4), LinkTipHeight(arm, 2), LinkTipPosition(arm, 3)]
    q = np.array([0.3, 1.0, -0.4, 0.9])
    jacs = [t.jacobian(q) for t in tasks]
    jacs[2] = jacs[2][:1]  # x of link 3's tip: fills the fourth degree of freedom exactly
    vels = [np.array([0.1, -0.3]), np.array([0.2]), np.array([-0.4])]
    qdot = RecursiveTaskPrioritySolver().solve(jacs, vels).qdot
    for jac, vel in zip(jacs, vels):
        assert_allclose(jac @ qdot, vel, atol=1e-10)


def test_recursive_lowest_level_gives_way_when_tasks_conflict():
    # 3R with 2 + 1 + 1 task dimensions: the third level has no freedom left.
    j1, j2 = STACK.jacobians([0.2, 0.9, -0.6])
    j3 = np.array([[1.0, 0.0, 0.0]])
    vels = [np.array([0.1, 0.2]), np.array([0.3]), np.array([5.0])]
    sol = RecursiveTaskPrioritySolver().solve([j1, j2, j3], vels)
    assert_allclose(j1 @ sol.qdot, vels[0], atol=1e-10)
    assert_allclose(j2 @ sol.qdot, vels[1], atol=1e-10)
    assert sol.singular and abs(j3[0] @ sol.qdot - 5.0) > 1.0


@given(angles, ee_velocity, rate)
def test_relative_convention_is_minimum_norm_in_dh_rates(theta, v, ydot):
    rel = TaskStack(ARM, ee_and_height_tasks(ARM), convention='relative')
    q_abs = rel.absolute(theta)
    assume(margins(q_abs).sigma_min_j1 > 0.1 and margins(q_abs).sigma_j2p1 > 0.1)
    j1r, j2r = rel.jacobians(theta)
    thetadot = make_solver('task_priority').solve([j1r, j2r], [v, [ydot]]).qdot
    assert_allclose(j1r @ thetadot, v, atol=1e-10)
    # Mapped to absolute rates it realises the same task velocities.
    qdot = relative_to_absolute_map(3) @ thetadot
    j1, j2 = STACK.jacobians(q_abs)
    assert_allclose(j1 @ qdot, v, atol=1e-10)
    # Primary-only: the relative solution is J1r^+ v, minimum-norm in thetadot.
    primary = make_solver('recursive').solve([j1r], [v]).qdot
    assert_allclose(primary, np.linalg.pinv(j1r) @ v, atol=1e-10)


@given(st.lists(arrays(np.float64, 3, elements=st.floats(-10, 10)), min_size=1, max_size=4),
       st.floats(0.1, 5.0))
# The primary fills the bound exactly: the secondary gets factor 0, and the third, which
# alone would fit, must be dropped all the same (it has lower priority than the one dropped).
@example([np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([-0.5, 0.0, 0.0])],
         1.0)
def test_task_scaling_obeys_the_limit_and_keeps_priorities(steps, limit):
    assume(np.max(np.abs(steps[0])) <= limit)
    qdot, scales = scale_lowest_priority_first(steps, limit)
    assert np.max(np.abs(qdot)) <= limit + 1e-9
    assert scales[0] == 1.0
    # Levels are kept whole from the top; the first that does not fit is scaled by some
    # factor in [0, 1), every later level is dropped: (1, ..., 1, f, 0, ..., 0).
    whole = next((k for k, s in enumerate(scales) if s < 1.0), len(scales))
    assert all(s == 1.0 for s in scales[:whole])
    assert all(s == 0.0 for s in scales[whole + 1:]), scales
    if whole < len(scales):
        assert 0.0 <= scales[whole] < 1.0
        # The factor is the largest that fits: with it the bound is active.
        assert np.max(np.abs(qdot)) == pytest.approx(limit, rel=1e-12)
    assert_allclose(qdot, sum(s * d for s, d in zip(scales, steps)), atol=1e-12)


def test_uniform_scaling_keeps_direction():
    qdot, factor = scale_to_limit(np.array([4.0, -2.0, 1.0]), 1.0)
    assert factor == 0.25
    assert_allclose(qdot, [1.0, -0.5, 0.25])
    same, one = scale_to_limit(np.array([0.1, 0.2]), 1.0)
    assert one == 1.0 and same.tolist() == [0.1, 0.2]


def test_damping_schedule_grows_smoothly_and_bounds_gain():
    schedule = DampingSchedule(0.1, 0.1)
    sig = np.linspace(0.0, 0.2, 401)
    lam = np.array([schedule.damping(s) for s in sig])
    assert lam[0] == pytest.approx(0.1) and np.all(lam[sig >= 0.1] == 0.0)
    assert np.all(np.diff(lam) <= 1e-15)
    gain = sig / (sig ** 2 + lam ** 2 + 1e-300)
    assert np.max(gain) <= 1.0 / 0.1 + 1e-9


@pytest.mark.parametrize('name', SOLVER_NAMES)
def test_bad_inputs_raise_clear_errors(name):
    solver = make_solver(name)
    j1, j2 = STACK.jacobians([0.2, 0.9, -0.6])
    with pytest.raises(ValueError, match='non-finite'):
        solver.solve([j1, j2], [[math.nan, 0.0], [0.0]])
    with pytest.raises(ValueError, match='does not fit'):
        solver.solve([j1, j2], [[0.0, 0.0, 0.0], [0.0]])


def test_unknown_method_and_bad_options_are_refused():
    with pytest.raises(ValueError, match='task_priority, task_priority_alpha'):
        make_solver('jacobian_transpose')
    with pytest.raises(ValueError, match='max_joint_speed'):
        robust_solver(max_joint_speed=-1.0)
    with pytest.raises(ValueError, match='threshold'):
        DampingSchedule(0.0, 0.1)


@pytest.mark.parametrize('name', SOLVER_NAMES)
def test_contributions_add_up_to_the_solution_and_secondary_lies_in_null_space(name):
    j1, j2 = STACK.jacobians([0.2, 0.9, -0.6])
    sol = make_solver(name).solve([j1, j2], [[0.3, -0.2], [0.5]])
    assert_allclose(sum(sol.contributions), sol.qdot, atol=1e-14)
    if name != 'extended':
        assert_allclose(j1 @ sol.contributions[1], [0.0, 0.0], atol=1e-12)


def test_priority_saturation_of_eq4_keeps_the_primary_exact_next_to_a_singularity():
    j1, j2 = STACK.jacobians([0.3, 1.1, PI / 2 + 1e-4])
    sol = make_solver('task_priority').solve([j1, j2], [[0.3, -0.2], [0.5]])
    assert np.max(np.abs(sol.qdot)) > 100.0
    qdot, scales = scale_lowest_priority_first(sol.contributions, 2.0)
    assert np.max(np.abs(qdot)) <= 2.0 + 1e-12 and scales[0] == 1.0 and scales[1] < 0.1
    assert_allclose(j1 @ qdot, [0.3, -0.2], atol=1e-10)
