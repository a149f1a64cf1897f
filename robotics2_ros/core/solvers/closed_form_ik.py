"""Closed-form fast path of eq. (4): 3 joints, a 2-D primary and a 1-D secondary task.

``ClosedFormTaskPrioritySolver`` has the interface of the solvers in ``velocity_ik``
(``solve(jacobians, velocities) -> VelocitySolution``) and returns what
``TaskPrioritySolver`` returns, computed with a handful of scalar operations instead of two
SVDs.  With J1 (2, 3) of rows r1, r2, J2 (1, 3) of row j, v (2,) and ydot (1,):

* n = r1 x r2 spans the null space of J1, and |n|^2 = det(J1 J1^T) (Lagrange's identity).
  J1# = J1^T (J1 J1^T)^-1 = J1^T adj(G) / |n|^2 with G = J1 J1^T = [[a, b], [b, c]]; by the
  BAC-CAB rule its columns are (r2 x n, n x r1) / |n|^2 (the dual basis of r1, r2 in the
  row space), so J1# v = m x n with m = (v1 r2 - v2 r1) / |n|^2.  This form never builds G
  (which would square the condition number of J1) and takes the determinant from the cross
  product, not as a c - b^2: its rounding stays eps times cond(J1), as the SVD's does.
* P1 = I - J1# J1 = n n^T / |n|^2, so J2 P1 = (j.n / |n|^2) n^T: its one singular value is
  |j.n| / |n| and its pseudoinverse is n / (j.n).  Eq. (4) becomes
  qdot = J1# v + n (ydot - j J1# v) / (j.n)
  (the re-projection by P1 that ``TaskPrioritySolver`` applies is the identity on n).
* sigma_min(J1) = |n| / sqrt(lambda_max(G)), lambda_max = (a + c + sqrt((a - c)^2 + 4 b^2)) / 2.

When it falls back.  The fast path answers only where it agrees with the general solver to
about 1e-12 relative; everywhere else it returns exactly what the fallback
(``TaskPrioritySolver(rank_tolerance)``) returns:

* the problem is not the exercise's shape (not two levels, not J1 (2, 3) and J2 (1, 3) with
  velocities (2,) and (1,)), or holds a non-finite number (the fallback raises its usual
  ``ValueError``);
* the configuration is singular or near it: sigma_min(J1) or sigma(J2 P1) at or below
  ``NEAR_SINGULAR_FACTOR * rank_tolerance`` (the general solver truncates at
  ``rank_tolerance``; the factor keeps rounding from putting the two on different sides of
  it), or the problem is ill-conditioned:
  (|J1|_F / sigma_min(J1)) (|J2| / sigma(J2 P1)) > ``condition_limit``.  Any two correct
  floating-point evaluations of eq. (4) differ by about eps times that product (the secondary
  step divides by sigma(J2 P1), whose rounding grows with the conditioning of J1), so next to
  an algorithmic or kinematic singularity no closed form can match the SVD to 1e-10; the
  solver hands those states to the SVD instead.  At a singularity both therefore return the
  same truncated answer (bit for bit).

``fast_solves`` and ``fallback_solves`` count how often each path answered.  Never imports
rclpy.

Example:
    >>> import numpy as np
    >>> j1 = np.array([[-1.0, -1.0, 0.0], [1.0, 0.0, 1.0]])
    >>> j2 = np.array([[1.0, 0.0, 0.0]])
    >>> sol = ClosedFormTaskPrioritySolver().solve([j1, j2], [np.zeros(2), np.ones(1)])
    >>> [round(x, 12) for x in sol.qdot.tolist()]
    [1.0, -1.0, -1.0]

"""

import math

import numpy as np

from robotics2_ros.core.solvers.velocity_ik import (
    DEFAULT_RANK_TOLERANCE, TaskPrioritySolver, VelocitySolution, VelocitySolver)

#: The fast path needs both singular values above this multiple of the rank tolerance.
NEAR_SINGULAR_FACTOR = 2.0

#: Default bound on (|J1|_F / sigma_min(J1)) (|J2| / sigma(J2 P1)) for the fast path: with
#: eps = 2.2e-16 the two evaluations then agree to a few 1e-12, relative.
DEFAULT_CONDITION_LIMIT = 1e3

_ZEROS = (0.0, 0.0)
_ONES = (1.0, 1.0)
_sqrt = math.sqrt
_isfinite = math.isfinite


