"""Inverse differential kinematics at velocity level: task priority and its relatives.

Every solver takes the task Jacobians (highest priority first, each (m_k, n), in whatever joint
coordinates the caller works in) and the desired task velocities, and returns a
``VelocitySolution``.  Pseudoinverses are minimum-norm in those joint coordinates.

Solvers (``make_solver(name)``):

* ``task_priority``: the exercise's eq. (4), two levels,
  qdot = J1# v + (J2 P1)# (ydot - J2 J1# v),   P1 = I - J1# J1.
* ``task_priority_alpha``: the exercise's alpha form for a 1-D secondary task,
  qdot = J1# v + alpha P1 J2^T,   alpha = (ydot - J2 J1# v) / (J2 P1 J2^T).
* ``extended``: qdot = J_E^-1 (v, ydot) with the stacked (extended) Jacobian; blows up at
  algorithmic singularities, kept for comparison.
* ``recursive``: the recursive task-priority formula for any number of levels
  (Siciliano-Slotine), qdot_k = qdot_{k-1} + (J_k P_{k-1})# (v_k - J_k qdot_{k-1}), with
  P_k = I - J_A,k# J_A,k the null-space projector of the augmented Jacobian of levels 1..k.
* ``robust``: the recursive formula with damped least squares whose damping grows smoothly as
  the smallest singular value of each projected Jacobian drops below a threshold
  (Nakamura-Hanafusa 1986 variable damping, as used by Chiaverini 1997), plus optional
  task scaling that shrinks the lowest-priority contributions first to respect a joint-speed
  bound.  Damped pseudoinverses of J_k P_{k-1} stay in the range of P_{k-1}, so higher-priority
  tasks are untouched; the primary task is damped only where sigma_min(J1) falls below its own
  (small) threshold, i.e. next to a kinematic singularity.

Singular values below ``rank_tolerance`` (absolute, in the Jacobian's units) count as zero in
undamped pseudoinverses: at an exact singularity the truncated direction contributes nothing.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np

#: Singular values below this (absolute) count as zero in undamped pseudoinverses.
DEFAULT_RANK_TOLERANCE = 1e-9


@dataclass(frozen=True)
class VelocitySolution:
    """Result of a velocity-level inverse kinematics solve.

    Attributes:
        qdot: joint velocities [rad/s], shape (n,), in the caller's joint coordinates.
        singular_values: per priority level, the smallest singular value of the projected
            Jacobian J_k P_{k-1} (level 0: of J1 itself); for ``extended``, of J_E.
        damping: per level, the damping factor used (0 where undamped).
        singular: True if some level was rank-deficient (truncated or damped).
        task_scale: per level, the factor in [0, 1] applied to that level's contribution by
            task scaling (1 where nothing was scaled).
        contributions: per level, that level's joint-velocity contribution (they add up to
            ``qdot`` before task scaling); ``extended`` has no levels: all of it is level 0.
            A caller can saturate by priority with ``scale_lowest_priority_first``.

    """

    qdot: np.ndarray
    singular_values: tuple
    damping: tuple
    singular: bool
    task_scale: tuple
    contributions: tuple = ()

    @property
    def scaled(self) -> bool:
        """True if task scaling shrank any level's contribution."""
        return any(s < 1.0 for s in self.task_scale)


def pseudoinverse(mat: np.ndarray, tol: float = DEFAULT_RANK_TOLERANCE):
    """Minimum-norm pseudoinverse of ``mat`` by SVD, and its singular values.

    Singular values <= ``tol`` count as zero (absolute threshold).
    Returns (pinv (n, m), singular values (min(m, n),)).
    """
    u, s, vt = np.linalg.svd(mat, full_matrices=False)
    inv = np.divide(1.0, s, out=np.zeros_like(s), where=s > tol)
    return (vt.T * inv) @ u.T, s


def damped_pseudoinverse(mat: np.ndarray, damping: float):
    """Damped least-squares inverse M^T (M M^T + damping^2 I)^-1, and M's singular values."""
    u, s, vt = np.linalg.svd(mat, full_matrices=False)
    gain = s / (s * s + damping * damping) if damping > 0.0 else np.divide(
        1.0, s, out=np.zeros_like(s), where=s > 0.0)
    return (vt.T * gain) @ u.T, s


