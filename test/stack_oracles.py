"""The recursive task-priority formula as textbooks write it: the oracle of the stack tests."""

import numpy as np


def _pinv(mat, tol):
    # numpy's pinv cuts singular values relative to the largest; the solvers cut at an
    # absolute tolerance (``tol``, None: numpy's rule).
    if tol is None:
        return np.linalg.pinv(mat)
    u, s, vt = np.linalg.svd(mat, full_matrices=False)
    keep = s > tol
    return (vt[keep].T / s[keep]) @ u[:, keep].T


def direct_recursive(jacobians, velocities, tol=None):
    """Solve by the recursive formula with pinv and augmented Jacobians (Siciliano-Slotine).

    qdot_k = qdot_{k-1} + pinv(J_k P_{k-1}) (xdot_k - J_k qdot_{k-1}),
    P_k = I - pinv(J_A,k) J_A,k with J_A,k the levels 1..k stacked.  ``tol``: singular values
    at or below it count as zero (absolute; None: numpy.linalg.pinv's relative rule).
    """
    n = jacobians[0].shape[1]
    qdot, projector = np.zeros(n), np.eye(n)
    for k, (jac, vel) in enumerate(zip(jacobians, velocities)):
        qdot = qdot + _pinv(jac @ projector, tol) @ (vel - jac @ qdot)
        augmented = np.vstack(jacobians[:k + 1])
        projector = np.eye(n) - _pinv(augmented, tol) @ augmented
    return qdot
