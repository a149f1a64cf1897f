"""URDF arms: pose plus posture by strict priority against pink and numpy, cost per joint count.

    python bench/fig_urdf.py [--quick] [--output-dir DIR]

Everything runs in this process (no ROS), candidates interleaved repeat by repeat
(``common.interleaved_timings``); ratios are median / median with the range of the per-repeat
ratios.  Nothing is asserted: a missed target is a row that says **missed**.

* Figure 11, the Panda (example-robot-data's ``panda.urdf``, chain ``panda_link0`` to
  ``panda_hand_tcp`` from ``load_chain``, 7 joints): a pose task on the tip with a desired twist
  (base axes) and, in its null space, a posture task towards the middle of the joint ranges
  (gain ``POSTURE_GAIN``), at random configurations ``MARGIN`` inside the position limits and
  away from singularities, the twists scaled so that the plain solution leaves the URDF's
  velocity limits in about half of the problems.  Side by side:

  - the baseline, a numpy transcription: Pinocchio's frame Jacobian, ``numpy.linalg.pinv``,
    the posture in the null space (``numpy_pose_posture``);
  - Pinocchio's Jacobians alone (``computeJointJacobians`` + ``getFrameJacobian``);
  - ours: ``SpatialTaskStack.jacobians`` alone (the configuration checked); the core solve
    (``stack.jacobians`` + ``RecursiveTaskPrioritySolver.solve(..., checked=True)``, as the law
    calls them); the control law ``TaskPriorityControlLaw.compute`` with ``method:
    task_priority`` (no joint limits: the symmetric 2 rad/s box), with it under the URDF's
    limits (``ControlSettings.joint_limits`` from the chain, uniform saturation) and with
    ``method: sns`` under them; the core SNS (``JointLimitSet.box`` + ``stack.jacobians`` +
    ``SaturationInNullSpaceSolver.solve``);
  - pink 4.4.0: ``Configuration.update(q)``, ``FrameTask.set_target`` (the twist as the pose it
    reaches in one step ``DT``) and ``solve_ik`` with a ``FrameTask`` and a ``PostureTask``
    under ``ConfigurationLimit`` and ``VelocityLimit``, for every QP solver of qpsolvers that
    is installed (``PINK_SOLVERS``).

  Targets (issue 17): the core solve at least 5x faster than pink's fastest solver and at
  least 2x faster than the numpy transcription; the SNS law at most 3x the plain law (the
  task_priority law without limits).  The law's own ratios are given beside, without target.
* Figure 12, cost against the joint count: the same problem (unscaled twists) on the UR5
  (6 joints, tip ``tool0``), the Panda (7) and generated serial chains (``chain_urdf``) of
  ``GROWTH_JOINTS`` joints, for ours (core, law, SNS law), the numpy transcription and pink.
  The plot goes to ``fig_urdf.png``.

It prints the figures as Markdown (the format of ``results.md``), writes the same text to
``DIR/fig_urdf.md`` and the plot to ``DIR/fig_urdf.png`` (default DIR: ``output/bench`` in the
checkout, which git ignores).  About 15 s in full, 5 s with ``--quick``, on the 2-core machine.
"""

import argparse
from dataclasses import dataclass
import importlib.util
import os
from pathlib import Path
import statistics
import sys
import time

import numpy as np

from common import (at_least, at_most, Figure, guarded, interleaved_timings, machine_info,
                    Measure, paired_spread, ratio_of_medians, Ratio, render, REPO)

ROBOTS = Path(np.__file__).parents[1] / 'cmeel.prefix/share/example-robot-data/robots'
PANDA = (ROBOTS / 'panda_description/urdf/panda.urdf', 'panda_hand_tcp')
UR5 = (ROBOTS / 'ur_description/urdf/ur5_robot.urdf', 'tool0')

PINK_TARGET = 5.0           # pink's fastest / our core solve, at least
NUMPY_TARGET = 2.0          # numpy transcription / our core solve, at least
SNS_TARGET = 3.0            # SNS law / plain law, at most
SNS_IK_US = (13.0, 73.0)    # sns_ik's published C++ velocity SNS [us per solve]
DT = 1e-3                   # pink's integration step [s]: the target pose is one step ahead
POSTURE_GAIN = 0.5          # [1/s], qdot_posture = gain (reference - q)
PINK_POSTURE_COST = 1e-3    # pink's posture weight against the frame task's 1
MARGIN = 0.4                # [rad] from each position limit: the velocity limits bind
SIGMA_FLOOR = 0.05          # sigma_min of the tip Jacobian above this [m/rad]
PINK_SOLVERS = ('quadprog', 'daqp', 'proxqp')
GROWTH_JOINTS = (9, 12, 16, 20)


