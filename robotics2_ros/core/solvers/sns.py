"""Task priority under hard joint-velocity bounds: saturation in the null space (SNS).

Flacco, De Luca, Khatib, "Control of Redundant Robots Under Hard Joint Constraints: Saturation
in the Null Space", IEEE T-RO 31(3), 2015 (and ICRA 2012).  Given task Jacobians J_1..J_l
(highest priority first, each (m_k, n)), task velocities xdot_k and a box lower <= qdot <= upper
(e.g. from ``robotics2_ros.core.joint_limits.velocity_bounds``; it need not contain 0), level k
is solved in the null space of the levels above, starting from the command q_{k-1} of those
levels (q_0 = 0):

* qdot_k = base + (J_k Pbar)# (s_k xdot_k - J_k base), where base starts at q_{k-1} and takes
  the saturated joints to their bounds by the minimum-norm change in range(P_{k-1}), and Pbar
  is the projector onto range(P_{k-1}) with the saturated joints' directions removed, so
  nothing the level adds moves a saturated joint or a higher-priority task;
* while qdot_k leaves the box, the most critical joint (the one that stops a scaled task
  earliest) is saturated at the bound it crosses and the level is recomputed; each time the
  largest task-scaling factor s in [0, 1] keeping qdot_k in the box is computed, and the best
  (largest s) solution is remembered;
* when no joint is left to saturate without losing rank in J_k Pbar, the level takes the best
  scaled solution.

What every level guarantees, for any box (with or without 0 in it):

* **Kept** (``least_squares[k]`` False): J_k qdot = s_k xdot_k with 0 <= s_k <= 1 (up to
  rounding and the rank of J_k P_{k-1}: a direction of xdot_k that J_k P_{k-1} cannot reach
  is left as the levels above made it).  s_k = 0 is a level held still, not dropped.
* **Least squares** (``least_squares[k]`` True, ``task_scale[k]`` 0): where no s >= 0 fits
  (not even holding the task still: a joint that must move back from past a limit moves the
  task, or an acceleration bound cannot stop a moving task within one step), qdot minimises
  |J_k qdot - xdot_k| inside the box with the levels above held.  The same as the kept case
  when that minimum is 0 (then s_k = 1).
* Every level, kept or not, is held by all the levels below it (strict priority), and qdot is
  inside the box: the solver's points are, up to ``BOX_TOLERANCE``; the final clip only
  removes that rounding, and a command further out raises ``FloatingPointError``.

The first trial of a level is the minimum-norm family from q_{k-1}: at level 1 from 0, so s_1
is never below the factor that scales J_1# xdot_1 into the box, where one exists.  Where that
family misses the box for every s in [0, 1] (at level 1 only a box without 0 can make it; below,
also the point the levels above chose), level 1 first tries the family from the point of the
box nearest 0, and every level then takes the exact path:
a bounded least-squares solve (``_box_least_squares``: an active-set method on the joints at
their bounds) of min |J_k qdot - xdot_k|; where it reaches xdot_k, s_k = 1; where the closest
task velocity y it reaches certifies that no s v fits (the hyperplane through y normal to
xdot_k - y separates the segment [0, xdot_k] from what the box allows), the level takes it as
its least-squares fallback; otherwise a second such solve of min |J_k qdot - s xdot_k| over
qdot and s in [0, 1] finds a point q0 with J_k q0 = s0 xdot_k (or proves there is none: the
fallback), and the greedy SNS above runs from q0, whose shifted box [lower - q0, upper - q0]
contains 0, so J_k qdot = s xdot_k holds along the whole family and s_k >= s0.

The scale found is not always the largest possible (the linear program max s s.t.
J qdot = s xdot, the levels above held, lower <= qdot <= upper): SNS saturates greedily.  It is
never above the optimum, and reaches it for a one-dimensional first-level task (every joint
ends at the bound that helps the task: the water-filling order of the greedy), which
``test/test_sns.py`` checks against the linear program.

Two choices beyond the paper:

* where the plain recursive solution (every level unscaled) already fits the box it is returned
  as is.  The paper checks the box on each level's partial sum, so a joint that level 1 alone
  would push out, and level 2 would bring back, gets saturated at level 1 and the result differs
  from the unconstrained optimum although that one was admissible;
* a level that cannot be met is held, not dropped: a level with s_k = 0 (or the least-squares
  fallback) constrains the levels below it like any other, since a lower level moving a task
  the box stopped could move it against its desired velocity.

Cost: one SVD of J_k P_{k-1} per level when no bound is active (the same SVDs give sigma_min,
the pseudoinverse and P_k; one- and two-row levels away from singularity take the cheaper Gram
form), plus one such decomposition per saturated joint; the exact path adds one or two small
active-set solves.
"""

