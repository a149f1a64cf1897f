"""The task-priority controller's control law, as one call: joint state in, command out.

``TaskPriorityControlLaw(stack, settings).compute(q, desired, errors)`` turns

* the joint configuration q [rad] (in the stack's joint convention),
* the desired velocity of each task level (None: no fresh desired velocity, i.e. zero),
* the task error of each level, reference minus actual [m or rad] (None: no reference, or a
  stale one: no feedback on that level),

into a ``ControlCommand``: the joint velocities [rad/s] to send, in the stack's joint
coordinates, with the saturation factors, a status, and the task residuals on demand.

The law, level k of the stack (highest priority first):

    xdot_k = desired_k + K_k e_k                (CLIK: feed-forward plus feedback)
    qdot   = solver(J_1..J_N, xdot_1..xdot_N)   (``method``: eq. 4 / recursive, alpha form,
                                                 robust, J_E^-1, or SNS inside the box)
    qdot   = saturate(qdot)                     (once, ``saturation``: uniform, priority, clamp)

The bound on qdot is a box per joint: |qdot_i| <= ``joint_velocity_limit`` without joint limits;
with ``joint_limits`` (ros2_control's fields, in the stack's joint coordinates) the box of
``robotics2_ros.core.limits.JointLimitSet.box`` for the next command: velocity, position
over the command's lifetime (braking-consistent), acceleration over the control step.
``sns`` solves inside that box (saturation in the null space: a lower level never disturbs a
higher one, a level that cannot be met is scaled); the other methods solve first and then
saturate once: ``uniform`` scales the whole command into the box (direction kept),
``priority`` shrinks the lowest levels first, ``clamp`` clips each joint on its own (what a
joint-level limiter does: the task is left, not slowed).

It is total: whatever finite or non-finite numbers arrive, it returns a finite command within
``joint_velocity_limit`` and says why when that command is not the law's answer.  A task
velocity that is not finite (K e overflows: a huge error times a large gain), a solver that
refuses the problem, or a solution that overflows give status ``HELD`` with a zero command and
a message naming the cause; zero is what a velocity-controlled arm does safely when nothing
sensible is left.  Never imports rclpy.
"""

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence

import numpy as np

from robotics2_ros.core.solvers.closed_form_ik import ClosedFormTaskPrioritySolver
from robotics2_ros.core.joint_limits import JointLimits
from robotics2_ros.core.limits import JointLimitSet
from robotics2_ros.core.solvers.sns import SaturationInNullSpaceSolver
from robotics2_ros.core.tasks.planar import TaskStack
from robotics2_ros.core.solvers.velocity_ik import (
    make_solver, RecursiveTaskPrioritySolver, robust_solver, scale_lowest_priority_first,
    scale_to_limit, VelocitySolution)

METHODS = ('task_priority', 'task_priority_alpha', 'robust', 'extended', 'sns')
SATURATIONS = ('uniform', 'priority', 'clamp')

#: Status of a command: the law's answer, that answer scaled to the limit, or held at zero.
OK, SATURATED, HELD = 'ok', 'saturated', 'held'


@dataclass(frozen=True)
class ControlSettings:
    """What the controller's parameters set.

    Attributes:
        method: one of ``METHODS``.
        joint_velocity_limit: max |qdot_i| [rad/s], > 0.
        saturation: ``uniform`` (the whole command scaled, its direction kept) or ``priority``
            (the lowest levels shrunk first; the primary kept exact while it alone fits).
        feedback_gains: K, one gain [1/s] per task component, levels concatenated (for the
            exercise's stack: ee.x, ee.y, height.y).  Empty: zero gains.
        robust_threshold: ``robust`` only, sigma(J_k P_{k-1}) [m/rad] below which damping
            starts; the largest damping equals it, so no level demands more than
            |task velocity| / threshold.
        joint_limits: one ``JointLimits`` per joint (stack order), or empty: only
            ``joint_velocity_limit``.  A joint's own velocity limit replaces
            ``joint_velocity_limit`` for it.
        command_lifetime: the longest time [s] the plant applies one command before it
            drops it (its command timeout): position limits are turned into velocity bounds
            over it, so a command held that long cannot carry a joint past its limit.
        recover_into_limits: a joint past a position limit is sent back into its range
            (True), or may only hold still or move back (False: no motion starts that no
            desired input asked for).

    """

    method: str = 'task_priority'
    joint_velocity_limit: float = 2.0
    saturation: str = 'uniform'
    feedback_gains: tuple = ()
    robust_threshold: float = 0.1
    joint_limits: tuple = ()
    command_lifetime: float = 0.1
    recover_into_limits: bool = False

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f'method {self.method!r} is not one of {", ".join(METHODS)}')
        if self.saturation not in SATURATIONS:
            raise ValueError(f'saturation {self.saturation!r} is not one of '
                             f'{", ".join(SATURATIONS)}')
        for name in ('joint_velocity_limit', 'robust_threshold', 'command_lifetime'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} = {value!r} must be finite and > 0')
        gains = tuple(float(g) for g in self.feedback_gains)
        if not all(math.isfinite(g) and g >= 0.0 for g in gains):
            raise ValueError(f'feedback_gains = {list(gains)} must be finite and >= 0')
        object.__setattr__(self, 'feedback_gains', gains)
        limits = tuple(self.joint_limits)
        if not all(isinstance(lim, JointLimits) for lim in limits):
            raise ValueError('joint_limits must hold one JointLimits per joint')
        object.__setattr__(self, 'joint_limits', limits)