# Arms and problems ---------------------------------------------------------------------------

def chain_urdf(n: int, link: float = 0.15) -> str:
    """Return a URDF: n revolute joints, axes z, y, y, z, y, z, ... (a generic arm), tip ``tip``.

    Links of ``link`` m along z; limits +-2.9 rad, 2 rad/s.
    """
    axes = ('0 0 1', '0 1 0', '0 1 0', '0 0 1', '0 1 0', '0 0 1')
    parts = ['<robot name="chain">', '<link name="base"/>']
    parent = 'base'
    for i in range(1, n + 1):
        parts.append(f'<link name="link{i}"/>')
        parts.append(
            f'<joint name="joint{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link{i}"/><origin xyz="0 0 {link if i > 1 else 0.1}"/>'
            f'<axis xyz="{axes[(i - 1) % len(axes)]}"/>'
            '<limit lower="-2.9" upper="2.9" velocity="2.0" effort="10"/></joint>')
        parent = f'link{i}'
    parts += ['<link name="tip"/>',
              f'<joint name="tip_joint" type="fixed"><parent link="{parent}"/>'
              f'<child link="tip"/><origin xyz="0 0 {link}"/></joint>', '</robot>']
    return '\n'.join(parts)


@dataclass
class Arm:
    """One arm's chain, our stack on it and the posture reference."""

    name: str
    chain: object
    stack: object
    tip: str
    reference: np.ndarray
    lower: np.ndarray        # position limits [rad]
    upper: np.ndarray
    max_velocity: np.ndarray  # [rad/s]


def load_arm(name: str, xml: str, tip: str) -> Arm:
    from robotics2_ros.core.tasks.spatial import LinkTask, PostureTask, SpatialTaskStack
    from robotics2_ros.ros.urdf_model import load_chain
    chain = load_chain(xml, '', tip)
    lower = np.array([lim.min_position for lim in chain.limits])
    upper = np.array([lim.max_position for lim in chain.limits])
    reference = 0.5 * (lower + upper)
    stack = SpatialTaskStack(chain.arm, [
        LinkTask('tip', 'pose', tip),
        PostureTask('posture', chain.joint_names, tuple(reference.tolist()), POSTURE_GAIN)])
    return Arm(name, chain, stack, tip, reference, lower, upper,
               np.array([lim.max_velocity for lim in chain.limits]))


def tip_jacobian(arm: Arm, q: np.ndarray) -> np.ndarray:
    """(6, n) Jacobian of the tip in base axes from Pinocchio directly (the baseline's)."""
    import pinocchio as pin
    model, data = arm.chain.arm.model, arm.chain.arm.data
    frame = model.getFrameId(arm.tip, pin.BODY)
    pin.computeJointJacobians(model, data, q)
    return pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)


def numpy_pose_posture(jac, twist, posture_velocity):
    """Return the textbook two-level solution with numpy.linalg.pinv: J# xi + (I - J# J) qdot_p.

    (The posture's Jacobian is the identity, so (I P)# = P# = P.)
    """
    jac_pinv = np.linalg.pinv(jac)
    return jac_pinv @ twist + (np.eye(jac.shape[1]) - jac_pinv @ jac) @ posture_velocity


@dataclass
class Problem:
    q: np.ndarray
    twist: np.ndarray          # desired tip twist: linear [m/s], angular [rad/s], base axes
    posture: np.ndarray        # the posture's velocity gain (reference - q) [rad/s]
    plain: np.ndarray          # numpy_pose_posture's answer [rad/s]


