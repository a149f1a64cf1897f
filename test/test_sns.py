"""SNS (saturation in the null space) against a linear program, least-squares oracles and numpy.

Stacks are random planar arms (2 to 10 links, relative joint angles as joint_states report
them) with up to four levels of tasks: a link tip's position, one coordinate of it, or a link's
absolute angle (the sum of the joint angles up to it, a row of ones).  Boxes are of three kinds:
symmetric (0 inside), shifted (any interval: a joint past a position limit must move back) and
small ones around a random velocity (acceleration bounds of a moving arm at 1 kHz); the last two
mostly exclude 0.

Oracles, none of them the code under test (which is numpy only, no scipy):

* ``scipy.optimize.linprog`` (HiGHS): the largest scale of a level, max s s.t. J_k qdot = s xdot_k
  with the levels above held at what the command gives them, inside the box (infeasible: no
  s >= 0 fits);
* ``scipy.optimize.lsq_linear`` (BVLS) for the first level's least-squares fallback, and, for
  lower levels on arms of at most 4 joints, the least-squares optimum by enumerating every face
  of the box (``least_squares_by_faces``, numpy: exact, as the optimum set has a vertex that is
  the unique least-squares point of its face);
* the recursive formula with ``numpy.linalg.pinv`` where the box does not bind.

The box is checked without leaning on the solver's final clip: ``solve`` raises
``FloatingPointError`` where its command was outside by more than rounding (2e-12 relative), so
every property test below also checks that, and
``test_a_command_outside_the_box_is_refused_not_clipped`` checks the refusal itself.
"""

import itertools

from hypothesis import assume, event, example, given, settings
from hypothesis import strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.optimize import linprog, lsq_linear

from robotics2_ros.core.arms.planar import PlanarArm, relative_to_absolute_map
from robotics2_ros.core.solvers.sns import SaturationInNullSpaceSolver

SNS = SaturationInNullSpaceSolver()
KINDS = ('position', 'position_x', 'position_y', 'orientation')
BOXES = ('symmetric', 'shifted', 'acceleration')
# Projected Jacobians with a smallest singular value below this are left out of exactness
# checks: next to a singularity the pseudoinverse is exact only up to eps / sigma.
WELL_CONDITIONED = 1e-2
# The issue-16 case: the old SNS returned (0.5, 0, 0), scale 0, and J qdot = (-1, 1).
ISSUE_16 = ([np.array([[-2.0, 2.0, -2.0], [2.0, 0.0, 2.0]])], [np.array([2.0, 1.0])],
            np.array([0.5, -1.5, -1.0]), np.array([1.5, 0.5, 0.5]))


def task_jacobian(arm, theta, kind, link):
    """Jacobian w.r.t. relative joint angles theta, built from the absolute-angle Jacobian."""
    n = arm.num_joints
    if kind == 'orientation':
        row = np.zeros((1, n))
        row[0, :link] = 1.0
        return row
    jac = arm.link_tip_jacobian(np.cumsum(theta), link) @ relative_to_absolute_map(n)
    return {'position': jac, 'position_x': jac[:1], 'position_y': jac[1:]}[kind]


