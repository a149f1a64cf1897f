"""Hybrid force/motion control of a URDF arm whose link is held on a plane or a line (no ROS).

The plant is ``models.SerialArmModel``'s constrained dynamics (SI units, base_link axes)::

    B(q) qdd + n(q, qdot) = u + A(q)^T lambda,        A qdd + Adot qdot = 0,

with ``A = N J_v`` (``N`` the constraint's orthonormal rows, ``J_v`` the link's linear
Jacobian) and ``lambda`` (m,) [N] the force of the surface on the link along each row: on a
plane, ``lambda > 0`` pushes the link along ``+normal`` (the RP arm's sign, ``rp_hybrid_control``,
where the arm presses towards ``+normal`` and pressing is ``lambda < 0``; a hand pressing down on a
table whose normal points up is pushed along ``+normal``: ``lambda_d > 0``).

The law (derivation and proof in ``docs/hybrid-control.md``) chooses the joint acceleration::

    [A; T J_v; J_w] qdd_d = [-Adot qdot; a_t - T Jdot_v qdot; wdot_c - Jdot_w qdot]
    a_t    = T (a_d + kd (v_d - v))              (tangent rows T: (2, 3) plane, (1, 3) line)
    wdot_c = ko e_R - kw w,    e_R = log(R_d R^T)   (the orientation held, base axes)
    qdd_d  = J_B^# r + (I - J_B^# J) qdd_p,   qdd_p = kq (q_p - q) - kqd qdot

(``J_B^#`` the inertia-weighted pseudoinverse of the stacked rows, evaluated once by
``dynamics.solve_constrained``: with a ``free`` acceleration ``qdd_p`` it returns exactly this),
then the effort is the inverse dynamics with the multiplier set to the commanded one::

    u = B qdd_d + n - A^T lambda_c,      lambda_c = lambda_d + e_I.

With the exact model the plant answers ``lambda = lambda_c`` and ``qdd = qdd_d``: the
constraint row, the tangential and the orientation tasks hold exactly, and the posture acts
only in what is left (one dimension on a 7-joint arm on a plane).  ``e_I`` is the optional force
feedback (as the RP law's): ``e_I <- e_I + ki dt (-delta_m - e_I)``, bounded, with
``delta_m = lambda_m - lambda^(q, qdot, u)`` the measured multiplier minus the model's for the
measured state and the effort applied there.

The law is total: ``compute`` never raises and returns a finite effort within the effort
limits, with a status (``OK``; ``SATURATED``: clamped per joint; ``SINGULAR``: the stacked task
rows are singular at this state, so the tasks are dropped, the constraint and lambda_c kept, the
joints braked in the constraint's null space; ``HELD``: zero effort, for non-finite or malformed
input, an overflow, or a constraint itself singular).  Never imports rclpy.
"""

from dataclasses import dataclass, field
import math
from typing import Optional

import numpy as np
import pinocchio as pin

from robotics2_ros.core.constrained.constraints import Constraint, line
from robotics2_ros.core.constrained.dynamics import (
    constrained_acceleration, ConstraintSingularError, solve_constrained)
from robotics2_ros.core.constrained.integration import ConstrainedIntegrator
from robotics2_ros.core.constrained.models import SerialArmModel

#: Status of a command (see the module docstring).
OK, SATURATED, SINGULAR, HELD = 'ok', 'saturated', 'singular', 'held'


def _gain(value, name, unit) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be a finite number [{unit}], got {value!r}') from exc
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f'{name} = {value!r} must be finite and >= 0 [{unit}]')
    return value


