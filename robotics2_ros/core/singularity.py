"""Singularity analysis of the exercise's two tasks: kinematic, extended and algorithmic.

Margins (continuous, all in absolute link angles):

* ``sigma_min_j1`` [m/rad]: smallest singular value of J1 (end-effector task); 0 at eq. (1).
* ``norm_j2`` [m/rad]: |J2| (height task, a row); 0 at eq. (2).
* ``det_je`` [(m/rad)^3]: det J_E of the extended Jacobian (square J_E only; NaN otherwise);
  0 at eq. (3).  Reported for comparison with the closed form, never compared with a
  tolerance: its unit is not the others'.
* ``sigma_min_je`` [m/rad]: smallest singular value of J_E; 0 exactly where det J_E is, and
  also defined for a non-square J_E.  The extended flag compares this one.
* ``sigma_j2p1`` [m/rad]: smallest singular value of J2 P1, P1 = I - J1# J1; 0 exactly where
  the secondary task loses its authority in the null space of the primary.

For a square J_E the Gram-determinant identity |det J_E| = sqrt(det(J1 J1^T)) |J2 P1| links the
two, so with J1 of full rank det J_E = 0 <=> J2 P1 = 0: this is what makes the
algorithmic-singularity predicate exact.

Each flag has its own absolute tolerance (``Tolerances``).  An algorithmic singularity is: not
ee_singular, not height_singular, and sigma_j2p1 below its tolerance, for a task pair whose
secondary task has null-space authority at a generic configuration
(``secondary_has_authority``); a pair where it has none anywhere (the height of the end
effector's own link, or an arm without redundancy) is degenerate everywhere, which is a
property of the pair, not of a configuration, so no configuration is flagged for it.

The exercise's case (3R arm, end-effector position and height of the tip of link 2) is a bit
mask: bit 1 (value 1) third link vertical (|cos q3| small), bit 2 (value 2) first two links
aligned (|sin(q2 - q1)| small).  Expanding J_E along the difference of its last two rows gives
det J_E = -l1 l2 l3 cos q3 sin(q2 - q1) for any link lengths, so the two cases hold for any
lengths.  With sigma1, sigma2 the singular values of J1, wherever the predicate holds
|cos q3 sin(q2 - q1)| = sigma1 sigma2 sigma_j2p1 / (l1 l2 l3) < sigma1 sigma2 tol / (l1 l2 l3),
so one factor is below the square root of that bound; the case uses sqrt(2) times it (room for
rounding), hence a flagged algorithmic singularity always names its case.
"""

from dataclasses import dataclass
import math
from typing import Callable, Union

import numpy as np

from robotics2_ros.core.solvers.velocity_ik import pseudoinverse

#: Default absolute tolerance on each margin for the boolean flags [m/rad].
DEFAULT_TOLERANCE = 1e-6

CASE_NONE = 0
CASE_THIRD_LINK_VERTICAL = 1
CASE_FIRST_TWO_ALIGNED = 2

MARGIN_LABELS = ('sigma_min_j1', 'norm_j2', 'det_je', 'sigma_j2p1')
FLAG_LABELS = ('ee_singular', 'height_singular', 'extended_singular',
               'algorithmic_singular', 'algorithmic_case')


@dataclass(frozen=True)
class Tolerances:
    """Absolute tolerance of each flag on its own margin, all in m/rad.

    Attributes:
        sigma_min_j1: ee_singular when sigma_min(J1) is below this.
        norm_j2: height_singular when |J2| is below this.
        sigma_min_je: extended_singular when sigma_min(J_E) is below this.
        sigma_j2p1: algorithmic_singular (with both tasks regular) when sigma(J2 P1) is below.

    """

    sigma_min_j1: float = DEFAULT_TOLERANCE
    norm_j2: float = DEFAULT_TOLERANCE
    sigma_min_je: float = DEFAULT_TOLERANCE
    sigma_j2p1: float = DEFAULT_TOLERANCE

    @classmethod
    def uniform(cls, tol: float) -> 'Tolerances':
        """Return the same tolerance [m/rad] for every flag."""
        return cls(tol, tol, tol, tol)

    def scaled(self, factor: float) -> 'Tolerances':
        """Return every tolerance multiplied by ``factor``."""
        return Tolerances(self.sigma_min_j1 * factor, self.norm_j2 * factor,
                          self.sigma_min_je * factor, self.sigma_j2p1 * factor)


DEFAULT_TOLERANCES = Tolerances()


@dataclass(frozen=True)
class SingularityReport:
    """Margins and flags at one configuration (see the module docstring)."""

    sigma_min_j1: float
    norm_j2: float
    det_je: float
    sigma_j2p1: float
    ee_singular: bool
    height_singular: bool
    extended_singular: bool
    algorithmic_singular: bool
    algorithmic_case: int
    sigma_min_je: float = math.nan

    def margins(self) -> tuple:
        """Return the four published margins in ``MARGIN_LABELS`` order."""
        return (self.sigma_min_j1, self.norm_j2, self.det_je, self.sigma_j2p1)

    def flags(self) -> tuple:
        """Return the flags in ``FLAG_LABELS`` order, as ints (0/1, case 0..3)."""
        return (int(self.ee_singular), int(self.height_singular), int(self.extended_singular),
                int(self.algorithmic_singular), int(self.algorithmic_case))