@dataclass(frozen=True)
class DampingSchedule:
    """Variable damping lambda(sigma) that grows smoothly as sigma drops below a threshold.

    lambda^2 = max_damping^2 (1 - (sigma / threshold)^2) for sigma < threshold, else 0
    (Nakamura-Hanafusa; Chiaverini 1997).  With ``max_damping == threshold`` the damped gain
    sigma / (sigma^2 + lambda^2) rises monotonically to 1 / threshold and never exceeds it, so
    the joint velocity a level can demand is at most |task error| / threshold.

    Attributes:
        threshold: singular value below which damping starts (Jacobian units, m/rad here).
        max_damping: damping at sigma = 0 (same units).

    """

    threshold: float = 0.1
    max_damping: float = 0.1

    def __post_init__(self):
        for field in ('threshold', 'max_damping'):
            value = getattr(self, field)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f'{field} = {value!r} must be finite and > 0')

    def damping(self, sigma: float) -> float:
        """Damping factor for smallest singular value ``sigma``."""
        if sigma >= self.threshold:
            return 0.0
        ratio = sigma / self.threshold
        return self.max_damping * float(np.sqrt(1.0 - ratio * ratio))


def _as_problem(jacobians: Sequence[np.ndarray], velocities: Sequence[np.ndarray]):
    jacs = [_as_float_array(j, 2) for j in jacobians]
    vels = [_as_float_array(v, 1) for v in velocities]
    if not jacs or len(jacs) != len(vels):
        raise ValueError(f'{len(jacs)} Jacobians for {len(vels)} task velocities')
    n = jacs[0].shape[1]
    for k, (j, v) in enumerate(zip(jacs, vels)):
        if j.shape[1] != n or j.shape[0] != v.shape[0]:
            raise ValueError(
                f'task {k}: Jacobian shape {j.shape} does not fit velocity {v.shape} and n={n}')
        # A finite sum proves every entry finite at a third of the cost of isfinite().all()
        # (this runs on every solve of a 1 kHz loop); only an overflowing sum is looked at.
        if not (math.isfinite(j.sum()) or np.isfinite(j).all()) or not (
                math.isfinite(v.sum()) or np.isfinite(v).all()):
            raise ValueError(f'task {k}: non-finite Jacobian or velocity')
    return jacs, vels, n


def _as_float_array(value, ndim: int) -> np.ndarray:
    if type(value) is np.ndarray and value.ndim == ndim and value.dtype == np.float64:
        return value
    value = np.asarray(value, dtype=float)
    return np.atleast_2d(value) if ndim == 2 else np.atleast_1d(value)


def _min_singular(s: np.ndarray, rows: int) -> float:
    # A (m, n) matrix with m > n has fewer singular values than rows: the missing ones are 0.
    return float(s.min()) if s.size >= rows else 0.0


class VelocitySolver:
    """Common interface: ``solve(jacobians, velocities) -> VelocitySolution``."""

    name = 'solver'

    def solve(self, jacobians, velocities) -> VelocitySolution:
        """Joint velocities realising the task velocities by this solver's rule."""
        raise NotImplementedError


class TaskPrioritySolver(VelocitySolver):
    """The exercise's eq. (4) for exactly two priority levels."""

    name = 'task_priority'

    def __init__(self, rank_tolerance: float = DEFAULT_RANK_TOLERANCE):
        self.rank_tolerance = rank_tolerance

    def solve(self, jacobians, velocities):
        """Eq. (4): J1# v + (J2 P1)# (ydot - J2 J1# v)."""
        (j1, j2), (v, ydot), n = _check_levels(jacobians, velocities, 2)
        j1_pinv, s1 = pseudoinverse(j1, self.rank_tolerance)
        q_primary = j1_pinv @ v
        p1 = np.eye(n) - j1_pinv @ j1
        proj_pinv, s2 = pseudoinverse(j2 @ p1, self.rank_tolerance)
        # (J2 P1)# already lies in range(P1); projecting once more is exact in theory and, in
        # floating point, cuts the leak into the primary task from eps/sigma^2 to eps/sigma.
        q_secondary = p1 @ (proj_pinv @ (ydot - j2 @ q_primary))
        sig = (_min_singular(s1, j1.shape[0]), _min_singular(s2, j2.shape[0]))
        return VelocitySolution(q_primary + q_secondary, sig, (0.0, 0.0),
                                min(sig) <= self.rank_tolerance, (1.0, 1.0),
                                (q_primary, q_secondary))


