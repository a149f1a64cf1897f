"""Joint limits, and the box of joint velocities they allow over the next control period.

``JointLimits`` carries one joint's limits with the field names of ros2_control's
joint_limits (``has_position_limits``, ``min_position``, ...), in the coordinates of
joint_states (rad for a revolute joint, m for a prismatic one).  ``robotics2_ros.core.limits``
turns them into bounds lower <= qdot <= upper on the next command, one class per kind of
limit.
"""

from dataclasses import dataclass
import math


@dataclass(frozen=True)
class JointLimits:
    """Limits of one joint (ros2_control joint_limits names; a ``has_`` flag enables a limit).

    Attributes:
        has_position_limits: whether ``min_position`` / ``max_position`` apply.
        min_position: lowest position [rad or m], joint_states coordinates.
        max_position: highest position [rad or m], > ``min_position``.
        has_velocity_limits: whether ``max_velocity`` applies.
        max_velocity: largest speed |qdot| [rad/s or m/s], finite and > 0.
        has_acceleration_limits: whether ``max_acceleration`` applies.
        max_acceleration: largest |qddot| [rad/s^2 or m/s^2], finite and > 0.

    A value whose flag is False is ignored (as in ros2_control), so it is not checked either.

    """

    has_position_limits: bool = False
    min_position: float = -math.inf
    max_position: float = math.inf
    has_velocity_limits: bool = False
    max_velocity: float = math.inf
    has_acceleration_limits: bool = False
    max_acceleration: float = math.inf

    def __post_init__(self):
        if self.has_position_limits:
            for field in ('min_position', 'max_position'):
                value = getattr(self, field)
                if not math.isfinite(value):
                    raise ValueError(f'{field} = {value!r} must be finite when '
                                     'has_position_limits is true')
            if not self.min_position < self.max_position:
                raise ValueError(f'min_position = {self.min_position!r} must be below '
                                 f'max_position = {self.max_position!r}')
        for flag, field in (('has_velocity_limits', 'max_velocity'),
                            ('has_acceleration_limits', 'max_acceleration')):
            value = getattr(self, field)
            if getattr(self, flag) and not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{field} = {value!r} must be finite and > 0 when {flag} '
                                 'is true')