def analyze(j1: np.ndarray, j2: np.ndarray, q_abs=None,
            tol: Union[float, Tolerances] = DEFAULT_TOLERANCES,
            secondary_has_authority: bool = True) -> SingularityReport:
    """Singularity report for primary Jacobian j1 (m1, n) and secondary j2 (m2, n).

    Args:
        j1, j2: task Jacobians w.r.t. absolute link angles [m/rad].
        q_abs: absolute link angles [rad] of the exercise's arm and task pair (3R, end
            effector, height of the tip of link 2: see ``exercise_case_applies``); with it the
            exercise's case is computed.  Leave it None for any other pair (case 0).
        tol: tolerances of the flags (a float: the same for all) [m/rad].
        secondary_has_authority: False for a pair whose secondary task has no null-space
            authority at any configuration (``secondary_task_has_authority``): then no
            configuration is algorithmically singular.

    """
    tols = Tolerances.uniform(float(tol)) if not isinstance(tol, Tolerances) else tol
    n = j1.shape[1]
    s1 = np.linalg.svd(j1, compute_uv=False)
    sigma_min_j1 = float(s1.min()) if s1.size >= j1.shape[0] else 0.0
    norm_j2 = float(np.linalg.norm(j2))
    sigma_j2p1 = _sigma_j2p1(j1, j2)
    extended = np.vstack((j1, j2))
    s_e = np.linalg.svd(extended, compute_uv=False)
    sigma_min_je = float(s_e.min()) if s_e.size >= extended.shape[0] else 0.0
    det_je = math.nan
    if extended.shape[0] == n:
        # LAPACK's LU warns on exactly singular input; a zero determinant is the answer here.
        with np.errstate(divide='ignore', invalid='ignore'):
            det_je = float(np.linalg.det(extended))

    ee_singular = sigma_min_j1 < tols.sigma_min_j1
    height_singular = norm_j2 < tols.norm_j2
    extended_singular = sigma_min_je < tols.sigma_min_je
    algorithmic = (secondary_has_authority and not ee_singular and not height_singular
                   and sigma_j2p1 < tols.sigma_j2p1)
    case = CASE_NONE
    if algorithmic and q_abs is not None and j1.shape == (2, 3) and j2.shape == (1, 3):
        lengths = np.hypot(j1[0], j1[1])  # column i of J1 is l_i (-sin q_i, cos q_i)
        bound = float(np.prod(s1)) * tols.sigma_j2p1 / float(np.prod(lengths))
        case = algorithmic_case_3r(q_abs, math.sqrt(2.0 * bound))
    return SingularityReport(sigma_min_j1, norm_j2, det_je, sigma_j2p1, ee_singular,
                             height_singular, extended_singular, algorithmic, case,
                             sigma_min_je)


def _sigma_j2p1(j1, j2) -> float:
    n = j1.shape[1]
    j1_pinv, _ = pseudoinverse(j1)
    s2 = np.linalg.svd(j2 @ (np.eye(n) - j1_pinv @ j1), compute_uv=False)
    return float(s2.min()) if s2.size >= j2.shape[0] else 0.0


def secondary_task_has_authority(jacobians: Callable, num_joints: int, samples: int = 16,
                                 seed: int = 0, rel_tol: float = 1e-9) -> bool:
    """Tell whether a task pair's J2 P1 is non-zero at generic configurations.

    A singularity is a configuration where a rank drops below its generic value; when J2 P1
    is zero at random configurations (probability one: at every configuration), the
    secondary task has no authority anywhere and the pair, not a configuration, is to blame.

    Args:
        jacobians: q_abs [rad] -> (j1, j2) [m/rad].
        num_joints: n, the length of q_abs.
        samples: random configurations tried (uniform in [-pi, pi)^n, fixed seed).
        seed: seed of the generator (deterministic answer).
        rel_tol: sigma(J2 P1) relative to |J2| below which it counts as zero.

    """
    rng = np.random.default_rng(seed)
    for _ in range(samples):
        j1, j2 = jacobians(rng.uniform(-math.pi, math.pi, num_joints))
        if _sigma_j2p1(j1, j2) > rel_tol * max(float(np.linalg.norm(j2)), 1.0):
            return True
    return False


@dataclass(frozen=True)
class LevelReport:
    """Per-level margins and flags of a task stack of any depth (highest priority first).

    Attributes:
        sigma: per level, sigma_min(J_k) of the level's Jacobian alone [task units/rad]; 0 at
            a kinematic singularity of that task.
        sigma_projected: per level, sigma_min(J_k P_{k-1}) with P_{k-1} the null-space
            projector of the augmented Jacobian of levels 1..k-1 (level 1: sigma itself).
        singular: per level, sigma_k below the tolerance (the task alone lost rank).
        algorithmic: per level, the task alone has full rank but its projection does not
            (a conflict with the levels above), for a level with null-space authority.

    """

    sigma: tuple
    sigma_projected: tuple
    singular: tuple
    algorithmic: tuple

    def flags(self) -> tuple:
        """Return (singular, algorithmic) per level, levels concatenated, as 0/1."""
        return tuple(int(f) for pair in zip(self.singular, self.algorithmic) for f in pair)

    def margins(self) -> tuple:
        """Return (sigma, sigma_projected) per level, levels concatenated."""
        return tuple(m for pair in zip(self.sigma, self.sigma_projected) for m in pair)