class TaskPriorityAlphaSolver(VelocitySolver):
    """The exercise's alpha form of eq. (4), valid for a 1-D secondary task."""

    name = 'task_priority_alpha'

    def __init__(self, rank_tolerance: float = DEFAULT_RANK_TOLERANCE):
        self.rank_tolerance = rank_tolerance

    def solve(self, jacobians, velocities):
        """J1# v + alpha P1 J2^T; alpha = 0 where J2 P1 J2^T <= rank_tolerance^2."""
        (j1, j2), (v, ydot), n = _check_levels(jacobians, velocities, 2)
        if j2.shape[0] != 1:
            raise ValueError(f'the alpha form needs a 1-D secondary task, got {j2.shape[0]}-D')
        j1_pinv, s1 = pseudoinverse(j1, self.rank_tolerance)
        q_primary = j1_pinv @ v
        p1 = np.eye(n) - j1_pinv @ j1
        p1_j2t = p1 @ j2[0]
        # J2 P1 J2^T = |P1 J2^T|^2 (P1 symmetric, idempotent).  Taking the norm of the vector
        # rather than sqrt(J2 P1 J2^T) keeps rounding at eps, not sqrt(eps), next to zero.
        sigma2 = float(np.linalg.norm(p1_j2t))
        alpha = 0.0
        if sigma2 > self.rank_tolerance:
            alpha = float(ydot[0] - j2[0] @ q_primary) / (sigma2 * sigma2)
        sig = (_min_singular(s1, j1.shape[0]), sigma2)
        q_secondary = p1 @ (alpha * p1_j2t)  # re-projected, as in TaskPrioritySolver
        return VelocitySolution(q_primary + q_secondary, sig, (0.0, 0.0),
                                min(sig) <= self.rank_tolerance, (1.0, 1.0),
                                (q_primary, q_secondary))


class ExtendedJacobianSolver(VelocitySolver):
    """qdot = J_E^-1 (v, ydot): no priorities; blows up next to det J_E = 0."""

    name = 'extended'

    def __init__(self, rank_tolerance: float = DEFAULT_RANK_TOLERANCE):
        self.rank_tolerance = rank_tolerance

    def solve(self, jacobians, velocities):
        """Inverse of the stacked Jacobian; at an exact singularity, its pseudoinverse."""
        jacs, vels, n = _as_problem(jacobians, velocities)
        j_ext = np.vstack(jacs)
        x_ext = np.concatenate(vels)
        j_pinv, s = pseudoinverse(j_ext, self.rank_tolerance)
        sigma = _min_singular(s, j_ext.shape[0])
        count = len(jacs)
        qdot = j_pinv @ x_ext
        return VelocitySolution(qdot, (sigma,) * count, (0.0,) * count,
                                sigma <= self.rank_tolerance, (1.0,) * count,
                                (qdot,) + (np.zeros(n),) * (count - 1))


