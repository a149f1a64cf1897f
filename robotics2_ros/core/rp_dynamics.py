"""Constrained dynamics of a planar RP arm whose end-effector is held on the line x = k.

Exercise 2 of the Robotics II exam of January 9, 2013 (see ``docs/seed-notes.md``).

Robot and conventions (all quantities in SI units, vectors in the base frame ``0``):

* joint 1 is revolute about ``z0`` at the base, ``q1`` [rad] is the angle of the link axis
  from ``x0``; joint 2 is prismatic along the rotated link axis, ``q2`` [m] is the distance
  of the end-effector from the base, so ``p_ee = q2 (cos q1, sin q1)``;
* link 1: inertia ``I1`` [kg m^2] about the ``z`` axis through its centre of mass, optional
  mass ``m1`` [kg] with the centre of mass at signed distance ``d_c1`` [m] along the link
  axis; the seed assumes ``d_c1 = 0`` and its footnote replaces ``I1`` by
  ``I1 + m1 d_c1^2`` otherwise (``RPArmParams.effective_link1_inertia``);
* link 2: mass ``m2`` [kg], inertia ``I2`` [kg m^2] about the ``z`` axis through its centre
  of mass, which lies ``d`` [m] behind the end-effector: ``p_c2 = (q2 - d)(cos q1, sin q1)``;
* optional uniform gravity ``g = (gx, gy)`` [m/s^2] in the base plane (default ``(0, 0)``:
  the arm moves on a horizontal plane, as in the seed); ``U = -m1 g.p_c1 - m2 g.p_c2`` and
  the gravity term is ``g(q) = dU/dq``;
* input ``u = (tau1 [N m], f2 [N])``; holonomic constraint ``h(q) = q2 cos q1 - k = 0``.

Constrained dynamics (Lagrange multiplier ``lambda`` [N], the force of the line on the
end-effector along ``x0``)::

    B(q) qdd + c(q, qdot) + g(q) = u + A(q)^T lambda,    h(q) = 0,

solved with the seed's dynamically consistent projection::

    B qdd = (I - A^T (A_B^#)^T)(u - c - g) - B A_B^# Adot qdot,
    A_B^# = B^-1 A^T (A B^-1 A^T)^-1.

The module holds a fixed, immutable model (``RPArm``, built from ``RPArmParams``) and the
drift-control choice (``Stabilization``). Every formula is written once, on plain floats:
``_terms`` gives ``h, B, c, g, A, Adot`` and ``_solve_constrained`` eliminates the
multiplier (the only evaluation of ``A_B^#``); ``_exact_acceleration``,
``_baumgarte_acceleration`` and ``_project`` compose them. The scalar kernels for hot loops
(``RPArm.terms``, ``acceleration``, ``acceleration_kernel``, ``projection_kernel``) are
generated from those functions by ``codegen`` (one function each, no call per formula, the
model's constants as literals; bit for bit what the functions return), and the integrator
inlines the same sources into its step loop (``acceleration_source``, ``projection_source``).
The numpy API for analysis and tests (``inertia_matrix``, ``weighted_pseudoinverse``,
``constrained_dynamics``, ...) wraps the kernels' results in arrays. It never imports rclpy.
"""

from collections import namedtuple
from dataclasses import dataclass
import functools
import math

import numpy as np

from robotics2_ros.core import codegen

#: Margin [rad] kept from the singular line ``|q1| = pi/2``: valid states have
#: ``|q1| <= pi/2 - Q1_DOMAIN_MARGIN``. At the margin ``q2 = k / cos q1 ~ 1e6 k``, far beyond
#: any real stroke, while ``cos q1`` still carries ~10 significant digits.
Q1_DOMAIN_MARGIN = 1e-6

#: Largest admissible ``|q1|`` [rad].
Q1_LIMIT = 0.5 * math.pi - Q1_DOMAIN_MARGIN

#: ``A(q)`` with all entries below this is treated as zero by ``weighted_pseudoinverse``.
A_NORM_TOLERANCE = 1e-12

#: Accepted constraint-drift control modes (see ``Stabilization``).
STABILIZATION_MODES = ('none', 'baumgarte', 'projection')

#: Default Baumgarte gains [1/s]: critically damped (alpha = beta), a double root at
#: ``s = -10 1/s`` (time constant 0.1 s), slow compared with a 1 ms step and fast compared with
#: the arm's motion.
DEFAULT_BAUMGARTE_ALPHA = 10.0
DEFAULT_BAUMGARTE_BETA = 10.0


