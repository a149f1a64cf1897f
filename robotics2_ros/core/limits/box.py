"""The box of joint velocities all limits allow for the next command, by priority."""

import math
from typing import Optional, Sequence

import numpy as np

from robotics2_ros.core.joint_limits import JointLimits
from robotics2_ros.core.limits.acceleration import AccelerationLimit
from robotics2_ros.core.limits.position import PositionLimit
from robotics2_ros.core.limits.velocity import VelocityLimit


def _meet(lo, hi, new_lo, new_hi):
    # Intersect [lo, hi] with [new_lo, new_hi] where they overlap; where they do not, the new
    # (lower-priority) bound gives way: keep the point of [lo, hi] nearest to it.
    cut_lo = np.maximum(lo, new_lo)
    cut_hi = np.minimum(hi, new_hi)
    apart = cut_lo > cut_hi
    if not apart.any():
        return cut_lo, cut_hi
    nearest = np.where(new_hi < lo, lo, hi)
    return np.where(apart, nearest, cut_lo), np.where(apart, nearest, cut_hi)


class JointLimitSet:
    """The limits of every joint of an arm, as one limit object per kind.

    Args:
        limits: one ``JointLimits`` per joint (ros2_control's fields), joint_states order.
        default_max_velocity: speed bound [rad/s] of the joints without their own (None:
            unbounded).
        recover: joints past a position limit are sent back (see ``PositionLimit``).

    """

    def __init__(self, limits: Sequence[JointLimits], default_max_velocity: Optional[float] = None,
                 recover: bool = False):
        if default_max_velocity is not None and not (math.isfinite(default_max_velocity)
                                                     and default_max_velocity > 0.0):
            raise ValueError(f'default_max_velocity = {default_max_velocity!r} must be finite '
                             'and > 0')
        self.n = len(limits)
        fallback = math.inf if default_max_velocity is None else default_max_velocity
        accel = np.array([lim.max_acceleration if lim.has_acceleration_limits else math.inf
                          for lim in limits], dtype=float)
        self.velocity = VelocityLimit([lim.max_velocity if lim.has_velocity_limits
                                       else fallback for lim in limits])
        self.position = PositionLimit(
            [lim.min_position if lim.has_position_limits else -math.inf for lim in limits],
            [lim.max_position if lim.has_position_limits else math.inf for lim in limits],
            accel, recover)
        self.acceleration = AccelerationLimit(accel)

    def box(self, q, lifetime: float, velocity=None, step: Optional[float] = None):
        """Return (lower, upper) [rad/s], each shape (n,), lower <= upper.

        Args:
            q: joint positions [rad or m], shape (n,), finite.
            lifetime: how long [s] the plant may apply this command (position limits).
            velocity: the velocity [rad/s] the plant runs at, shape (n,), or None: then no
                acceleration-step bound (position limits still brake at a).
            step: the control step [s]: the time until the plant takes the next command.

        The limits meet in this order: velocity, position, acceleration step.  Where the
        next does not overlap what is left it gives way, keeping the bound nearest to it:
        the speed limit is never exceeded, and position safety wins over the acceleration
        step (a joint moving too fast towards a limit is told the largest safe speed).
        """
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ValueError(f'{self.n} joint limits for positions of shape {q.shape}')
        lower, upper = self.velocity.bounds()
        lower, upper = _meet(lower, upper, *self.position.bounds(q, lifetime))
        if velocity is not None and step is not None and self.acceleration.limited.any():
            velocity = np.asarray(velocity, dtype=float)
            if velocity.shape != q.shape:
                raise ValueError(f'velocity has shape {velocity.shape}, expected {q.shape}')
            lower, upper = _meet(lower, upper, *self.acceleration.bounds(velocity, step))
        return lower, upper
