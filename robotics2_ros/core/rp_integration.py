"""Fixed-step integration of the constrained RP arm, with constraint-drift control.

The state is the tuple ``(q1 [rad], q2 [m], q1dot [rad/s], q2dot [m/s])`` of Python floats.
``RPIntegrator`` advances it by one step of ``dt`` seconds under a constant input
``u = (tau1 [N m], f2 [N])`` using the scalar kernel of ``rp_dynamics.RPArm`` (no numpy in
the hot loop). The index-3 DAE ``B qdd + c + g = u + A^T lambda, h(q) = 0`` is integrated
as the ODE ``A qdd + Adot qdot = 0`` (index 1), whose solution drifts off ``h = 0``; the
drift is controlled by one of the ``STABILIZATION_MODES``:

* ``'none'``: no correction (for measurements);
* ``'baumgarte'``: the constraint row becomes
  ``A qdd + Adot qdot + 2 alpha A qdot + beta^2 h = 0`` (J. Baumgarte, 1972), so the
  residual obeys ``e'' + 2 alpha e' + beta^2 e = 0``;
* ``'projection'``: after each step, ``q`` is put back on ``h(q) = 0`` by
  ``q2 = k / cos q1`` and ``qdot`` onto ``A qdot = 0`` by the dynamically consistent
  (``B``-orthogonal) projector ``I - A_B^# A``.

The mode and the gains come in one value, ``Stabilization`` (defined in ``rp_dynamics`` and
re-exported here); the accelerations and the projection are the model's own kernels
(``RPArm.acceleration_kernel(stabilization)``, ``RPArm.projection_kernel()``), so this module
writes no dynamics formula. Measured drift and cost figures are in ``docs/rp-integration.md``.
Never imports rclpy.
"""

from dataclasses import dataclass
import functools
import math

from robotics2_ros.core import codegen
from robotics2_ros.core.rp_dynamics import (
    ConstraintDomainError, DEFAULT_BAUMGARTE_ALPHA, DEFAULT_BAUMGARTE_BETA, Q1_LIMIT, RPArm,
    Stabilization, STABILIZATION_MODES)

#: Public names; ``Stabilization`` and its constants are ``rp_dynamics``'s, re-exported.
__all__ = [
    'consistent_initial_state', 'DEFAULT_BAUMGARTE_ALPHA', 'DEFAULT_BAUMGARTE_BETA',
    'INTEGRATORS', 'MAX_BAUMGARTE_RATE_TIMES_DT', 'monitor_state', 'project_state',
    'RPIntegrator', 'Stabilization', 'STABILIZATION_MODES', 'StateMonitor', 'step']

#: Accepted integrator names: classical 4th-order Runge-Kutta, semi-implicit Euler (the
#: velocity-level scheme of MuJoCo's default integrator) and explicit Euler.
INTEGRATORS = ('rk4', 'semi_implicit_euler', 'euler')

#: Bound on ``|s|_max dt``, where ``s`` are the roots of ``s^2 + 2 alpha s + beta^2``: the
#: constraint-error dynamics must be slow against the step (a sanity bound, not a proof of
#: stability of every integrator).
MAX_BAUMGARTE_RATE_TIMES_DT = 0.5

_INF = math.inf


@dataclass(frozen=True)
class StateMonitor:
    """Constraint residuals and energies of one state (see ``monitor_state``).

    Attributes
    ----------
    position_residual : float
        ``|h(q)|`` [m].
    velocity_residual : float
        ``|A(q) qdot|`` [m/s].
    kinetic_energy : float
        ``T`` [J].
    potential_energy : float
        ``U`` [J] (zero without gravity).
    """

    position_residual: float
    velocity_residual: float
    kinetic_energy: float
    potential_energy: float


def monitor_state(arm, state):
    """Return the ``StateMonitor`` of ``state = (q1, q2, q1dot, q2dot)`` for ``arm``.

    Example
    -------
    >>> from robotics2_ros.core.rp_dynamics import RPArmParams
    >>> arm = RPArm(RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0))
    >>> monitor_state(arm, (0.0, 1.0, 0.0, 0.0)).position_residual
    0.0
    """
    q1, q2, dq1, dq2 = state
    q, qdot = (q1, q2), (dq1, dq2)
    return StateMonitor(
        position_residual=abs(arm.constraint(q)),
        velocity_residual=abs(float(arm.constraint_jacobian(q)[0] @ qdot)),
        kinetic_energy=arm.kinetic_energy(q, qdot),
        potential_energy=arm.potential_energy(q),
    )


def consistent_initial_state(arm, q1, q1dot):
    """Return the state tuple on the constraint with the given ``q1`` [rad], ``q1dot`` [rad/s].

    See ``RPArm.consistent_state`` (raises ``ConstraintDomainError`` near ``|q1| = pi/2``).
    """
    q, qdot = arm.consistent_state(q1, q1dot)
    return float(q[0]), float(q[1]), float(qdot[0]), float(qdot[1])