@dataclass(frozen=True)
class ForceControlSettings:
    """Gains and limits of the law (immutable, validated).

    Attributes:
        velocity_gain: ``kd`` [1/s] on the tangent velocity error ``v_d - v``.
        orientation_gain: ``ko`` [1/s^2] on the rotation vector ``log(R_d R^T)`` [rad].
        angular_velocity_gain: ``kw`` [1/s] on the link's angular velocity.
        posture_gain: ``kq`` [1/s^2] on ``q_p - q`` (the remaining redundancy).
        posture_damping: ``kqd`` [1/s] on ``qdot`` in the posture (and the brake of a
            ``SINGULAR`` command).
        force_integral_gain: ``ki`` [1/s] of the force feedback (0: feed-forward only).
        force_integral_limit: bound [N] on every ``|e_I|`` row (anti-windup).
        effort_limits: per joint, the largest ``|u|`` [N m or N], each ``> 0`` (inf: none);
            empty: no clamp.

    """

    velocity_gain: float = 20.0
    orientation_gain: float = 100.0
    angular_velocity_gain: float = 20.0
    posture_gain: float = 25.0
    posture_damping: float = 10.0
    force_integral_gain: float = 20.0
    force_integral_limit: float = 20.0
    effort_limits: tuple = field(default=())

    def __post_init__(self):
        """Validate every field and normalise it to floats."""
        for name, unit in (('velocity_gain', '1/s'), ('orientation_gain', '1/s^2'),
                           ('angular_velocity_gain', '1/s'), ('posture_gain', '1/s^2'),
                           ('posture_damping', '1/s'), ('force_integral_gain', '1/s'),
                           ('force_integral_limit', 'N')):
            object.__setattr__(self, name, _gain(getattr(self, name), name, unit))
        limits = tuple(float(v) for v in self.effort_limits)
        if not all(v > 0.0 for v in limits):  # NaN fails too
            raise ValueError(f'effort_limits must each be > 0 [N m or N], got {list(limits)}')
        object.__setattr__(self, 'effort_limits', limits)


@dataclass(frozen=True)
class LinkMotion:
    """The constrained link at one state, base_link axes (linear rows first).

    Attributes:
        position: origin [m] (3,).
        rotation: (3, 3) rotation of the link in base axes.
        jacobian: (6, n): linear [m/s] and angular [rad/s] velocity per joint rate.
        bias: (6,) ``Jdot qdot``: the classical linear acceleration [m/s^2] of the origin and
            the angular acceleration [rad/s^2] at ``qdd = 0``.
        velocity: (6,) ``J qdot``.

    """

    position: np.ndarray
    rotation: np.ndarray
    jacobian: np.ndarray
    bias: np.ndarray
    velocity: np.ndarray


@dataclass(frozen=True)
class ForceCommand:
    """One answer of the law (SI units, base axes).

    Attributes:
        effort: (n,) tuple of floats to send, finite and within the limits.
        status: ``OK``, ``SATURATED``, ``SINGULAR`` or ``HELD``.
        message: why the effort is not the law's plain answer ('' for ``OK``).
        acceleration: ``qdd_d`` (n,) (NaN when held).
        lambda_command: ``lambda_c`` (m,) [N].
        force_integral: ``e_I`` (m,) [N] after this step (held while not ``OK``).
        velocity: the link's linear velocity [m/s] (3,) at the state.
        velocity_desired: ``v_d`` projected onto the plane or line [m/s] (3,).
        orientation_error: ``log(R_d R^T)`` [rad] (3,).
        residual: ``h`` [m] (m,).

    """

    effort: tuple
    status: str
    message: str = ''
    acceleration: np.ndarray = None
    lambda_command: np.ndarray = None
    force_integral: np.ndarray = None
    velocity: np.ndarray = None
    velocity_desired: np.ndarray = None
    orientation_error: np.ndarray = None
    residual: np.ndarray = None


def tangent_rows(constraint: Constraint) -> np.ndarray:
    """Return an orthonormal basis (k, 3) of the motions the constraint allows (k = 3 - m).

    A plane's two tangent rows are the rows of the line along its normal (the same
    Gram-Schmidt as ``constraints.line``); a line's one row is its direction.
    """
    if constraint.direction is not None:
        return constraint.direction[None, :].copy()
    return line(constraint.point, constraint.rows[0]).rows


