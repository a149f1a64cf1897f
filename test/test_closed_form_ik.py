"""The closed-form fast path of eq. (4) returns what TaskPrioritySolver returns.

"Equal to 1e-10 relative" means, for solutions ``fast`` and ``ref``:
|fast.qdot - ref.qdot| <= 1e-10 |ref.qdot|, each contribution within 1e-10 |ref.qdot| of the
reference one (they are orthogonal, so each is at most |qdot|), each singular value within
1e-10 of the reference one relative to it, and damping, singular flag and task scale identical.
Where the fast path falls back (singular or near it, other shapes) the answer is bit for bit the
fallback's.
"""

import math
from pathlib import Path
import subprocess
import sys

from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
import numpy as np
import pytest

from robotics2_ros.core.solvers.closed_form_ik import (
    ClosedFormTaskPrioritySolver, DEFAULT_CONDITION_LIMIT, NEAR_SINGULAR_FACTOR)
from robotics2_ros.core.arms.planar import PlanarArm
from robotics2_ros.core.tasks.planar import (
    ee_and_height_tasks, LinkTipHeight, LinkTipPosition, TaskStack)
from robotics2_ros.core.solvers.velocity_ik import (
    DEFAULT_RANK_TOLERANCE, make_solver, TaskPrioritySolver)

PI = math.pi
ARM = PlanarArm()
STACKS = {convention: TaskStack(ARM, ee_and_height_tasks(ARM), convention)
          for convention in ('absolute', 'relative')}
RTOL = 1e-10

angles = arrays(np.float64, 3, elements=st.floats(-PI, PI))
ee_velocity = arrays(np.float64, 2, elements=st.floats(-2.0, 2.0))
rate = st.floats(-2.0, 2.0)
convention = st.sampled_from(sorted(STACKS))
# Distance from a singular set, log-uniform from 1 down to 1e-15 (and exactly on it).
offset = st.one_of(st.just(0.0), st.builds(lambda k, s: s * 10.0 ** -k,
                                           st.floats(0.0, 15.0), st.sampled_from((-1.0, 1.0))))


def eq4_by_numpy(j1, j2, v, ydot):
    """Straight transcription of the seed's eq. (4) with numpy.linalg.pinv."""
    j1p = np.linalg.pinv(j1)
    p1 = np.eye(j1.shape[1]) - j1p @ j1
    return j1p @ v + np.linalg.pinv(j2 @ p1) @ (ydot - j2 @ j1p @ v)


def assert_same_solution(fast, ref, rtol=RTOL):
    """Fail unless ``fast`` equals ``ref`` to ``rtol`` relative (see the module docstring)."""
    scale = float(np.linalg.norm(ref.qdot))
    assert np.linalg.norm(fast.qdot - ref.qdot) <= rtol * scale, (fast.qdot, ref.qdot)
    assert len(fast.contributions) == len(ref.contributions)
    for mine, theirs in zip(fast.contributions, ref.contributions):
        assert np.linalg.norm(mine - theirs) <= rtol * scale, (mine, theirs)
    assert len(fast.singular_values) == len(ref.singular_values)
    for mine, theirs in zip(fast.singular_values, ref.singular_values):
        assert abs(mine - theirs) <= rtol * abs(theirs), (fast.singular_values,
                                                          ref.singular_values)
    assert fast.damping == ref.damping
    assert fast.singular == ref.singular
    assert fast.task_scale == ref.task_scale
    assert fast.scaled == ref.scaled


def assert_identical(fast, ref):
    """Fail unless the two solutions are the same numbers, bit for bit."""
    assert np.array_equal(fast.qdot, ref.qdot)
    assert all(np.array_equal(a, b) for a, b in zip(fast.contributions, ref.contributions))
    assert len(fast.contributions) == len(ref.contributions)
    assert fast.singular_values == ref.singular_values
    assert (fast.damping, fast.singular, fast.task_scale) == (
        ref.damping, ref.singular, ref.task_scale)


def both(jacobians, velocities, **options):
    """Solve with the fast path and with TaskPrioritySolver; return (fast, ref, solver)."""
    solver = ClosedFormTaskPrioritySolver(**options)
    fast = solver.solve(jacobians, velocities)
    ref = TaskPrioritySolver(solver.rank_tolerance).solve(jacobians, velocities)
    return fast, ref, solver


# Everywhere on the seed's arm ------------------------------------------------------------

