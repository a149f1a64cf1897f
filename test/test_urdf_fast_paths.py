"""The fast paths of the URDF arms' velocity IK, against independent oracles.

* A level whose Jacobian is the shared identity (a posture) is solved without a decomposition
  (its projected Jacobian is the projector of the levels above, its own pseudoinverse): checked
  against the textbook recursion with ``numpy.linalg.pinv`` (``urdf_oracles``) and against the
  general path, which the same level takes when its identity is any other array.
* Six-row levels take the Gram form (Eigen's eigenvalues and Cholesky through eigenpy, or
  numpy's eigh without it): both against the textbook recursion.
* ``SerialArm.link_jacobians`` (no poses, the base's constant placement) against the numpy
  forward kinematics of the URDF with central differences, for a base whose axes are not the
  world's.
* ``TaskPriorityControlLaw`` with ``task_priority`` on a URDF stack, and SNS with the identity
  fast path, against the same oracle.
"""

import math

import numpy as np
import pytest

from robotics2_ros.core.control_law import ControlSettings, TaskPriorityControlLaw
from robotics2_ros.core.solvers import velocity_ik
from robotics2_ros.core.solvers.sns import SaturationInNullSpaceSolver
from robotics2_ros.core.solvers.velocity_ik import (
    identity_jacobian, RecursiveTaskPrioritySolver, robust_solver)
from robotics2_ros.core.tasks.spatial import LinkTask, PostureTask, SpatialTaskStack
from robotics2_ros.ros.urdf_model import load_chain
from urdf_oracles import PANDA, textbook_task_priority, UR5, UrdfForwardKinematics


def panda_stack(tasks=('pose',)):
    chain = load_chain(PANDA.read_text(), '', 'panda_hand_tcp')
    middle = tuple(0.5 * (lim.min_position + lim.max_position) for lim in chain.limits)
    levels = [LinkTask(f't{k}', kind, 'panda_hand_tcp') for k, kind in enumerate(tasks)]
    levels.append(PostureTask('posture', chain.joint_names, middle, 0.7))
    return chain, SpatialTaskStack(chain.arm, levels)


def inside(chain, rng, margin=0.3, sigma_floor=0.05):
    """Draw q ``margin`` inside the limits where the tip's Jacobian has sigma_min > sigma_floor.

    Away from singularities any two correct evaluations agree to ~eps cond^2; next to them
    (``test_a_near_singular_six_row_level_leaves_the_gram_form_for_the_svd``) they do not.
    """
    lower = np.array([lim.min_position for lim in chain.limits]) + margin
    upper = np.array([lim.max_position for lim in chain.limits]) - margin
    while True:
        q = rng.uniform(lower, upper)
        jac = chain.arm.kinematics(q, (chain.tip_link,)).jacobians[chain.tip_link]
        if np.linalg.svd(jac, compute_uv=False).min() > sigma_floor:
            return q


def relative_error(got, ref):
    return float(np.linalg.norm(got - ref) / max(np.linalg.norm(ref), 1e-300))


def general(jacobians):
    """Return the levels with every identity replaced by a private copy: the general path."""
    return [np.eye(j.shape[0]) if j is identity_jacobian(j.shape[1]) else j for j in jacobians]


def test_the_posture_task_jacobian_is_the_shared_identity_the_solver_knows():
    chain, stack = panda_stack()
    jacobians = stack.jacobians(np.zeros(7))
    assert jacobians[1] is identity_jacobian(7)
    assert not jacobians[1].flags.writeable  # shared: nobody may write into it
    assert np.array_equal(jacobians[1], np.eye(7))


@pytest.mark.parametrize('tasks', [('pose',), ('position',), ('position_z',),
                                   ('position', 'orientation')])