class RecursiveTaskPrioritySolver(VelocitySolver):
    """Recursive task priority for any number of levels, optionally damped and speed-bounded.

    Args:
        rank_tolerance: singular values at or below this count as zero (undamped levels).
        damping: schedule for levels 2..N (None: undamped pseudoinverses).
        primary_damping: schedule for level 1 (None: undamped, exact wherever J1 has rank).
        max_joint_speed: if set [rad/s], the contributions of the lowest-priority levels are
            scaled down first so that max |qdot_i| stays at or below it; the primary level is
            scaled only if it alone exceeds the bound.

    """

    name = 'recursive'

    def __init__(self, rank_tolerance: float = DEFAULT_RANK_TOLERANCE,
                 damping: Optional[DampingSchedule] = None,
                 primary_damping: Optional[DampingSchedule] = None,
                 max_joint_speed: Optional[float] = None):
        if max_joint_speed is not None and not (np.isfinite(max_joint_speed)
                                                and max_joint_speed > 0.0):
            raise ValueError(f'max_joint_speed = {max_joint_speed!r} must be finite and > 0')
        self.rank_tolerance = rank_tolerance
        self.damping = damping
        self.primary_damping = primary_damping
        self.max_joint_speed = max_joint_speed

    def solve(self, jacobians, velocities, checked: bool = False):
        """Level-by-level solution; see the module docstring for the formula.

        ``checked=True`` skips the validation of shapes and finiteness, for a caller that
        guarantees both (the control law: its Jacobians come from a checked configuration,
        its task velocities are checked finite one by one); a third of a solve otherwise.
        """
        if checked:
            jacs, vels, n = jacobians, velocities, jacobians[0].shape[1]
        else:
            jacs, vels, n = _as_problem(jacobians, velocities)
        identity = _IDENTITIES.get(n)  # a posture's Jacobian, when it is this very array
        if (len(jacs) == 2 and jacs[1] is identity and jacs[0] is not identity
                and self.damping is None and self.primary_damping is None
                and self.max_joint_speed is None):
            return self._task_and_posture(jacs[0], vels[0], vels[1], n)
        qdot = None  # zero before the first level, without building it
        projector = None  # the identity before the first level, without building it
        free = n  # rank of the projector: the freedom the levels above left
        count = len(jacs)
        contributions, sigmas, dampings = [], [], []
        singular = False
        for level, (jac, vel) in enumerate(zip(jacs, vels)):
            schedule = self.primary_damping if level == 0 else self.damping
            on_projector = jac is identity
            if on_projector:
                # J_k = I: M = P_{k-1}, an orthogonal projector, and M# = M; no decomposition.
                proj_pinv, sigma = _projector_level(projector, n, free)
                projected = proj_pinv
                residual = vel if qdot is None else vel - qdot
            else:
                # ndarray.dot, not @: for these tiny matrices it is several times cheaper.
                projected = jac if projector is None else jac.dot(projector)
                proj_pinv, sigma, rank = _level_pseudoinverse(projected, self.rank_tolerance)
                residual = vel if qdot is None else vel - jac.dot(qdot)
            lam = 0.0
            if schedule is None:
                singular |= sigma <= self.rank_tolerance
                damped = proj_pinv
            else:
                lam = schedule.damping(sigma)
                singular |= lam > 0.0
                if lam == 0.0:
                    damped = proj_pinv
                elif on_projector:
                    # A projector's singular values are 1 and 0: the damped gains 1 / (1 + l^2)
                    # and 0, i.e. M / (1 + l^2).
                    damped = proj_pinv * (1.0 / (1.0 + lam * lam))
                else:
                    damped = damped_pseudoinverse(projected, lam)[0]
            step = damped.dot(residual)
            contributions.append(step)
            qdot = step if qdot is None else qdot + step
            sigmas.append(sigma)
            dampings.append(lam)
            if level + 1 < count:
                if on_projector:  # M# M = M: nothing is left for the levels below
                    projector, free = np.zeros((n, n)), 0
                    continue
                # Null space of levels 1..k inside that of 1..k-1: P_k = P_{k-1} - M# M with
                # M = J_k P_{k-1}, whose rows lie in range(P_{k-1}); the undamped M# is the
                # one that spans M's row space, whatever the damping of the step.
                drop = proj_pinv.dot(projected)
                projector = (_identity(n) - drop) if projector is None else projector - drop
                free -= rank
        scales = (1.0,) * count
        if self.max_joint_speed is not None:
            qdot, scales = scale_lowest_priority_first(contributions, self.max_joint_speed)
        return VelocitySolution(qdot, tuple(sigmas), tuple(dampings), singular, scales,
                                tuple(contributions))

    def _task_and_posture(self, jac, vel, posture, n):
        """Return the loop's answer for [a task, a posture below it], undamped, in a line.

        The commonest stack of a URDF arm (a link task, then the posture in its null space);
        without the loop's bookkeeping its cost is the task level's pseudoinverse and four
        products.  P1 r = r - J# (J r) (P1 = I - J# J is never built); P1# = P1, whose
        smallest singular value is 0 where J takes any rank (1 where it takes none); where J
        takes all n joints the posture gets exactly nothing, as the SVD's truncation gives.
        """
        tol = self.rank_tolerance
        rows = jac.shape[0]
        found = gram_pseudoinverse(jac, tol) if 2 < rows <= n else None
        if found is not None:  # a well-conditioned pose or position task: straight to the Gram
            pinv, sigma, rank = found[0], math.sqrt(float(found[1][0])), rows
        else:
            pinv, sigma, rank = _level_pseudoinverse(jac, tol)
        primary = pinv.dot(vel)
        residual = posture - primary
        if rank >= n:
            secondary, sigma2 = np.zeros(n), 0.0
        else:
            secondary = residual - pinv.dot(jac.dot(residual))
            sigma2 = 0.0 if rank else 1.0
        return VelocitySolution(primary + secondary, (sigma, sigma2), (0.0, 0.0),
                                sigma <= tol or sigma2 <= tol, (1.0, 1.0),
                                (primary, secondary))


