"""Providers of ``ConstrainedTerms``: the RP arm's closed forms, and any URDF arm (Pinocchio).

Each provider answers ``terms(q, qdot)`` (``robotics2_ros.core.constrained.dynamics``) and
the energies; the formula that eliminates the multiplier is not here, it is written once in
``dynamics.solve_constrained``.

* ``RPLineModel``: Exercise 2's arm on the line ``x = k`` (``robotics2_ros.core.rp_dynamics``),
  its terms from the closed forms; q = (q1 [rad], q2 [m]).
* ``SerialArmModel``: a ``SerialArm`` (a URDF chain) whose link is held on a ``Constraint``;
  ``B`` by Pinocchio's CRBA, ``n = c + g`` by its RNEA at ``qdd = 0``, the link's linear
  Jacobian and classical acceleration at ``qdd = 0`` (the drift) by its frame algorithms.
  Vectors of the constraint and gravity are in base_link axes.
"""

from typing import Sequence

import numpy as np
import pinocchio as pin

from robotics2_ros.core.arms.serial import SerialArm
from robotics2_ros.core.constrained.constraints import Constraint, plane
from robotics2_ros.core.constrained.dynamics import ConstrainedTerms
from robotics2_ros.core.rp_dynamics import RPArm

#: Gravity [m/s^2] in base_link axes when none is given: the base's z axis points up.
STANDARD_GRAVITY = (0.0, 0.0, -9.81)


class RPLineModel:
    """Exercise 2's RP arm on ``x = k``, its terms from the closed forms (one row)."""

    def __init__(self, arm: RPArm):
        self.arm = arm
        self.num_joints = 2
        k = arm.params.line_x
        #: The line x = k of the plane of motion, as the plane of normal x0 through (k, 0, 0).
        self.constraint = plane((k, 0.0, 0.0), (1.0, 0.0, 0.0))

    def terms(self, q: np.ndarray, qdot: np.ndarray) -> ConstrainedTerms:
        """Return the terms at (q, qdot) (finite values assumed)."""
        t = self.arm.terms(float(q[0]), float(q[1]), float(qdot[0]), float(qdot[1]))
        jacobian = np.array([[t.a1, t.a2]])
        return ConstrainedTerms(
            inverse_inertia=np.array([[1.0 / t.b11, 0.0], [0.0, 1.0 / t.b22]]),
            bias=np.array([t.c1 + t.g1, t.c2 + t.g2]),
            jacobian=jacobian,
            drift=np.array([t.adot1 * qdot[0] + t.adot2 * qdot[1]]),
            residual=np.array([t.h]),
            rate=jacobian @ qdot)

    def position_terms(self, q: np.ndarray) -> ConstrainedTerms:
        """Return the terms at (q, 0): what a projection uses (``B^-1``, ``A``, ``h``)."""
        return self.terms(q, np.zeros(2))

    def kinetic_energy(self, q: np.ndarray, qdot: np.ndarray) -> float:
        """Return ``T = 1/2 qdot^T B qdot`` [J]."""
        return self.arm.kinetic_energy(q, qdot)

    def inertia(self, q: np.ndarray) -> np.ndarray:
        """Return ``B(q)`` (2, 2)."""
        return self.arm.inertia_matrix(q)

    def potential_energy(self, q: np.ndarray) -> float:
        """Return the gravity potential [J] (zero at the base, or without gravity)."""
        return self.arm.potential_energy(q)