class ConstraintDomainError(ValueError):
    """A state left the domain where the constrained RP dynamics is defined.

    The domain is ``|q1| <= pi/2 - Q1_DOMAIN_MARGIN`` and ``q2 > 0`` with every component
    finite: outside it the line ``x = k > 0`` cannot be reached (``cos q1 <= 0``) or the
    state is not a number. Raised instead of returning NaN or infinity.
    """


def _finite_float(value, name):
    """Return ``value`` as a float, or raise ValueError naming ``name``."""
    try:
        result = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be a finite real number, got {value!r}') from exc
    if not math.isfinite(result):
        raise ValueError(f'{name} must be a finite real number, got {value!r}')
    return result


@dataclass(frozen=True)
class RPArmParams:
    """Physical parameters of the RP arm (immutable, validated on construction).

    Attributes
    ----------
    link1_inertia : float
        ``I1`` [kg m^2], inertia of link 1 about the ``z`` axis through its centre of mass
        (about the joint-1 axis when ``link1_com_distance == 0``, the seed's assumption).
        Range ``>= 0``.
    link2_inertia : float
        ``I2`` [kg m^2], inertia of link 2 about the ``z`` axis through its centre of mass.
        Range ``>= 0``; ``effective_link1_inertia + link2_inertia`` must be ``> 0``.
    link2_mass : float
        ``m2`` [kg], range ``> 0``.
    link2_com_offset : float
        ``d`` [m], distance of the link-2 centre of mass behind the end-effector along the
        link axis (``p_c2 = (q2 - d)(cos q1, sin q1)``). Any finite value.
    line_x : float
        ``k`` [m], abscissa of the constraint line ``x = k`` in the base frame, range ``> 0``.
    link1_mass : float
        ``m1`` [kg], range ``>= 0`` (default 0: only matters with gravity or ``d_c1 != 0``).
    link1_com_distance : float
        ``d_c1`` [m], signed distance of the link-1 centre of mass from the joint-1 axis along
        the link axis. Any finite value (default 0).
    gravity : tuple of 2 floats
        ``(gx, gy)`` [m/s^2], gravity acceleration in the base frame; default ``(0, 0)``
        (horizontal plane). For a vertical plane with ``y0`` up use ``(0.0, -9.81)``.

    Raises
    ------
    ValueError
        The message names the offending parameter and its accepted range.

    Example
    -------
    >>> RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0).effective_link1_inertia
    0.5
    """

    link1_inertia: float
    link2_inertia: float
    link2_mass: float
    link2_com_offset: float
    line_x: float
    link1_mass: float = 0.0
    link1_com_distance: float = 0.0
    gravity: tuple = (0.0, 0.0)

    def __post_init__(self):
        """Validate every field and normalise it to Python floats."""
        ranges = {
            'link1_inertia': ('>= 0', lambda v: v >= 0.0),
            'link2_inertia': ('>= 0', lambda v: v >= 0.0),
            'link2_mass': ('> 0', lambda v: v > 0.0),
            'link2_com_offset': ('finite', lambda v: True),
            'line_x': ('> 0', lambda v: v > 0.0),
            'link1_mass': ('>= 0', lambda v: v >= 0.0),
            'link1_com_distance': ('finite', lambda v: True),
        }
        for name, (accepted, is_valid) in ranges.items():
            value = _finite_float(getattr(self, name), f'{name} ({accepted})')
            if not is_valid(value):
                raise ValueError(f'{name} must be {accepted}, got {value!r}')
            object.__setattr__(self, name, value)
        try:
            gravity = tuple(self.gravity)
        except TypeError as exc:
            raise ValueError(
                f'gravity must be a sequence of 2 finite floats (gx, gy) [m/s^2], '
                f'got {self.gravity!r}') from exc
        if len(gravity) != 2:
            raise ValueError(
                f'gravity must have length 2 (gx, gy) [m/s^2], got length {len(gravity)}')
        gravity = tuple(_finite_float(v, 'gravity component') for v in gravity)
        object.__setattr__(self, 'gravity', gravity)
        total = self.effective_link1_inertia + self.link2_inertia
        if not total > 0.0:
            raise ValueError(
                'link1_inertia + link1_mass * link1_com_distance**2 + link2_inertia must be '
                f'> 0 (otherwise B is singular at q2 = d), got {total!r}')

    @property
    def effective_link1_inertia(self):
        """``I1 + m1 d_c1^2`` [kg m^2], link-1 inertia about the joint-1 axis (Steiner)."""
        return self.link1_inertia + self.link1_mass * self.link1_com_distance ** 2


