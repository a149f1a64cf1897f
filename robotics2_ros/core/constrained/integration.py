"""Fixed-step integration of a constrained model, with drift control.

``ConstrainedIntegrator`` integrates ``(q, qdot)`` under a constant effort over each step by
RK4 on ``dynamics.constrained_acceleration`` (the exact row ``A qdd = -Adot qdot``, or with
Baumgarte's terms), then, with ``stabilization = 'projection'`` (default), puts the state back
on the constraint: Newton steps ``q <- q - A_B^# h`` until ``|h|`` stops falling or reaches
rounding (quadratic convergence: one step from a step's drift), then
``qdot <- (I - A_B^# A) qdot``.
Both corrections are the least ones in the kinetic-energy metric, the same choice as the RP
arm's integrator (``robotics2_ros.core.rp_integration``) on its closed forms.
"""

from typing import Optional, Tuple

import numpy as np

from robotics2_ros.core.constrained.dynamics import (
    constrained_acceleration, position_correction, projected_velocity)

STABILIZATION_MODES = ('projection', 'baumgarte', 'none')
#: Newton steps of a projection at most (one suffices after a step's drift).
MAX_PROJECTION_STEPS = 20
#: A projection that leaves ``max |h|`` above this [m] failed: the state is not projectable.
PROJECTION_TOLERANCE = 1e-10
#: ``max |h|`` [m] at which a projection stops: rounding of positions of a metre or so.
ROUNDING = 1e-15


class ProjectionError(ValueError):
    """A state could not be put on the constraint (the surface out of reach, a singularity)."""


class ConstrainedIntegrator:
    """RK4 steps of ``dt`` [s] on a model (``models.RPLineModel``, ``models.SerialArmModel``).

    Args:
        model: the provider of ``terms(q, qdot)``.
        dt: step [s], finite and > 0.
        stabilization: one of ``STABILIZATION_MODES``.
        baumgarte: (alpha, beta) [1/s] for ``'baumgarte'``.

    """

    def __init__(self, model, dt: float, stabilization: str = 'projection',
                 baumgarte: Tuple[float, float] = (10.0, 10.0)):
        dt = float(dt)
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be a finite number > 0 [s], got {dt!r}')
        if stabilization not in STABILIZATION_MODES:
            raise ValueError(f'stabilization {stabilization!r} is not one of '
                             f'{list(STABILIZATION_MODES)}')
        self.model = model
        self.dt = dt
        self.stabilization = stabilization
        self._gains = tuple(float(v) for v in baumgarte) if stabilization == 'baumgarte' \
            else None

    def acceleration(self, q: np.ndarray, qdot: np.ndarray,
                     effort: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return ``(qdd, lambda)`` at a state, with this integrator's row."""
        return constrained_acceleration(self.model.terms(q, qdot), effort, self._gains)

    def multiplier(self, q: np.ndarray, qdot: np.ndarray, effort: np.ndarray) -> np.ndarray:
        """Return the exact ``lambda`` (m,) [N] at a state (no drift-control terms)."""
        return constrained_acceleration(self.model.terms(q, qdot), effort)[1]

    def project(self, q: np.ndarray, qdot: np.ndarray,
                tolerance: Optional[float] = None) -> Tuple[np.ndarray, np.ndarray]:
        """Return the state put on ``h = 0``, ``A qdot = 0`` (see the module docstring).

        Raises:
            ProjectionError: ``|h|`` stays above ``tolerance`` (``PROJECTION_TOLERANCE``)
                after the Newton steps, or a step is singular or not finite.

        """
        tolerance = PROJECTION_TOLERANCE if tolerance is None else tolerance
        q = np.array(q, dtype=float)
        try:
            terms = self.model.position_terms(q)
            size = float(np.max(np.abs(terms.residual)))
            for _ in range(MAX_PROJECTION_STEPS):
                if size <= ROUNDING:
                    break
                moved = q + position_correction(terms)
                moved_terms = self.model.position_terms(moved)
                moved_size = float(np.max(np.abs(moved_terms.residual)))
                if not moved_size < size:  # no longer falling: rounding reached (or diverging)
                    break
                q, terms, size = moved, moved_terms, moved_size
            velocity = projected_velocity(terms, np.asarray(qdot, dtype=float))
        except (ArithmeticError, ValueError) as err:
            raise ProjectionError(f'the state cannot be put on the constraint: {err}') from err
        if not (size <= tolerance and np.all(np.isfinite(q)) and np.all(np.isfinite(velocity))):
            raise ProjectionError(f'the state cannot be put on the constraint: |h| = '
                                  f'{size:.3e} m after {MAX_PROJECTION_STEPS} Newton steps')
        return q, velocity

    def step(self, q: np.ndarray, qdot: np.ndarray,
             effort: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return the state one step later under a constant effort."""
        dt, acc = self.dt, self.acceleration
        k1v, _ = acc(q, qdot, effort)
        q2, v2 = q + 0.5 * dt * qdot, qdot + 0.5 * dt * k1v
        k2v, _ = acc(q2, v2, effort)
        q3, v3 = q + 0.5 * dt * v2, qdot + 0.5 * dt * k2v
        k3v, _ = acc(q3, v3, effort)
        q4, v4 = q + dt * v3, qdot + dt * k3v
        k4v, _ = acc(q4, v4, effort)
        q_next = q + dt / 6.0 * (qdot + 2.0 * v2 + 2.0 * v3 + v4)
        v_next = qdot + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        if self.stabilization == 'projection':
            return self.project(q_next, v_next)
        return q_next, v_next

    def run(self, q: np.ndarray, qdot: np.ndarray, effort: np.ndarray,
            n_steps: int) -> Tuple[np.ndarray, np.ndarray]:
        """Return the state ``n_steps`` steps later under a constant effort."""
        q, qdot = np.asarray(q, dtype=float), np.asarray(qdot, dtype=float)
        effort = np.asarray(effort, dtype=float)
        for _ in range(n_steps):
            q, qdot = self.step(q, qdot, effort)
        return q, qdot