from dataclasses import dataclass
import math

import numpy as np

from robotics2_ros.core.solvers.velocity_ik import (
    _as_problem, _identity, _IDENTITIES, _min_singular, DEFAULT_RANK_TOLERANCE,
    GRAM_CONDITION_FLOOR, gram_pseudoinverse, VelocitySolution, VelocitySolver)

#: Relative slack [-] on the box in feasibility tests (times 1 + the largest finite |bound|):
#: the solver's points are inside the box up to this, and the command is clipped by at most it.
BOX_TOLERANCE = 1e-12
#: A saturation that leaves sigma_min(J_k Pbar) at or below this times sigma_max(J_k P_{k-1})
#: counts as a loss of rank: inverting it would amplify rounding by more than 1e6.
MIN_SATURATED_CONDITION = 1e-6
#: A joint whose squared share of the level's free motion, Pbar_jj, is at or below this is not
#: saturated: fixing it would move the other joints by 1 / Pbar_jj times its correction.
MIN_FREEDOM = 1e-9
#: A joint whose squared row of the free basis (orthonormal columns) is at or below this does
#: not move with the free joints: its row is rounding, its motion at most 1e-13 of a step.
ROW_NOISE = 1e-26
#: A least-squares residual [task units] at or below this times (1 + |xdot_k|) counts as 0:
#: the task velocity (or a multiple of it) is reached.  Rounding leaves ~1e-15.
REACHED = 1e-11


@dataclass(frozen=True)
class SaturationSolution(VelocitySolution):
    """A ``VelocitySolution`` with, per level, whether it took the least-squares fallback.

    Attributes:
        least_squares: per level, True where no s >= 0 fits and qdot minimises
            |J_k qdot - xdot_k| inside the box instead (its ``task_scale`` is then 0).

    """

    least_squares: tuple = ()


