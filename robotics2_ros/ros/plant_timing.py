"""The simulated time of a plant integrated in fixed steps on the steady clock.

``rp_simulator`` and ``constrained_arm_simulator`` share this timing (their docstrings say it
for their users):

* A tick of a wall-clock timer owes the wall time elapsed since the previous tick times the
  real-time factor, as whole steps of ``dt``; the fraction of a step left over is carried to the
  next tick.  ``real_time_factor = 0`` owes no number: the tick integrates for its whole budget.
* The integration of one tick stops at a deadline (its compute budget): the steps that do not
  fit are dropped, not carried, and counted as lag.
* A tick later than the command timeout means the process did not run (a stall): one period
  is integrated, the rest dropped as lag, and ``tick`` returns how long the stall was, so that
  the node's command does not age by it.
* The simulated time is the integer step count times ``dt``; stamps in it (or in the node's
  clock) never decrease.

Pure Python: wall times are given as ``time.monotonic()`` numbers.
"""

import math
import time
from typing import Callable, Optional, Tuple

#: Share of a tick period [1] that the integration of one tick may take.
COMPUTE_BUDGET_FRACTION = 0.5
#: Steps integrated between two looks at the wall clock.
CHUNK_STEPS = 50


class PlantClock:
    """Steps owed per tick, the simulated time and the lag of a fixed-step plant.

    Args:
        dt: the step [s].
        now: the wall time [s] the first tick's elapsed time counts from.

    Attributes:
        steps: steps integrated since start-up (never reset): simulated time = steps dt.
        dropped_steps: steps given up (budget, stalls): the lag is dropped_steps dt.

    """

    def __init__(self, dt: float, now: float):
        self.dt = dt
        self.steps = 0
        self.dropped_steps = 0
        self.carry = 0.0            # simulated time owed, less than one step [s]
        self.last_tick = now
        self.last_stamp_ns = 0
        self._window = (now, 0, 0)  # wall time, steps, dropped steps at the last report

    def tick(self, now: float, period: float, timeout: float, rtf: float,
             running: bool) -> Tuple[float, float]:
        """Return ``(elapsed, stalled)`` [s] wall time of this tick: to integrate, and stalled.

        ``stalled`` is 0 unless the tick came later than ``timeout``: then ``elapsed`` is one
        ``period`` and the rest of the gap is dropped (counted as lag while ``running`` in
        real time).
        """
        elapsed = now - self.last_tick
        self.last_tick = now
        stalled = 0.0
        if elapsed > timeout:
            stalled = elapsed - period
            elapsed -= stalled
            if rtf > 0.0 and running:
                self.dropped_steps += int(stalled * rtf / self.dt)
        return elapsed, stalled

    def advance(self, elapsed: float, deadline: float, rtf: float,
                run: Callable[[int], int]) -> int:
        """Integrate the steps owed for ``elapsed`` wall seconds, by ``deadline`` at most.

        ``run(count)`` integrates ``count`` steps and returns how many it did: fewer means the
        plant faulted, and the integration stops there (those steps are not lag).  Returns the
        steps done.
        """
        owed = None
        if rtf > 0.0:
            sim_time = self.carry + elapsed * rtf
            owed = int(math.floor(sim_time / self.dt + 1e-9))
            self.carry = max(sim_time - owed * self.dt, 0.0)
        done = 0
        faulted = False
        while owed is None or done < owed:
            chunk = CHUNK_STEPS if owed is None else min(CHUNK_STEPS, owed - done)
            ran = run(chunk)
            done += ran
            if ran < chunk:
                faulted = True
                break
            if time.monotonic() >= deadline:
                break
        self.steps += done
        if owed is not None and not faulted and done < owed:
            self.dropped_steps += owed - done
        return done

    def restart(self, now: float) -> None:
        """Count the next tick from ``now``, owing nothing (a resume, a reset)."""
        self.last_tick = now
        self.carry = 0.0

    def sim_ns(self) -> int:
        """Return the simulated time [ns]."""
        return int(round(self.steps * self.dt * 1e9))

    def stamp_ns(self, clock_ns: Optional[int]) -> int:
        """Return the next stamp [ns]: simulated time (``clock_ns`` None) or ``clock_ns``.

        A stamp is never earlier than the previous one (a backward clock step is held).
        """
        ns = self.sim_ns() if clock_ns is None else clock_ns
        self.last_stamp_ns = max(ns, self.last_stamp_ns)
        return self.last_stamp_ns

    def report(self, now: float) -> Tuple[float, float, int]:
        """Return ``(window [s], real-time factor achieved, steps dropped)`` since the last."""
        wall, steps, dropped = self._window
        window = now - wall
        achieved = (self.steps - steps) * self.dt / window if window > 0 else 0.0
        self._window = (now, self.steps, self.dropped_steps)
        return window, achieved, self.dropped_steps - dropped

    def deadline(self, now: float, period: float) -> float:
        """Return the wall time by which a tick started at ``now`` stops integrating."""
        return now + COMPUTE_BUDGET_FRACTION * period
