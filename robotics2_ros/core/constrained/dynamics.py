"""The constrained dynamics of any model, written once: ``A_B^#`` and its projection.

An arm with inertia ``B(q)`` (n, n), bias forces ``n(q, qdot) = c + g`` (n,) and effort ``u``
(n,), whose holonomic constraint ``h(q) = 0`` (m rows) has Jacobian ``A = dh/dq`` (m, n) and
drift ``Adot qdot`` (m,), moves by::

    B qdd + n = u + A^T lambda,        A qdd + Adot qdot = 0,

so, with the inertia-weighted (dynamically consistent) pseudoinverse
``A_B^# = B^-1 A^T (A B^-1 A^T)^-1``::

    qdd = (I - A_B^# A) B^-1 (u - n) - A_B^# Adot qdot,
    lambda = -(A B^-1 A^T)^-1 (A B^-1 (u - n) + Adot qdot),

Exercise 2's projection formula ``B qdd = (I - A^T (A_B^#)^T)(u - n) - B A_B^# Adot qdot`` for
any n and m.  ``solve_constrained`` is the one evaluation of it; the terms come from a model
(``ConstrainedTerms``: the RP arm's closed forms, or Pinocchio for a URDF arm,
``robotics2_ros.core.constrained.models``).  Baumgarte's drift control replaces the row by
``A qdd + Adot qdot + 2 alpha hdot + beta^2 h = 0``; the same elimination with ``f = B qdot``
and ``r = 0`` is the ``B``-orthogonal projection of a velocity onto ``A qdot = 0``.
"""

import math
from typing import NamedTuple, Optional, Tuple

import numpy as np

#: ``A B^-1 A^T`` with a reciprocal condition number below this is singular: the constraint
#: rows are (nearly) dependent at this state, or the link cannot move across the surface.
MIN_RCOND = 1e-12
#: A one-row ``A B^-1 A^T`` at or below this is zero: the link cannot move across the plane.
MIN_SCHUR = 1e-300


class ConstraintSingularError(ValueError):
    """``A B^-1 A^T`` is singular (the rows dependent, or the link stuck normal to them)."""


class ConstrainedTerms(NamedTuple):
    """A model's terms at one state (units of the joints: rad or m; N m or N).

    A named tuple, not a dataclass: the integrator builds four per step.

    Attributes:
        inverse_inertia: ``B(q)^-1`` (n, n), symmetric positive definite.
        bias: ``n(q, qdot) = c(q, qdot) + g(q)`` (n,), the effort that holds the arm still.
        jacobian: ``A(q) = dh/dq`` (m, n).
        drift: ``Adot qdot`` (m,) [m/s^2]: the rows of the constrained point's acceleration
            at ``qdd = 0``.
        residual: ``h(q)`` (m,) [m].
        rate: ``hdot = A qdot`` (m,) [m/s].

    """

    inverse_inertia: np.ndarray
    bias: np.ndarray
    jacobian: np.ndarray
    drift: np.ndarray
    residual: np.ndarray
    rate: np.ndarray


def solve_constrained(inverse_inertia: np.ndarray, force: Optional[np.ndarray],
                      jacobian: np.ndarray, target: np.ndarray,
                      free: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Return ``(v, lam)`` with ``B v = f + A^T lam`` and ``A v = r``.

    The one place ``A_B^#`` is evaluated: ``lam = (A B^-1 A^T)^-1 (r - A B^-1 f)`` and
    ``v = B^-1 f + A_B^# (r - A B^-1 f)``, with ``A_B^# = B^-1 A^T (A B^-1 A^T)^-1``.  With
    ``f = u - n`` and ``r = -Adot qdot`` that is the constrained acceleration and the
    multiplier; with ``f = B qdot, r = 0`` the projected velocity ``(I - A_B^# A) qdot``; with
    ``f = 0, r = -h`` the least-``B``-norm Newton step onto ``h = 0``.  ``free``, when given,
    is ``B^-1 f`` itself (``force`` is then unused): ``qdot`` for ``f = B qdot``.

    Raises:
        ConstraintSingularError: ``A B^-1 A^T`` is singular.

    """
    if free is None:
        free = inverse_inertia @ force
    if jacobian.shape[0] == 1:
        # One row (a plane): vectors and a scalar, a third of the matrix version's cost.
        row = jacobian[0]
        weighted = inverse_inertia @ row
        s = float(row @ weighted)
        # s >= |A|^2 / lambda_max(B) > 0 for any non-zero row: only A = 0 makes it vanish.
        if not MIN_SCHUR < s < math.inf:
            raise ConstraintSingularError(
                f'A = {jacobian.tolist()}: the constrained link cannot move across the surface')
        lam = (float(target[0]) - float(row @ free)) / s
        return free + weighted * lam, np.array([lam])
    weighted = inverse_inertia @ jacobian.T
    schur = jacobian @ weighted
    rcond = 1.0 / np.linalg.cond(schur)
    if not rcond >= MIN_RCOND:
        raise ConstraintSingularError(
            f'A B^-1 A^T is singular (reciprocal condition number {rcond:.3e}): the '
            'constrained link cannot move across the surface along every row')
    lam = np.linalg.solve(schur, target - jacobian @ free)
    return free + weighted @ lam, lam


def weighted_pseudoinverse(inverse_inertia: np.ndarray, jacobian: np.ndarray) -> np.ndarray:
    """Return ``A_B^# = B^-1 A^T (A B^-1 A^T)^-1`` (n, m), by ``solve_constrained``."""
    n, m = inverse_inertia.shape[0], jacobian.shape[0]
    columns = [solve_constrained(inverse_inertia, None, jacobian, np.eye(m)[k],
                                 free=np.zeros(n))[0] for k in range(m)]
    return np.column_stack(columns)


def constrained_acceleration(terms: ConstrainedTerms, effort: np.ndarray,
                             baumgarte: Optional[Tuple[float, float]] = None):
    """Return ``(qdd, lambda)`` under ``effort`` u (n,) [N m or N].

    ``baumgarte``: ``(alpha, beta)`` [1/s] adds ``2 alpha hdot + beta^2 h`` to the row
    (None: the exact row ``A qdd = -Adot qdot``).
    """
    target = -terms.drift
    if baumgarte is not None:
        alpha, beta = baumgarte
        target = target - 2.0 * alpha * terms.rate - beta * beta * terms.residual
    return solve_constrained(terms.inverse_inertia, effort - terms.bias, terms.jacobian, target)


def projected_velocity(terms: ConstrainedTerms, velocity: np.ndarray) -> np.ndarray:
    """Return ``(I - A_B^# A) qdot``: the nearest velocity with ``A qdot = 0`` in ``B``'s norm."""
    return solve_constrained(terms.inverse_inertia, None, terms.jacobian,
                             np.zeros(terms.jacobian.shape[0]), free=velocity)[0]


def position_correction(terms: ConstrainedTerms) -> np.ndarray:
    """Return ``-A_B^# h``: the Newton step onto ``h = 0`` of least ``B``-norm."""
    return solve_constrained(terms.inverse_inertia, None, terms.jacobian, -terms.residual,
                             free=np.zeros(terms.inverse_inertia.shape[0]))[0]