class SerialArmModel:
    """A URDF chain whose ``link`` origin is held on ``constraint`` (see the module docstring).

    Args:
        arm: the chain (its Pinocchio model keeps the URDF's inertias; it is copied, so the
            gravity set here does not reach the arm's other users).
        link: the constrained link (a link of the chain).
        constraint: the plane or line, in base_link axes.
        gravity: (3,) [m/s^2] in base_link axes.

    Raises:
        ValueError: ``link`` not on the chain, or gravity not 3 finite numbers.

    """

    def __init__(self, arm: SerialArm, link: str, constraint: Constraint,
                 gravity: Sequence[float] = STANDARD_GRAVITY):
        if link not in arm.links and link != arm.base_link:
            raise ValueError(f'constraint link {link!r} is not on the chain {list(arm.links)}')
        gravity = np.asarray(gravity, dtype=float)
        if gravity.shape != (3,) or not np.all(np.isfinite(gravity)):
            raise ValueError(f'gravity must be 3 finite numbers [m/s^2], got '
                             f'{np.asarray(gravity).tolist()!r}')
        self.arm = arm
        self.link = link
        self.constraint = constraint
        self.num_joints = arm.num_joints
        self.model = arm.model.copy()
        self.data = self.model.createData()
        self._frame = self.model.getFrameId(link, pin.BODY)
        base = self.model.getFrameId(arm.base_link, pin.BODY)
        neutral = pin.neutral(self.model)
        pin.framesForwardKinematics(self.model, self.data, neutral)
        # load_chain roots the model so that base_link does not move with the joints.
        placement = self.data.oMf[base]
        self._base_rotation = np.array(placement.rotation)
        self._base_translation = np.array(placement.translation)
        self.gravity = gravity
        self.model.gravity.linear = self._base_rotation @ gravity
        self._zero = np.zeros(self.model.nv)
        # The rows and point in world axes: one product per call instead of three.
        self._rows_world = constraint.rows @ self._base_rotation.T
        self._point_world = self._base_rotation @ constraint.point + self._base_translation

    def terms(self, q: np.ndarray, qdot: np.ndarray) -> ConstrainedTerms:
        """Return the terms at (q, qdot) (finite values of the right shape assumed)."""
        model, data, frame = self.model, self.data, self._frame
        config = self.arm.pinocchio_configuration(q)
        # Pinocchio's B^-1 (both triangles) and RNEA at qdd = 0; then the link's classical
        # acceleration at qdd = 0 from the velocities alone (the drift).
        inverse_inertia = pin.computeMinverse(model, data, config).copy()
        bias = pin.nonLinearEffects(model, data, config, qdot).copy()
        pin.forwardKinematics(model, data, config, qdot, self._zero)
        drift = self._rows_world @ pin.getFrameClassicalAcceleration(
            model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
        jacobian, residual = self._rows(config)
        return ConstrainedTerms(inverse_inertia, bias, jacobian, drift, residual,
                                jacobian @ qdot)

    def position_terms(self, q: np.ndarray) -> ConstrainedTerms:
        """Return ``B^-1``, ``A`` and ``h`` at q (the rest None): what a projection uses."""
        config = self.arm.pinocchio_configuration(q)
        inverse_inertia = pin.computeMinverse(self.model, self.data, config).copy()
        jacobian, residual = self._rows(config)
        return ConstrainedTerms(inverse_inertia, None, jacobian, None, residual, None)

    def _rows(self, config):
        """Return ``(A, h)``: the rows of the link's linear Jacobian and of its position."""
        jac = pin.computeFrameJacobian(self.model, self.data, config, self._frame,
                                       pin.LOCAL_WORLD_ALIGNED)
        rows = self._rows_world
        return (rows @ jac[:3],
                rows @ (self.data.oMf[self._frame].translation - self._point_world))

    def inertia(self, q: np.ndarray) -> np.ndarray:
        """Return ``B(q)`` (n, n), both triangles (Pinocchio's CRBA fills the upper one)."""
        upper = pin.crba(self.model, self.data, self.arm.pinocchio_configuration(q))
        return np.triu(upper) + np.triu(upper, 1).T

    def massless_joints(self) -> tuple:
        """Return the joints whose moving body (the links fixed to it) has no mass nor inertia.

        Such a body makes ``B(q)`` singular unless the links further out span its motion; the
        simulator names these joints when it refuses a singular ``B``.
        """
        return tuple(self.model.names[i] for i in range(1, self.model.njoints)
                     if self.model.inertias[i].mass <= 0.0
                     and not np.any(self.model.inertias[i].inertia))

    def check_inertia(self, q: np.ndarray) -> None:
        """Raise ValueError if a moving body has no inertia, or ``B(q)`` is not positive definite.

        A body without mass nor inertia (its links without ``<inertial>``) is refused even where
        the links further out keep ``B`` invertible: its joint's acceleration would rest on
        them alone, and a description that forgot an ``<inertial>`` is more likely than one
        that means it (Panda, UR5, Kinova Jaco2, SO-100 and the RP arm have none).
        """
        culprits = self.massless_joints()
        if culprits:
            raise ValueError(f'the links moved by {", ".join(culprits)} have no inertia (no '
                             '<inertial>, or mass and inertia 0)')
        inertia = self.inertia(q)
        try:
            np.linalg.cholesky(inertia)
            singular = 1.0 / np.linalg.cond(inertia) < 1e-12
        except np.linalg.LinAlgError:
            singular = True
        if singular:
            raise ValueError('the mass matrix B(q) is singular: the links lack inertia')

    def link_position(self, q: np.ndarray) -> np.ndarray:
        """Return the constrained link's origin [m] in base_link axes."""
        return self.arm.kinematics(q, (self.link,), checked=True,
                                   jacobians=False).positions[self.link]

    def kinetic_energy(self, q: np.ndarray, qdot: np.ndarray) -> float:
        """Return ``T = 1/2 qdot^T B qdot`` [J]."""
        return float(0.5 * qdot @ self.inertia(q) @ qdot)

    def potential_energy(self, q: np.ndarray) -> float:
        """Return the gravity potential ``-sum m_i g^T c_i`` [J] (world origin at 0)."""
        return float(pin.computePotentialEnergy(self.model, self.data,
                                                self.arm.pinocchio_configuration(q)))