@st.composite
def stacks(draw, max_levels=4, boxes=('symmetric',), kinds=KINDS, max_joints=10):
    n = draw(st.integers(2, max_joints))
    arm = PlanarArm(tuple(draw(st.lists(st.floats(0.2, 1.5), min_size=n, max_size=n))))
    # No subnormal Jacobian entries: np.linalg.pinv (the oracle) fails to converge on them.
    angle = st.floats(-3.0, 3.0).map(lambda t: 0.0 if abs(t) < 1e-200 else t)
    theta = np.array(draw(st.lists(angle, min_size=n, max_size=n)))
    jacs, vels = [], []
    for _ in range(draw(st.integers(1, max_levels))):
        kind = draw(st.sampled_from(kinds))
        jac = task_jacobian(arm, theta, kind, draw(st.integers(1, n)))
        jacs.append(jac)
        vels.append(np.array(draw(st.lists(st.floats(-2.0, 2.0), min_size=jac.shape[0],
                                           max_size=jac.shape[0]))))

    def floats(lo, hi):
        return np.array(draw(st.lists(st.floats(lo, hi), min_size=n, max_size=n)))

    box = draw(st.sampled_from(boxes))
    if box == 'shifted':
        lower = floats(-2.0, 2.0)
        return jacs, vels, lower, lower + floats(0.0, 2.0)
    if box == 'acceleration':
        # |qdot - qdot_prev| <= a dt around a moving joint: excludes 0 where |qdot_prev| > a dt.
        centre, half = floats(-2.0, 2.0), draw(st.floats(1e-3, 0.2))
        return jacs, vels, centre - half, centre + half
    return jacs, vels, -floats(1e-3, 2.0), floats(1e-3, 2.0)


def recursive_by_numpy(jacs, vels):
    """Recursive task priority by definition (np.linalg.pinv); sigma_min of each J_k P_{k-1}.

    SNS holds every level, so these P_{k-1} are its projectors too.
    """
    n = jacs[0].shape[1]
    qdot = np.zeros(n)
    projector = np.eye(n)
    sigmas = []
    for k, (jac, vel) in enumerate(zip(jacs, vels)):
        projected = jac @ projector
        sigmas.append(np.linalg.svd(projected, compute_uv=False).min()
                      if projected.shape[0] <= n else 0.0)
        qdot = qdot + np.linalg.pinv(projected) @ (vel - jac @ qdot)
        augmented = np.vstack(jacs[:k + 1])
        projector = np.eye(n) - np.linalg.pinv(augmented) @ augmented
    return qdot, sigmas


def conditioned(sigmas):
    """Tell whether no level is nearly (but not exactly) singular.

    A level with sigma_min between the solver's rank tolerance (1e-9) and ~1e-3 is inverted,
    and its rounding, amplified by 1 / sigma, leaks into the levels above beyond 1e-9: such
    stacks are left out of the exactness checks.
    """
    return all(s > WELL_CONDITIONED or s < 1e-12 for s in sigmas)


def in_box(qdot, lower, upper, tol):
    return bool(np.all(qdot >= lower - tol) and np.all(qdot <= upper + tol))


def held_rows(jacs, qdot, k):
    """Return (A, t): the levels above k held where the command puts them, A qdot = t."""
    if not k:
        return np.zeros((0, jacs[0].shape[1])), np.zeros(0)
    above = np.vstack(jacs[:k])
    return above, above @ qdot


def max_scale_by_lp(jac, vel, held, lower, upper):
    """Optimum of max s s.t. J qdot = s xdot, held rows, box, 0 <= s <= 1 (HiGHS); None: none."""
    n = jac.shape[1]
    above, values = held
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    a_eq = np.vstack((np.hstack((jac, -vel[:, None])),
                      np.hstack((above, np.zeros((above.shape[0], 1))))))
    result = linprog(cost, A_eq=a_eq, b_eq=np.concatenate((np.zeros(jac.shape[0]), values)),
                     bounds=list(zip(lower, upper)) + [(0.0, 1.0)], method='highs',
                     options={'primal_feasibility_tolerance': 1e-10,
                              'dual_feasibility_tolerance': 1e-10})
    assert result.status in (0, 2), result.message
    return result.x[-1] if result.status == 0 else None