@given(angles, ee_velocity, rate, convention)
def test_equals_task_priority_solver_at_any_configuration(q, v, ydot, conv):
    j1, j2 = STACKS[conv].jacobians(q)
    fast, ref, _ = both([j1, j2], [v, np.array([ydot])])
    assert_same_solution(fast, ref)


@given(arrays(np.float64, 3, elements=st.floats(0.1, 3.0)), angles, ee_velocity, rate)
def test_equals_task_priority_solver_for_any_link_lengths(lengths, q, v, ydot):
    arm = PlanarArm(tuple(lengths))
    j1, j2 = TaskStack(arm, ee_and_height_tasks(arm)).jacobians(q)
    fast, ref, _ = both([j1, j2], [v, np.array([ydot])])
    assert_same_solution(fast, ref)


@given(arrays(np.float64, (2, 3), elements=st.floats(-10.0, 10.0)),
       arrays(np.float64, (1, 3), elements=st.floats(-10.0, 10.0)),
       ee_velocity, rate, st.floats(-6.0, 6.0))
def test_equals_task_priority_solver_for_any_jacobians_of_the_seed_shape(j1, j2, v, ydot,
                                                                        exponent):
    # Any task pair of these dimensions (other tasks, other coordinates), at any scale.
    scale = 10.0 ** exponent
    fast, ref, _ = both([scale * j1, j2], [v, np.array([ydot])])
    assert_same_solution(fast, ref)


@given(angles, ee_velocity, rate, convention)
def test_equals_the_numpy_transcription_of_eq4_wherever_both_levels_have_rank(q, v, ydot,
                                                                             conv):
    j1, j2 = STACKS[conv].jacobians(q)
    # Both levels have rank, with the documented conditioning (|J1|_F / sigma_min(J1))
    # (|J2| / sigma(J2 P1)) measured here with numpy well inside the closed form's limit: there
    # the closed form must answer (no fallback), and equal the textbook formula.
    p1 = np.eye(3) - np.linalg.pinv(j1) @ j1
    sigma1, sigma2 = np.linalg.svd(j1, compute_uv=False).min(), np.linalg.norm(j2 @ p1)
    assume(np.linalg.norm(j1) * np.linalg.norm(j2)
           < 0.5 * DEFAULT_CONDITION_LIMIT * sigma1 * sigma2)
    solver = ClosedFormTaskPrioritySolver()
    fast = solver.solve([j1, j2], [v, np.array([ydot])])
    assert solver.fast_solves == 1 and solver.fallback_solves == 0
    reference = eq4_by_numpy(j1, j2, v, np.array([ydot]))
    assert np.linalg.norm(fast.qdot - reference) <= RTOL * np.linalg.norm(reference)


def test_the_seeds_configurations_take_the_fast_path():
    solver = ClosedFormTaskPrioritySolver()
    for q in ([0.2, 0.9, -0.6], [0.233, 0.307, 1.387], [0.6, 0.2, 1.2], [PI / 4, PI / 2, 0.0]):
        for conv, stack in STACKS.items():
            j1, j2 = stack.jacobians(np.array(q))
            before = solver.fast_solves
            fast = solver.solve([j1, j2], [np.array([0.1, -0.2]), np.array([0.3])])
            assert solver.fast_solves == before + 1, (q, conv)
            assert_same_solution(fast, TaskPrioritySolver().solve(
                [j1, j2], [np.array([0.1, -0.2]), np.array([0.3])]))
    assert solver.fallback_solves == 0


# At and near the singularities --------------------------------------------------------------

def third_link_vertical(q, delta):
    return np.array([q[0], q[1], math.copysign(PI / 2, q[2]) + delta])


def first_two_aligned(q, delta):
    folded = PI if q[2] > 0.0 else 0.0  # links 1 and 2 in line, stretched or folded
    return np.array([q[0], q[0] + folded + delta, q[2]])


def stretched(q, delta):
    return np.array([q[0], q[0] + delta, q[0] - 0.5 * delta])  # J1 loses rank


SINGULAR_SETS = {'third_link_vertical': third_link_vertical,
                 'first_two_aligned': first_two_aligned, 'stretched': stretched}


@pytest.mark.parametrize('singular_set', sorted(SINGULAR_SETS))
@given(angles, offset, ee_velocity, rate, convention)
def test_equals_task_priority_solver_at_and_near_singularities(singular_set, q, delta, v,
                                                               ydot, conv):
    q = SINGULAR_SETS[singular_set](q, delta)
    j1, j2 = STACKS[conv].jacobians(q)
    fast, ref, solver = both([j1, j2], [v, np.array([ydot])])
    assert_same_solution(fast, ref)
    if solver.fallback_solves:
        assert_identical(fast, ref)