def _domain_error(state, u, cause=None):
    """Build the ConstraintDomainError (or ValueError for a bad ``u``) for a failed step."""
    tau1, f2 = u
    if not (math.isfinite(tau1) and math.isfinite(f2)):
        return ValueError(f'u = (tau1, f2) must be finite, got {(tau1, f2)!r}')
    detail = f' ({type(cause).__name__}: {cause})' if cause is not None else ''
    return ConstraintDomainError(
        f'state {tuple(state)!r} is outside the domain |q1| <= {Q1_LIMIT!r} rad, q2 > 0, '
        f'all finite{detail}')


class RPIntegrator:
    """Fixed-step integrator of the constrained RP arm (immutable configuration).

    Parameters
    ----------
    arm : RPArm
        The model.
    dt : float
        Step [s], finite and ``> 0``.
    integrator : str
        One of ``INTEGRATORS``: ``'rk4'`` (4 kernel calls per step, 4th order),
        ``'semi_implicit_euler'`` (1 call: ``qdot += dt qdd(q, qdot)``, then
        ``q += dt qdot``; for the cost see ``docs/rp-integration.md``. It is symplectic only for a
        constant mass matrix without constraints: here ``B`` depends on ``q2`` and the
        constraint enters through ``A qdd = -Adot qdot``, so it is merely first order and
        its energy error grows secularly, see ``docs/rp-integration.md``), ``'euler'``
        (1 call, explicit, for comparison; its energy grows fastest).
    stabilization : Stabilization or None
        Drift control; ``None`` means ``Stabilization()`` (projection).

    Raises
    ------
    ValueError
        Bad ``dt``, integrator name, or Baumgarte gains too stiff for ``dt``
        (``Stabilization.max_error_rate * dt > MAX_BAUMGARTE_RATE_TIMES_DT``).

    Example
    -------
    >>> from robotics2_ros.core.rp_dynamics import RPArmParams
    >>> arm = RPArm(RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0))
    >>> sim = RPIntegrator(arm, 1e-3)
    >>> state = sim.run(consistent_initial_state(arm, 0.3, 0.5), (0.0, 0.0), 1000)
    >>> monitor_state(arm, state).position_residual < 1e-12
    True
    """

    __slots__ = ('_arm', '_dt', '_integrator', '_run', '_stabilization')

    def __init__(self, arm, dt, integrator='rk4', stabilization=None):
        """Validate the configuration and build the step function."""
        if not isinstance(arm, RPArm):
            raise TypeError(f'arm must be an RPArm, got {type(arm).__name__}')
        try:
            dt = float(dt)
        except (TypeError, ValueError) as exc:
            raise ValueError(f'dt must be a finite number > 0 [s], got {dt!r}') from exc
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be a finite number > 0 [s], got {dt!r}')
        if integrator not in INTEGRATORS:
            raise ValueError(f'integrator {integrator!r} is not one of {INTEGRATORS}')
        if stabilization is None:
            stabilization = Stabilization()
        if not isinstance(stabilization, Stabilization):
            raise TypeError(
                f'stabilization must be a Stabilization, got {type(stabilization).__name__}')
        if (stabilization.mode == 'baumgarte'
                and stabilization.max_error_rate * dt > MAX_BAUMGARTE_RATE_TIMES_DT):
            raise ValueError(
                f'Baumgarte gains alpha={stabilization.alpha!r}, beta={stabilization.beta!r} '
                f'[1/s] are too stiff for dt={dt!r} s: need max|s| * dt <= '
                f'{MAX_BAUMGARTE_RATE_TIMES_DT} (max|s| = {stabilization.max_error_rate!r})')
        object.__setattr__(self, '_arm', arm)
        object.__setattr__(self, '_dt', dt)
        object.__setattr__(self, '_integrator', integrator)
        object.__setattr__(self, '_stabilization', stabilization)
        object.__setattr__(self, '_run', _make_run(
            arm.params, dt, integrator, stabilization,
            key=repr((arm.params, dt, integrator, stabilization))))

    def __setattr__(self, name, value):
        """Refuse every assignment: the configuration is immutable."""
        raise AttributeError(f'RPIntegrator is immutable, cannot set {name!r}')

    @property
    def arm(self):
        """The ``RPArm`` model."""
        return self._arm

    @property
    def dt(self):
        """Step [s]."""
        return self._dt

    @property
    def integrator(self):
        """Integrator name, one of ``INTEGRATORS``."""
        return self._integrator

    @property
    def stabilization(self):
        """The ``Stabilization`` in use."""
        return self._stabilization

    def step(self, state, u):
        """Advance ``state`` by one step ``dt`` under the constant input ``u``.

        Parameters
        ----------
        state : sequence of 4 floats
            ``(q1 [rad], q2 [m], q1dot [rad/s], q2dot [m/s])``.
        u : sequence of 2 floats
            ``(tau1 [N m], f2 [N])``, held constant over the step.

        Returns
        -------
        tuple of 4 floats
            The new state (after drift control).

        Raises
        ------
        ConstraintDomainError
            If the new state leaves the domain or is not finite (never returns NaN).
        ValueError
            If ``u`` is not finite.
        """
        q1, q2, dq1, dq2 = state
        tau1, f2 = u
        return self._run(float(q1), float(q2), float(dq1), float(dq2), float(tau1), float(f2),
                         1)

    def run(self, state, u, n_steps):
        """Apply ``step`` ``n_steps`` times with the constant input ``u``; return the state."""
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 0:
            raise ValueError(f'n_steps must be an int >= 0, got {n_steps!r}')
        q1, q2, dq1, dq2 = (float(v) for v in state)
        return self._run(q1, q2, dq1, dq2, float(u[0]), float(u[1]), n_steps)