def least_squares_by_faces(jac, vel, held, lower, upper):
    """Return min |J qdot - xdot| s.t. held rows and the box, by every face of the box (n <= 4).

    Per face (each joint at its lower bound, its upper bound or free), the minimum-norm
    least-squares point of the free joints under the held rows; the smallest residual of those
    inside the box.  The optimum set (a polytope) has a vertex, and a vertex is the unique
    least-squares point of the face it lies inside: so the enumeration meets the optimum.
    """
    above, values = held
    best = np.inf
    for face in itertools.product((-1, 0, 1), repeat=jac.shape[1]):
        face = np.array(face)
        fixed, free = face != 0, face == 0
        qdot = np.where(face < 0, lower, upper).astype(float)
        rhs = values - above[:, fixed] @ qdot[fixed]
        if free.any():
            rows = above[:, free]
            particular = np.linalg.lstsq(rows, rhs, rcond=None)[0] if rows.size else (
                np.zeros(free.sum()))
            if rows.size and np.abs(rows @ particular - rhs).max() > 1e-9:
                continue
            if rows.size:
                _, s, vt = np.linalg.svd(rows)
                null = vt[int(np.count_nonzero(s > 1e-10)):].T
            else:
                null = np.eye(free.sum())
            task = jac[:, free]
            goal = vel - jac[:, fixed] @ qdot[fixed] - task @ particular
            z = np.linalg.lstsq(task @ null, goal, rcond=None)[0] if null.size else []
            qdot[free] = particular + (null @ z if null.size else 0.0)
        elif rhs.size and np.abs(rhs).max() > 1e-9:
            continue
        if in_box(qdot, lower, upper, 1e-9):
            best = min(best, float(np.linalg.norm(jac @ qdot - vel)))
    return best


def least_squares_oracle(jac, vel, held, lower, upper):
    """Return the fallback's least-squares optimum, None where no oracle applies (k > 0, n > 4)."""
    if not held[0].shape[0]:
        # lsq_linear wants lower < upper: a zero-width bound fixes its joint.
        qdot, free = lower.astype(float), lower < upper
        if free.any():
            goal = vel - jac[:, ~free] @ qdot[~free]
            qdot[free] = lsq_linear(jac[:, free], goal, (lower[free], upper[free]),
                                    method='bvls', tol=1e-14).x
        return float(np.linalg.norm(jac @ qdot - vel))
    if jac.shape[1] <= 4:
        return least_squares_by_faces(jac, vel, held, lower, upper)
    return None


def uniform_scale(jac, vel, lower, upper):
    """Largest s in [0, 1] with s J# xdot inside the box, None where there is none."""
    direction = np.linalg.pinv(jac) @ vel
    grid = []
    for d, lo, hi in zip(direction, lower, upper):
        if d == 0.0:
            if not lo <= 0.0 <= hi:
                return None
            continue
        grid.append(sorted((lo / d, hi / d)))
    start = max([0.0] + [g[0] for g in grid])
    end = min([1.0] + [g[1] for g in grid])
    return end if start <= end else None


@settings(max_examples=300, deadline=None)
@given(stacks(boxes=BOXES))
@example(ISSUE_16)
def test_every_level_is_a_nonnegative_multiple_of_its_task_or_its_least_squares_fallback(stack):
    jacs, vels, lower, upper = stack
    sol = SNS.solve(jacs, vels, lower, upper)  # raises where the command left the box
    assert in_box(sol.qdot, lower, upper, 0.0)
    sigmas = recursive_by_numpy(jacs, vels)[1]
    assume(conditioned(sigmas))
    size = 1.0 + max(np.max(np.abs(c)) for c in sol.contributions)
    n = jacs[0].shape[1]
    for k, (jac, vel) in enumerate(zip(jacs, vels)):
        below = np.sum(sol.contributions[k + 1:], axis=0) if k + 1 < len(jacs) else np.zeros(n)
        # Whatever the levels below add is invisible to level k, kept or not (strict priority).
        assert_allclose(jac @ below, 0.0, atol=1e-9 * size, rtol=0.0)
        if sigmas[k] <= WELL_CONDITIONED:
            continue
        held = held_rows(jacs, sol.qdot, k)
        optimum = max_scale_by_lp(jac, vel, held, lower, upper)
        scale = sol.task_scale[k]
        event('box without 0' if not in_box(np.zeros(n), lower, upper, 0.0) else 'box with 0')
        event('least squares' if sol.least_squares[k] else 's = 1' if scale == 1.0 else
              's = 0' if scale == 0.0 else '0 < s < 1')
        if not sol.least_squares[k]:
            assert 0.0 <= scale <= 1.0
            assert_allclose(jac @ sol.qdot, scale * vel, atol=1e-9 * size, rtol=0.0)
            assert optimum is not None and scale <= optimum + 1e-9
        else:
            # No s >= 0 fits: the LP must agree, and the task error is the least possible.
            assert scale == 0.0 and optimum is None
            best = least_squares_oracle(jac, vel, held, lower, upper)
            if best is not None:
                assert np.linalg.norm(jac @ sol.qdot - vel) <= best + 1e-9