def _factor(projected, tol, with_drop=True):
    """Return (pinv, drop, rank, singular values, descending) of one level's matrix M.

    ``drop`` = M# M, the projector onto M's row space: P_k = P - drop (None unless
    ``with_drop``: a trial saturation needs only the inverse).  One- and two-row
    levels away from singularity take the Gram form M# = M^T (M M^T)^-1 in closed form, as
    ``velocity_ik`` does (LAPACK's call overhead would be most of the level's cost); anything
    else an SVD with singular values at or below ``tol`` truncated.
    """
    rows, cols = projected.shape
    if rows == 1:
        row = projected[0]
        g = float(row.dot(row))
        sigma = np.sqrt(g)
        if sigma > tol:
            pinv = projected.T / g
            return pinv, pinv.dot(projected) if with_drop else None, 1, np.array([sigma])
        return np.zeros((cols, 1)), np.zeros((cols, cols)), 0, np.array([sigma])
    if cols == 1:
        # One column (the last free joint of a bounded least-squares step): M# = M^T / |M|^2.
        g = float(projected[:, 0].dot(projected[:, 0]))
        if g > tol * tol:
            pinv = projected.T / g
            return pinv, pinv.dot(projected) if with_drop else None, 1, np.array([np.sqrt(g)])
        return np.zeros((1, rows)), np.zeros((1, 1)), 0, np.array([np.sqrt(g)])
    if rows == 2:
        gram = projected.dot(projected.T)
        a, b, c = float(gram[0, 0]), float(gram[0, 1]), float(gram[1, 1])
        largest = 0.5 * (a + c) + float(np.hypot(0.5 * (a - c), b))
        det = a * c - b * b
        # sigma_min^2 = det / largest: relative condition and the absolute rank tolerance.
        if det > GRAM_CONDITION_FLOOR * largest * largest and det > tol * tol * largest > 0.0:
            pinv = projected.T.dot(np.array(((c, -b), (-b, a))) / det)
            s = np.sqrt(np.array((largest, det / largest)))
            return pinv, pinv.dot(projected) if with_drop else None, 2, s
    elif rows <= cols:
        # A pose task's six rows: the Gram form, as ``velocity_ik`` takes it, while the
        # conditioning allows; the singular values are the roots of the Gram's eigenvalues.
        found = gram_pseudoinverse(projected, tol)
        if found is not None:
            pinv, eig = found
            s = np.sqrt(eig[::-1])
            return pinv, pinv.dot(projected) if with_drop else None, rows, s
    try:
        u, s, vt = np.linalg.svd(projected, full_matrices=False)
    except np.linalg.LinAlgError:
        # LAPACK can fail to converge on subnormal entries; they are far below any rank
        # tolerance, so flush them and retry.  Solve stays total on finite input.
        tiny = np.abs(projected) < np.finfo(float).tiny
        u, s, vt = np.linalg.svd(np.where(tiny, 0.0, projected), full_matrices=False)
    rank = int(np.count_nonzero(s > tol))
    basis = vt[:rank]
    pinv = (basis.T / s[:rank]).dot(u[:, :rank].T)
    return pinv, basis.T.dot(basis) if with_drop else None, rank, s


def _decompose(jac, projector, tol, with_drop=True):
    """``_factor`` of M = J_k P for one level.

    A level whose Jacobian is ``velocity_ik.identity_jacobian(n)`` (a posture) has M = P, an
    orthogonal projector (the levels above, less the saturated joints' directions): its own
    pseudoinverse and row-space projector, of rank trace P and singular values 1 and 0; no
    decomposition.
    """
    if jac is _IDENTITIES.get(jac.shape[1]):
        rank = round(float(projector.trace()))
        s = np.zeros(jac.shape[0])
        s[:rank] = 1.0
        if rank <= 0:
            zeros = np.zeros_like(projector)
            return zeros, zeros if with_drop else None, 0, s
        return projector, projector if with_drop else None, rank, s
    return _factor(jac.dot(projector), tol, with_drop)


def _check_box(lower, upper, n):
    # asarray, not array: the box is only read here, never written.
    lo = np.full(n, -np.inf) if lower is None else np.asarray(lower, dtype=float)
    hi = np.full(n, np.inf) if upper is None else np.asarray(upper, dtype=float)
    if lo.shape != (n,) or hi.shape != (n,):
        raise ValueError(f'velocity bounds of shapes {lo.shape} and {hi.shape}, expected ({n},)')
    # One comparison catches both NaN (never <=) and crossed bounds.
    if not (lo <= hi).all():
        bad = np.flatnonzero(~(lo <= hi)).tolist()
        raise ValueError(f'velocity bounds at joints {bad} are NaN or have lower > upper')
    return lo, hi


