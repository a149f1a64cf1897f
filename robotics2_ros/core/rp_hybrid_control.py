"""Hybrid force/motion control of the RP arm whose end-effector is held on the line x = k.

The plant is ``rp_dynamics``'s constrained model (all SI units, base frame ``0``)::

    B(q) qdd + c(q, qdot) + g(q) = u + A(q)^T lambda,      A qdd + Adot qdot = 0,

with ``lambda`` [N] the force of the line on the end-effector along ``+x0`` (the simulator's
convention: pressing the end-effector into the line from the base side is ``lambda < 0``).
The end-effector moves along the line by its ordinate ``y = q2 sin q1`` [m]; the law sets its
acceleration and the multiplier at once (derivation in ``docs/hybrid-control.md``)::

    ydd_c = a_d + kd (v_d - ydot) [+ kp (y_r - y)],      lambda_c = lambda_d + e_I
    qdd_d = -A_B^# Adot qdot + t sigma,  t = (cos q1 / q2, sin q1),
    sigma = ydd_c - Jy_dot qdot - Jy qdd_0,  qdd_0 = -A_B^# Adot qdot
    u     = B qdd_d + c + g - A^T lambda_c

where ``Jy = (q2 cos q1, sin q1)`` is the ``y`` row of the end-effector Jacobian, ``t`` spans the
null space of ``A`` with ``Jy t = 1``, and ``e_I`` [N] is the optional force feedback: the
integral ``e_I <- e_I + ki dt (-delta_m - e_I)`` of the model's force error
``delta_m = lambda_m - lambda^(q_m, qdot_m, u_m)``, the measured multiplier minus the model's
for the measured state and the effort applied there (gain ``force_integral_gain`` [1/s]).
With the exact model and ``e_I = 0`` the plant answers ``lambda = lambda_c`` and
``ydd = ydd_c`` (subtract the two equations: ``B (qdd - qdd_d) = A^T (lambda - lambda_c)``
and ``A (qdd - qdd_d) = 0`` give ``A B^-1 A^T (lambda - lambda_c) = 0``).

``B, c, g, A, Adot, A_B^#`` are the model's (``RPArm``): nothing of the dynamics is written
again here. The law is total: for any input it returns a finite effort within
``effort_limits`` and says why when that effort is not the law's answer (``SATURATED``:
clamped per component; ``HELD``: zero, for a state outside the domain, non-finite numbers or an
overflow). ``simulate`` runs the law against a plant model with the timing of the ROS loop (the
mismatch study of ``docs/hybrid-control.md``, ``tools/hybrid_mismatch_study.py``, runs it).
Never imports rclpy.
"""

from dataclasses import dataclass
import math
from typing import Callable, Optional

from robotics2_ros.core.rp_dynamics import ConstraintDomainError, Q1_LIMIT, RPArm
from robotics2_ros.core.rp_integration import consistent_initial_state, RPIntegrator

#: Status of a command: the law's answer, that answer clamped to the limits, or zero.
OK, SATURATED, HELD = 'ok', 'saturated', 'held'


def _finite_at_least(value, name, low, unit, low_open=False):
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be a finite number [{unit}], got {value!r}') from exc
    ok = math.isfinite(value) and (value > low if low_open else value >= low)
    if not ok:
        relation = '>' if low_open else '>='
        raise ValueError(f'{name} = {value!r} must be finite and {relation} {low:g} [{unit}]')
    return value