@settings(max_examples=300, deadline=None)
@given(stacks(max_levels=1, boxes=BOXES, kinds=KINDS[1:]))
def test_a_one_dimensional_first_level_reaches_the_lp_optimum(stack):
    # Where greedy SNS reaches the optimum: a 1-D task on the whole joint space.  From any point
    # of the box on the scaled family (q_0 = 0 where the box holds it, else the exact path's
    # q0), every joint moves towards the bound that helps the task, is saturated there when it
    # reaches it, and the others speed up: the water-filling order, which ends with every joint
    # at its helping bound (or s = 1), the LP optimum.
    jacs, vels, lower, upper = stack
    jac, vel = jacs[0], vels[0]
    # The greedy stops saturating once the joints left move the task less than 1e-6 of the
    # whole (MIN_SATURATED_CONDITION): their share of the optimum is then left out.
    left = np.abs(jac[0])[np.abs(jac[0]) > 0.0]
    # A zero row has no authority: SNS meets its projection onto range(J) (nothing), the LP
    # only s = 0; the guarantee is up to the rank (module docstring), so rank 1 here.
    # (numerically: sigma = |J| above the rank tolerance, by a margin).
    assume(np.linalg.norm(jac) > 1e-6 and left.min() > 1e-6 * np.linalg.norm(jac))
    sol = SNS.solve(jacs, vels, lower, upper)
    optimum = max_scale_by_lp(jac, vel, held_rows(jacs, sol.qdot, 0), lower, upper)
    assert sol.least_squares[0] == (optimum is None)
    if optimum is not None:
        assert abs(sol.task_scale[0] - optimum) <= 1e-9
        assert_allclose(jac @ sol.qdot, sol.task_scale[0] * vel, atol=1e-9, rtol=0.0)


@settings(max_examples=150, deadline=None)
@given(stacks(max_levels=1, boxes=BOXES))
@example(([np.array([[0.54030231, 0.0, 0.0, 0.0, 0.0, 0.0]])], [np.array([0.001])],
          -np.ones(6), np.array([0.001, 1.0, 1.0, 1.0, 1.0, 1.0])))
def test_first_level_scale_is_at_least_the_uniform_scale(stack):
    # Basic SNS is not always LP-optimal: it saturates greedily.  What it guarantees is (i) never
    # more than the optimum (above) and (ii) never less than scaling J# xdot uniformly into the
    # box (its first trial), where some factor in [0, 1] does that; the example once came out
    # 1e-9 above the optimum, from the box widened by its rounding slack.
    jacs, vels, lower, upper = stack
    jac, vel = jacs[0], vels[0]
    assume(np.linalg.svd(jac, compute_uv=False).min() > WELL_CONDITIONED)
    uniform = uniform_scale(jac, vel, lower, upper)
    assume(uniform is not None)
    sol = SNS.solve(jacs, vels, lower, upper)
    assert not sol.least_squares[0]
    assert sol.task_scale[0] >= uniform - 1e-9
    assert sol.task_scale[0] <= max_scale_by_lp(jac, vel, held_rows(jacs, sol.qdot, 0),
                                                lower, upper) + 1e-9
    assert_allclose(jac @ sol.qdot, sol.task_scale[0] * vel, atol=1e-9, rtol=0.0)