@dataclass(frozen=True)
class ControlCommand:
    """One answer of the law.

    Attributes:
        qdot: joint velocities [rad/s] to command, finite, max |qdot_i| <= the limit.
        task_velocities: per level, the task velocity the law asked for (desired + K e); the
            residuals compare against these.  Zeros where the command is ``HELD``.
        level_scales: per level, the factor in [0, 1] saturation applied to that level's
            contribution (uniform saturation: the same factor for every level).
        status: ``OK``, ``SATURATED`` (scaled to the limit) or ``HELD`` (zero, see message).
        message: why the command is held, or which feedback was dropped; '' if nothing to say.
        solution: the solver's answer before saturation (None where it did not answer).
        jacobians: the task Jacobians at q, in the stack's joint coordinates.

    """

    qdot: np.ndarray
    task_velocities: tuple
    level_scales: tuple
    status: str
    message: str = ''
    solution: Optional[VelocitySolution] = None
    jacobians: tuple = field(default=(), repr=False)

    @property
    def scale(self) -> float:
        """Smallest level scale factor: 1 when no level was shrunk."""
        return min(self.level_scales) if self.level_scales else 1.0

    def residuals(self) -> tuple:
        """Per level |J_k qdot - xdot_k| [task units/s] of the command actually sent.

        Computed on demand: a controller publishes them only when someone listens.
        """
        return tuple(float(np.linalg.norm(j @ self.qdot - x))
                     for j, x in zip(self.jacobians, self.task_velocities))