@dataclass(frozen=True)
class Stabilization:
    """Constraint-drift control: the one way to choose it and its gains (immutable, validated).

    Attributes
    ----------
    mode : str
        One of ``STABILIZATION_MODES``; default ``'projection'``. ``'none'``: no correction;
        ``'baumgarte'``: the constraint row becomes
        ``A qdd + Adot qdot + 2 alpha A qdot + beta^2 h = 0`` (``RPArm.acceleration_kernel``);
        ``'projection'``: the state is projected onto ``h = 0, A qdot = 0`` after each step
        (``RPArm.projection_kernel``, applied by ``rp_integration.RPIntegrator``).
    alpha : float
        Baumgarte damping [1/s], ``> 0``; used by ``'baumgarte'`` only.
    beta : float
        Baumgarte stiffness [1/s], ``> 0``; used by ``'baumgarte'`` only.

    Raises
    ------
    ValueError
        Naming the bad value and the accepted set or range.
    """

    mode: str = 'projection'
    alpha: float = DEFAULT_BAUMGARTE_ALPHA
    beta: float = DEFAULT_BAUMGARTE_BETA

    def __post_init__(self):
        """Validate ``mode`` and the gains."""
        if self.mode not in STABILIZATION_MODES:
            raise ValueError(
                f'stabilization mode {self.mode!r} is not one of {STABILIZATION_MODES}')
        for name in ('alpha', 'beta'):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f'Baumgarte {name} must be a finite number > 0 [1/s], got {value!r}'
                ) from exc
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(
                    f'Baumgarte {name} must be a finite number > 0 [1/s], got {value!r}')
            object.__setattr__(self, name, value)

    @property
    def max_error_rate(self):
        """Largest ``|s|`` [1/s] over the roots of ``s^2 + 2 alpha s + beta^2 = 0``."""
        alpha, beta = self.alpha, self.beta
        if alpha >= beta:
            return alpha + math.sqrt(alpha * alpha - beta * beta)
        return beta


@dataclass(frozen=True)
class ConstrainedDynamics:
    """Result of ``RPArm.constrained_dynamics`` (arrays are read-only).

    Attributes
    ----------
    qddot : numpy.ndarray, shape (2,)
        ``(q1dd [rad/s^2], q2dd [m/s^2])``.
    multiplier : float
        ``lambda`` [N], Lagrange multiplier of ``h(q) = q2 cos q1 - k``.
    generalized_constraint_force : numpy.ndarray, shape (2,)
        ``A^T lambda`` = ``(torque [N m], force [N])`` that the constraint adds to ``u``.
    cartesian_force : numpy.ndarray, shape (2,)
        Force [N] that the line exerts on the end-effector, base frame: ``(lambda, 0)``,
        normal to the line (``h = x_ee - k``, so ``J_ee^T (lambda, 0) = A^T lambda``).
    """

    qddot: np.ndarray
    multiplier: float
    generalized_constraint_force: np.ndarray
    cartesian_force: np.ndarray


def _readonly(array):
    array.flags.writeable = False
    return array


def _state_vector(value, name):
    """Return ``value`` as a float array of shape (2,); non-finite -> ConstraintDomainError."""
    vector = np.asarray(value, dtype=float)
    if vector.shape != (2,):
        raise ValueError(f'{name} must have shape (2,), got shape {vector.shape}')
    if not np.all(np.isfinite(vector)):
        raise ConstraintDomainError(f'{name} must be finite, got {vector.tolist()!r}')
    return vector


#: Names of the model terms, in the order ``_terms`` returns them (all floats, SI):
#: ``h`` [m]; ``B = diag(b11 [kg m^2], b22 [kg])``; ``c`` and ``g`` [N m, N]; ``A`` [m, 1];
#: ``Adot`` [m/s, 1/s].
_ModelTerms = namedtuple(
    '_ModelTerms', ('h', 'b11', 'b22', 'c1', 'c2', 'g1', 'g2', 'a1', 'a2', 'adot1', 'adot2'))

#: The constants of the formulas, from ``RPArmParams`` (``_model_constants``): ``inertia =
#: I1 + m1 d_c1^2 + I2`` [kg m^2], ``m2`` [kg], ``d`` [m], ``k`` [m], ``first_moment_1 =
#: m1 d_c1`` [kg m], ``gx, gy`` [m/s^2], and ``has_gravity`` (bool: ``(gx, gy) != (0, 0)``).
_ModelConstants = namedtuple(
    '_ModelConstants', ('inertia', 'm2', 'd', 'k', 'first_moment_1', 'gx', 'gy', 'has_gravity'))