class LinkFrame:
    """The constrained link's Jacobian and acceleration bias on a model's Pinocchio data.

    ``SerialArmModel`` gives the constraint's rows only; the orientation task needs the whole
    (6, n) Jacobian and ``Jdot qdot``, computed here from the same Pinocchio model and data.
    """

    def __init__(self, model: SerialArmModel):
        self.model = model
        pmodel, pdata = model.model, model.data
        self.frame = pmodel.getFrameId(model.link, pin.BODY)
        base = pmodel.getFrameId(model.arm.base_link, pin.BODY)
        pin.framesForwardKinematics(pmodel, pdata, pin.neutral(pmodel))
        # The base is fixed (load_chain roots the model there): world -> base axes, once.
        self._base_rotation_t = np.array(pdata.oMf[base].rotation).T
        self._base_translation = np.array(pdata.oMf[base].translation)
        self._zero = np.zeros(pmodel.nv)

    def motion(self, q: np.ndarray, qdot: np.ndarray) -> LinkMotion:
        """Return the link's ``LinkMotion`` at (q, qdot) (finite, right shapes assumed)."""
        pmodel, pdata, frame = self.model.model, self.model.data, self.frame
        config = self.model.arm.pinocchio_configuration(q)
        pin.forwardKinematics(pmodel, pdata, config, qdot, self._zero)
        pin.computeJointJacobians(pmodel, pdata, config)
        pin.updateFramePlacements(pmodel, pdata)
        rt = self._base_rotation_t
        jac = pin.getFrameJacobian(pmodel, pdata, frame, pin.LOCAL_WORLD_ALIGNED)
        jacobian = np.vstack((rt @ jac[:3], rt @ jac[3:]))
        acc = pin.getFrameClassicalAcceleration(pmodel, pdata, frame, pin.LOCAL_WORLD_ALIGNED)
        bias = np.concatenate((rt @ acc.linear, rt @ acc.angular))
        placement = pdata.oMf[frame]
        return LinkMotion(rt @ (placement.translation - self._base_translation),
                          rt @ placement.rotation, jacobian, bias, jacobian @ qdot)


def predicted_state(model: SerialArmModel, q, qdot, effort, horizon: float):
    """Return ``(q, qdot)`` on the constraint ``horizon`` [s] after ``(q, qdot)``.

    A second-order step ``q + qdot h + qdd h^2 / 2``, ``qdot + qdd h`` with the model's
    constrained ``qdd`` under ``effort`` (None: ``qdd`` at ``u = n``, no net force), put back on
    the constraint by the integrator's projection (``ConstrainedIntegrator.project``).

    Raises:
        ValueError, ArithmeticError: a state or effort the model cannot take (``ProjectionError``
            is a ValueError).

    """
    q = np.asarray(q, dtype=float)
    qdot = np.asarray(qdot, dtype=float)
    terms = model.terms(q, qdot)
    u = terms.bias if effort is None else np.asarray(effort, dtype=float)
    qdd = constrained_acceleration(terms, u)[0]
    q_next = q + horizon * (qdot + 0.5 * horizon * qdd)
    qdot_next = qdot + horizon * qdd
    return ConstrainedIntegrator(model, 1.0).project(q_next, qdot_next)


#: Rows of the law's stack: m constraint rows, 3 - m tangent rows and 3 orientation rows.
STACK_ROWS = 6