@dataclass(frozen=True)
class HybridSettings:
    """Gains and limits of the hybrid law (immutable, validated).

    Attributes:
        position_gain: ``kp`` [1/s^2] on ``y_r - y`` (used only with a position reference).
        velocity_gain: ``kd`` [1/s] on ``v_d - ydot``.
        force_integral_gain: ``ki`` [1/s]: ``e_I`` moves by ``ki dt (-delta_m - e_I)`` per
            measurement (``ki dt`` capped at 1), so it settles on minus the model's force error
            with the time constant ``1/ki``; 0 disables the force feedback (feed-forward
            ``lambda_c = lambda_d`` only).
        force_integral_limit: bound [N] on ``|e_I|`` (anti-windup), ``>= 0``.
        effort_limits: ``(tau1_max [N m], f2_max [N])``, each ``> 0``: every component of
            ``u`` is clamped to ``[-max, max]``.

    """

    position_gain: float = 100.0
    velocity_gain: float = 20.0
    force_integral_gain: float = 20.0
    force_integral_limit: float = 20.0
    effort_limits: tuple = (20.0, 50.0)

    def __post_init__(self):
        """Validate every field and normalise it to floats."""
        for name, unit in (('position_gain', '1/s^2'), ('velocity_gain', '1/s'),
                           ('force_integral_gain', '1/s'), ('force_integral_limit', 'N')):
            object.__setattr__(self, name,
                               _finite_at_least(getattr(self, name), name, 0.0, unit))
        limits = tuple(self.effort_limits)
        if len(limits) != 2:
            raise ValueError(f'effort_limits must be (tau1_max N m, f2_max N), got {limits!r}')
        limits = tuple(_finite_at_least(v, 'effort_limits entry', 0.0, 'N m, N', True)
                       for v in limits)
        object.__setattr__(self, 'effort_limits', limits)


@dataclass(frozen=True)
class HybridCommand:
    """One answer of the law (all floats, SI).

    Attributes:
        effort: ``(tau1 [N m], f2 [N])`` to send, finite and within the limits.
        status: ``OK``, ``SATURATED`` or ``HELD``.
        message: why the effort is not the law's answer ('' for ``OK``).
        y, ydot: end-effector ordinate [m] and its rate [m/s] at the state (NaN if unknown).
        acceleration_command: ``ydd_c`` [m/s^2].
        lambda_command: ``lambda_c = lambda_d + e_I`` [N].
        force_integral: ``e_I`` [N] after this step (kept unchanged while saturated or held).

    """

    effort: tuple
    status: str
    message: str = ''
    y: float = math.nan
    ydot: float = math.nan
    acceleration_command: float = math.nan
    lambda_command: float = math.nan
    force_integral: float = 0.0


def line_coordinates(q, qdot):
    """Return ``(y [m], ydot [m/s])`` of the end-effector: ``y = q2 sin q1``."""
    q1, q2 = float(q[0]), float(q[1])
    dq1, dq2 = float(qdot[0]), float(qdot[1])
    s, c = math.sin(q1), math.cos(q1)
    return q2 * s, q2 * c * dq1 + s * dq2


def predicted_state(arm: RPArm, q, qdot, effort, horizon: float):
    """Return ``(q, qdot)`` on the line ``horizon`` [s] after ``(q, qdot)`` under ``effort``.

    A second-order step of the line coordinate, ``y + ydot h + ydd h^2 / 2`` and
    ``ydot + ydd h``, with ``ydd`` the model's (``RPArm.acceleration``) under ``effort``
    ``(tau1 [N m], f2 [N])`` (None: ``ydd = 0``), mapped back onto the line: ``q1 = atan(y / k)``,
    ``q2 = sqrt(k^2 + y^2)``, ``qdot = t ydot`` with ``t = (cos q1 / q2, sin q1)``.  The state
    reached is on the constraint exactly (``h = 0``, ``A qdot = 0``); it differs from the
    plant's by ``O(h^3)`` in position, ``O(h^2)`` in velocity.

    Raises:
        ConstraintDomainError, ArithmeticError, ValueError: a state or effort the model cannot
            take.

    Example
    -------
    >>> from robotics2_ros.core.rp_dynamics import RPArmParams
    >>> arm = RPArm(RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0))
    >>> q, qdot = predicted_state(arm, (0.0, 1.0), (0.1, 0.0), None, 0.5)
    >>> round(line_coordinates(q, qdot)[0], 12)
    0.05
    """
    q1, q2 = float(q[0]), float(q[1])
    dq1, dq2 = float(qdot[0]), float(qdot[1])
    y, ydot = line_coordinates((q1, q2), (dq1, dq2))
    ydd = 0.0
    if effort is not None:
        qdd1, qdd2, _ = arm.acceleration(q1, q2, dq1, dq2, float(effort[0]), float(effort[1]))
        s, c = math.sin(q1), math.cos(q1)
        ydd = q2 * c * qdd1 + s * qdd2 + 2.0 * c * dq1 * dq2 - q2 * s * dq1 * dq1
    y += horizon * (ydot + 0.5 * horizon * ydd)
    ydot += horizon * ydd
    k = arm.params.line_x
    p1, p2 = math.atan2(y, k), math.hypot(k, y)
    arm.check_domain((p1, p2))
    return (p1, p2), (math.cos(p1) / p2 * ydot, math.sin(p1) * ydot)