@given(stacks())
def test_without_bounds_or_where_the_recursive_solution_fits_sns_returns_it(stack):
    jacs, vels, lower, upper = stack
    reference, sigmas = recursive_by_numpy(jacs, vels)
    assume(min(sigmas) > WELL_CONDITIONED)
    scale = 1.0 + np.max(np.abs(reference))
    unbounded = SNS.solve(jacs, vels)
    assert_allclose(unbounded.qdot, reference, atol=1e-9 * scale, rtol=0.0)
    assert unbounded.task_scale == (1.0,) * len(jacs)
    assert_allclose(unbounded.singular_values, sigmas, rtol=1e-9, atol=1e-12)
    # Widen the drawn box until the reference fits it: SNS must then return the reference.
    lower = np.minimum(lower, reference)
    upper = np.maximum(upper, reference)
    sol = SNS.solve(jacs, vels, lower, upper)
    assert_allclose(sol.qdot, reference, atol=1e-9 * scale, rtol=0.0)
    assert sol.task_scale == (1.0,) * len(jacs)


@given(stacks())
def test_primary_task_is_exact_wherever_its_minimum_norm_solution_fits(stack):
    jacs, vels, lower, upper = stack
    j1 = jacs[0]
    sigmas = recursive_by_numpy(jacs, vels)[1]
    assume(sigmas[0] > WELL_CONDITIONED and conditioned(sigmas))
    primary = np.linalg.pinv(j1) @ vels[0]
    assume(in_box(primary, lower, upper, 0.0))
    sol = SNS.solve(jacs, vels, lower, upper)
    assert sol.task_scale[0] == 1.0
    assert_allclose(j1 @ sol.qdot, vels[0], atol=1e-9, rtol=0.0)


def test_the_issue_16_box_without_zero_gives_the_lp_optimum_by_hand():
    # The LP optimum is 1/3: J q = (2/3, 1/3) needs q1 + q3 = 1/6 and -q1 + q2 - q3 = 1/3, so
    # q2 = 1/2 (its upper bound) with q1 in [0.5, 1.5]; s > 1/3 would need q2 > 1/2.
    jacs, vels, lower, upper = ISSUE_16
    sol = SNS.solve(jacs, vels, lower, upper)
    assert not sol.least_squares[0]
    assert_allclose(sol.task_scale, [1.0 / 3.0], atol=1e-12, rtol=0.0)
    assert_allclose(jacs[0] @ sol.qdot, vels[0] / 3.0, atol=1e-12, rtol=0.0)
    assert in_box(sol.qdot, lower, upper, 0.0)


def test_a_task_that_the_box_cannot_hold_still_takes_its_least_squares_by_hand():
    # Joint 1 must move at >= 0.5 (back from past a limit), J = [1 1] wants +1 but joint 2 can
    # only go from -2 to -1.8: the task moves at q1 + q2 <= 1 - 1.8 < 0 whatever the command,
    # so no s >= 0 fits.  The closest to +1: q1 = 1 (its upper bound), q2 = -1.8, J q = -0.8.
    sol = SNS.solve([[[1.0, 1.0]]], [[1.0]], [0.5, -2.0], [1.0, -1.8])
    assert sol.least_squares == (True,) and sol.task_scale == (0.0,)
    assert_allclose(sol.qdot, [1.0, -1.8], atol=1e-15, rtol=0.0)