def arm_problems(arm: Arm, count: int, seed: int, scaled: bool) -> list:
    """``count`` problems on ``arm``: q ``MARGIN`` inside the limits, sigma_min(J) > SIGMA_FLOOR.

    Twists: linear uniform in [-0.1, 0.1]^3 m/s, angular in [-0.3, 0.3]^3 rad/s.  ``scaled``:
    each twist is scaled so that the plain answer's peak max_i |qdot_i| / max_velocity_i is
    uniform in [0.4, 1.6] (the velocity limits bind in about half); a problem whose posture
    alone exceeds its draw is drawn again.
    """
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        q = rng.uniform(arm.lower + MARGIN, arm.upper - MARGIN)
        jac = np.array(tip_jacobian(arm, q))
        if np.linalg.svd(jac, compute_uv=False).min() <= SIGMA_FLOOR:
            continue
        twist = np.concatenate((rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.3, 0.3, 3)))
        posture = POSTURE_GAIN * (arm.reference - q)
        if scaled:
            goal = rng.uniform(0.4, 1.6)
            twist = scale_to_peak(jac, twist, posture, arm.max_velocity, goal)
            if twist is None:
                continue
        out.append(Problem(q, twist, posture, numpy_pose_posture(jac, twist, posture)))
    return out


def scale_to_peak(jac, twist, posture, max_velocity, goal):
    """Return c twist with peak(c) = max_i |qdot_i(c)| / max_velocity_i = goal, or None.

    qdot(c) = c J# twist + P posture, so peak is convex in c; bisection from peak(0).
    """
    def peak(c):
        return float(np.max(np.abs(numpy_pose_posture(jac, c * twist, posture)) / max_velocity))
    if peak(0.0) >= goal:
        return None
    low, high = 0.0, 1.0
    while peak(high) < goal:
        high *= 2.0
    for _ in range(50):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if peak(mid) < goal else (low, mid)
    return high * twist


# Candidates ------------------------------------------------------------------------------------

def pink_solvers():
    """Return the QP solvers of ``PINK_SOLVERS`` that qpsolvers has here."""
    import qpsolvers
    return [s for s in PINK_SOLVERS if s in qpsolvers.available_solvers]


class PinkProblem:
    """pink on one arm: Configuration, FrameTask, PostureTask and both limits, built once."""

    def __init__(self, arm: Arm):
        import pink
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask, PostureTask
        self.pink = pink
        model = arm.chain.arm.model
        self.configuration = pink.Configuration(model, model.createData(), arm.reference)
        self.frame_task = FrameTask(arm.tip, position_cost=1.0, orientation_cost=1.0)
        # pink's task gain is the share of the error removed in one step dt.
        self.posture_task = PostureTask(cost=PINK_POSTURE_COST, gain=POSTURE_GAIN * DT)
        self.posture_task.set_target(arm.reference)
        self.limits = [ConfigurationLimit(model), VelocityLimit(model)]
        self.tip = arm.tip

    def target(self, problem: Problem):
        """Return the tip pose one step DT ahead along the twist (base axes = world axes here)."""
        import pinocchio as pin
        self.configuration.update(problem.q)
        pose = self.configuration.get_transform_frame_to_world(self.tip)
        rot_t = pose.rotation.T  # the twist in the tip's own axes, as pink's error is
        body = np.concatenate((rot_t @ problem.twist[:3], rot_t @ problem.twist[3:]))
        return pose * pin.exp6(body * DT)

    def solve(self, q, target, solver):
        self.configuration.update(q)
        self.frame_task.set_target(target)
        return self.pink.solve_ik(self.configuration, [self.frame_task, self.posture_task], DT,
                                  solver=solver, limits=self.limits)


