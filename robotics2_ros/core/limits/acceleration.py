"""The acceleration limit, over the control step (the time until the plant takes a command)."""

import math

import numpy as np


class AccelerationLimit:
    """|qdot_new - qdot_now| <= a step, per joint.

    Args:
        max_acceleration: a [rad/s^2 or m/s^2], shape (n,), > 0; inf where none.

    The step is the control step, not the command's lifetime: a plant that takes a new
    command every 1 ms at a = 2 rad/s^2 may change its velocity by 2 mrad/s per command
    (taking the lifetime, 0.1 s, allowed 0.2 rad/s per command: 100 times too much at 1 kHz).
    """

    def __init__(self, max_acceleration):
        self.max_acceleration = np.asarray(max_acceleration, dtype=float)
        self.limited = np.isfinite(self.max_acceleration)

    def bounds(self, velocity, step: float):
        """Return (lower, upper) [rad/s] around ``velocity`` [rad/s] for a ``step`` [s] > 0."""
        if not (math.isfinite(step) and step > 0.0):
            raise ValueError(f'control step = {step!r} must be finite and > 0 s')
        change = np.where(self.limited, self.max_acceleration * step, math.inf)
        velocity = np.asarray(velocity, dtype=float)
        return velocity - change, velocity + change
