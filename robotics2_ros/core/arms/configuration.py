"""The one check every arm model makes of a joint configuration before using it."""

from typing import Sequence

import numpy as np


def checked_configuration(q: Sequence[float], num_joints: int) -> np.ndarray:
    """Return q as a float array of shape (num_joints,), or raise ValueError saying why.

    Wrong length and non-finite values are refused: every model's answer would be garbage.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (num_joints,):
        raise ValueError(f'configuration has shape {q.shape}, expected ({num_joints},)')
    if not np.isfinite(q).all():  # the method: np.all's wrapper costs as much again
        raise ValueError(f'configuration {q.tolist()} is not finite')
    return q