def candidates_for(arm: Arm, problems: list, passes: int, names: dict) -> dict:
    """Return {label: loop} for ``interleaved_timings``; ``names`` picks and labels them."""
    import pinocchio as pin
    from robotics2_ros.core.control_law import ControlSettings, TaskPriorityControlLaw
    from robotics2_ros.core.limits import JointLimitSet
    from robotics2_ros.core.solvers.sns import SaturationInNullSpaceSolver
    from robotics2_ros.core.solvers.velocity_ik import RecursiveTaskPrioritySolver
    stack = arm.stack
    posture = stack.tasks[1]
    model, data = arm.chain.arm.model, arm.chain.arm.data
    frame = model.getFrameId(arm.tip, pin.BODY)
    solver = RecursiveTaskPrioritySolver()
    sns = SaturationInNullSpaceSolver()
    plain_law = TaskPriorityControlLaw(stack, ControlSettings(method='task_priority'))
    limits_law = TaskPriorityControlLaw(stack, ControlSettings(method='task_priority',
                                                               joint_limits=arm.chain.limits))
    sns_law = TaskPriorityControlLaw(stack, ControlSettings(method='sns',
                                                            joint_limits=arm.chain.limits))
    box = JointLimitSet(arm.chain.limits, ControlSettings().joint_velocity_limit)
    lifetime = ControlSettings().command_lifetime
    none = [None, None]

    def numpy_one(p):
        pin.computeJointJacobians(model, data, p.q)
        jac = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        return numpy_pose_posture(jac, p.twist, POSTURE_GAIN * (arm.reference - p.q))

    def pinocchio_one(p):
        pin.computeJointJacobians(model, data, p.q)
        return pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)

    # As the law calls them: the Jacobians of a checked configuration, and the solve told so.
    def core_one(p):
        return solver.solve(stack.jacobians(p.q), [p.twist, posture.velocity(p.q)],
                            checked=True)

    def core_sns_one(p):
        lower, upper = box.box(p.q, lifetime)
        return sns.solve(stack.jacobians(p.q), [p.twist, posture.velocity(p.q)], lower, upper)

    # The law takes every level's desired velocity; the posture's is its own (the node's
    # own_velocities), computed in the call as the node does.
    def plain_law_one(p):
        return plain_law.compute(p.q, [p.twist, posture.velocity(p.q)], none)

    def limits_law_one(p):
        return limits_law.compute(p.q, [p.twist, posture.velocity(p.q)], none)

    def sns_law_one(p):
        return sns_law.compute(p.q, [p.twist, posture.velocity(p.q)], none)

    functions = {'numpy': numpy_one, 'pinocchio': pinocchio_one,
                 'jacobians': lambda p: stack.jacobians(p.q), 'core': core_one,
                 'core_sns': core_sns_one, 'law': plain_law_one, 'law_limits': limits_law_one,
                 'law_sns': sns_law_one}
    pink_problem = None
    loops = {}
    for key, label in names.items():
        if key.startswith('pink:'):
            pink_problem = pink_problem or PinkProblem(arm)
            loops[label] = pink_loop(pink_problem, problems, passes, key.split(':', 1)[1])
        else:
            loops[label] = looper(functions[key], problems, passes)
    return loops


def looper(fn, problems, passes):
    def loop():
        for _ in range(passes):
            for problem in problems:
                fn(problem)
        return passes * len(problems)
    return loop


def pink_loop(pink_problem, problems, passes, solver):
    targets = [pink_problem.target(p) for p in problems]
    pairs = [(p.q, t) for p, t in zip(problems, targets)]
    solve = pink_problem.solve

    def loop():
        for _ in range(passes):
            for q, target in pairs:
                solve(q, target, solver)
        return passes * len(pairs)
    return loop


def us_measures(samples):
    return {name: Measure(name, 'us/solve', [s * 1e6 for s in values])
            for name, values in samples.items()}


# Figure 11: the Panda ----------------------------------------------------------------------------

LABELS = {
    'numpy': 'baseline: numpy (Pinocchio Jacobian + pinv, posture in the null space)',
    'pinocchio': 'Pinocchio Jacobians alone (computeJointJacobians + getFrameJacobian)',
    'jacobians': 'ours: SpatialTaskStack.jacobians alone',
    'core': 'ours: stack.jacobians + RecursiveTaskPrioritySolver.solve(checked=True)',
    'law': 'ours: TaskPriorityControlLaw.compute, task_priority',
    'law_limits': "ours: TaskPriorityControlLaw.compute, task_priority under the URDF's limits",
    'law_sns': "ours: TaskPriorityControlLaw.compute, sns under the URDF's limits",
    'core_sns': 'ours: JointLimitSet.box + stack.jacobians + SaturationInNullSpaceSolver.solve',
}


def pink_label(solver):
    return f'pink solve_ik ({solver}), with Configuration.update and set_target'