class HybridForceLaw:
    """The hybrid force/motion law on a model (which may differ from the plant).

    ``compute`` is the whole controller step; the node, the study and the tests call it.

    Args:
        model: the law's model of the arm and its constraint.
        settings: gains and limits (None: defaults, no effort clamp).
        posture: ``q_p`` (n,) [rad or m] (None: the posture task only damps, ``q_p = q``).

    """

    def __init__(self, model: SerialArmModel, settings: Optional[ForceControlSettings] = None,
                 posture=None):
        if not isinstance(model, SerialArmModel):
            raise TypeError(f'model must be a SerialArmModel, got {type(model).__name__}')
        settings = settings or ForceControlSettings()
        n = model.num_joints
        if n < STACK_ROWS:
            # The constraint's rows, the tangent's and the orientation's make six: an arm with
            # fewer joints cannot serve them all at any state (every answer would be singular).
            raise ValueError(f'the hybrid law stacks {STACK_ROWS} rows (the constraint, the '
                             'tangent motion, the orientation held) and needs as many joints: '
                             f'this chain has {n}')
        if settings.effort_limits and len(settings.effort_limits) != n:
            raise ValueError(f'effort_limits has {len(settings.effort_limits)} entries for '
                             f'{n} joints')
        if posture is not None:
            posture = np.asarray(posture, dtype=float)
            if posture.shape != (n,) or not np.all(np.isfinite(posture)):
                raise ValueError(f'posture must be {n} finite numbers, got {posture.tolist()}')
        self.model = model
        self.settings = settings
        self.posture = posture
        self.frame = LinkFrame(model)
        self.tangent = tangent_rows(model.constraint)
        self.size = model.constraint.size
        self._limits = (np.asarray(settings.effort_limits) if settings.effort_limits
                        else np.full(n, np.inf))
        self._rotation_key = self._rotation = None

    def _held_rotation(self, matrix: np.ndarray) -> np.ndarray:
        """Return the rotation nearest to ``matrix``, kept for the next call with the same one."""
        key = matrix.tobytes()
        if self._rotation_key != key:
            self._rotation_key, self._rotation = key, _nearest_rotation(matrix)
        return self._rotation

    def with_settings(self, settings: ForceControlSettings) -> 'HybridForceLaw':
        """Return the same law (model, posture) with other settings."""
        return HybridForceLaw(self.model, settings, self.posture)

    def link_rotation(self, q) -> np.ndarray:
        """Return the constrained link's rotation (3, 3) in base axes at q (to hold it)."""
        q = np.asarray(q, dtype=float)
        return self.frame.motion(q, np.zeros_like(q)).rotation

    def force_error(self, q, qdot, effort, lambda_measured) -> Optional[np.ndarray]:
        """Return ``delta_m = lambda_m - lambda^`` (m,) [N], or None if it cannot be computed.

        ``lambda^`` is the model's multiplier at the measured state under the effort applied
        there (the simulator's ``joint_states.effort``); zero to rounding with the exact model.
        """
        n = self.model.num_joints
        try:
            q, qdot, effort = (np.asarray(v, dtype=float) for v in (q, qdot, effort))
            lam_m = np.asarray(lambda_measured, dtype=float).reshape(-1)
            if (q.shape != (n,) or qdot.shape != (n,) or effort.shape != (n,)
                    or lam_m.shape != (self.size,)):
                return None
            with np.errstate(all='ignore'):
                lam = constrained_acceleration(self.model.terms(q, qdot), effort)[1]
                error = lam_m - lam
        except (ArithmeticError, TypeError, ValueError):
            return None
        return error if np.all(np.isfinite(error)) else None

    def _held(self, message, integral):
        return ForceCommand(tuple(0.0 for _ in range(self.model.num_joints)), HELD, message,
                            force_integral=integral)

    def compute(self, q, qdot, lambda_desired, velocity_desired, rotation_desired,
                acceleration_desired=None, force_error=None, force_integral=None,
                dt: float = 0.0) -> ForceCommand:
        """Return the effort for the state ``(q, qdot)`` and the references.

        Args:
            q, qdot: (n,) joint positions [rad or m] and rates, on the constraint.
            lambda_desired: ``lambda_d`` (m,) [N] (a plane: one value along the normal).
            velocity_desired: ``v_d`` (3,) [m/s], base axes; only its projection onto the
                plane or line is used.
            rotation_desired: ``R_d`` (3, 3), the link's rotation to hold, base axes.
            acceleration_desired: ``a_d`` (3,) [m/s^2] feed-forward (None: 0), projected too.
            force_error: ``delta_m`` (m,) [N] of a new measurement (``force_error``), or None
                (the integral is held).
            force_integral: ``e_I`` (m,) [N] of the previous step (None: 0).
            dt: time [s] since the previous measurement, for the integral.

        Never raises: malformed or non-finite input gives ``HELD``.
        """
        m, n = self.size, self.model.num_joints
        integral = np.zeros(m)
        try:
            if force_integral is not None:
                candidate = np.asarray(force_integral, dtype=float).reshape(-1)
                if candidate.shape == (m,) and np.all(np.isfinite(candidate)):
                    integral = candidate
            q = np.asarray(q, dtype=float)
            qdot = np.asarray(qdot, dtype=float)
            lambda_d = np.asarray(lambda_desired, dtype=float).reshape(-1)
            v_d = np.asarray(velocity_desired, dtype=float)
            r_d = np.asarray(rotation_desired, dtype=float)
            a_d = (np.zeros(3) if acceleration_desired is None
                   else np.asarray(acceleration_desired, dtype=float))
        except (TypeError, ValueError) as err:
            return self._held(f'inputs are not arrays of numbers: {err}', integral)
        shapes = ((q, (n,), 'q'), (qdot, (n,), 'qdot'), (lambda_d, (m,), 'lambda_d'),
                  (v_d, (3,), 'v_d'), (r_d, (3, 3), 'R_d'), (a_d, (3,), 'a_d'))
        for value, shape, name in shapes:
            if value.shape != shape:
                return self._held(f'{name} has shape {value.shape}, not {shape}', integral)
            if not np.all(np.isfinite(value)):
                return self._held(f'{name} = {value.tolist()} is not finite', integral)
        with np.errstate(all='ignore'):
            return self._compute(q, qdot, lambda_d, v_d, r_d, a_d, force_error, integral, dt)

    def _compute(self, q, qdot, lambda_d, v_d, r_d, a_d, force_error, integral, dt):
        s, m = self.settings, self.size
        try:
            terms = self.model.terms(q, qdot)
            link = self.frame.motion(q, qdot)
            # R_d need not be exactly orthonormal (a rounding of a message): log3 of its
            # product with R^T, projected onto SO(3) by Pinocchio, is the error to close.
            error_r = np.asarray(pin.log3(self._held_rotation(r_d) @ link.rotation.T))
        except (ArithmeticError, ValueError, RuntimeError) as err:
            return self._held(f'the model cannot take the state: {err}', integral)
        rows_t = self.tangent
        velocity = link.velocity[:3]
        tangent_v_d = rows_t.T @ (rows_t @ v_d)
        if force_error is not None and s.force_integral_gain > 0.0 and dt > 0.0:
            error = np.asarray(force_error, dtype=float).reshape(-1)
            if error.shape == (m,) and np.all(np.isfinite(error)):
                rate = min(s.force_integral_gain * dt, 1.0)
                limit = s.force_integral_limit
                candidate = np.clip(integral + rate * (-error - integral), -limit, limit)
            else:
                candidate = integral
        else:
            candidate = integral
        lambda_c = lambda_d + candidate
        a_t = rows_t @ (a_d + s.velocity_gain * (v_d - velocity))
        wdot_c = s.orientation_gain * error_r - s.angular_velocity_gain * link.velocity[3:]
        jac, bias = link.jacobian, link.bias
        stack = np.vstack((terms.jacobian, rows_t @ jac[:3], jac[3:]))
        target = np.concatenate((-terms.drift, a_t - rows_t @ bias[:3], wdot_c - bias[3:]))
        posture = q if self.posture is None else self.posture
        qdd_p = s.posture_gain * (posture - q) - s.posture_damping * qdot
        status, message = OK, ''
        try:
            # J_B^# r + (I - J_B^# J) qdd_p: the stacked rows exactly, the posture in their
            # B-weighted null space (solve_constrained with qdd_p as the free acceleration).
            qdd_d = solve_constrained(terms.inverse_inertia, None, stack, target,
                                      free=qdd_p)[0]
        except ConstraintSingularError as err:
            status, message = SINGULAR, f'the tasks are singular here ({err}): dropped'
            try:
                qdd_d = solve_constrained(terms.inverse_inertia, None, terms.jacobian,
                                          -terms.drift, free=-s.posture_damping * qdot)[0]
            except ConstraintSingularError as err2:
                return self._held(f'the constraint is singular here: {err2}', integral)
        # B qdd_d + n by the model's RNEA (the same Pinocchio model as B^-1 and n above).
        effort = (pin.rnea(self.model.model, self.model.data,
                           self.model.arm.pinocchio_configuration(q), qdot, qdd_d)
                  - terms.jacobian.T @ lambda_c)
        extra = dict(acceleration=qdd_d, lambda_command=lambda_c, velocity=velocity,
                     velocity_desired=tangent_v_d, orientation_error=error_r,
                     residual=terms.residual)
        if not np.all(np.isfinite(effort)):
            return self._held('the law overflows: a desired value is too large '
                              f'(lambda_c = {lambda_c.tolist()} N, v_d = {v_d.tolist()} m/s)',
                              integral)
        clamped = np.clip(effort, -self._limits, self._limits)
        if status == OK and np.any(clamped != effort):
            # Conditional integration (anti-windup): a clamped effort does not deliver
            # lambda_c, so its force error must not be integrated.
            joints = [self.model.arm.joint_names[i] for i in np.flatnonzero(clamped != effort)]
            status, message = SATURATED, f'effort clamped to effort_limits at {", ".join(joints)}'
        keep = candidate if status == OK else integral
        return ForceCommand(tuple(float(v) for v in clamped), status, message,
                            force_integral=keep, **extra)


def _nearest_rotation(matrix: np.ndarray) -> np.ndarray:
    """Return the rotation nearest to ``matrix`` (polar factor by SVD, det +1)."""
    u, _, vt = np.linalg.svd(matrix)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag((1.0, 1.0, d)) @ vt