def test_a_command_outside_the_box_is_refused_not_clipped(monkeypatch):
    # The final clip removes rounding only: a level that left the box is a defect, and the
    # control law turns the error into a held command with its message.
    solve_level = SaturationInNullSpaceSolver._level

    def outside(self, *args):
        scale, qdot, fallback = solve_level(self, *args)
        return scale, qdot + 1e-9, fallback

    monkeypatch.setattr(SaturationInNullSpaceSolver, '_level', outside)
    with pytest.raises(FloatingPointError, match='outside the box'):
        SaturationInNullSpaceSolver().solve([[[1.0, 1.0]]], [[2.0]], [-0.5, -0.5], [0.5, 0.5])


def test_saturating_one_joint_meets_the_task_by_hand():
    # J = [1 1], xdot = 2: minimum norm (1, 1) breaks |qdot_1| <= 0.5; SNS fixes joint 1 at
    # 0.5 and joint 2 takes the rest, 1.5, unscaled.
    sol = SNS.solve([[[1.0, 1.0]]], [[2.0]], [-0.5, -10.0], [0.5, 10.0])
    assert_allclose(sol.qdot, [0.5, 1.5], atol=1e-15, rtol=0.0)
    assert sol.task_scale == (1.0,)


def test_task_scaled_when_saturation_is_not_enough_by_hand():
    # Both joints within 0.5: 0.5 + 0.5 = 1 of the 2 asked, scale 0.5 (also the LP optimum).
    sol = SNS.solve([[[1.0, 1.0]]], [[2.0]], [-0.5, -0.5], [0.5, 0.5])
    assert_allclose(sol.qdot, [0.5, 0.5], atol=1e-15, rtol=0.0)
    assert_allclose(sol.task_scale, [0.5], atol=1e-15, rtol=0.0)


def test_joint_past_its_limit_is_pushed_back_while_the_task_holds_by_hand():
    # Joint 1 must move at >= 0.2 rad/s (back from past a limit), the task J = [1 1] wants 0:
    # joint 2 compensates with -0.2.
    sol = SNS.solve([[[1.0, 1.0]]], [[0.0]], [0.2, -1.0], [1.0, 1.0])
    assert_allclose(sol.qdot, [0.2, -0.2], atol=1e-15, rtol=0.0)
    assert sol.task_scale == (1.0,)


def test_secondary_scaled_then_a_third_level_held_still_by_hand():
    # Primary qdot_1 = 0.4 (exact); secondary qdot_2 = 3 needs scale 1/3 under |qdot_2| <= 1;
    # the third, qdot_2 + qdot_3 = -5 s, is left only qdot_3 >= -1 with qdot_2 = 1 fixed above:
    # no s > 0 fits, but s = 0 does (qdot_3 = -1), so the third task is held still.  The old
    # SNS dropped it with qdot_3 = 0: the third task then moved at +1, against the -5 asked.
    jacs = [[[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]], [[0.0, 1.0, 1.0]]]
    sol = SNS.solve(jacs, [[0.4], [3.0], [-5.0]], [-1.0] * 3, [1.0] * 3)
    assert_allclose(sol.qdot, [0.4, 1.0, -1.0], atol=1e-15, rtol=0.0)
    assert_allclose(sol.task_scale, [1.0, 1.0 / 3.0, 0.0], atol=1e-15, rtol=0.0)
    assert sol.least_squares == (False, False, False)
    assert_allclose(sol.contributions[2], [0.0, 0.0, -1.0], atol=1e-15, rtol=0.0)


def test_bad_boxes_are_refused():
    with pytest.raises(ValueError, match='shape'):
        SNS.solve([[[1.0, 1.0]]], [[1.0]], [-1.0], [1.0])
    with pytest.raises(ValueError, match='lower > upper'):
        SNS.solve([[[1.0, 1.0]]], [[1.0]], [1.0, -1.0], [0.0, 1.0])
    with pytest.raises(ValueError, match='NaN'):
        SNS.solve([[[1.0, 1.0]]], [[1.0]], [np.nan, -1.0], [0.0, 1.0])