def panda_figure(quick=False):
    """Measure figure 11 on the Panda and return it."""
    start = time.monotonic()
    fig = Figure(11, 'URDF arm (Panda): pose + posture against pink and numpy',
                 'Time of one velocity-IK answer on the Panda (example-robot-data, `load_chain` '
                 'from panda_link0 to panda_hand_tcp, 7 joints): a pose task on the tip with a '
                 'desired twist (base axes) and a posture task towards the middle of the joint '
                 f'ranges (gain {POSTURE_GAIN} 1/s) below it, at random configurations '
                 f'{MARGIN} rad inside the position limits with sigma_min(J) > {SIGMA_FLOOR} '
                 'm/rad, the twists scaled so that the plain solution leaves the URDF velocity '
                 'limits in about half of the problems. Every candidate includes the kinematics '
                 'at the new q. pink: weighted QP (frame task cost 1, posture cost '
                 f'{PINK_POSTURE_COST:g}) under ConfigurationLimit and VelocityLimit, the twist '
                 f'given as the pose one step dt = {DT:g} s ahead. Baseline: the numpy '
                 'transcription with `numpy.linalg.pinv`.')
    if importlib.util.find_spec('pink') is None:
        fig.error = 'pink is not installed (pip install -r bench/requirements.txt)'
        fig.seconds = time.monotonic() - start
        return fig
    arm = load_arm('Panda', PANDA[0].read_text(), PANDA[1])
    count, passes, repeats = (32, 1, 5) if quick else (64, 3, 31)
    problems = arm_problems(arm, count, seed=17, scaled=True)
    solvers = pink_solvers()
    names = dict(LABELS)
    names.update({f'pink:{s}': pink_label(s) for s in solvers})
    samples = interleaved_timings(candidates_for(arm, problems, passes, names), repeats=repeats)
    measures = us_measures(samples)
    fig.measures = list(measures.values())
    base, core = measures[LABELS['numpy']], measures[LABELS['core']]
    law, law_sns = measures[LABELS['law']], measures[LABELS['law_sns']]
    pink = {s: measures[pink_label(s)] for s in solvers}
    fastest = min(pink, key=lambda s: pink[s].median) if pink else None

    def ratio(label, num, den, target='', met=None):
        return Ratio(label, ratio_of_medians(num, den), target, met,
                     paired_spread(num.samples, den.samples))

    value = ratio_of_medians(base, core)
    fig.ratios.append(ratio('numpy transcription / our core solve', base, core,
                            f'>= {NUMPY_TARGET:g}', at_least(value, NUMPY_TARGET)))
    if fastest:
        value = ratio_of_medians(pink[fastest], core)
        fig.ratios.append(ratio(f"pink's fastest ({fastest}) / our core solve", pink[fastest],
                                core, f'>= {PINK_TARGET:g}', at_least(value, PINK_TARGET)))
    value = ratio_of_medians(law_sns, law)
    fig.ratios.append(ratio('SNS law under the URDF limits / plain law', law_sns, law,
                            f'<= {SNS_TARGET:g}', at_most(value, SNS_TARGET)))
    fig.ratios.append(ratio('numpy transcription / our plain law', base, law))
    if fastest:
        fig.ratios.append(ratio(f"pink's fastest ({fastest}) / our plain law", pink[fastest],
                                law))
        fig.ratios.append(ratio(f"pink's fastest ({fastest}) / our SNS law (both under the "
                                'limits)', pink[fastest], law_sns))
    fig.ratios.append(ratio('SNS law / the task_priority law under the same limits (uniform '
                            'saturation)', law_sns, measures[LABELS['law_limits']]))
    fig.ratios.append(ratio('core SNS / core solve', measures[LABELS['core_sns']], core))
    fig.ratios.append(ratio("plain law / core solve (the law's checks, saturation, status)",
                            law, core))
    fig.notes += panda_notes(arm, problems, measures, solvers, fastest)
    fig.notes.append('Ratios are median / median; "paired repeats" are the ratios within each '
                     f'interleaved repeat. {count} problems, {passes} pass(es) per repeat, '
                     f'{repeats} repeats.')
    fig.seconds = time.monotonic() - start
    return fig