def test_posture_in_the_null_space_equals_the_textbook_recursion(tasks):
    chain, stack = panda_stack(tasks)
    rng = np.random.default_rng(17)
    solver = RecursiveTaskPrioritySolver()
    # A speed bound far above any answer here: nothing scaled, but the level loop runs.
    looping = RecursiveTaskPrioritySolver(max_joint_speed=1e9)
    for _ in range(40):
        q = inside(chain, rng)
        jacobians = stack.jacobians(q)
        velocities = [rng.uniform(-0.3, 0.3, j.shape[0]) for j in jacobians[:-1]]
        velocities.append(stack.own_velocities(q)[-1])
        ref = textbook_task_priority(jacobians, velocities)
        fast = solver.solve(jacobians, velocities)  # two levels in a line
        looped = looping.solve(jacobians, velocities)  # the loop, its posture level P# = P
        slow = solver.solve(general(jacobians), velocities)  # the loop, an SVD per level
        assert relative_error(fast.qdot, ref) < 1e-10
        assert relative_error(looped.qdot, ref) < 1e-10
        assert relative_error(slow.qdot, ref) < 1e-10
        for a, b, c in zip(fast.contributions, looped.contributions, slow.contributions):
            np.testing.assert_allclose(a, c, atol=1e-12)
            np.testing.assert_allclose(b, c, atol=1e-12)
        assert looped.singular_values == fast.singular_values
        # The posture level's projected Jacobian is a projector of rank 7 - rank(above): its
        # smallest singular value is 0, as the SVD of the general path finds (to rounding).
        assert fast.singular_values[-1] == 0.0
        assert slow.singular_values[-1] < 1e-12
        np.testing.assert_allclose(fast.singular_values[:-1], slow.singular_values[:-1],
                                   rtol=1e-9)
        assert fast.singular == slow.singular


def test_posture_first_or_between_levels_equals_the_textbook_recursion():
    chain = load_chain(PANDA.read_text(), '', 'panda_hand_tcp')
    rng = np.random.default_rng(5)
    solver = RecursiveTaskPrioritySolver()
    posture = PostureTask('posture', chain.joint_names, (0.0,) * 7)
    orders = ([posture, LinkTask('pose', 'pose', 'panda_hand_tcp')],
              [LinkTask('z', 'position_z', 'panda_link4'), posture,
               LinkTask('pose', 'pose', 'panda_hand_tcp')],
              [posture])
    for tasks in orders:
        stack = SpatialTaskStack(chain.arm, tasks)
        for _ in range(10):
            q = inside(chain, rng)
            jacobians = stack.jacobians(q)
            velocities = [rng.uniform(-0.3, 0.3, j.shape[0]) for j in jacobians]
            # After a posture no freedom is left: the levels below it contribute nothing.
            # (The textbook's relative rcond would invert the rounding left in P there.)
            after = [k for k, t in enumerate(tasks) if t is posture][0] + 1
            ref = textbook_task_priority(jacobians[:after], velocities[:after])
            got = solver.solve(jacobians, velocities)
            assert relative_error(got.qdot, ref) < 1e-10
            for step in got.contributions[after:]:
                assert np.array_equal(step, np.zeros(7))


def test_posture_under_a_pose_that_takes_all_six_joints_gets_nothing_as_the_textbook():
    chain = load_chain(UR5.read_text(), '', 'tool0')
    stack = SpatialTaskStack(chain.arm, [LinkTask('pose', 'pose', 'tool0'),
                                         PostureTask('posture', chain.joint_names, (0.0,) * 6)])
    rng = np.random.default_rng(2)
    solver = RecursiveTaskPrioritySolver()
    for _ in range(20):
        q = rng.uniform(-2.0, 2.0, 6)
        jacobians = stack.jacobians(q)
        if np.linalg.svd(jacobians[0], compute_uv=False).min() < 0.05:
            continue
        velocities = [rng.uniform(-0.3, 0.3, 6), rng.uniform(-1.0, 1.0, 6)]
        got = solver.solve(jacobians, velocities)
        # The pose level alone (the textbook's relative rcond would invert the rounding left
        # in P = I - J# J = 0 if it were given the posture level too).
        ref = textbook_task_priority(jacobians[:1], velocities[:1])
        looped = RecursiveTaskPrioritySolver(max_joint_speed=1e9).solve(jacobians, velocities)
        for answer in (got, looped):
            assert relative_error(answer.qdot, ref) < 1e-10
            assert np.array_equal(answer.contributions[1], np.zeros(6))
            assert answer.singular_values[1] == 0.0 and answer.singular