#: Baumgarte gains as the constraint row uses them: ``2 alpha`` [1/s], ``beta^2`` [1/s^2].
_BaumgarteGains = namedtuple('_BaumgarteGains', ('two_alpha', 'beta_sq'))


def _model_constants(params):
    gx, gy = params.gravity
    return _ModelConstants(
        params.effective_link1_inertia + params.link2_inertia, params.link2_mass,
        params.link2_com_offset, params.line_x,
        params.link1_mass * params.link1_com_distance, gx, gy, gx != 0.0 or gy != 0.0)


# The functions below up to RPArm are the model, written once. They are plain Python (call them
# with a ``_ModelConstants`` to evaluate them directly), and also straight-line sources that
# ``codegen`` inlines into the generated kernels and integrator loops, constants as literals.
def _terms(q1, q2, dq1, dq2, p):
    """Return ``(h, b11, b22, c1, c2, g1, g2, a1, a2, adot1, adot2)`` (``_ModelTerms`` order).

    The one place where the model's formulas are written; ``p`` is a ``_ModelConstants``.
    """
    c = math.cos(q1)
    s = math.sin(q1)
    m2r = p.m2 * (q2 - p.d)
    # g = dU/dq with U = -m1 g.p_c1 - m2 g.p_c2, p_c2 = (q2 - d)(cos q1, sin q1). Exactly 0 on
    # a horizontal plane (the default): the generated kernels then skip it, as ``x - 0.0``.
    moment = p.first_moment_1 + m2r
    g1 = -moment * (p.gy * c - p.gx * s) if p.has_gravity else 0.0
    g2 = -p.m2 * (p.gx * c + p.gy * s) if p.has_gravity else 0.0
    return (q2 * c - p.k,
            p.inertia + m2r * (q2 - p.d), p.m2,
            2.0 * m2r * dq1 * dq2, -m2r * dq1 * dq1,
            g1, g2,
            -q2 * s, c,
            -dq2 * s - q2 * c * dq1, -s * dq1)


def _solve_constrained(b11, b22, a1, a2, f1, f2, r):
    """Return ``(v1, v2, lam)`` solving ``B v = f + A^T lam``, ``A v = r``, ``B = diag(b11, b22)``.

    The one place where ``A_B^# = B^-1 A^T (A B^-1 A^T)^-1`` is evaluated: eliminating ``v``
    gives ``lam = (r - A B^-1 f) / (A B^-1 A^T)`` and ``v = B^-1 f + A_B^# (r - A B^-1 f)``.
    With ``f = u - c - g`` and ``r = -Adot qdot`` this is the seed's projection formula
    ``B qdd = (I - A^T (A_B^#)^T) f - B A_B^# Adot qdot``; with ``f = 0, r = 1`` it returns
    ``v = A_B^#``; with ``f = B qdot, r = 0`` it returns ``(I - A_B^# A) qdot``, the
    ``B``-orthogonal projection of ``qdot`` onto ``A v = 0``. (``B`` of this arm is diagonal.)
    """
    x1 = a1 / b11
    x2 = a2 / b22
    lam = (r - x1 * f1 - x2 * f2) / (a1 * x1 + a2 * x2)
    return f1 / b11 + x1 * lam, f2 / b22 + x2 * lam, lam


def _exact_acceleration(q1, q2, dq1, dq2, tau1, f2, p):
    """Return ``(q1dd, q2dd, lambda)`` of the exact constraint row ``A qdd = -Adot qdot``."""
    _, b11, b22, c1, c2, g1, g2, a1, a2, ad1, ad2 = _terms(q1, q2, dq1, dq2, p)
    return _solve_constrained(b11, b22, a1, a2, tau1 - c1 - g1, f2 - c2 - g2,
                              -(ad1 * dq1 + ad2 * dq2))


def _baumgarte_acceleration(q1, q2, dq1, dq2, tau1, f2, p, gains):
    """Return ``(q1dd, q2dd, lambda)`` of ``A qdd = -Adot qdot - 2 alpha A qdot - beta^2 h``.

    ``gains`` is a ``_BaumgarteGains``; the exact row is ``_exact_acceleration`` (which skips
    these terms instead of multiplying them by zero).
    """
    h, b11, b22, c1, c2, g1, g2, a1, a2, ad1, ad2 = _terms(q1, q2, dq1, dq2, p)
    r = -(ad1 * dq1 + ad2 * dq2) - gains.two_alpha * (a1 * dq1 + a2 * dq2) - gains.beta_sq * h
    return _solve_constrained(b11, b22, a1, a2, tau1 - c1 - g1, f2 - c2 - g2, r)