@pytest.mark.parametrize('singular_set', sorted(SINGULAR_SETS))
@given(angles, st.floats(1.0, 4.0), st.sampled_from((-1.0, 1.0)), ee_velocity, rate,
       convention)
def test_equals_task_priority_solver_at_the_edge_of_the_fallback_band(singular_set, q, k, sign,
                                                                      v, ydot, conv):
    # Offsets 1e-1 .. 1e-4 put the conditioning around the limit, where the closed form's
    # rounding (about eps times the conditioning) is largest.
    j1, j2 = STACKS[conv].jacobians(SINGULAR_SETS[singular_set](q, sign * 10.0 ** -k))
    fast, ref, _ = both([j1, j2], [v, np.array([ydot])])
    assert_same_solution(fast, ref)


@pytest.mark.parametrize('singular_set', sorted(SINGULAR_SETS))
def test_the_path_changes_next_to_each_singular_set_and_the_answer_does_not(singular_set):
    v, ydot = np.array([0.3, -0.2]), np.array([0.5])
    solver = ClosedFormTaskPrioritySolver()
    reference = TaskPrioritySolver()
    paths = []
    for k in range(0, 17):
        q = SINGULAR_SETS[singular_set](np.array([0.3, 1.1, 0.7]), 10.0 ** -k if k < 16 else 0.0)
        j1, j2 = STACKS['absolute'].jacobians(q)
        before = solver.fast_solves
        fast = solver.solve([j1, j2], [v, ydot])
        ref = reference.solve([j1, j2], [v, ydot])
        assert_same_solution(fast, ref)
        fast_path = solver.fast_solves > before
        if not fast_path:
            assert_identical(fast, ref)
        paths.append(fast_path)
    # Far from the set the closed form answers, next to it the SVD does, and once only.
    assert paths[0] and not paths[-1]
    assert paths == sorted(paths, reverse=True), paths


@pytest.mark.parametrize('j1, j2', [
    ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[1.0, 1.0, 0.0]]),   # J2 P1 = 0 exactly
    ([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0]], [[0.0, 0.0, 1.0]]),   # J1 of rank 1
    ([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]]),   # J1 = 0
    ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[0.0, 0.0, 0.0]]),   # J2 = 0
    ([[1.0, 0.0, 0.0], [0.0, 1e-9, 0.0]], [[0.0, 0.0, 1.0]]),  # sigma_min(J1) = tolerance
    ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[0.0, 1.0, 1.5e-9]]),  # sigma(J2 P1) in the band
])
def test_at_exact_singularities_the_same_truncated_answer(j1, j2):
    v, ydot = np.array([0.3, -0.2]), np.array([0.5])
    fast, ref, solver = both([np.array(j1), np.array(j2)], [v, ydot])
    assert solver.fallback_solves == 1 and solver.fast_solves == 0
    assert_identical(fast, ref)
    assert fast.singular == (min(ref.singular_values) <= DEFAULT_RANK_TOLERANCE)
    assert np.all(np.isfinite(fast.qdot))


def test_the_seeds_algorithmic_singularities_are_truncated_as_by_the_svd():
    v, ydot = np.array([0.3, -0.2]), np.array([0.5])
    for q in [(0.3, 1.1, PI / 2), (0.4, 0.4, 1.2), (0.0, 0.0, PI / 2), (-2.0, 0.7, -PI / 2)]:
        j1, j2 = STACKS['absolute'].jacobians(np.array(q))
        fast, ref, solver = both([j1, j2], [v, ydot])
        assert solver.fallback_solves == 1
        assert_identical(fast, ref)
        assert fast.singular
        assert np.allclose(j1 @ fast.qdot, v, atol=1e-12)


def test_the_fallback_band_follows_the_rank_tolerance_and_the_condition_limit():
    j1 = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    v, ydot = np.array([0.3, -0.2]), np.array([0.5])
    for tol in (1e-9, 1e-6, 1e-3):
        floor = NEAR_SINGULAR_FACTOR * tol
        for sigma2, fast_path in ((0.5 * floor, False), (floor, False), (2.0 * floor, True)):
            j2 = np.array([[0.0, 0.0, sigma2]])
            fast, ref, solver = both([j1, j2], [v, ydot], rank_tolerance=tol,
                                     condition_limit=1e12)
            assert (solver.fast_solves == 1) == fast_path, (tol, sigma2)
            assert_same_solution(fast, ref)
    # (|J1|_F / sigma1) (|J2| / sigma2) = sqrt(2) * 1 / 1e-2 ~ 141: inside 1e3, outside 1e2.
    j2 = np.array([[1.0, 0.0, 1e-2]])
    for limit, fast_path in ((DEFAULT_CONDITION_LIMIT, True), (1e2, False)):
        fast, ref, solver = both([j1, j2], [v, ydot], condition_limit=limit)
        assert (solver.fast_solves == 1) == fast_path, limit
        assert_same_solution(fast, ref)


