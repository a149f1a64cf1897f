"""The actuator's speed limit: |qdot_i| <= max_velocity_i."""

import numpy as np


class VelocityLimit:
    """Symmetric speed bounds, one per joint.

    Args:
        max_velocity: largest |qdot_i| [rad/s or m/s], shape (n,), > 0; inf where none.

    """

    def __init__(self, max_velocity):
        self.max_velocity = np.asarray(max_velocity, dtype=float)

    def bounds(self):
        """Return (lower, upper) [rad/s]: the box holds for any time step."""
        return -self.max_velocity, self.max_velocity