class TaskPriorityControlLaw:
    """The control law of ``task_priority_controller`` for one task stack and its settings.

    Args:
        stack: the task stack (arm, tasks by priority, joint convention).
        settings: method, limit, saturation, gains; ``with_settings`` builds a new law.

    Raises:
        ValueError: the gains do not match the stack's task dimensions.

    """

    def __init__(self, stack: TaskStack, settings: ControlSettings):
        self.stack = stack
        self.settings = settings
        dims = stack.dims
        gains = settings.feedback_gains or (0.0,) * sum(dims)
        if len(gains) != sum(dims):
            raise ValueError(f'feedback_gains has {len(gains)} entries, the tasks have '
                             f'{sum(dims)} components')
        bounds = np.cumsum((0,) + dims)
        self._gains = tuple(np.array(gains[bounds[k]:bounds[k + 1]]) for k in range(len(dims)))
        self._has_gain = tuple(bool(g.any()) for g in self._gains)
        self._zeros = tuple(np.zeros(d) for d in dims)
        self._n = n = stack.arm.num_joints
        if settings.joint_limits and len(settings.joint_limits) != n:
            raise ValueError(f'joint_limits has {len(settings.joint_limits)} entries for {n} '
                             'joints')
        limit = settings.joint_velocity_limit
        self._lower, self._upper = np.full(n, -limit), np.full(n, limit)
        self._limits = (JointLimitSet(settings.joint_limits, limit,
                                      settings.recover_into_limits)
                        if settings.joint_limits else None)
        self.solver = _make_solver(settings, stack)
        # Exactly the recursive class (robust is one too): it can skip checks done here.
        self._prechecked = isinstance(self.solver, RecursiveTaskPrioritySolver)

    def with_settings(self, settings: ControlSettings) -> 'TaskPriorityControlLaw':
        """Return the law for the same stack with other settings."""
        return TaskPriorityControlLaw(self.stack, settings)

    def held(self, message: str, jacobians=()) -> ControlCommand:
        """Zero command with status ``HELD`` and the reason."""
        return ControlCommand(np.zeros(self._n), self._zeros, (0.0,) * len(self._zeros),
                              HELD, message, None, tuple(jacobians))

    def hold(self, q: np.ndarray, message: str, velocity: Optional[np.ndarray] = None,
             step: Optional[float] = None, state_age: float = 0.0) -> ControlCommand:
        """Status ``HELD``: the joint velocities nearest to zero that the limits allow.

        Zero, unless an acceleration limit forbids stopping within one control step (then
        each joint brakes at its limit) or a joint is past a position limit with
        ``recover_into_limits`` (then it goes on returning).  No task is served.
        Arguments as ``compute``'s.
        """
        if self._limits is None:
            return self.held(message)
        try:
            lower, upper = self._box(np.asarray(q, float), velocity, step, state_age)
        except ValueError as err:
            return self.held(f'{message}; joint limits refused the state: {err}')
        qdot = np.minimum(np.maximum(0.0, lower), upper)
        if not np.isfinite(qdot).all():
            return self.held(message)
        return ControlCommand(qdot, self._zeros, (0.0,) * len(self._zeros), HELD, message)

    def compute(self, q: np.ndarray, desired: Sequence[Optional[np.ndarray]],
                errors: Sequence[Optional[np.ndarray]], velocity: Optional[np.ndarray] = None,
                step: Optional[float] = None, state_age: float = 0.0) -> ControlCommand:
        """Return the command for configuration ``q`` (see the module docstring).

        Args:
            q: joint positions [rad], shape (n,), in the stack's convention.
            desired: per level, the desired task velocity (shape (m_k,)) or None (zero).
            errors: per level, the task error reference - actual (shape (m_k,)) or None (no
                feedback on that level).
            velocity: the joint velocities [rad/s] the plant runs at (shape (n,)): the
                measured ones, or the last command sent; None: no acceleration-step bound.
            step: the control step [s], the time until the plant takes the next command
                (the plant's period): with acceleration limits, |qdot - velocity| <= a step.
                Position limits use ``command_lifetime`` instead, whatever the step.
            state_age: how old [s] ``q`` is when the command goes out (the joint_states
                stamp's age).  With joint limits and ``velocity``, the box is taken at the
                position the plant has reached meanwhile, q + velocity * state_age: a
                velocity-controlled plant keeps moving while the state travels and waits in
                queues, and a box from the old position would let it pass the limit by
                velocity * age (2 mrad seen in the demo under load).

        """
        levels = len(self._zeros)
        if len(desired) != levels or len(errors) != levels:
            return self.held(f'expected {levels} desired velocities and errors, got '
                             f'{len(desired)} and {len(errors)}')
        try:
            jacobians = self.stack.jacobians(q)
        except ValueError as err:
            return self.held(f'joint state refused: {err}')
        # Overflow is expected input here (K e with a huge error): it is checked, not warned.
        with np.errstate(over='ignore', invalid='ignore'):
            velocities = []
            for k in range(levels):
                x = self._zeros[k] if desired[k] is None else np.asarray(desired[k], float)
                if errors[k] is not None and self._has_gain[k]:
                    error = np.asarray(errors[k], float)
                    if error.shape != self._zeros[k].shape:
                        return self.held(f'task {k + 1} error has shape {error.shape}, the task '
                                         f'{self._zeros[k].shape}', jacobians)
                    x = x + self._gains[k] * error
                if x.shape != self._zeros[k].shape or not np.isfinite(x).all():
                    return self.held(
                        f'task {k + 1} velocity {np.asarray(x).tolist()} (desired + K e) is '
                        'not a finite vector of the task size', jacobians)
                velocities.append(x)
            method = self.settings.method
            try:
                lower, upper = self._box(q, velocity, step, state_age)
                if method == 'sns':
                    solution = self.solver.solve(jacobians, velocities, lower, upper,
                                                 checked=True)
                elif self._prechecked:
                    solution = self.solver.solve(jacobians, velocities, checked=True)
                else:
                    solution = self.solver.solve(jacobians, velocities)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError) as err:
                return self.held(f'{method} refused the problem: {err}', jacobians)
            qdot, scales = self._saturate(solution, lower, upper)
        if not np.isfinite(qdot).all():
            return self.held(f'{method} gave the non-finite joint velocities '
                             f'{solution.qdot.tolist()}', jacobians)
        if not self.settings.joint_limits:
            # The symmetric box of joint_velocity_limit: a command that was not scaled is in
            # it; scaling by limit / peak can land one ulp above the limit: never send that
            # (SNS solves inside the box: nothing to clip).
            if min(scales) < 1.0 and method != 'sns':
                limit = self.settings.joint_velocity_limit
                qdot = np.minimum(np.maximum(qdot, -limit), limit)  # np.clip, without its wrapper
            status = SATURATED if min(scales) < 1.0 else OK
            return ControlCommand(qdot, tuple(velocities), tuple(scales), status, '',
                                  solution, tuple(jacobians))
        if method == 'sns':
            # SNS solves inside the box, with or without zero in it (it refuses a command
            # outside by more than rounding): nothing is clipped here, so a box defect shows.
            status = SATURATED if min(scales) < 1.0 else OK
            return ControlCommand(qdot, tuple(velocities), tuple(scales), status, '', solution,
                                  tuple(jacobians))
        # The last ulp of a scaling, and a box that does not hold zero, are clipped here.
        bounded = np.minimum(np.maximum(qdot, lower), upper)
        clipped = bool((bounded != qdot).any())
        status = SATURATED if min(scales) < 1.0 or clipped else OK
        return ControlCommand(bounded, tuple(velocities), tuple(scales), status, '', solution,
                              tuple(jacobians))

    def _box(self, q, velocity, step, state_age=0.0):
        """Lower and upper joint-velocity bounds [rad/s] for this command."""
        if self._limits is None:
            return self._lower, self._upper
        if velocity is not None and state_age > 0.0 and math.isfinite(state_age):
            q = q + np.asarray(velocity, float) * state_age
        if step is not None and not (math.isfinite(step) and step > 0.0):
            step = None
        return self._limits.box(q, self.settings.command_lifetime, velocity, step)

    def _saturate(self, solution: VelocitySolution, lower, upper):
        """Return (qdot, per-level scales): the solution saturated once into the box."""
        levels = len(self._zeros)
        if self.settings.method == 'sns':
            return solution.qdot, tuple(solution.task_scale)
        saturation = self.settings.saturation
        if saturation == 'priority':
            return scale_lowest_priority_first(solution.contributions, upper, lower)
        if saturation == 'clamp':
            asked = solution.qdot
            clamped = np.minimum(np.maximum(asked, lower), upper)
            # Clipping joints one by one has no task-space factor: report how much of its
            # speed the most clipped joint kept (1: nothing clipped), the same for every level.
            changed = clamped != asked
            factor = 1.0
            if changed.any():
                # A joint asked to hold and moved by the box (past a limit) kept nothing.
                asked_speed = np.abs(asked[changed])
                kept = np.abs(clamped[changed]) / np.where(asked_speed > 0.0, asked_speed, np.inf)
                factor = float(np.clip(kept.min(), 0.0, 1.0 - 1e-12))
            return clamped, (factor,) * levels
        if self.settings.joint_limits:
            qdot, factor = scale_to_limit(solution.qdot, upper, lower)
        else:  # the symmetric box of joint_velocity_limit: a peak, not a per-joint search
            qdot, factor = scale_to_limit(solution.qdot, self.settings.joint_velocity_limit)
        return qdot, (factor,) * levels


