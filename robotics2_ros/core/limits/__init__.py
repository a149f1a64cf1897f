"""Joint limits as bounds on the next joint-velocity command, one class per kind of limit.

Each limit turns what it knows (positions, the velocity the plant runs at) into a box
lower <= qdot <= upper for the next command, over its own time step:

* ``VelocityLimit``: the actuator's speed, no time step;
* ``PositionLimit``: over the command's *lifetime* (the longest a plant applies one command
  before it drops it: ros2_control's command timeout), so that a command held that long cannot
  carry a joint past its range, and with an acceleration limit it can still stop there;
* ``AccelerationLimit``: over the *control step* (the time until the plant takes the next
  command), around the velocity it runs at.

``JointLimitSet.box`` intersects them by priority.  A new kind of limit is a new class
here with a ``bounds`` method and a place in that order.
"""

from robotics2_ros.core.limits.acceleration import AccelerationLimit
from robotics2_ros.core.limits.box import JointLimitSet
from robotics2_ros.core.limits.position import PositionLimit
from robotics2_ros.core.limits.velocity import VelocityLimit

__all__ = ['AccelerationLimit', 'JointLimitSet', 'PositionLimit', 'VelocityLimit']