_IDENTITIES = {}


def _identity(n: int) -> np.ndarray:
    # Read-only and shared: building np.eye(n) costs as much as a level's products.
    eye = _IDENTITIES.get(n)
    if eye is None:
        eye = _IDENTITIES[n] = np.eye(n)
        eye.flags.writeable = False
    return eye


def identity_jacobian(n: int) -> np.ndarray:
    """Return the (n, n) identity, read-only and shared: the Jacobian of a task on all joints.

    ``RecursiveTaskPrioritySolver`` knows this very array (a posture task's Jacobian) and
    solves its level without a decomposition: J_k P_{k-1} = P_{k-1} is an orthogonal
    projector, its own pseudoinverse.  Any other array, ``np.eye(n)`` included, takes the
    general path, with the same answer to rounding.
    """
    return _identity(n)


def _projector_level(projector, n: int, free: int):
    """Return (M#, sigma_min) for M = P, the orthogonal projector of the levels above.

    M# = P (P symmetric and idempotent); its singular values are 1 (``free`` = rank P of
    them: n minus the ranks the levels above kept) and 0, so sigma_min is 1 where the levels
    above took nothing (P = I) and 0 otherwise.  Where no freedom is left, M# is exactly
    zero, as the SVD's truncation makes it.
    """
    if projector is None:
        return _identity(n), 1.0
    if free <= 0:
        return np.zeros((n, n)), 0.0
    return projector, 1.0 if free >= n else 0.0


#: Below this ratio sigma_min^2 / sigma_max^2, a level's pseudoinverse comes from an SVD: the
#: Gram form loses about eps / ratio of relative accuracy, too much next to a singularity.
GRAM_CONDITION_FLOOR = 1e-6


#: eigenpy's (Eigen's) SelfAdjointEigenSolver, its success code and option for eigenvalues
#: only, and its Cholesky LLT; None where eigenpy (installed with Pinocchio) is missing.  Looked
#: up at the first use, not at import.
_EIGEN_SOLVER = ()