def test_posture_below_a_rank_deficient_level_keeps_the_freedom_the_svd_leaves():
    # Level 1 has three rows of rank 2 (the SVD path truncates one): the posture moves in a
    # five-dimensional null space, not four.
    rng = np.random.default_rng(9)
    solver = RecursiveTaskPrioritySolver()
    for _ in range(20):
        rows = rng.normal(size=(2, 7))
        j1 = np.vstack((rows, rows[0] - 2.0 * rows[1]))
        v1 = j1 @ rng.normal(size=7)  # reachable
        v2 = rng.normal(size=7)
        jacobians = [j1, identity_jacobian(7)]
        for answer in (solver.solve(jacobians, [v1, v2]),
                       RecursiveTaskPrioritySolver(max_joint_speed=1e9).solve(jacobians,
                                                                              [v1, v2])):
            ref = textbook_task_priority(jacobians, [v1, v2])
            assert relative_error(answer.qdot, ref) < 1e-9
            assert answer.singular_values[1] == 0.0
            # The posture's share lies in the null space of j1, of dimension 5.
            np.testing.assert_allclose(j1 @ answer.contributions[1], 0.0, atol=1e-10)


def test_damped_posture_level_equals_the_damped_svd_of_the_general_path():
    chain, stack = panda_stack()
    rng = np.random.default_rng(4)
    solver = robust_solver()
    for _ in range(20):
        q = inside(chain, rng)
        jacobians = stack.jacobians(q)
        velocities = [rng.uniform(-0.3, 0.3, 6), stack.own_velocities(q)[1]]
        fast = solver.solve(jacobians, velocities)
        slow = solver.solve(general(jacobians), velocities)
        np.testing.assert_allclose(fast.qdot, slow.qdot, rtol=1e-10, atol=1e-13)
        assert fast.damping == pytest.approx(slow.damping, abs=1e-12)
        # The projector's singular values are 1 and 0: damping scales it by 1 / (1 + l^2).
        lam = fast.damping[1]
        assert lam > 0.0
        p1 = np.eye(7) - np.linalg.pinv(jacobians[0]) @ jacobians[0]
        expected = p1 @ (velocities[1] - fast.contributions[0]) / (1.0 + lam * lam)
        np.testing.assert_allclose(fast.contributions[1], expected, atol=1e-12)


@pytest.mark.parametrize('backend', ('eigenpy', 'numpy'))
def test_six_row_levels_equal_the_textbook_recursion_with_either_eigensolver(
        backend, monkeypatch):
    if backend == 'numpy':
        monkeypatch.setattr(velocity_ik, '_EIGEN_SOLVER', None)
    chain, stack = panda_stack()
    rng = np.random.default_rng(11)
    solver = RecursiveTaskPrioritySolver()
    for _ in range(30):
        q = inside(chain, rng)
        jacobians = stack.jacobians(q)
        velocities = [rng.uniform(-0.3, 0.3, 6), stack.own_velocities(q)[1]]
        got = solver.solve(jacobians, velocities)
        assert relative_error(got.qdot, textbook_task_priority(jacobians, velocities)) < 1e-10
        sigma = np.linalg.svd(jacobians[0], compute_uv=False).min()
        assert got.singular_values[0] == pytest.approx(sigma, rel=1e-9)
    if backend == 'eigenpy':
        assert velocity_ik._EIGEN_SOLVER is not None  # eigenpy comes with Pinocchio


def test_a_near_singular_six_row_level_leaves_the_gram_form_for_the_svd():
    # Two rows almost parallel: sigma_min^2 / sigma_max^2 below the Gram floor.
    rng = np.random.default_rng(1)
    j1 = rng.normal(size=(6, 7))
    j1[5] = j1[4] + 1e-5 * rng.normal(size=7)
    v1 = rng.normal(size=6)
    v2 = rng.normal(size=7)
    jacobians = [j1, identity_jacobian(7)]
    got = RecursiveTaskPrioritySolver().solve(jacobians, [v1, v2])
    assert relative_error(got.qdot, textbook_task_priority(jacobians, [v1, v2])) < 1e-8
    assert got.singular_values[0] == pytest.approx(
        np.linalg.svd(j1, compute_uv=False).min(), rel=1e-6)