def ideal_effort(arm: RPArm, q, qdot, ydd_command: float, lambda_command: float) -> tuple:
    """Return ``u = (tau1 [N m], f2 [N])`` that gives ``ydd = ydd_command``, ``lambda_command``.

    Exact for the plant ``arm`` (see the module docstring), on the model's scalar path
    (``RPArm.terms``, ``RPArm.acceleration``). ``q`` must be in the domain.

    Raises:
        ConstraintDomainError: ``q`` outside the domain or a non-finite state.

    """
    q1, q2 = float(q[0]), float(q[1])
    dq1, dq2 = float(qdot[0]), float(qdot[1])
    if not (abs(q1) <= Q1_LIMIT and 0.0 < q2 < math.inf and abs(dq1) < math.inf
            and abs(dq2) < math.inf):
        arm.check_domain((q1, q2))  # raises, naming the bound
        raise ConstraintDomainError(f'qdot = {[dq1, dq2]} is not finite')
    t = arm.terms(q1, q2, dq1, dq2)
    # qdd_0 = -A_B^# Adot qdot is the model's constrained acceleration when no net force acts
    # (u = c + g): the seed's drift term, from the one place that evaluates A_B^#.
    qdd0_1, qdd0_2, _ = arm.acceleration(q1, q2, dq1, dq2, t.c1 + t.g1, t.c2 + t.g2)
    s, c = math.sin(q1), math.cos(q1)
    # Jy = (q2 cos q1, sin q1) and Jydot qdot; t = (cos q1 / q2, sin q1) spans ker A, Jy t = 1.
    jy_dot_qdot = 2.0 * c * dq1 * dq2 - q2 * s * dq1 * dq1
    sigma = ydd_command - jy_dot_qdot - (q2 * c * qdd0_1 + s * qdd0_2)
    qdd1 = qdd0_1 + (c / q2) * sigma
    qdd2 = qdd0_2 + s * sigma
    return (t.b11 * qdd1 + t.c1 + t.g1 - t.a1 * lambda_command,
            t.b22 * qdd2 + t.c2 + t.g2 - t.a2 * lambda_command)