def gram_pseudoinverse(mat: np.ndarray, tol: float):
    """Return (M#, eigenvalues of M M^T ascending) for a well-conditioned (m, n) M, m <= n.

    M# = M^T (M M^T)^-1, where the Gram matrix G = M M^T has its smallest eigenvalue above
    ``GRAM_CONDITION_FLOOR`` times its largest and above tol^2; None otherwise (the caller then
    takes the SVD: the Gram form loses eps / ratio of relative accuracy).  Through eigenpy
    (Eigen) where it is installed: G's eigenvalues alone, then a Cholesky solve G X = M,
    X^T = M#; for a pose task's 6x6 G that costs a third of ``numpy.linalg.eigh``, whose Python
    wrapper alone (checks, error state, result tuple) outweighs LAPACK's work at this size.
    Without eigenpy, ``numpy.linalg.eigh`` and M^T V diag(1/w) V^T.
    """
    global _EIGEN_SOLVER
    if _EIGEN_SOLVER == ():
        try:
            from eigenpy import ComputationInfo, DecompositionOptions, LLT, \
                SelfAdjointEigenSolver
            _EIGEN_SOLVER = (SelfAdjointEigenSolver, ComputationInfo.Success,
                             DecompositionOptions.EigenvaluesOnly, LLT)
        except ImportError:
            _EIGEN_SOLVER = None
    gram = mat.dot(mat.T)
    if _EIGEN_SOLVER is None:
        try:
            eig, vecs = np.linalg.eigh(gram)
        except np.linalg.LinAlgError:
            return None
    else:
        solver_type, success, values_only, cholesky = _EIGEN_SOLVER
        solver = solver_type(gram, values_only)
        if solver.info() != success:
            return None
        eig = solver.eigenvalues()
    low, high = float(eig[0]), float(eig[-1])
    if not (low > GRAM_CONDITION_FLOOR * high and low > tol * tol):
        return None
    if _EIGEN_SOLVER is None:
        return mat.T.dot((vecs / eig).dot(vecs.T)), eig
    # Positive definite with condition below 1e6 (just checked): the factorisation holds.
    return cholesky(gram).solve(mat).T, eig


def _level_pseudoinverse(mat: np.ndarray, tol: float):
    """Return (M#, sigma_min, rank) for one level's (m, n) matrix M.

    Well-conditioned levels (the common case) take M# = M^T (M M^T)^-1 with the small Gram
    matrix inverted in closed form for m <= 2: several times cheaper than an SVD for the
    exercise's sizes.  Anything else (m > n, nearly or exactly singular) goes through the SVD
    with singular values <= ``tol`` truncated, as ``pseudoinverse`` does.  ``rank`` is the
    number of singular values M# inverts (m on the Gram path).
    """
    rows, cols = mat.shape
    if rows <= cols:
        if rows == 1:
            g = float(mat.dot(mat.T)[0, 0])
            if g > tol * tol:
                return mat.T / g, math.sqrt(g), 1
            # The one singular value is sqrt(g) <= tol: truncated, as the SVD would.
            return np.zeros((cols, 1)), math.sqrt(g), 0
        elif rows == 2:
            gram = mat.dot(mat.T)
            a, b, c = float(gram[0, 0]), float(gram[0, 1]), float(gram[1, 1])
            half_gap = math.hypot(0.5 * (a - c), b)
            largest = 0.5 * (a + c) + half_gap
            det = a * c - b * b
            # sigma_min^2 = det / largest: the relative condition and, as the SVD would, the
            # absolute rank tolerance (a level left no freedom is rounding, ~1e-16, both ways).
            if det > GRAM_CONDITION_FLOOR * largest * largest and det > tol * tol * largest > 0:
                inverse = np.array(((c, -b), (-b, a))) / det
                return mat.T.dot(inverse), math.sqrt(det / largest), 2
        else:
            found = gram_pseudoinverse(mat, tol)
            if found is not None:
                return found[0], math.sqrt(float(found[1][0])), rows
    inv, s = pseudoinverse(mat, tol)
    return inv, _min_singular(s, rows), int(np.count_nonzero(s > tol))


def robust_solver(threshold: float = 0.1, max_damping: float = 0.1,
                  primary_threshold: float = 0.01, primary_max_damping: float = 0.01,
                  max_joint_speed: Optional[float] = None,
                  rank_tolerance: float = DEFAULT_RANK_TOLERANCE) -> RecursiveTaskPrioritySolver:
    """Build the singularity-robust task-priority solver (``robust``), documented defaults.

    Secondary levels are damped below sigma = ``threshold`` (0.1 m/rad), the primary only below
    ``primary_threshold`` (0.01 m/rad, i.e. within a hair of a kinematic singularity).
    """
    solver = RecursiveTaskPrioritySolver(
        rank_tolerance=rank_tolerance,
        damping=DampingSchedule(threshold, max_damping),
        primary_damping=DampingSchedule(primary_threshold, primary_max_damping),
        max_joint_speed=max_joint_speed)
    solver.name = 'robust'
    return solver