def panda_notes(arm, problems, measures, solvers, fastest):
    """Return the notes: the answers checked once (the tests check far more), peers' times."""
    from robotics2_ros.core.control_law import ControlSettings, TaskPriorityControlLaw
    from robotics2_ros.core.limits import JointLimitSet
    stack, posture = arm.stack, arm.stack.tasks[1]
    plain = TaskPriorityControlLaw(stack, ControlSettings(method='task_priority'))
    settings = ControlSettings(method='sns', joint_limits=arm.chain.limits)
    sns = TaskPriorityControlLaw(stack, settings)
    box = JointLimitSet(arm.chain.limits, settings.joint_velocity_limit)
    worst, outside, scaled, binding, velocity_box = 0.0, 0, [], 0, 0
    for p in problems:
        desired = [p.twist, posture.velocity(p.q)]
        got = plain.compute(p.q, desired, [None, None]).solution.qdot
        worst = max(worst, float(np.linalg.norm(got - p.plain) / np.linalg.norm(p.plain)))
        command = sns.compute(p.q, desired, [None, None])
        lower, upper = box.box(p.q, settings.command_lifetime)
        velocity_box += bool(np.array_equal(upper, arm.max_velocity)
                             and np.array_equal(lower, -arm.max_velocity))
        outside += bool(np.any(command.qdot > upper + 1e-9) or np.any(command.qdot < lower - 1e-9))
        if np.any(np.abs(p.plain) > arm.max_velocity):
            binding += 1
            scaled.append(command.level_scales[0])
    notes = [
        f'The plain answer leaves the URDF velocity limits in {binding} of {len(problems)} '
        f'problems; there the SNS law scales the pose level (direction kept) to a median '
        f'{statistics.median(scaled) if scaled else float("nan"):.2f} of its twist; its command '
        f'leaves the box (by more than 1e-9 rad/s) in {outside}.',
        'Largest relative difference of our plain solution (before saturation) from the numpy '
        f'transcription: {worst:.1e}.',
        f'The box of the URDF limits is the velocity limits alone in {velocity_box} of '
        f'{len(problems)} problems (the position limits, over the {settings.command_lifetime:g} s '
        "command lifetime, allow more); pink's ConfigurationLimit (gain 0.5 over one step "
        f'of {DT:g} s) binds nowhere near.',
    ]
    if fastest:
        pink_problem = PinkProblem(arm)
        free, bound = [], []
        for p in problems:
            target = pink_problem.target(p)
            qdot = pink_problem.solve(p.q, target, fastest)
            jac = np.array(tip_jacobian(arm, p.q))
            miss = float(np.linalg.norm(jac @ qdot - p.twist) / np.linalg.norm(p.twist))
            (bound if np.any(np.abs(p.plain) > arm.max_velocity) else free).append(miss)
        notes.append(
            "pink's pose-task residual |J qdot - xi| / |xi| (its weights trade the pose against "
            f'the posture and the limits): median {statistics.median(free):.1e} where the limits '
            f'do not bind, {statistics.median(bound) if bound else float("nan"):.2f} where they '
            'do (ours: 0 by construction up to rounding where they do not bind; SNS scales the '
            'twist along itself where they do).')
    sns_us = measures[LABELS['law_sns']].median
    core_sns_us = measures[LABELS['core_sns']].median
    notes.append(
        f'sns_ik publishes {SNS_IK_US[0]:g}-{SNS_IK_US[1]:g} us for its C++ velocity SNS; our '
        f'SNS here takes {core_sns_us:.0f} us (core) and {sns_us:.0f} us (the law, with its '
        f'checks), i.e. {core_sns_us / SNS_IK_US[1]:.1f}x and {sns_us / SNS_IK_US[1]:.1f}x its '
        'slowest published case, in Python with numpy and Pinocchio (different machines: an '
        'order of magnitude, not a ratio).')
    if 'proxqp' not in solvers:
        notes.append('proxqp (proxsuite) is not installed here: pink ran with '
                     + ', '.join(solvers) + '.')
    notes.append(peer_table(measures, fastest))
    return notes