# A 10-link, 4-level draw where the saturations at levels 2 and 4 pick joints with little
# freedom left (small Pbar_jj): rounding in Pbar, divided by Pbar_jj, leaked 1.2e-8 into the
# primary task before the saturation direction was taken back into range(P_{k-1}).
LEAK_JACOBIANS = [[[-4.739940393565184, -4.384436374640291, -3.510696159730813,
    -2.8723320300173727, -1.4118439032048822, -1.7090060309158308, -0.847844017270249,
    -1.3196682077760926, 0.0, 0.0]], [[-4.756027604631843, -4.400523585706951,
    -3.5267833707974723, -2.888419241084032, -1.4279311142715412, -1.7250932419824898,
    -0.8639312283369083, -1.3357554188427518, -0.016087211066659224, 0.575095049737087],
    [-1.6828609394570744, -1.4733887528473706, -1.5491418729983395, -2.2565685548610643,
    -2.1827014701838787, -2.5555798542036765, -2.80285417975256, -1.4505416334083114,
    -1.0534689903202787, -0.8427458966675588]], [[1.1199932402954855, 1.3294654269051893,
    1.2537123067542204, 0.5462856248914955, 0.6201527095686813, 0.2472743255488836, 0.0, 0.0, 0.0,
    0.0]], [[-3.4202721857890914, -3.0647681668641984, -2.19102795195472, -1.55266382224128,
    -0.0921756954287895, -0.38933782313973825, 0.4718241905058435, 0.0, 0.0, 0.0]]]
LEAK_VELOCITIES = [[-0.33438431322095274], [-1.531995057000826, -1.1999483635083132], [-0.0],
    [1.4036766296709762]]
LEAK_LOWER = [-1.6237002431954197, -0.9487715252516364, -0.6353486437972019, -0.8378322972883785,
    -0.8996403536096221, -1.7743788237179328, -0.5484832530197691, -0.6708536197729027,
    -0.04054623503992186, -0.6507133897058623]
LEAK_UPPER = [0.4733336578915731, 0.7994580288813562, 0.9730525294035689, 1.3638897589893073,
    0.6392974126057763, 1.6238957245296464, 1.4625596856943517, 1.5640351073385965,
    1.5624876286825577, 1.3681214936588462]


def test_saturating_a_joint_with_little_freedom_does_not_leak_into_the_primary():
    jacs = [np.array(j) for j in LEAK_JACOBIANS]
    primary = np.linalg.pinv(jacs[0]) @ LEAK_VELOCITIES[0]
    assert in_box(primary, np.array(LEAK_LOWER), np.array(LEAK_UPPER), 0.0)
    sol = SNS.solve(jacs, LEAK_VELOCITIES, LEAK_LOWER, LEAK_UPPER)
    assert sol.task_scale[0] == 1.0 and 0.0 < min(s for s in sol.task_scale if s) < 1.0
    assert_allclose(jacs[0] @ sol.qdot, LEAK_VELOCITIES[0], atol=1e-11, rtol=0.0)


def test_a_saturation_that_leaves_the_task_nearly_singular_is_not_taken():
    # Links 3 and 4 of this arm are almost aligned: once joints 1 and 2 are saturated, what is
    # left of J has sigma_min 5e-8, and its inverse spread 7.5e-10 of rounding into the scaled
    # task.  Refusing that saturation keeps the best earlier scale, met to rounding.
    jac = np.zeros((2, 8))
    jac[:, :4] = [[0.23896699, 0.23896699, 0.23896699, 0.12017261],
                  [-0.42641306, -1.42641306, -1.67641306, -0.84304047]]
    upper = np.ones(8)
    upper[1] = 0.5
    sol = SNS.solve([jac], [[1.0, 0.0]], -np.ones(8), upper)
    assert 0.0 < sol.task_scale[0] < 1.0
    assert_allclose(jac @ sol.qdot, [sol.task_scale[0], 0.0], atol=1e-12, rtol=0.0)