def test_link_jacobians_match_the_numpy_urdf_kinematics_for_a_turned_base():
    xml = PANDA.read_text()
    oracle = UrdfForwardKinematics(xml)
    rng = np.random.default_rng(8)
    for base in ('panda_link0', 'panda_link2'):  # panda_link2's axes are not the world's
        chain = load_chain(xml, base, 'panda_hand_tcp')
        arm = chain.arm
        # Two links (joint Jacobians, then each frame's) and one (its frame Jacobian alone).
        for links in (('panda_link5', 'panda_hand_tcp'), ('panda_hand_tcp',), ('panda_link6',)):
            for _ in range(5):
                q = inside(chain, rng)
                fast = arm.link_jacobians(q, links)
                poses = arm.kinematics(q, links)
                assert len(fast) == len(links)
                for link, jac in zip(links, fast):
                    ref = oracle.jacobian(base, link, chain.joint_names, q)
                    np.testing.assert_allclose(jac, ref, atol=1e-7)
                    np.testing.assert_allclose(jac, poses.jacobians[link], atol=1e-12)


def test_link_jacobians_refuse_what_kinematics_refuses():
    chain = load_chain(PANDA.read_text(), '', 'panda_hand_tcp')
    with pytest.raises(ValueError, match='not finite'):
        chain.arm.link_jacobians(np.full(7, math.nan), ('panda_hand_tcp',))
    with pytest.raises(ValueError, match='not finite'):
        chain.arm.link_jacobians(np.array([1e308, 1e308, 0, 0, 0, 0, math.inf]),
                                 ('panda_hand_tcp',))
    with pytest.raises(ValueError, match='shape'):
        chain.arm.link_jacobians(np.zeros(6), ('panda_hand_tcp',))
    with pytest.raises(ValueError, match='not on the chain'):
        chain.arm.link_jacobians(np.zeros(7), ('panda_leftfinger',))
    assert chain.arm.check_configuration(np.full(7, 1e308)).shape == (7,)


def test_the_law_on_a_urdf_stack_answers_the_textbook_recursion():
    chain, stack = panda_stack()
    law = TaskPriorityControlLaw(stack, ControlSettings(method='task_priority',
                                                        joint_velocity_limit=50.0))
    assert type(law.solver) is RecursiveTaskPrioritySolver
    rng = np.random.default_rng(6)
    for _ in range(20):
        q = inside(chain, rng)
        desired = [rng.uniform(-0.2, 0.2, 6), stack.own_velocities(q)[1]]
        command = law.compute(q, desired, [None, None])
        ref = textbook_task_priority(stack.jacobians(q), desired)
        assert command.status == 'ok'
        assert relative_error(command.qdot, ref) < 1e-10


def test_sns_with_the_identity_fast_path_equals_its_general_path_and_holds_the_box():
    chain, stack = panda_stack()
    rng = np.random.default_rng(12)
    sns = SaturationInNullSpaceSolver()
    limit = np.array([lim.max_velocity for lim in chain.limits])
    bound_somewhere = 0
    for _ in range(40):
        q = inside(chain, rng)
        jacobians = stack.jacobians(q)
        velocities = [rng.uniform(-1.0, 1.0, 6), stack.own_velocities(q)[1]]
        fast = sns.solve(jacobians, velocities, -limit, limit)
        slow = sns.solve(general(jacobians), velocities, -limit, limit)
        np.testing.assert_allclose(fast.qdot, slow.qdot, rtol=1e-8, atol=1e-10)
        assert fast.task_scale == pytest.approx(slow.task_scale, abs=1e-9)
        assert np.all(np.abs(fast.qdot) <= limit + 1e-12)
        plain = textbook_task_priority(jacobians, velocities)
        if np.all(np.abs(plain) <= limit):
            assert relative_error(fast.qdot, plain) < 1e-10
        else:
            bound_somewhere += 1
            # The pose level is kept along its own direction: J qdot = s xdot.
            s = fast.task_scale[0]
            np.testing.assert_allclose(jacobians[0] @ fast.qdot, s * velocities[0], atol=1e-9)
    assert bound_somewhere > 5


