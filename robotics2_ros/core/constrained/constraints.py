"""Holonomic constraints on a point of a link: a plane (1 row) or a line (2 rows).

A constraint holds the origin ``p`` [m] of a link on a plane through ``point`` with unit
``normal`` (``h = n^T (p - point)``, one row) or on a line through ``point`` along unit
``direction`` (``h = N (p - point)``, two rows: ``N`` an orthonormal basis of the plane
normal to the line).  Every vector is in the axes of one frame (the arm's base): the rows of
``N`` are fixed in it, so ``A = N J_v`` and the drift ``Adot qdot = N a_0``, with ``J_v`` the
point's linear Jacobian and ``a_0`` its classical acceleration at ``qdd = 0``.

The multiplier ``lambda`` of a row is the force [N] the surface exerts on the link along that
row's vector: on a plane, ``lambda > 0`` pushes along ``+normal`` (the RP arm's sign: its line
``x = k`` is the plane ``normal = (1, 0, 0)``, and pressing on it is ``lambda < 0``).
"""

from dataclasses import dataclass

import numpy as np

#: Kinds of constraint and how many rows each has.
CONSTRAINT_KINDS = {'plane': 1, 'line': 2}
#: A normal or direction shorter than this [m or 1] is refused (its unit vector is noise).
MIN_VECTOR_NORM = 1e-9


def _vector3(value, name) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be 3 finite numbers, got {np.asarray(value).tolist()!r}')
    return array


def _unit(value, name) -> np.ndarray:
    vector = _vector3(value, name)
    norm = float(np.linalg.norm(vector))
    if not norm > MIN_VECTOR_NORM:
        raise ValueError(f'{name} {vector.tolist()} has zero length: it gives no direction')
    return vector / norm


@dataclass(frozen=True)
class Constraint:
    """Rows ``N`` (m, 3) and a point [m] of a plane or a line, in base axes.

    Build it with ``plane`` or ``line`` (they validate); ``rows`` is orthonormal.
    """

    kind: str
    point: np.ndarray
    rows: np.ndarray
    #: The line's unit direction (None for a plane): the tangent of the motion.
    direction: np.ndarray = None

    @property
    def size(self) -> int:
        """Number of rows m."""
        return self.rows.shape[0]

    @property
    def row_names(self) -> tuple:
        """Names of the rows: ``('normal',)`` for a plane, ``('normal_1', 'normal_2')``."""
        return ('normal',) if self.size == 1 else ('normal_1', 'normal_2')

    def residual(self, position: np.ndarray) -> np.ndarray:
        """Return ``h = N (p - point)`` [m], shape (m,), for the link origin ``p`` [m]."""
        return self.rows @ (np.asarray(position, dtype=float) - self.point)

    def project_point(self, position: np.ndarray) -> np.ndarray:
        """Return the point of the plane or line nearest to ``position`` [m]."""
        position = np.asarray(position, dtype=float)
        return position - self.rows.T @ self.residual(position)

    def tangent_projector(self) -> np.ndarray:
        """Return ``I - N^T N`` (3, 3): velocities along the plane or the line."""
        return np.eye(3) - self.rows.T @ self.rows


def plane(point, normal) -> Constraint:
    """Return the plane through ``point`` [m] with ``normal`` (any non-zero length)."""
    n = _unit(normal, 'constraint normal')
    return Constraint('plane', _vector3(point, 'constraint point'), n[None, :].copy())


def line(point, direction) -> Constraint:
    """Return the line through ``point`` [m] along ``direction`` (any non-zero length)."""
    d = _unit(direction, 'constraint direction')
    # Two orthonormal rows normal to d: Gram-Schmidt from the axis least aligned with d.
    seed = np.eye(3)[int(np.argmin(np.abs(d)))]
    n1 = seed - d * (d @ seed)
    n1 /= np.linalg.norm(n1)
    n2 = np.cross(d, n1)
    return Constraint('line', _vector3(point, 'constraint point'), np.vstack((n1, n2)), d)


def make_constraint(kind: str, point, vector) -> Constraint:
    """Return ``plane(point, vector)`` or ``line(point, vector)`` by ``kind``."""
    if kind == 'plane':
        return plane(point, vector)
    if kind == 'line':
        return line(point, vector)
    raise ValueError(f'constraint type {kind!r} is not one of {sorted(CONSTRAINT_KINDS)}')