class ClosedFormTaskPrioritySolver(VelocitySolver):
    """Eq. (4) in closed form for the exercise's shape; ``TaskPrioritySolver`` everywhere else.

    Args:
        rank_tolerance: as ``TaskPrioritySolver`` (singular values at or below it count as
            zero); the fallback is ``TaskPrioritySolver(rank_tolerance)``.
        condition_limit: largest (|J1|_F / sigma_min(J1)) (|J2| / sigma(J2 P1)) answered in
            closed form (see the module docstring); must be >= 1.

    """

    name = 'task_priority'

    def __init__(self, rank_tolerance: float = DEFAULT_RANK_TOLERANCE,
                 condition_limit: float = DEFAULT_CONDITION_LIMIT):
        if not (math.isfinite(rank_tolerance) and rank_tolerance >= 0.0):
            raise ValueError(f'rank_tolerance = {rank_tolerance!r} must be finite and >= 0')
        if not (math.isfinite(condition_limit) and condition_limit >= 1.0):
            raise ValueError(f'condition_limit = {condition_limit!r} must be finite and >= 1')
        self.rank_tolerance = rank_tolerance
        self.condition_limit = condition_limit
        self.fallback = TaskPrioritySolver(rank_tolerance)
        self.fast_solves = 0
        self.fallback_solves = 0
        self._sigma_floor = NEAR_SINGULAR_FACTOR * rank_tolerance

    def solve(self, jacobians, velocities) -> VelocitySolution:
        """Eq. (4): J1# v + (J2 P1)# (ydot - J2 J1# v), in closed form where it is safe."""
        solution = self._closed_form(jacobians, velocities)
        if solution is None:
            self.fallback_solves += 1
            return self.fallback.solve(jacobians, velocities)
        self.fast_solves += 1
        return solution

    def _closed_form(self, jacobians, velocities):
        """Return the VelocitySolution, or None where the fallback must answer."""
        try:
            j1, j2 = jacobians
            v, ydot = velocities
            (a1, a2, a3), (b1, b2, b3) = j1.tolist()
            ((c1, c2, c3),) = j2.tolist()
            v1, v2 = v.tolist()
            (y,) = ydot.tolist()
            # Null-space direction n = r1 x r2 and the Gram matrix G = [[a, b], [b, c]].
            n1 = a2 * b3 - a3 * b2
            n2 = a3 * b1 - a1 * b3
            n3 = a1 * b2 - a2 * b1
            det = n1 * n1 + n2 * n2 + n3 * n3
            a = a1 * a1 + a2 * a2 + a3 * a3
            b = a1 * b1 + a2 * b2 + a3 * b3
            c = b1 * b1 + b2 * b2 + b3 * b3
            j_norm_sq = c1 * c1 + c2 * c2 + c3 * c3
            jn = c1 * n1 + c2 * n2 + c3 * n3
            diff = a - c
            lam_max = 0.5 * (a + c + _sqrt(diff * diff + 4.0 * b * b))
            # Comparisons are False on NaN: a non-finite J1 or J2 (or an overflow) falls back.
            if not (det > 0.0 and lam_max > 0.0 and j_norm_sq > 0.0):
                return None
            norm_n = _sqrt(det)
            sigma1 = norm_n / _sqrt(lam_max)
            sigma2 = abs(jn) / norm_n
            floor = self._sigma_floor
            bound = self.condition_limit * sigma1 * sigma2  # (** would raise on overflow)
            if not (sigma1 > floor and sigma2 > floor
                    and (a + c) * j_norm_sq <= bound * bound):
                return None
            # Primary: J1# v = (v1 r2 x n + v2 n x r1) / |n|^2 = m x n, m = (v1 r2 - v2 r1) / |n|^2
            # (the columns of J1# are the dual basis of r1, r2 in the row space of J1).
            m1 = (v1 * b1 - v2 * a1) / det
            m2 = (v1 * b2 - v2 * a2) / det
            m3 = (v1 * b3 - v2 * a3) / det
            p1 = m2 * n3 - m3 * n2
            p2 = m3 * n1 - m1 * n3
            p3 = m1 * n2 - m2 * n1
            # Secondary: n (ydot - j J1# v) / (j.n).
            f = (y - (c1 * p1 + c2 * p2 + c3 * p3)) / jn
            s1 = f * n1
            s2 = f * n2
            s3 = f * n3
            q1 = p1 + s1
            q2 = p2 + s2
            q3 = p3 + s3
            # A non-finite v or ydot (or an overflow) ends here.
            if not _isfinite(q1 + q2 + q3):
                return None
        except (AttributeError, TypeError, ValueError, ArithmeticError):
            return None  # not the exercise's shape, not arrays, or not real numbers
        return VelocitySolution(
            np.array((q1, q2, q3)), (sigma1, sigma2), _ZEROS, False, _ONES,
            (np.array((p1, p2, p3)), np.array((s1, s2, s3))))