class HybridForceMotionLaw:
    """The hybrid force/motion law on a model ``arm`` (which may differ from the plant).

    ``compute`` is the whole controller step; the node, the benchmark and the tests use it.

    Example
    -------
    >>> from robotics2_ros.core.rp_dynamics import RPArmParams
    >>> arm = RPArm(RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0))
    >>> law = HybridForceMotionLaw(arm, HybridSettings(force_integral_gain=0.0))
    >>> q, qdot = arm.consistent_state(0.2, 0.1)
    >>> cmd = law.compute(q, qdot, velocity_desired=0.1, lambda_desired=-5.0)
    >>> abs(arm.constrained_dynamics(q, qdot, cmd.effort).multiplier + 5.0) < 1e-9
    True
    """

    def __init__(self, arm: RPArm, settings: Optional[HybridSettings] = None):
        """Keep the model and the settings (``None``: defaults)."""
        if not isinstance(arm, RPArm):
            raise TypeError(f'arm must be an RPArm, got {type(arm).__name__}')
        settings = settings or HybridSettings()
        if not isinstance(settings, HybridSettings):
            raise TypeError(f'settings must be HybridSettings, got {type(settings).__name__}')
        self.arm = arm
        self.settings = settings

    def with_settings(self, settings: HybridSettings) -> 'HybridForceMotionLaw':
        """Return the same law on the same model with other settings."""
        return HybridForceMotionLaw(self.arm, settings)

    def force_error(self, q, qdot, effort, lambda_measured) -> Optional[float]:
        """Return ``delta_m = lambda_m - lambda^`` [N], or None if it cannot be computed.

        ``lambda^`` is the model's multiplier at the measured state ``(q, qdot)`` under the
        effort applied there (``effort``, the simulator's ``joint_states.effort``): the error
        does not depend on which effort was applied or how late the measurement is, and with
        the exact model it is zero to rounding.
        """
        try:
            if not (abs(float(q[0])) <= Q1_LIMIT and float(q[1]) > 0.0):
                return None
            lam = self.arm.acceleration(float(q[0]), float(q[1]), float(qdot[0]),
                                        float(qdot[1]), float(effort[0]), float(effort[1]))[2]
        except (ArithmeticError, TypeError, ValueError, IndexError):
            return None
        error = float(lambda_measured) - lam
        return error if math.isfinite(error) else None

    def _held(self, message, integral):
        return HybridCommand((0.0, 0.0), HELD, message, force_integral=integral)

    def compute(self, q, qdot, velocity_desired: float, lambda_desired: float,
                position_reference: Optional[float] = None, acceleration_desired: float = 0.0,
                force_error: Optional[float] = None, force_integral: float = 0.0,
                dt: float = 0.0) -> HybridCommand:
        """Return the effort for the state ``(q, qdot)`` and the references.

        Args:
            q, qdot: ``(q1 [rad], q2 [m])``, ``(q1dot [rad/s], q2dot [m/s])``.
            velocity_desired: ``v_d`` [m/s], desired ``ydot``.
            lambda_desired: ``lambda_d`` [N], simulator's sign convention.
            position_reference: ``y_r`` [m], or None (no position feedback).
            acceleration_desired: ``a_d`` [m/s^2], feed-forward of ``ydd``.
            force_error: ``delta_m`` [N] of a new measurement (``force_error``), or None
                (the integral is held).
            force_integral: ``e_I`` [N] of the previous step.
            dt: time [s] since the previous measurement, for the integral (``>= 0``).

        Never raises: a non-finite or out-of-domain input gives ``HELD``.
        """
        s = self.settings
        integral = float(force_integral) if math.isfinite(force_integral) else 0.0
        try:
            q1, q2 = (float(v) for v in q)
            dq1, dq2 = (float(v) for v in qdot)
        except (TypeError, ValueError) as err:
            return self._held(f'state is not two pairs of numbers: {err}', integral)
        q, qdot = (q1, q2), (dq1, dq2)
        if not all(math.isfinite(v) for v in (q1, q2, dq1, dq2)):
            return self._held(f'state q = {list(q)}, qdot = {list(qdot)} is not finite',
                              integral)
        if not (abs(q1) <= Q1_LIMIT and q2 > 0.0):
            try:
                self.arm.check_domain(q)
            except ConstraintDomainError as err:
                return self._held(f'state outside the domain: {err}', integral)
        references = [velocity_desired, lambda_desired, acceleration_desired]
        if position_reference is not None:
            references.append(position_reference)
        if not all(math.isfinite(float(v)) for v in references):
            return self._held(f'references {references} are not finite', integral)
        if (force_error is not None and math.isfinite(force_error)
                and s.force_integral_gain > 0.0 and dt > 0.0):
            rate = min(s.force_integral_gain * dt, 1.0)
            candidate = integral + rate * (-force_error - integral)
            limit = s.force_integral_limit
            candidate = min(max(candidate, -limit), limit)
        else:
            candidate = integral
        y, ydot = line_coordinates(q, qdot)
        # Python floats overflow to inf (caught below), never raise, in + - *.
        ydd = acceleration_desired + s.velocity_gain * (velocity_desired - ydot)
        if position_reference is not None:
            ydd += s.position_gain * (position_reference - y)
        lambda_c = lambda_desired + candidate
        try:
            u = ideal_effort(self.arm, q, qdot, ydd, lambda_c)
        except (ArithmeticError, ValueError) as err:
            return self._held(f'the law cannot answer: {err}', integral)
        if not all(math.isfinite(v) for v in u):
            return self._held(
                f'the law overflows (ydd_c = {ydd!r} m/s^2, lambda_c = {lambda_c!r} N): '
                'a desired value is too large', integral)
        limits = s.effort_limits
        clamped = tuple(min(max(float(v), -m), m) for v, m in zip(u, limits))
        if clamped != u:
            # Conditional integration (anti-windup): a clamped effort does not deliver
            # lambda_c, so the force error it leaves must not be integrated.
            return HybridCommand(
                clamped, SATURATED,
                f'effort {list(u)} clamped to the limits {list(limits)}',
                y, ydot, ydd, lambda_c, integral)
        return HybridCommand(clamped, OK, '', y, ydot, ydd, lambda_c, candidate)