def step(arm, state, u, dt, integrator='rk4', stabilization=None):
    """Advance ``state`` by one step (convenience wrapper; build an ``RPIntegrator`` in loops).

    Same arguments and errors as ``RPIntegrator`` and ``RPIntegrator.step``.
    """
    return RPIntegrator(arm, dt, integrator, stabilization).step(state, u)


def project_state(arm, state):
    """Project ``state = (q1, q2, q1dot, q2dot)`` onto ``h(q) = 0`` and ``A qdot = 0``.

    The same projection as ``Stabilization('projection')`` (``RPArm.projection_kernel``):
    ``q2 = k / cos q1``, then ``qdot <- (I - A_B^# A) qdot``. Returns a tuple of 4 floats.

    Raises
    ------
    ConstraintDomainError
        If ``state`` is not finite or ``q1`` is outside the domain (``q2`` is replaced, so
        its value does not matter).
    """
    q1, q2, dq1, dq2 = (float(v) for v in state)
    if not (abs(q1) <= Q1_LIMIT and abs(dq1) < _INF and abs(dq2) < _INF):
        raise _domain_error((q1, q2, dq1, dq2), (0.0, 0.0))
    return arm.projection_kernel()(q1, dq1, dq2)


# The integration schemes, as straight-line sources for ``codegen`` (``acceleration`` is the
# model's kernel source, inlined at each stage; ``dt`` [s] becomes a literal). They return the
# new state before drift control.
def _rk4(q1, q2, dq1, dq2, tau1, f2, acceleration, dt):
    half_dt = 0.5 * dt
    sixth_dt = dt / 6.0
    a1, a2, _ = acceleration(q1, q2, dq1, dq2, tau1, f2)
    v1b = dq1 + half_dt * a1
    v2b = dq2 + half_dt * a2
    b1, b2, _ = acceleration(q1 + half_dt * dq1, q2 + half_dt * dq2, v1b, v2b, tau1, f2)
    v1c = dq1 + half_dt * b1
    v2c = dq2 + half_dt * b2
    c1, c2, _ = acceleration(q1 + half_dt * v1b, q2 + half_dt * v2b, v1c, v2c, tau1, f2)
    v1d = dq1 + dt * c1
    v2d = dq2 + dt * c2
    d1, d2, _ = acceleration(q1 + dt * v1c, q2 + dt * v2c, v1d, v2d, tau1, f2)
    return (q1 + sixth_dt * (dq1 + 2.0 * (v1b + v1c) + v1d),
            q2 + sixth_dt * (dq2 + 2.0 * (v2b + v2c) + v2d),
            dq1 + sixth_dt * (a1 + 2.0 * (b1 + c1) + d1),
            dq2 + sixth_dt * (a2 + 2.0 * (b2 + c2) + d2))


def _semi_implicit_euler(q1, q2, dq1, dq2, tau1, f2, acceleration, dt):
    a1, a2, _ = acceleration(q1, q2, dq1, dq2, tau1, f2)
    v1 = dq1 + dt * a1
    v2 = dq2 + dt * a2
    return q1 + dt * v1, q2 + dt * v2, v1, v2


def _euler(q1, q2, dq1, dq2, tau1, f2, acceleration, dt):
    a1, a2, _ = acceleration(q1, q2, dq1, dq2, tau1, f2)
    return q1 + dt * dq1, q2 + dt * dq2, dq1 + dt * a1, dq2 + dt * a2


_SCHEMES = {'rk4': _rk4, 'semi_implicit_euler': _semi_implicit_euler, 'euler': _euler}