def _make_solver(settings: ControlSettings, stack: TaskStack):
    # No solver saturates: the law does it once, as ``saturation`` says (SNS is the
    # saturation, so it gets the box).
    dims = stack.dims
    if settings.method == 'sns':
        return SaturationInNullSpaceSolver()
    if settings.method == 'task_priority_alpha' and (len(dims) != 2 or dims[1] != 1):
        raise ValueError(f'method task_priority_alpha needs two levels with a 1-D secondary '
                         f'task; the stack has levels of size {list(dims)}')
    if settings.method == 'task_priority' and (dims != (2, 1) or stack.arm.num_joints != 3):
        # Eq. (4) is the two-level case of the recursive formula: any depth, and any other
        # shape (a URDF arm's pose and posture), takes that; the closed form below would only
        # hand them to its SVD fallback.
        return RecursiveTaskPrioritySolver()
    if settings.method == 'robust':
        return robust_solver(threshold=settings.robust_threshold,
                             max_damping=settings.robust_threshold)
    if settings.method == 'task_priority':
        # Eq. (4) in closed form for the exercise's shape (3 joints, tasks of size 2 and 1);
        # it hands every other shape, and every near-singular state, to the SVD solver.
        return ClosedFormTaskPrioritySolver()
    return make_solver(settings.method)