@dataclass(frozen=True)
class Sample:
    """One control period of ``simulate`` (SI units).

    ``lam``: the plant's multiplier at ``state`` under ``command.effort`` (what the law
    delivers at once); ``lam_reported``: under the effort of the previous period (what
    ``constraint_state`` reports, and what the law reads as measured).
    """

    t: float
    state: tuple
    position_reference: Optional[float]
    velocity_desired: float
    lambda_desired: float
    command: HybridCommand
    lam: float
    lam_reported: float


def simulate(plant: RPArm, law: HybridForceMotionLaw, profile: Callable, duration: float,
             q1_start: float = 0.0, control_period: float = 0.005, plant_dt: float = 0.001):
    """Run the law against ``plant`` with the timing of the ROS loop; return the Samples.

    Every ``control_period`` the law reads the state and the multiplier the plant reports
    for it (``lambda`` of the exact dynamics at that state under the effort applied over the
    previous period, as ``rp_simulator``'s ``constraint_state``); its effort is held over the
    next period, integrated by RK4 with projection at ``plant_dt``. ``profile(t)`` returns
    ``(y_r [m] or None, v_d [m/s], a_d [m/s^2], lambda_d [N])``.
    """
    integrator = RPIntegrator(plant, plant_dt)
    steps = int(round(control_period / plant_dt))
    state = consistent_initial_state(plant, q1_start, 0.0)
    applied = (0.0, 0.0)
    integral = 0.0
    samples = []
    for k in range(int(round(duration / control_period))):
        t = k * control_period
        q, qdot = state[:2], state[2:]
        reported = plant.acceleration(*state, *applied)[2]
        y_r, v_d, a_d, lambda_d = profile(t)
        command = law.compute(q, qdot, v_d, lambda_d, position_reference=y_r,
                              acceleration_desired=a_d,
                              force_error=law.force_error(q, qdot, applied, reported),
                              force_integral=integral, dt=control_period)
        integral = command.force_integral
        applied = command.effort
        samples.append(Sample(t, state, y_r, v_d, lambda_d, command,
                              plant.acceleration(*state, *applied)[2], reported))
        state = integrator.run(state, applied, steps)
    return samples
