"""The URDF arm model and its tasks against independent constructions (no Pinocchio oracle).

* Link poses and Jacobians of ``SerialArm`` against ``urdf_oracles``' numpy forward kinematics
  of the same URDF text (its own XML reading, central differences), on four real arms.
* The recursive solver on a spatial stack against the textbook recursion with
  ``numpy.linalg.pinv``; SNS under the URDF's limits against an LP (HiGHS).
* Task values and errors against their definitions (scipy's rotation vectors).
* The chain's reading of the description: limits, continuous joints, names.
"""

from hypothesis import assume, given, settings, strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

from robotics2_ros.core.control_law import ControlSettings, TaskPriorityControlLaw
from robotics2_ros.core.limits import JointLimitSet
from robotics2_ros.core.singularity import analyze_levels
from robotics2_ros.core.solvers.sns import SaturationInNullSpaceSolver
from robotics2_ros.core.solvers.velocity_ik import RecursiveTaskPrioritySolver
from robotics2_ros.core.tasks.spatial import LinkTask, PostureTask, SpatialTaskStack
from robotics2_ros.ros.urdf_model import load_chain, UrdfError
from urdf_oracles import KINOVA, PANDA, SO100, textbook_task_priority, UR5, UrdfForwardKinematics

ARMS = {
    'panda': (PANDA, 'panda_hand_tcp'),
    'kinova': (KINOVA, ''),
    'so100': (SO100, 'gripper'),
    'ur5': (UR5, 'tool0'),
}
_CHAINS = {}


def chain_of(name):
    if name not in _CHAINS:
        path, tip = ARMS[name]
        xml = path.read_text()
        _CHAINS[name] = (load_chain(xml, '', tip), UrdfForwardKinematics(xml))
    return _CHAINS[name]


def configurations(n, low=-3.0, high=3.0):
    return st.lists(st.floats(low, high), min_size=n, max_size=n).map(np.array)