def _project(q1, dq1, dq2, p):
    """Return ``(q1, q2, dq1, dq2)`` on ``h = 0``, ``A qdot = 0`` (see ``projection_kernel``)."""
    q2 = p.k / math.cos(q1)
    _, b11, b22, _, _, _, _, a1, a2, _, _ = _terms(q1, q2, 0.0, 0.0, p)
    v1, v2, _ = _solve_constrained(b11, b22, a1, a2, b11 * dq1, b22 * dq2, 0.0)
    return q1, q2, v1, v2


class RPArm:
    """Immutable model of the RP arm with its end-effector on the line ``x = k``.

    All matrix-valued methods take ``q = (q1 [rad], q2 [m])`` and
    ``qdot = (q1dot [rad/s], q2dot [m/s])`` as array-likes of shape (2,), return new numpy
    arrays and raise ``ConstraintDomainError`` for non-finite states. Only the methods that
    need a state on the constrained problem's domain (``constrained_dynamics``,
    ``consistent_state``) call ``check_domain``; the others are the plain model functions,
    defined for every finite ``q``.

    One source: ``B, c, g, h, A, Adot`` are written once (``_terms``) and ``A_B^#`` once
    (``_solve_constrained``); the scalar kernels (``terms``, ``acceleration_kernel``,
    ``projection_kernel``) are generated from them with this model's constants inlined
    (``codegen``), and the numpy methods wrap the kernels' scalars in arrays.

    Example
    -------
    >>> arm = RPArm(RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0))
    >>> q, qdot = arm.consistent_state(0.3, 0.5)
    >>> abs(arm.constraint(q)) < 1e-15
    True
    """

    __slots__ = ('_constants', '_exact', '_generated', '_params', '_project', '_terms')

    def __init__(self, params):
        """Build the model from ``params`` (an ``RPArmParams``)."""
        if not isinstance(params, RPArmParams):
            raise TypeError(f'params must be an RPArmParams, got {type(params).__name__}')
        object.__setattr__(self, '_params', params)
        object.__setattr__(self, '_constants', _model_constants(params))
        # Kernels are generated on first use (a few ms each), then kept: a cache, not state.
        # The three of the hot paths get a slot each, the Baumgarte kernels a dict.
        object.__setattr__(self, '_generated', {})
        for slot in ('_exact', '_project', '_terms'):
            object.__setattr__(self, slot, None)

    def _kernel(self, source, name, slot=None):
        """Return the generated function of ``source`` (a partial of a formula function)."""
        key = (source.func, repr(sorted(source.keywords.items())))
        kernel = self._generated.get(key)
        if kernel is None:
            kernel = self._generated[key] = _generate(source.func, name, key[1],
                                                      **source.keywords)
            if slot is not None:
                object.__setattr__(self, slot, kernel)
        return kernel

    def _exact_kernel(self):
        return self._exact or self._kernel(self.acceleration_source(), 'acceleration', '_exact')

    def __setattr__(self, name, value):
        """Refuse every assignment: the model is immutable."""
        raise AttributeError(f'RPArm is immutable, cannot set {name!r}')

    def __repr__(self):
        """Return ``RPArm(RPArmParams(...))``."""
        return f'RPArm({self._params!r})'

    @property
    def params(self):
        """The ``RPArmParams`` of this model."""
        return self._params

    def _terms_at(self, q, qdot=(0.0, 0.0)):
        """Return the ``_ModelTerms`` at ``(q, qdot)`` (validated shapes, finite values).

        It calls the formula function itself: the same numbers as the generated ``terms``.
        """
        q1, q2 = _state_vector(q, 'q')
        dq1, dq2 = _state_vector(qdot, 'qdot')
        return _ModelTerms._make(
            _terms(float(q1), float(q2), float(dq1), float(dq2), self._constants))

    def terms(self, q1, q2, dq1, dq2):
        """Return the model terms at a state as a namedtuple of Python floats (scalar path).

        Fields ``h, b11, b22, c1, c2, g1, g2, a1, a2, adot1, adot2``: ``h`` [m],
        ``B = diag(b11 [kg m^2], b22 [kg])``, ``c`` and ``g`` [N m, N], ``A`` [m, 1],
        ``Adot`` [m/s, 1/s]; the same numbers the numpy methods return, for callers that run
        at a controller's rate. No validation: pass finite floats.
        """
        terms = self._terms or self._kernel(
            functools.partial(_terms, p=self._constants), 'terms', '_terms')
        return _ModelTerms._make(terms(q1, q2, dq1, dq2))

    # ----------------------------------------------------------------- domain
    @staticmethod
    def check_domain(q):
        """Raise ``ConstraintDomainError`` unless ``q`` is in the constrained domain.

        The domain is ``|q1| <= Q1_LIMIT = pi/2 - Q1_DOMAIN_MARGIN`` (the line ``x = k > 0`` is
        reachable only with ``cos q1 > 0``) and ``q2 > 0``, all finite.

        Parameters
        ----------
        q : array-like, shape (2,)
            ``(q1 [rad], q2 [m])``.
        """
        q1, q2 = _state_vector(q, 'q')
        _check_q1(q1)
        if not q2 > 0.0:
            raise ConstraintDomainError(f'q2 = {q2!r} m is outside the domain q2 > 0')

    def consistent_state(self, q1, q1dot):
        """Return the state on the constraint with the given ``q1`` and ``q1dot``.

        ``q2 = k / cos q1`` solves ``h(q) = 0`` and ``q2dot = -A_1 q1dot / A_2 =
        q2 tan(q1) q1dot`` solves ``A(q) qdot = 0``.

        Parameters
        ----------
        q1 : float
            Joint-1 angle [rad], ``|q1| <= Q1_LIMIT``.
        q1dot : float
            Joint-1 rate [rad/s].

        Returns
        -------
        q, qdot : numpy.ndarray, shape (2,) each

        Raises
        ------
        ConstraintDomainError
            If ``|q1| > Q1_LIMIT`` or a value is not finite.

        Example
        -------
        >>> arm = RPArm(RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0))
        >>> q, qdot = arm.consistent_state(0.0, 1.0)
        >>> q.tolist(), qdot.tolist()
        ([0.0, 1.0], [1.0, 0.0])
        """
        q1, q1dot = _state_vector((q1, q1dot), '(q1, q1dot)')
        _check_q1(q1)
        q2 = self._params.line_x / math.cos(q1)
        t = self._terms_at((q1, q2))
        q2dot = -t.a1 * q1dot / t.a2
        return np.array([q1, q2]), np.array([q1dot, q2dot])

    # ------------------------------------------------------------- kinematics
    def end_effector_position(self, q):
        """Return ``p_ee = q2 (cos q1, sin q1)`` [m], base frame, shape (2,)."""
        q1, q2 = _state_vector(q, 'q')
        return np.array([q2 * math.cos(q1), q2 * math.sin(q1)])

    def end_effector_jacobian(self, q):
        """Return ``J_ee = d p_ee / d q``, shape (2, 2), rows ``(x, y)`` of the base frame.

        Columns: ``[m/rad]`` for joint 1, dimensionless for joint 2.
        """
        q1, q2 = _state_vector(q, 'q')
        c, s = math.cos(q1), math.sin(q1)
        return np.array([[-q2 * s, c], [q2 * c, s]])

    def constraint(self, q):
        """Return ``h(q) = q2 cos q1 - k`` [m] (the ``x`` error of the end-effector)."""
        return self._terms_at(q).h

    def constraint_jacobian(self, q):
        """Return ``A(q) = dh/dq = (-q2 sin q1, cos q1)``, shape (1, 2), units ``(m, 1)``."""
        t = self._terms_at(q)
        return np.array([[t.a1, t.a2]])

    def constraint_jacobian_dot(self, q, qdot):
        """Return ``Adot = dA/dt`` along ``qdot``, shape (1, 2).

        ``Adot = (-q2dot sin q1 - q2 cos q1 q1dot, -sin q1 q1dot)``, units ``(m/s, 1/s)``.
        """
        t = self._terms_at(q, qdot)
        return np.array([[t.adot1, t.adot2]])

    # --------------------------------------------------------------- dynamics
    def inertia_matrix(self, q):
        """Return ``B(q) = diag(I1 + m1 d_c1^2 + I2 + m2 (q2 - d)^2, m2)``, shape (2, 2).

        Units ``[[kg m^2, kg m], [kg m, kg]]`` (the off-diagonal terms are zero).
        """
        t = self._terms_at(q)
        return np.array([[t.b11, 0.0], [0.0, t.b22]])

    def coriolis_centrifugal(self, q, qdot):
        """Return ``c(q, qdot) = (2 m2 (q2 - d) q1dot q2dot, -m2 (q2 - d) q1dot^2)``.

        Shape (2,), units ``(N m, N)``; from the Christoffel symbols of ``B``.
        """
        t = self._terms_at(q, qdot)
        return np.array([t.c1, t.c2])

    def gravity_vector(self, q):
        """Return ``g(q) = dU/dq``, shape (2,), units ``(N m, N)``; zero without gravity.

        ``g1 = -(m1 d_c1 + m2 (q2 - d))(gy cos q1 - gx sin q1)``,
        ``g2 = -m2 (gx cos q1 + gy sin q1)``.
        """
        t = self._terms_at(q)
        return np.array([t.g1, t.g2])

    def potential_energy(self, q):
        """Return ``U(q) = -m1 g.p_c1 - m2 g.p_c2`` [J] (zero at the base, or without gravity)."""
        q1, q2 = _state_vector(q, 'q')
        p = self._params
        gx, gy = p.gravity
        moment = p.link1_mass * p.link1_com_distance + p.link2_mass * (q2 - p.link2_com_offset)
        return float(-moment * (gx * math.cos(q1) + gy * math.sin(q1)))

    def kinetic_energy(self, q, qdot):
        """Return ``T = 1/2 qdot^T B(q) qdot`` [J]."""
        qdot = _state_vector(qdot, 'qdot')
        return float(0.5 * qdot @ self.inertia_matrix(q) @ qdot)

    def weighted_pseudoinverse(self, q):
        """Return ``A_B^# = B^-1 A^T (A B^-1 A^T)^-1``, shape (2, 1).

        The inertia-weighted (dynamically consistent) right pseudoinverse of ``A``:
        ``A A_B^# = 1``. Units ``(1/m, 1)``. Computed by the same elimination as the
        constrained dynamics (``B v = A^T lam``, ``A v = 1``).

        Raises
        ------
        ConstraintDomainError
            If ``max |A_i| <= A_NORM_TOLERANCE``, i.e. ``q2 sin q1`` and ``cos q1`` both vanish
            (only near ``q2 = 0, cos q1 = 0``, outside the domain).
        """
        t = self._terms_at(q)
        if not max(abs(t.a1), abs(t.a2)) > A_NORM_TOLERANCE:
            raise ConstraintDomainError(
                f'A(q) = {[t.a1, t.a2]!r} is numerically zero at q = '
                f'{np.asarray(q).tolist()!r} (|A| <= {A_NORM_TOLERANCE})')
        v1, v2, _ = _solve_constrained(t.b11, t.b22, t.a1, t.a2, 0.0, 0.0, 1.0)
        return np.array([[v1], [v2]])

    def constrained_dynamics(self, q, qdot, u):
        """Return the constrained acceleration and constraint force at ``(q, qdot)``.

        Solves ``B qdd + c + g = u + A^T lambda`` with ``A qdd + Adot qdot = 0``, i.e. the
        seed's projection formula ``B qdd = (I - A^T (A_B^#)^T)(u - c - g) - B A_B^# Adot qdot``
        with ``lambda = (A_B^#)^T (B qdd - (u - c - g))``, by the scalar kernel
        (``acceleration``).

        Parameters
        ----------
        q, qdot : array-like, shape (2,)
            State; ``q`` must be in the domain (``check_domain``), it need not satisfy
            ``h(q) = 0`` exactly.
        u : array-like, shape (2,)
            ``(tau1 [N m], f2 [N])``.

        Returns
        -------
        ConstrainedDynamics
        """
        self.check_domain(q)
        qdot = _state_vector(qdot, 'qdot')
        u = np.asarray(u, dtype=float)
        if u.shape != (2,) or not np.all(np.isfinite(u)):
            raise ValueError(f'u = (tau1, f2) must be 2 finite numbers, got {u.tolist()!r}')
        t = self._terms_at(q, qdot)
        q1, q2 = (float(v) for v in q)
        ddq1, ddq2, lam = self._exact_kernel()(q1, q2, float(qdot[0]), float(qdot[1]),
                                               float(u[0]), float(u[1]))
        return ConstrainedDynamics(
            qddot=_readonly(np.array([ddq1, ddq2])),
            multiplier=lam,
            generalized_constraint_force=_readonly(np.array([t.a1 * lam, t.a2 * lam])),
            cartesian_force=_readonly(np.array([lam, 0.0])),
        )

    # ------------------------------------------------------------ scalar path
    def acceleration(self, q1, q2, dq1, dq2, tau1, f2):
        """Return ``(q1dd, q2dd, lambda)`` as Python floats (scalar fast path, no numpy).

        The exact constrained dynamics, as ``constrained_dynamics``, without drift control
        (for that, build ``acceleration_kernel(stabilization)``). No domain check: callers
        check the state (``check_domain``) at their own rate.

        Parameters
        ----------
        q1 [rad], q2 [m], dq1 [rad/s], dq2 [m/s], tau1 [N m], f2 [N] : float

        Example
        -------
        >>> arm = RPArm(RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0))
        >>> [round(v, 4) for v in arm.acceleration(0.0, 1.0, 0.0, 0.0, 1.68, 0.0)]
        [1.0, 0.0, 0.0]
        """
        return (self._exact or self._exact_kernel())(q1, q2, dq1, dq2, tau1, f2)

    def acceleration_kernel(self, stabilization=None):
        """Return the hot-loop function ``kernel(q1, q2, dq1, dq2, tau1, f2)``.

        It returns ``(q1dd [rad/s^2], q2dd [m/s^2], lambda [N])`` as Python floats. With
        ``Stabilization('baumgarte', alpha, beta)`` its constraint row is
        ``A qdd = -Adot qdot - 2 alpha A qdot - beta^2 h(q)``; with ``None`` or any other mode
        it is the exact ``A qdd = -Adot qdot`` (the kernel of ``acceleration``).

        Parameters
        ----------
        stabilization : Stabilization or None
        """
        source = self.acceleration_source(stabilization)
        if source.func is _exact_acceleration:
            return self._exact_kernel()
        return self._kernel(source, 'acceleration')

    def acceleration_source(self, stabilization=None):
        """Return the source of ``acceleration_kernel(stabilization)``, for code generators.

        A ``functools.partial`` of the model's formula functions with this model's constants
        (and the Baumgarte gains) bound: an accepted source of ``codegen``, which the
        integrator inlines into its step loop; it can also be called as it is, slowly, with the
        kernel's arguments, and returns the kernel's numbers bit for bit.
        """
        if stabilization is not None and not isinstance(stabilization, Stabilization):
            raise TypeError(
                f'stabilization must be a Stabilization, got {type(stabilization).__name__}')
        if stabilization is None or stabilization.mode != 'baumgarte':
            return functools.partial(_exact_acceleration, p=self._constants)
        gains = _BaumgarteGains(2.0 * stabilization.alpha, stabilization.beta ** 2)
        return functools.partial(_baumgarte_acceleration, p=self._constants, gains=gains)

    def projection_kernel(self):
        """Return ``project(q1, dq1, dq2) -> (q1, q2, dq1, dq2)`` on Python floats.

        Position: on the domain the constraint manifold is the graph ``q2 = k / cos q1``, so
        setting ``q2`` from ``q1`` is an exact projection (``|h|`` at rounding level) for one
        division, with no iteration; ``q1``, the independent coordinate, is kept. (A
        ``B``-metric Gauss-Newton step ``q -= A_B^# h`` would also move ``q1`` but is only
        first-order exact, so it leaves ``O(h^2)`` behind and needs iterating.)
        Velocity: ``qdot <- (I - A_B^# A) qdot`` at the projected ``q``, the ``B``-orthogonal
        projection onto ``A qdot = 0`` (the admissible velocity closest to ``qdot`` in
        kinetic-energy norm), by the same elimination as the dynamics: ``B v = B qdot +
        A^T mu``, ``A v = 0``. No domain check.
        """
        return self._project or self._kernel(self.projection_source(), 'project', '_project')

    def projection_source(self):
        """Return the source of ``projection_kernel()``, for code generators.

        As ``acceleration_source``: a ``functools.partial`` of ``_project`` with this model's
        constants bound.
        """
        return functools.partial(_project, p=self._constants)


@functools.lru_cache(maxsize=64)
def _generate(function, name, key, **constants):
    """Return ``function`` with ``constants`` bound, generated (``codegen``).

    Cached by ``key``, the repr of the constants (which tells 0.0 from -0.0), so models with
    equal parameters share their kernels.
    """
    return codegen.compile_function(functools.partial(function, **constants), name)


def _check_q1(q1):
    """Raise ``ConstraintDomainError`` unless ``|q1| <= Q1_LIMIT``."""
    if not abs(q1) <= Q1_LIMIT:
        raise ConstraintDomainError(
            f'q1 = {q1!r} rad is outside the domain |q1| <= pi/2 - {Q1_DOMAIN_MARGIN} = '
            f'{Q1_LIMIT!r} rad: the end-effector reaches the line x = k > 0 only with '
            'cos q1 > 0')