def _scale_range(a, b, lo, hi, tol):
    # Interval of s with lo <= a s + b <= hi for every joint, intersected with [0, 1]; and per
    # joint the largest s <= 1 at which it is inside (-inf if none: scaling cannot fix it).
    # The upper end uses the exact bounds, so the binding joint lands on its bound; the lower
    # end and the joints that a does not move get the slack ``tol``, so rounding does not make
    # a feasible level infeasible.  Every s of the interval is thus within [lo - tol, hi + tol].
    # |a| below 1e-200 counts as 0, so the divisions neither overflow nor divide by zero
    # (cheaper than an np.errstate block); such a joint does not move with s anyway.
    flat = np.abs(a) < 1e-200
    inverse = 1.0 / np.where(flat, 1.0, a)
    t_lo = (lo - b) * inverse
    t_hi = (hi - b) * inverse
    s_hi = np.maximum(t_lo, t_hi)
    s_lo = np.minimum(t_lo, t_hi) - tol * np.abs(inverse)
    if flat.any():
        inside = (b >= lo - tol) & (b <= hi + tol)
        s_lo = np.where(flat, np.where(inside, -np.inf, np.inf), s_lo)
        s_hi = np.where(flat, np.where(inside, np.inf, -np.inf), s_hi)
    capped = np.minimum(s_hi, 1.0)
    exit_scale = np.where(s_lo <= capped, capped, -np.inf)
    return max(0.0, float(s_lo.max())), min(1.0, float(s_hi.min())), exit_scale


def _fix(free, joint):
    """Return an orthonormal basis of the columns' span with ``joint``'s motion removed.

    ``free`` (N, f) has orthonormal columns; the result (N, f - 1) spans the directions of
    range(free) that leave x[joint] unchanged.  A Householder reflection maps the joint's row
    onto the first column, which is dropped: orthogonal, so it stays accurate however small
    the joint's share of the motion is (a rank-one downdate of a projector would divide by it).
    """
    row = free[joint]
    norm = math.sqrt(float(row.dot(row)))
    if norm == 0.0:
        return free
    u = row.copy()
    u[0] += math.copysign(norm, u[0])
    return (free - np.outer(free.dot(u), u * (2.0 / float(u.dot(u)))))[:, 1:]


def _box_least_squares(mat, target, x, basis, lo, hi, tol):
    """Return the x' minimising |mat x' - target| over x + range(basis), lo <= x' <= hi.

    A primal active-set method (bounded-variable least squares, Stark and Parker 1995, on an
    affine subspace): from the feasible ``x`` (inside the box up to rounding), step to the
    least-squares point of the joints not at a bound (minimum-norm where it is not unique)
    or as far as the box lets; a joint that stops the step is fixed at that bound; at the
    least-squares point of the free joints, a bound whose multiplier pulls inward is released.
    ``basis`` (N, r) has orthonormal columns (the motion the levels above allow), None for
    all of R^N (then the free motion is the free joints themselves).  Finite for a convex
    problem except through degenerate cycling, which the step limit cuts off (the point
    returned is then feasible, not optimal).  Singular values of mat restricted to the free
    motion at or below ``tol`` count as zero.
    """
    x = np.array(x, dtype=float)
    if basis is not None and basis.shape[1] == 1:
        return _line_least_squares(mat, target, x, basis[:, 0], lo, hi, tol)
    size = x.shape[0]
    lows, highs = lo.tolist(), hi.tolist()
    at = [0] * size  # -1 at lower, +1 at upper, 0 free
    free = basis
    # Per joint the logic runs on Python floats: these matrices are a few joints wide, where
    # each numpy call costs more than the arithmetic it does.
    for _ in range(4 * size + 8):
        loose = [j for j in range(size) if not at[j]]
        moves = None
        if basis is None:
            if loose:
                sub = _pinv(mat[:, loose], tol).dot(target - mat.dot(x)).tolist()
                moves = list(zip(loose, sub))
        elif free.shape[1]:
            step = free.dot(_pinv(mat.dot(free), tol).dot(target - mat.dot(x)))
            # A joint whose row of the free basis is rounding (it moves with the fixed joints
            # only) neither stops a step nor gets fixed: that would remove a real direction.
            reach = np.einsum('ij,ij->i', free, free).tolist()
            moves = [(j, d) for j, d in zip(loose, step[loose].tolist()) if reach[j] > ROW_NOISE]
        if moves:
            xs = x.tolist()
            alpha, stopped = 1.0, []
            for joint, d in moves:
                if d == 0.0:
                    continue
                room = max(((highs[joint] if d > 0.0 else lows[joint]) - xs[joint]) / d, 0.0)
                if room < alpha:
                    alpha, stopped = room, [(joint, d)]
                elif room == alpha < 1.0:
                    stopped.append((joint, d))
            if basis is None:
                step = np.zeros(size)
                step[[j for j, _ in moves]] = [d for _, d in moves]
            if stopped:
                # Every joint the step stops at (several where x sits on a corner: the others
                # would each cost a step of length 0) is fixed at the bound it is pushed past.
                x += alpha * step
                for joint, d in stopped:
                    if basis is not None:
                        if float(free[joint].dot(free[joint])) <= ROW_NOISE:
                            continue  # fixed already by the joints fixed before it
                        free = _fix(free, joint)
                    at[joint] = 1 if d > 0.0 else -1
                    x[joint] = highs[joint] if d > 0.0 else lows[joint]
                continue
            x += step
        held = [j for j in range(size) if at[j]]
        if not held:
            return x
        # KKT at the free motion's optimum: basis^T (gradient + sum mu_j e_j) = 0; a bound holds
        # the optimum back where mu_j points out of the box (mu_j >= 0 at upper, <= 0 at lower).
        gradient = mat.T.dot(mat.dot(x) - target)
        if basis is None:
            mu = (-gradient[held]).tolist()
        else:
            mu = (-_pinv(basis[held], 1e-10).T.dot(basis.T.dot(gradient))).tolist()
        pull, worst = min((at[j] * m, j) for j, m in zip(held, mu))
        if pull >= -1e-12 * (1.0 + float(np.abs(gradient).max())):
            break
        at[worst] = 0
        if basis is not None:
            free = basis
            for joint in held:
                if at[joint]:
                    free = _fix(free, joint)
    # The joints at a bound sit on it (their rows of the free motion are rounding).
    for joint in range(size):
        if at[joint]:
            x[joint] = highs[joint] if at[joint] > 0 else lows[joint]
    return x