@pytest.mark.parametrize('arm', sorted(ARMS))
@settings(max_examples=15, deadline=None)
@given(data=st.data())
def test_link_poses_and_jacobians_equal_a_numpy_forward_kinematics_of_the_urdf(arm, data):
    chain, fk = chain_of(arm)
    n = len(chain.joint_names)
    # Continuous joints take unwrapped angles: beyond 2 pi too.
    q = data.draw(configurations(n, -8.0, 8.0))
    links = [chain.tip_link, chain.links[len(chain.links) // 2]]
    kin = chain.arm.kinematics(q, links)
    positions = dict(zip(chain.joint_names, q))
    for link in links:
        pose = fk.relative(chain.base_link, link, positions)
        assert_allclose(kin.positions[link], pose[:3, 3], atol=1e-12)
        assert_allclose(kin.rotations[link], pose[:3, :3], atol=1e-12)
        jac = fk.jacobian(chain.base_link, link, chain.joint_names, q)
        assert_allclose(kin.jacobians[link], jac, atol=1e-8)


def test_the_chain_reads_joints_limits_and_continuous_joints_from_the_description():
    kinova, _ = chain_of('kinova')
    assert kinova.joint_names == tuple(f'j2s6s200_joint_{i}' for i in range(1, 7))
    assert kinova.continuous == (True, False, False, True, False, True)
    # A continuous joint has no position limit whatever its <limit> says (+-2 pi here).
    assert [lim.has_position_limits for lim in kinova.limits] == [
        False, True, True, False, True, False]
    assert kinova.limits[1].min_position == pytest.approx(0.820304748437)
    assert kinova.limits[1].max_velocity == pytest.approx(0.628318530718)
    panda, _ = chain_of('panda')
    assert panda.movable_joints[-2:] == ('panda_finger_joint1', 'panda_finger_joint2')
    assert panda.tip_link == 'panda_hand_tcp'
    # SO-100 names a joint and a link 'gripper': the link is the tip, the joint is off it.
    so100, _ = chain_of('so100')
    assert so100.joint_names[-1] == 'wrist_roll' and so100.tip_link == 'gripper'
    assert len(so100.joint_names) == 5
    assert load_chain(SO100.read_text()).tip_link == 'jaw'  # the only movable chain's end


@pytest.mark.parametrize('kwargs, named', [
    ({'tip_link': 'nowhere'}, "tip_link 'nowhere' is not a link"),
    ({'base_link': 'nowhere'}, "base_link 'nowhere' is not a link"),
    ({'base_link': 'panda_link5', 'tip_link': 'panda_link2'},
     "tip_link 'panda_link2' is not below base_link 'panda_link5'"),
    ({}, "branches at link 'panda_hand' into movable chains"),
])
def test_a_chain_that_cannot_be_taken_is_refused_naming_it(kwargs, named):
    with pytest.raises(UrdfError, match=named):
        load_chain(PANDA.read_text(), **kwargs)


def test_a_base_inside_the_chain_expresses_everything_in_its_axes():
    chain = load_chain(PANDA.read_text(), 'panda_link2', 'panda_hand_tcp')
    assert chain.joint_names == tuple(f'panda_joint{i}' for i in range(3, 8))
    fk = UrdfForwardKinematics(PANDA.read_text())
    q = np.array([0.3, -0.7, 0.4, 1.2, -0.5])
    # The joints above the base move it, not the chain relative to it: any values do.
    positions = dict(zip(chain.joint_names, q), panda_joint1=0.9, panda_joint2=-0.4)
    kin = chain.arm.kinematics(q, ['panda_hand_tcp'])
    pose = fk.relative('panda_link2', 'panda_hand_tcp', positions)
    assert_allclose(kin.positions['panda_hand_tcp'], pose[:3, 3], atol=1e-12)
    assert_allclose(kin.jacobians['panda_hand_tcp'], _jacobian_with(fk, positions, chain),
                    atol=1e-8)


def _jacobian_with(fk, positions, chain):
    """Central differences in the chain's joints, the others where ``positions`` put them."""
    h = 1e-6
    jac = np.zeros((6, len(chain.joint_names)))
    for i, joint in enumerate(chain.joint_names):
        plus, minus = dict(positions), dict(positions)
        plus[joint] += h
        minus[joint] -= h
        tp = fk.relative(chain.base_link, 'panda_hand_tcp', plus)
        tm = fk.relative(chain.base_link, 'panda_hand_tcp', minus)
        jac[:3, i] = (tp[:3, 3] - tm[:3, 3]) / (2 * h)
        jac[3:, i] = Rotation.from_matrix(tp[:3, :3] @ tm[:3, :3].T).as_rotvec() / (2 * h)
    return jac


@settings(max_examples=20, deadline=None)
@given(q=configurations(7, -2.5, 2.5), v=configurations(6, -0.5, 0.5),
       w=configurations(7, -0.5, 0.5))
def test_pose_and_posture_follow_the_textbook_recursion(q, v, w):
    chain, fk = chain_of('panda')
    tasks = [LinkTask('tool', 'pose', 'panda_hand_tcp'),
             PostureTask('rest', chain.joint_names, tuple(q + w), 1.5)]
    stack = SpatialTaskStack(chain.arm, tasks)
    jac = fk.jacobian(chain.base_link, 'panda_hand_tcp', chain.joint_names, q)
    posture = stack.own_velocities(q)[1]
    assert_allclose(posture, 1.5 * w, atol=1e-12)
    sigma = np.linalg.svd(jac, compute_uv=False).min()
    solution = RecursiveTaskPrioritySolver().solve(stack.jacobians(q), [v, posture])
    expected = textbook_task_priority([jac, np.eye(7)], [v, posture])
    # Central differences (1e-8) amplified by 1 / sigma_min of the pose Jacobian.
    assert_allclose(solution.qdot, expected, atol=1e-7 / min(sigma, 1.0))
    assert_allclose(jac @ solution.qdot, v, atol=1e-7 / min(sigma, 1.0))


def _lp_scale(jac, vel, lower, upper):
    n = jac.shape[1]
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    result = linprog(cost, A_eq=np.hstack((jac, -vel[:, None])), b_eq=np.zeros(jac.shape[0]),
                     bounds=list(zip(lower, upper)) + [(0.0, 1.0)], method='highs')
    return result.x[-1] if result.status == 0 else None


@settings(max_examples=25, deadline=None)
@given(fraction=st.lists(st.floats(0.05, 0.95), min_size=7, max_size=7),
       direction=configurations(6, -1.0, 1.0), speed=st.floats(0.05, 3.0))
def test_sns_under_the_urdf_limits_keeps_the_pose_exact_or_scaled_never_the_box_left(
        fraction, direction, speed):
    chain, _ = chain_of('panda')
    # Inside the URDF's ranges, away from the singular poses (the guarantee is up to the
    # rank of J: sns.py's docstring).
    q = np.array([lim.min_position + f * (lim.max_position - lim.min_position)
                  for lim, f in zip(chain.limits, fraction)])
    stack = SpatialTaskStack(chain.arm, [LinkTask('tool', 'pose', 'panda_hand_tcp')])
    jac = stack.jacobians(q)[0]
    assume(np.linalg.svd(jac, compute_uv=False).min() > 1e-2)
    vel = speed * direction
    lower, upper = JointLimitSet(chain.limits).box(q, 0.1)
    solution = SaturationInNullSpaceSolver().solve([jac], [vel], lower, upper)
    assert np.all(solution.qdot >= lower - 1e-12) and np.all(solution.qdot <= upper + 1e-12)
    optimum = _lp_scale(jac, vel, lower, upper)
    if optimum is None or solution.least_squares[0]:
        return  # the box holds no multiple of the twist: the least-squares fallback (test_sns)
    scale = solution.task_scale[0]
    assert_allclose(jac @ solution.qdot, scale * vel, atol=1e-9 * max(1.0, speed))
    # The LP's optimum is HiGHS's, exact to its tolerances (1e-7 primal and dual feasibility by
    # default): SNS's answer, in the box to 1e-12 and on J qdot = s v to 1e-9, is a feasible
    # point of that LP and once came out 2e-9 above its reported optimum (CI).
    assert scale <= optimum + 1e-7
    if np.any(lower > 0) or np.any(upper < 0):
        return  # a joint past a limit: zero is not in the box, no uniform scaling to compare
    # Never worse than scaling the minimum-norm answer uniformly into the box.
    plain = np.linalg.pinv(jac) @ vel
    ratios = np.where(plain > 0, upper / np.where(plain > 0, plain, 1.0),
                      np.where(plain < 0, lower / np.where(plain < 0, plain, 1.0), np.inf))
    uniform = min(1.0, ratios.min())
    assert scale >= uniform - 1e-9


def test_the_law_on_a_urdf_stack_holds_the_urdf_limits_with_sns():
    chain, _ = chain_of('panda')
    stack = SpatialTaskStack(chain.arm, [LinkTask('tool', 'position', 'panda_hand_tcp')])
    law = TaskPriorityControlLaw(stack, ControlSettings(method='sns', joint_limits=chain.limits))
    # Joint 4's range is [-3.0718, -0.0698]: 2 mrad from its upper limit.
    q = np.array([0.0, 0.3, 0.0, -0.0718, 0.0, 1.5, 0.7])
    command = law.compute(q, [np.array([0.5, 0.0, -0.5])], [None])
    assert command.status in ('ok', 'saturated'), command.message
    # Braking-consistent over the 0.1 s lifetime: |qdot| tau + qdot^2 / (2 a) <= d, no a here.
    assert q[3] + command.qdot[3] * 0.1 <= chain.limits[3].max_position + 1e-12
    assert np.all(np.abs(command.qdot) <= [lim.max_velocity for lim in chain.limits])


def test_the_wrist_singularity_of_a_six_joint_arm_flags_the_pose_level():
    chain, fk = chain_of('ur5')
    stack = SpatialTaskStack(chain.arm, [LinkTask('tool', 'pose', 'tool0')])
    generic = np.array([0.3, -1.2, 1.5, -0.8, 1.1, 0.4])
    wrist = generic.copy()
    wrist[4] = 0.0  # wrist 2 at zero: the wrist 1 and wrist 3 axes are parallel
    # The oracle's Jacobian says which pose is singular (rank 5), independently of the model.
    ranks = [np.linalg.matrix_rank(fk.jacobian(chain.base_link, 'tool0', chain.joint_names, q),
                                   tol=1e-6) for q in (generic, wrist)]
    assert ranks == [6, 5]
    report = analyze_levels(stack.jacobians(generic), 1e-3)
    assert report.flags() == (0, 0) and report.sigma[0] > 0.1
    report = analyze_levels(stack.jacobians(wrist), 1e-3)
    assert report.flags() == (1, 0) and report.sigma[0] < 1e-12


def test_link_task_values_and_errors_meet_their_definitions():
    chain, fk = chain_of('kinova')
    q = np.array([0.4, 2.9, 1.3, -0.6, 2.5, 0.8])
    pose_task = LinkTask('hand', 'pose', chain.tip_link)
    stack = SpatialTaskStack(chain.arm, [pose_task])
    pose = fk.relative(chain.base_link, chain.tip_link, dict(zip(chain.joint_names, q)))
    value = stack.values(q)[0]
    assert_allclose(value[:3], pose[:3, 3], atol=1e-12)
    assert_allclose(Rotation.from_rotvec(value[3:]).as_matrix(), pose[:3, :3], atol=1e-12)
    # The error's rotation vector e turns the actual orientation into the reference:
    # exp(e) R = R_ref, in base axes.
    ref_rotation = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix() @ pose[:3, :3]
    ref_position = pose[:3, 3] + [0.01, -0.02, 0.03]
    error = pose_task.error(pose[:3, 3], pose[:3, :3], ref_position, ref_rotation)
    assert_allclose(error[:3], [0.01, -0.02, 0.03], atol=1e-12)
    assert_allclose(error[3:], [0.3, -0.2, 0.5], atol=1e-12)
    for kind, rows in (('position', slice(0, 3)), ('orientation', slice(3, 6)),
                       ('position_z', slice(2, 3))):
        task = LinkTask('t', kind, chain.tip_link)
        assert_allclose(task.error(pose[:3, 3], pose[:3, :3], ref_position, ref_rotation),
                        error[rows], atol=1e-12)


def _two_joint_arm(second_type: str) -> str:
    return f"""<robot name="two">
  <link name="base"/><link name="l1"/><link name="l2"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <joint name="j2" type="{second_type}"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 0 1"/></joint>
</robot>"""


@pytest.mark.parametrize('kind', ['floating', 'planar'])
def test_a_floating_or_planar_joint_on_the_chain_is_refused_naming_it(kind):
    with pytest.raises(UrdfError, match=f"joint 'j2' on the chain is {kind}"):
        load_chain(_two_joint_arm(kind))


def test_a_joint_without_its_parent_link_or_a_second_root_is_refused():
    with pytest.raises(UrdfError, match="joint 'j2' names the unknown link 'l1x'"):
        load_chain(_two_joint_arm('revolute').replace('<parent link="l1"/>',
                                                      '<parent link="l1x"/>'))
    with pytest.raises(UrdfError, match='one root link'):
        load_chain(_two_joint_arm('revolute').replace('<link name="l2"/>',
                                                      '<link name="l2"/><link name="loose"/>'))


def test_joints_that_form_a_cycle_are_refused_not_followed_forever():
    cyclic = _two_joint_arm('revolute').replace('</robot>', """
  <link name="a"/><link name="b"/>
  <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
  <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>
</robot>""")
    with pytest.raises(UrdfError, match=r"links \['a', 'b'\] are not below the root"):
        load_chain(cyclic, tip_link='a')


def test_the_law_holds_a_task_error_of_another_shape_instead_of_raising():
    # task_errors labelled for a previous model can reach the law once: held, named.
    chain, _ = chain_of('ur5')
    stack = SpatialTaskStack(chain.arm, [LinkTask('tool', 'pose', 'tool0')])
    law = TaskPriorityControlLaw(stack, ControlSettings(feedback_gains=(1.0,) * 6))
    q = np.array([0.3, -1.2, 1.5, -0.8, 1.1, 0.4])
    command = law.compute(q, [np.zeros(6)], [np.ones(7)])
    assert command.status == 'held' and 'shape (7,)' in command.message
    assert_allclose(command.qdot, 0.0)