def peer_table(measures, fastest):
    """Return the README-ready comparison with the peers: a Markdown table after a title."""
    law, sns = measures[LABELS['law']].median, measures[LABELS['law_sns']].median
    core = measures[LABELS['core']].median
    pink = f'{measures[pink_label(fastest)].median:.0f} us ({fastest}, measured here)' \
        if fastest else 'not measured'
    rows = [
        ('strict priorities',
         'no: one weighted QP, a posture task competes with the frame task (roboplan #202)',
         'no: one Cartesian command, no null-space tasks',
         'yes: STD, SCALE and SNS on a stack of tasks',
         'yes: recursive null-space projection, any number of levels'),
        ("SNS under the URDF's limits",
         'no: ConfigurationLimit and VelocityLimit as QP inequalities on the weighted sum',
         'no: one common scale factor, halt inside a joint-limit margin',
         'yes, velocity SNS; ROS 1 only, no ROS 2 port (sns_ik #104)',
         '`method: sns` in the box from the URDF `<limit>` (ros2_control `joint_limits.*` '
         'override)'),
        ('per-level singularity flags',
         'no: regularised by damping',
         'one condition number of the whole Jacobian: slows down, then halts (moveit2 #3573)',
         'no: per-task scale factors only (sns_velocity_ik.hpp)',
         'yes: sigma_min(J_k) and sigma_min(J_k P_k-1), singular and algorithmic flag per level'),
        ('time per solve, Panda pose + posture',
         pink, 'not measured (C++, inside its servo loop)',
         f'{SNS_IK_US[0]:g}-{SNS_IK_US[1]:g} us published (C++, velocity SNS)',
         f'{core:.0f} us core, {law:.0f} us law, {sns:.0f} us SNS law (Python, measured here)'),
    ]
    lines = ['Peers (README-ready):', '',
             '| | pink 4.4.0 | MoveIt Servo | sns_ik | robotics2_ros |',
             '|---|---|---|---|---|']
    lines += ['| ' + ' | '.join(row) + ' |' for row in rows]
    return '\n'.join(lines + [''])


# Figure 12: cost against the joint count -------------------------------------------------------

GROWTH_KEYS = ('core', 'law', 'law_sns', 'numpy')


def growth_arms():
    """Return the UR5, the Panda and the generated chains, by joint count."""
    arms = [load_arm('UR5', UR5[0].read_text(), UR5[1]),
            load_arm('Panda', PANDA[0].read_text(), PANDA[1])]
    arms += [load_arm(f'chain {n}', chain_urdf(n), 'tip') for n in GROWTH_JOINTS]
    return arms


def growth_figure(quick=False, plot_path=None, caption=''):
    """Measure figure 12 (cost against the joint count); plot it to ``plot_path`` if given."""
    start = time.monotonic()
    fig = Figure(12, 'URDF arms: cost against the joint count',
                 "Time of one answer to figure 11's problem (pose + posture, unscaled twists: "
                 'linear up to 0.1 m/s, angular up to 0.3 rad/s per axis) on the UR5 (6 joints, '
                 'tip tool0), the Panda (7) and generated serial chains (`fig_urdf.chain_urdf`: '
                 'axes z, y, y, z, y, z, ..., 0.15 m links) of '
                 f'{", ".join(map(str, GROWTH_JOINTS))} joints. All arms and candidates '
                 'interleaved repeat by repeat.')
    if importlib.util.find_spec('pink') is None:
        fig.error = 'pink is not installed (pip install -r bench/requirements.txt)'
        fig.seconds = time.monotonic() - start
        return fig
    count, passes, repeats = (12, 1, 3) if quick else (32, 1, 21)
    solvers = pink_solvers()
    arms = growth_arms()
    loops = {}
    for index, arm in enumerate(arms):
        problems = arm_problems(arm, count, seed=1200 + index, scaled=False)
        names = {key: (arm.name, key) for key in GROWTH_KEYS}
        names.update({f'pink:{s}': (arm.name, f'pink:{s}') for s in solvers})
        loops.update(candidates_for(arm, problems, passes, names))
    samples = interleaved_timings(loops, repeats=repeats)
    joints = [arm.chain.arm.num_joints for arm in arms]
    keys = GROWTH_KEYS + tuple(f'pink:{s}' for s in solvers)
    medians = {key: [statistics.median(samples[(arm.name, key)]) * 1e6 for arm in arms]
               for key in keys}
    for arm in arms:
        for key in keys:
            fig.measures.append(Measure(f'{arm.name} (n = {arm.chain.arm.num_joints}): '
                                        f'{growth_label(key)}', 'us/solve',
                                        [s * 1e6 for s in samples[(arm.name, key)]]))
    for key in keys:
        slope, intercept = np.polyfit(joints, medians[key], 1)
        fig.ratios.append(Ratio(f'{growth_label(key)}: us per added joint (linear fit, '
                                f'intercept {intercept:.0f} us)', float(slope), unit='us/joint'))
    for key in keys[1:]:
        fig.ratios.append(Ratio(f'{growth_label(key)} / ours, core, at n = {joints[-1]}',
                                medians[key][-1] / medians['core'][-1]))
    if plot_path is not None:
        written = Path(plot_growth(joints, medians, plot_path, caption)).resolve()
        shown = written.relative_to(REPO) if written.is_relative_to(REPO) else written.name
        fig.notes.append(f'Plot: `{shown}`.')
    lines = ['Median us per answer:', '',
             '| arm | n | ' + ' | '.join(growth_label(k) for k in keys) + ' |',
             '|---|---|' + '---|' * len(keys)]
    lines += [f'| {arm.name} | {n} | ' + ' | '.join(f'{medians[k][i]:.1f}' for k in keys) + ' |'
              for i, (arm, n) in enumerate(zip(arms, joints))]
    fig.notes.append('\n'.join(lines + ['']))
    fig.notes.append(f'{count} problems per arm, {passes} pass(es), {repeats} repeats.')
    fig.seconds = time.monotonic() - start
    return fig