def _line_least_squares(mat, target, x, u, lo, hi, tol):
    """``_box_least_squares`` where the free motion is one line x + t u (|u| = 1), exactly.

    A 7-joint arm under a pose task leaves one such line to the levels below.  The objective
    is a parabola in t: its minimum t = g.(target - mat x) / |g|^2 (g = mat u; t = 0 where
    |g| <= tol) clipped to the interval the box leaves along u, which holds 0 (x is inside);
    the joints whose bound ends the interval there are set on it, as the active-set method
    sets the joints it stops at.  A joint whose |u_j|^2 is rounding (ROW_NOISE) does not move
    with t and constrains nothing.
    """
    g = mat.dot(u)
    gg = float(g.dot(g))
    t = float(g.dot(target - mat.dot(x))) / gg if gg > tol * tol else 0.0
    if t == 0.0:
        return x
    moving = u * u > ROW_NOISE
    if not moving.any():
        return x
    rows = np.flatnonzero(moving)
    step = u[rows]
    bound = np.where(step * t > 0.0, hi[rows], lo[rows])
    room = np.maximum((bound - x[rows]) / (step * math.copysign(1.0, t)), 0.0)
    reach = float(room.min())
    if abs(t) <= reach:
        return x + t * u
    t = math.copysign(reach, t)
    x = x + t * u
    stopped = rows[room == reach]
    x[stopped] = bound[room == reach]
    return x


def _pinv(mat, tol):
    # The pseudoinverse alone (singular values at or below tol cut), the cheap forms first.
    rows, cols = mat.shape
    if rows == 1 or cols == 1:
        g = float(np.einsum('ij,ij->', mat, mat))
        return mat.T / g if g > tol * tol else np.zeros((cols, rows))
    if rows == 2:
        (a, b), (_, c) = mat.dot(mat.T).tolist()
        largest = 0.5 * (a + c) + math.hypot(0.5 * (a - c), b)
        det = a * c - b * b
        # As in _factor: sigma_min^2 = det / largest, relative and absolute tolerance.
        if det > GRAM_CONDITION_FLOOR * largest * largest and det > tol * tol * largest > 0.0:
            return mat.T.dot(np.array(((c / det, -b / det), (-b / det, a / det))))
    return _factor(mat, tol, with_drop=False)[0]