def test_box_least_squares_along_one_line_is_the_bounded_minimum_of_the_parabola():
    # The free motion of a 7-joint arm below a pose task is one line; the closed form there
    # against a bounded scalar minimisation over the interval found by bisection.
    from scipy.optimize import minimize_scalar
    from robotics2_ros.core.solvers.sns import _box_least_squares
    rng = np.random.default_rng(21)
    for _ in range(200):
        n = 7
        u = rng.normal(size=n)
        u /= np.linalg.norm(u)
        lo, hi = -rng.uniform(0.2, 2.0, n), rng.uniform(0.2, 2.0, n)
        x = rng.uniform(lo, hi)
        mat = rng.normal(size=(int(rng.integers(1, 8)), n))
        target = rng.normal(size=mat.shape[0]) * 3.0

        def feasible(t, x=x, u=u, lo=lo, hi=hi):
            return bool(np.all(x + t * u >= lo - 1e-12) and np.all(x + t * u <= hi + 1e-12))

        def cost(t, x=x, u=u, mat=mat, target=target):
            return float(np.sum((mat @ (x + t * u) - target) ** 2))

        ends = []
        for sign in (1.0, -1.0):
            inside, outside = 0.0, sign * 1e3
            for _ in range(200):
                mid = 0.5 * (inside + outside)
                inside, outside = (mid, outside) if feasible(mid) else (inside, mid)
            ends.append(inside)
        best = minimize_scalar(cost, bounds=(ends[1], ends[0]), method='bounded',
                               options={'xatol': 1e-12})
        got = _box_least_squares(mat, target, x, u[:, None], lo, hi, 1e-9)
        assert np.all(got >= lo - 1e-12) and np.all(got <= hi + 1e-12)
        np.testing.assert_allclose(got, x + best.x * u, atol=1e-7)
        # On the line: got - x is along u.
        t = float((got - x) @ u)
        np.testing.assert_allclose(got, x + t * u, atol=1e-12)


def test_position_bounds_without_acceleration_limits_are_the_braking_formula_bit_for_bit():
    # No joint with an acceleration limit (a URDF's <limit> has none): the bounds skip the
    # braking term, and must equal the general formula, which a huge finite acceleration
    # takes (its braking term 2 room / 1e308 vanishes against lifetime^2), bit for bit; and
    # v = room / lifetime, the definition for a = inf.
    from robotics2_ros.core.limits.position import PositionLimit
    rng = np.random.default_rng(30)
    lower, upper = -rng.uniform(0.5, 3.0, 7), rng.uniform(0.5, 3.0, 7)
    lower[3], upper[3] = -math.inf, math.inf  # an unlimited joint among them
    fast = PositionLimit(lower, upper, np.full(7, math.inf))
    general = PositionLimit(lower, upper, np.full(7, 1e308))
    for recover in (False, True):
        fast.recover = general.recover = recover
        for _ in range(200):
            q = rng.uniform(np.maximum(lower, -5.0) - 0.5, np.minimum(upper, 5.0) + 0.5)
            lifetime = float(rng.uniform(0.001, 0.5))
            got, ref = fast.bounds(q, lifetime), general.bounds(q, lifetime)
            assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1])
            inside = (q > lower) & (q < upper)
            np.testing.assert_allclose(got[1][inside], ((upper - q) / lifetime)[inside],
                                       rtol=1e-15)
            np.testing.assert_allclose(got[0][inside], ((lower - q) / lifetime)[inside],
                                       rtol=1e-15)


def test_posture_below_a_level_of_no_rank_takes_every_joint():
    rng = np.random.default_rng(13)
    jacobians = [np.zeros((3, 7)), identity_jacobian(7)]
    velocities = [rng.normal(size=3), rng.normal(size=7)]
    for solver in (RecursiveTaskPrioritySolver(),
                   RecursiveTaskPrioritySolver(max_joint_speed=1e9)):
        got = solver.solve(jacobians, velocities)
        np.testing.assert_allclose(got.qdot, velocities[1], rtol=1e-15)
        assert got.singular_values == (0.0, 1.0) and got.singular