def level_flag_labels(names) -> tuple:
    """Return ``<task>.singular``, ``<task>.algorithmic`` per task, as ``LevelReport.flags``."""
    return tuple(f'{name}.{kind}' for name in names for kind in ('singular', 'algorithmic'))


def level_margin_labels(names) -> tuple:
    """Return ``<task>.sigma``, ``<task>.sigma_projected`` per task, as ``LevelReport.margins``."""
    return tuple(f'{name}.{kind}' for name in names for kind in ('sigma', 'sigma_projected'))


def analyze_levels(jacobians, tol: float = DEFAULT_TOLERANCE, authority=None) -> LevelReport:
    """Per-level singularity report of the Jacobians J_1..J_N (each (m_k, n)).

    Args:
        jacobians: task Jacobians, highest priority first, any joint coordinates.
        tol: absolute tolerance of every flag on its margin [task units/rad].
        authority: per level, False where the level has no null-space authority at any
            configuration (``levels_with_authority``): no algorithmic flag for it.  None: all.

    SVDs throughout: a monitor must be right next to the singularity, where it matters.
    """
    n = jacobians[0].shape[1]
    projector = np.eye(n)
    sigma, projected, singular, algorithmic = [], [], [], []
    for k, jac in enumerate(jacobians):
        rows = jac.shape[0]
        s_alone = np.linalg.svd(jac, compute_uv=False)
        alone = float(s_alone.min()) if s_alone.size >= rows else 0.0
        mat = jac @ projector
        inv, s_proj = pseudoinverse(mat)
        proj = float(s_proj.min()) if s_proj.size >= rows else 0.0
        has_authority = True if authority is None else bool(authority[k])
        sigma.append(alone)
        projected.append(proj)
        singular.append(alone < tol)
        algorithmic.append(has_authority and k > 0 and alone >= tol and proj < tol)
        projector = projector - inv @ mat
    return LevelReport(tuple(sigma), tuple(projected), tuple(singular), tuple(algorithmic))


def levels_with_authority(jacobians: Callable, num_joints: int, samples: int = 16,
                          seed: int = 0, rel_tol: float = 1e-9) -> tuple:
    """Per level, whether J_k P_{k-1} is non-zero at some random configuration.

    The stack version of ``secondary_task_has_authority``: a level whose projection vanishes
    at random configurations (with probability one: everywhere) is degenerate by design (a
    task repeated, or one the levels above already fix), not singular at a configuration.

    Args:
        jacobians: q [rad] -> list of the level Jacobians.
        num_joints: n, the length of q.
        samples, seed, rel_tol: as in ``secondary_task_has_authority``.

    """
    rng = np.random.default_rng(seed)
    found = None
    for _ in range(samples):
        jacs = jacobians(rng.uniform(-math.pi, math.pi, num_joints))
        report = analyze_levels(jacs, 0.0)
        scale = [max(float(np.linalg.norm(j)), 1.0) for j in jacs]
        here = [p > rel_tol * s for p, s in zip(report.sigma_projected, scale)]
        found = here if found is None else [a or b for a, b in zip(found, here)]
        if all(found):
            break
    return tuple(found)


def exercise_case_applies(num_joints: int, ee_link: int, height_link: int) -> bool:
    """Tell whether the exercise's case formulas hold: a 3R arm, tip of link 3 and of link 2.

    Args:
        num_joints: joints of the arm.
        ee_link: link whose tip is the primary (position) task.
        height_link: link whose tip height is the secondary task.

    """
    return num_joints == 3 and ee_link == 3 and height_link == 2


def algorithmic_case_3r(q_abs, tol: float) -> int:
    """Bit mask of the exercise's algorithmic-singularity cases at absolute angles q_abs (3R).

    1: third link vertical (|cos q3| < tol); 2: first two links aligned (|sin(q2 - q1)| < tol).
    Only meaningful for the exercise's pair where the algorithmic predicate holds (``analyze``
    checks both).
    """
    case = CASE_NONE
    if abs(math.cos(q_abs[2])) < tol:
        case |= CASE_THIRD_LINK_VERTICAL
    if abs(math.sin(q_abs[1] - q_abs[0])) < tol:
        case |= CASE_FIRST_TWO_ALIGNED
    return case


def det_extended_jacobian_3r(q_abs, link_lengths=(1.0, 1.0, 1.0)) -> float:
    """Evaluate eq. (3): det J_E = -l1 l2 l3 cos q3 sin(q2 - q1) [(m/rad)^3]."""
    l1, l2, l3 = link_lengths
    return -l1 * l2 * l3 * math.cos(q_abs[2]) * math.sin(q_abs[1] - q_abs[0])
