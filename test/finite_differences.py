"""Central finite differences, the oracle every analytic derivative in the tests is held to."""

import numpy as np


def central_difference(f, x, step=1e-6):
    """Return the central-difference Jacobian of f at x, shape f(x).shape + (len x,)."""
    x = np.asarray(x, dtype=float)
    columns = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = step
        columns.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2.0 * step))
    return np.stack(columns, axis=-1)