def scale_lowest_priority_first(contributions: Sequence[np.ndarray], limit, lower=None):
    """Sum per-level joint-velocity contributions, shrinking low priorities to obey a bound.

    The bound is |qdot_i| <= ``limit`` (a number or one per joint), or, with ``lower`` given,
    the box lower_i <= qdot_i <= limit_i [rad/s].  Levels are kept whole from the top while
    their running sum stays in the bound; the first level that would break it is scaled by the
    largest factor in [0, 1] that keeps it, and lower levels are dropped.  If the primary alone
    breaks it, the primary is scaled uniformly (its direction kept).  Returns (qdot, per-level
    scale factors).  A box that does not hold zero (a joint past a position limit being
    pushed back) can leave the sum outside it: the caller clips.
    """
    upper = np.asarray(limit, dtype=float)
    lower = -upper if lower is None else np.asarray(lower, dtype=float)
    total = np.zeros_like(contributions[0])
    scales = []
    room = True
    for step in contributions:
        if not room:
            scales.append(0.0)
            continue
        candidate = total + step
        if ((candidate <= upper) & (candidate >= lower)).all():
            total = candidate
            scales.append(1.0)
            continue
        factor = largest_feasible_factor(total, step, lower, upper)
        total = total + factor * step
        scales.append(factor)
        room = False
    return total, tuple(scales)


def largest_feasible_factor(base: np.ndarray, step: np.ndarray, lower, upper) -> float:
    """Largest s in [0, 1] with lower <= base + s step <= upper, per joint (0 if none).

    ``base`` is assumed inside the box; joints where it is not constrain nothing more.
    """
    base, step = np.asarray(base, float), np.asarray(step, float)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    if lower.shape != base.shape:  # a number, or one bound for every joint
        lower = np.broadcast_to(lower, base.shape)
    if upper.shape != base.shape:
        upper = np.broadcast_to(upper, base.shape)
    factor = 1.0
    # Only a step that leaves the box within [0, 1] constrains the factor.
    over = (step > 0.0) & (base + step > upper)
    if over.any():
        factor = min(factor, float(np.min((upper[over] - base[over]) / step[over])))
    under = (step < 0.0) & (base + step < lower)
    if under.any():
        factor = min(factor, float(np.min((lower[under] - base[under]) / step[under])))
    return max(0.0, factor)


def scale_to_limit(qdot: np.ndarray, limit, lower=None):
    """Uniformly scale ``qdot`` into |qdot_i| <= ``limit`` or the box [lower, limit].

    The direction is kept.  Returns (scaled qdot, factor in [0, 1]).
    """
    if lower is None:
        if not qdot.size:
            peak = 0.0
        elif isinstance(limit, float):
            # Dividing by one positive number keeps the order: the peak of |qdot| / limit.
            peak = float(np.abs(qdot).max()) / limit
        else:
            peak = float(np.max(np.abs(qdot) / limit))
        if peak <= 1.0:
            return qdot, 1.0
        return qdot / peak, 1.0 / peak
    factor = largest_feasible_factor(np.zeros_like(qdot), qdot, lower, limit)
    return (qdot, 1.0) if factor >= 1.0 else (qdot * factor, factor)


def _check_levels(jacobians, velocities, count):
    jacs, vels, n = _as_problem(jacobians, velocities)
    if len(jacs) != count:
        raise ValueError(f'this solver takes {count} priority levels, got {len(jacs)}')
    return jacs, vels, n


SOLVER_NAMES = ('task_priority', 'task_priority_alpha', 'robust', 'extended', 'recursive')


def make_solver(name: str, **options) -> VelocitySolver:
    """Build a solver by name (``SOLVER_NAMES``); options go to its constructor."""
    factories = {
        'task_priority': TaskPrioritySolver,
        'task_priority_alpha': TaskPriorityAlphaSolver,
        'extended': ExtendedJacobianSolver,
        'recursive': RecursiveTaskPrioritySolver,
        'robust': robust_solver,
    }
    if name not in factories:
        raise ValueError(f'method {name!r} is not one of {", ".join(SOLVER_NAMES)}')
    return factories[name](**options)