def _range_basis(projector):
    # Orthonormal basis of range(P) of an orthogonal projector (eigenvalues 0 or 1).  Of rank
    # one (trace 1: a 7-joint arm under a pose task), P = u u^T: its largest column, scaled.
    if round(float(projector.trace())) == 1:
        joint = int(np.argmax(np.diagonal(projector)))
        return projector[:, joint:joint + 1] / math.sqrt(float(projector[joint, joint]))
    values, vectors = np.linalg.eigh(projector)
    return vectors[:, values > 0.5]


class SaturationInNullSpaceSolver(VelocitySolver):
    """SNS: strict task priority with hard joint-velocity bounds and per-level task scaling.

    Args:
        rank_tolerance: singular values of J_k P_{k-1} at or below this count as zero.

    ``solve`` returns a ``SaturationSolution`` with ``task_scale`` the per-level factor s_k,
    ``least_squares`` the per-level fallback flags (see the module docstring) and
    ``contributions`` the per-level joint velocities q_k - q_{k-1} (they add up to ``qdot``).

    """

    name = 'sns'

    def __init__(self, rank_tolerance: float = DEFAULT_RANK_TOLERANCE):
        self.rank_tolerance = rank_tolerance

    def solve(self, jacobians, velocities, lower=None, upper=None,
              checked: bool = False) -> SaturationSolution:
        """Joint velocities [rad/s] realising the tasks by priority within lower <= qdot <= upper.

        Args:
            jacobians: task Jacobians, highest priority first, each (m_k, n).
            velocities: task velocities xdot_k, each (m_k,).
            lower, upper: joint-velocity box, each (n,) (None: unbounded, giving the plain
                recursive task-priority solution); infinite entries are allowed, and the box
                need not contain 0.
            checked: the Jacobians and velocities are known to be float arrays of matching
                shapes and finite (the control law's: its Jacobians come from a checked
                configuration, its task velocities are checked one by one), as
                ``RecursiveTaskPrioritySolver.solve`` takes it; the box is checked anyway.

        Raises:
            ValueError: bounds of the wrong shape, NaN or crossed.
            FloatingPointError: the command left the box by more than the rounding slack
                (a defect of the solver, never clipped away silently).

        """
        if checked:
            jacs, vels, n = jacobians, velocities, jacobians[0].shape[1]
        else:
            jacs, vels, n = _as_problem(jacobians, velocities)
        lo, hi = _check_box(lower, upper, n)
        # The largest finite |bound| sets the slack; inf - inf is NaN, which max() skips.
        peak = max((abs(v) for v in lo.tolist() + hi.tolist() if v - v == 0.0), default=0.0)
        tol = BOX_TOLERANCE * (1.0 + peak)
        lo_slack, hi_slack = lo - tol, hi + tol

        # Pass 1, the plain recursive solution: where it fits the box it is the answer (every
        # task met in full), and its per-level decompositions and projectors serve pass 2
        # (which holds every level, so its P_{k-1} are the same).
        levels, projectors, steps, partials = [], [], [], []
        qdot = np.zeros(n)
        projector = _identity(n)
        count = len(jacs)
        for jac, vel in zip(jacs, vels):
            # The last level's projector update is never used: skip its product.
            level = _decompose(jac, projector, self.rank_tolerance,
                               with_drop=len(levels) + 1 < count)
            levels.append(level)
            projectors.append(projector)
            step = level[0].dot(vel - jac.dot(qdot))
            steps.append(step)
            qdot = qdot + step
            partials.append(qdot)
            if len(levels) < len(jacs):
                projector = projector - level[1]
        sigmas = [lev[3] for lev in levels]
        if ((qdot >= lo_slack) & (qdot <= hi_slack)).all():
            return self._solution(qdot, lo, hi, tol, steps, [1.0] * count, [False] * count,
                                  sigmas, jacs)

        # Pass 2, SNS, from q_0 = 0.  Where the box holds 0, SNS repeats pass 1 for the
        # leading levels whose partial sums fit the box.
        zero_inside = bool((lo_slack <= 0.0).all() and (hi_slack >= 0.0).all())
        done = 0
        if zero_inside:
            while ((partials[done] >= lo_slack) & (partials[done] <= hi_slack)).all():
                done += 1  # stops before the last: the last partial does not fit
        scales = [1.0] * done
        fallbacks = [False] * done
        contributions = list(steps[:done])
        qdot = partials[done - 1] if done else np.zeros(n)
        for k in range(done, count):
            scale, solved, fallback = self._level(k, jacs[k], vels[k], projectors[k], qdot,
                                                  levels[k], lo, hi, tol, zero_inside)
            scales.append(scale)
            fallbacks.append(fallback)
            contributions.append(solved - qdot)
            qdot = solved
        return self._solution(qdot, lo, hi, tol, contributions, scales, fallbacks, sigmas, jacs)

    def _level(self, k, jac, vel, projector, qdot, level, lo, hi, tol, zero_inside):
        # One level: (scale, joint velocities, least-squares fallback?).  Greedy SNS from the
        # first base whose minimum-norm family meets the box; else the exact path.
        bases = [qdot]
        if k == 0 and not zero_inside:
            bases.append(np.minimum(np.maximum(0.0, lo), hi))
        for base in bases:
            found = self._greedy(jac, vel, projector, base, level, lo, hi, tol, k > 0)
            if found is not None:
                return found[0], found[1], False
        return self._exact(k, jac, vel, projector, qdot, level, lo, hi, tol)

    def _greedy(self, jac, vel, projector, base, level, lo, hi, tol, below_a_level,
                start=None):
        # Greedy SNS from ``base``; ``start`` = (s0, q0), a point of the box with
        # J q0 = s0 xdot, or None: then None is returned where the first family misses the box
        # (saturating from there could fix a joint at the bound that works against the task).
        pinv, _, rank, unsaturated = level
        reference = unsaturated[0] if rank else 0.0  # sigma_max of J_k P_{k-1}
        free = projector  # Pbar: range(P_{k-1}) minus the saturated joints' directions
        saturated = np.zeros(base.shape[0], dtype=bool)
        best_scale, best = start if start is not None else (-1.0, None)
        slack_lo, slack_hi = lo - tol, hi + tol
        while True:
            a = pinv.dot(vel)
            b = base - pinv.dot(jac.dot(base))
            full = a + b
            out = (full < slack_lo) | (full > slack_hi)
            if not out.any():
                return 1.0, full
            s_min, s_max, exit_scale = _scale_range(a, b, lo, hi, tol)
            if s_min <= s_max and s_max > best_scale:
                best_scale, best = s_max, a * s_max + b
            if best is None:
                return None
            pivots = np.diagonal(free)
            candidates = out & ~saturated & (pivots > MIN_FREEDOM)
            if not candidates.any():
                break
            # Most critical: the joint that stops the scaled task earliest (Flacco's choice);
            # joints that no factor in [0, 1] brings inside come first (-inf).
            joint = int(np.argmin(np.where(candidates, exit_scale, np.inf)))
            target = min(max(full[joint], lo[joint]), hi[joint])
            # Saturating joint j: the minimum-norm change in range(Pbar) that sets it to its
            # bound is along p = Pbar e_j; then Pbar loses that direction (rank-one downdate,
            # exact for an orthogonal projector since p^T p = Pbar_jj).
            column = free[:, joint]
            if below_a_level:
                # Rounding in Pbar would leak into the tasks above, amplified by 1 / Pbar_jj:
                # take p back into range(P_{k-1}).
                column = projector.dot(column)
            base = base + column * ((target - base[joint]) / column[joint])
            free = free - np.outer(column, column / column[joint])
            saturated[joint] = True
            trial = _decompose(jac, free, self.rank_tolerance, with_drop=False)
            if trial[2] < rank or (rank and trial[3][rank - 1]
                                   <= MIN_SATURATED_CONDITION * reference):
                # The task no longer fits in what is left (or only at a near-singular J Pbar,
                # whose huge inverse would spread rounding into this and the higher tasks):
                # saturating more cannot help.
                break
            pinv = trial[0]
        return max(best_scale, 0.0), best

    def _exact(self, k, jac, vel, projector, qdot, level, lo, hi, tol):
        # The level whose minimum-norm families all miss the box (see the module docstring).
        n = qdot.shape[0]
        pinv, _, rank, _ = level
        if rank < jac.shape[0]:
            # Only range(J_k P_{k-1}) can be reached: compare the tasks' projections onto it.
            reach = jac.dot(projector).dot(pinv)
            mat, target = reach.dot(jac), reach.dot(vel)
        else:
            mat, target = jac, vel
        if k == 0:
            # q_0 = 0 need not be in the box: start from the box's point nearest to it.
            basis, inside = None, np.minimum(np.maximum(0.0, lo), hi)
        else:
            basis, inside = _range_basis(projector), qdot
        closest = _box_least_squares(mat, target, inside, basis, lo, hi, self.rank_tolerance)
        reached = mat.dot(closest)
        miss = target - reached
        size = 1.0 + float(np.abs(target).max())
        if float(np.abs(miss).max()) <= REACHED * size:
            return 1.0, closest, False
        # What the box allows lies on reached's side of the plane through it normal to miss;
        # s target is beyond it for every s in [0, 1] where 0 is (by more than rounding).
        if float(miss.dot(reached)) < -REACHED * size * float(np.abs(miss).max()):
            return 0.0, closest, True
        ext_basis = None
        if basis is not None:
            ext_basis = np.zeros((n + 1, basis.shape[1] + 1))
            ext_basis[:n, :-1] = basis
            ext_basis[n, -1] = 1.0
        norm2 = float(target.dot(target))
        s_init = min(max(float(reached.dot(target)) / norm2, 0.0), 1.0) if norm2 > 0 else 0.0
        ray = _box_least_squares(np.hstack((mat, -target[:, None])), np.zeros(target.shape[0]),
                                 np.append(closest, s_init), ext_basis, np.append(lo, 0.0),
                                 np.append(hi, 1.0), self.rank_tolerance)
        q0, s0 = ray[:n], float(ray[n])
        if float(np.abs(mat.dot(q0) - s0 * target).max()) > REACHED * size:
            return 0.0, closest, True
        scale, solved = self._greedy(jac, vel, projector, q0, level, lo, hi, tol, k > 0,
                                     (s0, q0))
        return scale, solved, False

    def _solution(self, qdot, lo, hi, tol, contributions, scales, fallbacks, sigma_lists, jacs):
        # Every point the levels produce is inside the box up to the slack ``tol``: clip that
        # rounding, and refuse anything further out (a defect, not rounding).  The correction
        # joins the first contribution, so the contributions still add up to qdot.
        clipped = np.minimum(np.maximum(qdot, lo), hi)
        excess = float(np.abs(clipped - qdot).max()) if qdot.size else 0.0
        if not excess <= 2.0 * tol:
            raise FloatingPointError(f'SNS command {qdot.tolist()} is {excess:.3g} rad/s outside '
                                     'the box: a solver defect')
        contributions = list(contributions)
        contributions[0] = contributions[0] + (clipped - qdot)
        sigmas = tuple(_min_singular(s, j.shape[0]) for s, j in zip(sigma_lists, jacs))
        return SaturationSolution(clipped, sigmas, (0.0,) * len(jacs),
                                  min(sigmas) <= self.rank_tolerance, tuple(scales),
                                  tuple(contributions), tuple(fallbacks))