# Other shapes and bad input go to the general solver -------------------------------------

def test_other_shapes_fall_back_to_the_general_solver():
    v, ydot = np.array([0.3, -0.2]), np.array([0.5])
    arm4 = PlanarArm((1.0, 0.8, 0.6, 0.4))
    four = [t.jacobian(np.array([0.3, 1.0, -0.4, 0.9]))
            for t in (LinkTipPosition(arm4, 4), LinkTipHeight(arm4, 2))]
    j1, j2 = STACKS['absolute'].jacobians(np.array([0.2, 0.9, -0.6]))
    cases = [
        (four, [v, ydot]),                                        # four joints
        ([j1, np.vstack((j2, j2[:, ::-1]))], [v, np.array([0.5, 0.1])]),  # 2-D secondary
        ([j1, j2], [v.tolist(), ydot.tolist()]),                   # lists, not arrays
        ([j1.tolist(), j2.tolist()], [v, ydot]),
        ([j1, j2[0]], [v, 0.5]),                                   # a row and a scalar
        ([j1, j2.astype(np.float32)], [v, ydot]),                  # float32 (converted)
    ]
    for jacobians, velocities in cases:
        solver = ClosedFormTaskPrioritySolver()
        fast = solver.solve(jacobians, velocities)
        ref = TaskPrioritySolver().solve(jacobians, velocities)
        assert_same_solution(fast, ref)


def test_integer_jacobians_take_the_fast_path_and_agree():
    j1, j2 = np.array([[1, 2, 0], [0, 1, 1]]), np.array([[1, 0, 1]])
    fast, ref, solver = both([j1, j2], [np.array([1, 2]), np.array([3])])
    assert solver.fast_solves == 1
    assert_same_solution(fast, ref)


@pytest.mark.parametrize('velocities, message', [
    ([[math.nan, 0.0], [0.0]], 'non-finite'),
    ([[0.0, 0.0], [math.inf]], 'non-finite'),
    ([[0.0, 0.0, 0.0], [0.0]], 'does not fit'),
])
def test_bad_inputs_raise_the_general_solvers_errors(velocities, message):
    j1, j2 = STACKS['absolute'].jacobians(np.array([0.2, 0.9, -0.6]))
    velocities = [np.asarray(x, dtype=float) for x in velocities]
    with pytest.raises(ValueError, match=message):
        ClosedFormTaskPrioritySolver().solve([j1, j2], velocities)


def test_non_finite_jacobians_and_wrong_level_counts_raise_as_the_general_solver():
    j1, j2 = STACKS['absolute'].jacobians(np.array([0.2, 0.9, -0.6]))
    v, ydot = np.array([0.3, -0.2]), np.array([0.5])
    bad = j1.copy()
    bad[0, 1] = math.inf
    with pytest.raises(ValueError, match='non-finite'):
        ClosedFormTaskPrioritySolver().solve([bad, j2], [v, ydot])
    with pytest.raises(ValueError, match='2 priority levels, got 3'):
        ClosedFormTaskPrioritySolver().solve([j1, j2, j2], [v, ydot, ydot])
    # Finite but huge: the fast path must not overflow into a wrong answer.
    fast, ref, _ = both([j1 * 1e200, j2 * 1e-200], [v, ydot])
    assert_identical(fast, ref)


def test_options_are_checked_and_the_name_is_the_methods():
    assert ClosedFormTaskPrioritySolver().name == make_solver('task_priority').name
    for options in ({'condition_limit': 0.5}, {'condition_limit': math.inf},
                    {'rank_tolerance': -1.0}, {'rank_tolerance': math.nan}):
        with pytest.raises(ValueError, match=next(iter(options))):
            ClosedFormTaskPrioritySolver(**options)


def test_it_is_core_code_that_never_imports_ros():
    code = ('import sys; import robotics2_ros.core.solvers.closed_form_ik; '
            'sys.exit(sorted(m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "std_msgs", "sensor_msgs")) or 0)')
    result = subprocess.run([sys.executable, '-c', code], cwd=Path(__file__).resolve().parents[1],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