def growth_label(key):
    return {'core': 'ours, core', 'law': 'ours, law', 'law_sns': 'ours, SNS law',
            'numpy': 'numpy + pinv'}.get(key, key.replace('pink:', 'pink, '))


def plot_growth(joints, medians, path, title=''):
    """Write the cost-against-joints plot to ``path``; return it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as MplFigure
    fig = MplFigure(figsize=(8, 4.8), dpi=110, layout='constrained')
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    styles = {'core': 'o-', 'law': 's-', 'law_sns': '^-', 'numpy': 'd--'}
    for key, us in medians.items():
        ax.plot(joints, us, styles.get(key, 'x:'), ms=5, label=growth_label(key))
    ax.set(xlabel='joints n (UR5 6, Panda 7, generated chains above)',
           ylabel='us per answer (median)', yscale='log',
           title='Pose + posture: cost against the joint count')
    ax.set_xticks(joints)
    from matplotlib.ticker import NullFormatter, ScalarFormatter
    low = min(min(us) for us in medians.values())
    high = max(max(us) for us in medians.values())
    ax.set_yticks([v * 10 ** e for e in range(0, 5) for v in (1, 1.5, 2, 3, 4, 5, 7)
                   if low / 1.2 <= v * 10 ** e <= high * 1.2])
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8, loc='center right', framealpha=0.8)
    fig.suptitle(title, fontsize=8)
    fig.savefig(path)
    return path


# Main ------------------------------------------------------------------------------------------

def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='fewer repeats (about 5 s)')
    parser.add_argument('--output-dir', default=str(REPO / 'output' / 'bench'),
                        help='folder for fig_urdf.png and fig_urdf.md (default: %(default)s)')
    return parser.parse_args(argv)


def main(argv):
    """Run figures 11 and 12, print them, write the plot and the Markdown."""
    options = parse_args(argv)
    start = time.monotonic()
    machine = machine_info()
    out = Path(options.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    png = out / 'fig_urdf.png'
    caption = (f'median over interleaved repeats; {"quick" if options.quick else "full"} run '
               f'{machine["date"]}, git {machine["git"]}, load average at start '
               f'{machine["load average (1, 5, 15 min) at start"]}')
    figures = [guarded(11, 'URDF arm (Panda): pose + posture against pink and numpy',
                       panda_figure, options.quick),
               guarded(12, 'URDF arms: cost against the joint count', growth_figure,
                       options.quick, png, caption)]
    machine['load average (1, 5, 15 min) at the end'] = ', '.join(
        f'{x:.2f}' for x in os.getloadavg())
    command = 'python bench/fig_urdf.py' + (' --quick' if options.quick else '')
    text = render(figures, machine, command, time.monotonic() - start,
                  'quick run' if options.quick else 'full run')
    (out / 'fig_urdf.md').write_text(text)
    print(text)
    print(f'[bench] wrote {png} and {out / "fig_urdf.md"}', flush=True)
    missed = [f'{f.number}: {r.label}' for f in figures for r in f.ratios if r.met is False]
    missed += [f'{f.number}: not measured' for f in figures if f.error]
    if missed:
        print('[bench] targets missed: ' + '; '.join(missed), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
