"""The hybrid controllers' force feedback: a measured lambda paired with the state of its tick.

A simulator publishes, per tick, ``joint_states`` (the state and the effort it applied) and a
``constraint_state`` whose ``stamp`` entry is that joint_states' header stamp (``sec + 1e-9
nanosec``).  The model's force error ``lambda_m - lambda^(q, qdot, u)`` is only meaningful for
a measurement and the state and effort of the same tick: ``TickPairing`` pairs them by that
stamp, whichever arrives first, once per stamp (a paused simulator on its own clock repeats
its stamp while the effort may change), and hands each error out once, with the time step its
integral takes.  rp_hybrid_controller and hybrid_force_controller share it.
"""

from typing import Callable, Optional, Tuple


def stamp_seconds(stamp) -> Optional[float]:
    """Return a header stamp as ``sec + 1e-9 nanosec`` [s] (the simulators' form), None if 0."""
    if stamp.sec == 0 and stamp.nanosec == 0:
        return None
    return stamp.sec + 1e-9 * stamp.nanosec


class TickPairing:
    """Pairs joint_states and constraint_state of one tick into the model's force error.

    Args:
        force_error: ``(q, qdot, effort, lambda_m) -> error``, the law's (read at each pair:
            the law may be replaced).
        max_step: the longest time step [s] one error is integrated over (after a stall).

    """

    def __init__(self, force_error: Callable, max_step: float):
        self.force_error = force_error
        self.max_step = max_step
        self.reset()

    def reset(self) -> None:
        """Forget every measurement and state (a new model)."""
        self.plant = None      # (stamp [s] or None, (q, qdot, applied effort) or None)
        self.measured = None   # (stamp [s] or None, lambda), not paired yet
        self.paired = None     # stamp [s] of the last pair: a stamp pairs once
        self.pending = None    # the force error of a pair not integrated yet
        self.integrated = None  # monotonic time [s] of the last integration

    @property
    def state_stamp(self) -> Optional[float]:
        """The stamp [s] of the last joint_states (None: none, or unstamped)."""
        return None if self.plant is None else self.plant[0]

    def add_state(self, stamp: Optional[float], state: Optional[tuple]) -> None:
        """Take a joint_states: its stamp and ``(q, qdot, effort)``, None if unusable."""
        self.plant = (stamp, state)
        self._pair()

    def add_measurement(self, stamp: Optional[float], lam) -> None:
        """Take a constraint_state: its ``stamp`` entry (None: absent) and lambda."""
        self.measured = (stamp, lam)
        self._pair()

    def take(self, now: float, use: bool) -> Tuple[float, Optional[object]]:
        """Return ``(dt [s], error)`` to integrate now, once; ``(0, None)`` if none or not ``use``.

        A measurement not used (a halted command, no fresh lambda) is dropped: the integral
        holds.
        """
        error, self.pending = self.pending, None
        if not use or error is None:
            return 0.0, None
        dt = 0.0 if self.integrated is None else min(now - self.integrated, self.max_step)
        self.integrated = now
        return dt, error

    def _pair(self):
        if self.plant is None or self.measured is None:
            return
        (stamp_q, state), (stamp_l, lam) = self.plant, self.measured
        if stamp_q is None or stamp_l is None or state is None:
            return
        if stamp_q == stamp_l and stamp_q != self.paired:
            self.pending = self.force_error(*state, lam)
            self.measured = None
            self.paired = stamp_q
