"""Timing a controller needs from its plant: the control step, the state's age, its own stalls.

* ``ControlStep`` estimates the plant's period from the joint_states it answers: the time until
  the plant takes the next command, which is the step of an acceleration limit.  The median of
  the last intervals, by header stamp (the plant's clock) or by receipt when unstamped, so one
  late or bunched message (a loaded machine, a queue drained after a stall) moves it little;
  the shortest interval until a few are known.
* ``StallClock`` tells how late a periodic timer ran: a timer that runs late means this
  process did not run (descheduled, stopped, a slow callback), and whatever was received
  before should not age by that time.

Pure Python: clocks are given as numbers.
"""

from collections import deque
import math
from typing import Optional

#: Intervals the control step is the median of.
STEP_WINDOW = 15
#: Intervals needed before the median is used (the shortest one before).
MEDIAN_FROM = 5


class ControlStep:
    """Median interval [s] between the joint_states of one plant.

    Args:
        longest: intervals longer than this [s] (a pause, a restart) are not counted.

    """

    def __init__(self, longest: float):
        self.longest = longest
        self._last = None
        self._intervals = deque(maxlen=STEP_WINDOW)

    def update(self, t: float) -> Optional[float]:
        """Count a joint_states at time ``t`` [s]; return the step, None before two came."""
        if self._last is not None:
            interval = t - self._last
            if 0.0 < interval <= self.longest:
                self._intervals.append(interval)
        self._last = t
        return self.value

    @property
    def value(self) -> Optional[float]:
        """The current estimate [s], or None."""
        if not self._intervals:
            return None
        ordered = sorted(self._intervals)
        # Few intervals may all be jittered long (the first timer ticks of a plant): the
        # shortest then, the safe side for an acceleration step; the median once it means
        # something.
        if len(ordered) < MEDIAN_FROM:
            return ordered[0]
        return ordered[len(ordered) // 2]


class StallClock:
    """How late [s] a periodic check came, from the times it ran.

    Args:
        period: the period [s] of the timer that checks while the process runs; other
            callbacks may check too (each check re-arms the clock).
        now: the time [s] of the first check.

    """

    def __init__(self, period: float, now: float):
        self.period = period
        self._ran = now

    def stall(self, now: float, timeout: float) -> float:
        """Seconds [s] this process did not run before ``now``; 0 unless a stall is plain.

        The checking timer runs every period while this process runs; overdue by more than
        half of ``timeout`` (the inputs' command_timeout) means the process did not run
        (descheduled, stopped, a slow callback): what it received before did not age
        meanwhile, and missing inputs count from the end of the stall.
        """
        late = self.late(now)
        return late if late > 0.5 * timeout else 0.0

    def late(self, now: float) -> float:
        """Seconds the run at ``now`` came after its due time (0 when on time)."""
        late = now - self._ran - self.period
        self._ran = now
        return max(late, 0.0) if math.isfinite(late) else 0.0