def _keep(q1, q2, dq1, dq2):
    return q1, q2, dq1, dq2


def _projected(q1, q2, dq1, dq2, project):
    return project(q1, dq1, dq2)


def _drift_then_step(q1, q2, dq1, dq2, tau1, f2, drift, scheme):
    """Return the state after drift control and the next step's new state, as one source."""
    p1, p2, p3, p4 = drift(q1, q2, dq1, dq2)
    n1, n2, n3, n4 = scheme(p1, p2, p3, p4, tau1, f2)
    return p1, p2, p3, p4, n1, n2, n3, n4


#: The generated loop: ``n_steps`` steps of the scheme, the domain check of each new state,
#: then the drift control. The drift control of a step and the next step are generated as one
#: block (software pipelining), so that the projection and the first stage share what they both
#: evaluate at the projected state (``cos q1``, ``sin q1``, ``B``, ``A``, ``A B^-1``). A failed
#: step raises with the state it produced (domain), or, for an arithmetic error, with the last
#: valid state.
_RUN_TEMPLATE = """\
def run(q1, q2, dq1, dq2, tau1, f2, n_steps):
    if n_steps < 1:
        return q1, q2, dq1, dq2
    try:
{first}
        n1, n2, n3, n4 = {first_results}
        for _ in range(n_steps - 1):
            {check}
{fused}
            n1, n2, n3, n4 = {fused_results}
        {check}
{last}
        q1, q2, dq1, dq2 = {last_results}
    except ConstraintDomainError:
        raise
    except (ArithmeticError, ValueError) as exc:
        raise domain_error((q1, q2, dq1, dq2), (tau1, f2), exc) from exc
    return q1, q2, dq1, dq2
"""

_CHECK = ('if not (-q1_limit <= n1 <= q1_limit and 0.0 < n2 < inf and -inf < n3 < inf '
          'and -inf < n4 < inf): raise domain_error((n1, n2, n3, n4), (tau1, f2))')

_RUN_NAMES = ('q1', 'q2', 'dq1', 'dq2', 'tau1', 'f2', 'n_steps', 'exc', 'run',
              'n1', 'n2', 'n3', 'n4')


def _lines(block, indent, after=None):
    """Return the block's lines indented, with ``after = (names, line)`` inserted.

    ``line`` goes in as soon as ``names`` are assigned (first if they are all arguments).
    """
    lines = list(block.lines)
    if after is not None:
        names, extra = after
        defined = [i for i, line in enumerate(lines) if line.split(' = ', 1)[0] in names]
        lines.insert(max(defined) + 1 if defined else 0, extra)
    return '\n'.join(' ' * indent + line for line in lines) or ' ' * indent + 'pass'


def _joined(results):
    return ', '.join(results)


@functools.lru_cache(maxsize=64)
def _make_run(params, dt, integrator, stabilization, key):
    """Return ``run(q1, q2, dq1, dq2, tau1, f2, n_steps) -> (q1, q2, dq1, dq2)`` on floats.

    One generated function (``codegen``): the scheme with the model's kernel inlined at every
    stage and the projection after each step, the model's constants and ``dt`` as literals, so
    a step costs no Python call but ``cos`` and ``sin``. Cached by ``key``, the repr of the
    other arguments (which tells 0.0 from -0.0): ``step`` builds an integrator per call.
    """
    arm = RPArm(params)
    generator = codegen.Generator(reserved=_RUN_NAMES)
    scheme = functools.partial(_SCHEMES[integrator],
                               acceleration=arm.acceleration_source(stabilization), dt=dt)
    if stabilization.mode == 'projection':
        drift = functools.partial(_projected, project=arm.projection_source())
    else:
        drift = _keep
    first = generator.block(scheme, 'q1', 'q2', 'dq1', 'dq2', 'tau1', 'f2')
    fused = generator.block(functools.partial(_drift_then_step, drift=drift, scheme=scheme),
                            'n1', 'n2', 'n3', 'n4', 'tau1', 'f2')
    last = generator.block(drift, 'n1', 'n2', 'n3', 'n4')
    projected = fused.results[:4]
    source = _RUN_TEMPLATE.format(
        first=_lines(first, 8), first_results=_joined(first.results), check=_CHECK,
        fused=_lines(fused, 12, (projected, f'q1, q2, dq1, dq2 = {_joined(projected)}')),
        fused_results=_joined(fused.results[4:]), last=_lines(last, 8),
        last_results=_joined(last.results))
    run = codegen.compile_source(source, {
        'q1_limit': Q1_LIMIT, 'inf': _INF, 'domain_error': _domain_error,
        'ConstraintDomainError': ConstraintDomainError})['run']
    run.__doc__ = f'Generated by rp_integration._make_run:\n\n{source}'
    return run
