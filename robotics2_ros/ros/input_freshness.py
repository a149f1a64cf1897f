"""One rule for how old a controller's inputs may be, shared by every controller of the suite.

A controller answers each joint_states with a command built from its other inputs (desired
velocities, references, measurements).  Each input is judged the same way, by two ages:

* **receipt age**: the time since this node received it (monotonic clock), minus any stall of
  this process since (``discount``): a process that was not running did not see its inputs
  age;
* **stamp age**, for a message with a header stamp: how much older the stamp is than the state
  being answered (the joint_states stamp, or this node's clock when the state has none).
  Judged against the state, not against the clock, so that a backlog of joint_states and
  desired velocities queued together during a stall is answered as it was published: the
  desired velocity published with a state goes with it.

An input is fresh while both ages are at most ``timeout``.  One that was never published is
*absent* (a task held at zero on purpose), not stale.  The policy says what a stale input does
to the command:

* ``halt`` (default): the whole command is a hold (status held, no task served).  A command
  that serves some tasks while another's input went stale would move the arm for a goal
  nobody asked for: the tasks are solved together, and dropping one changes what the others
  do (with a twist stale by its stamp and a height rate fresh by receipt, 41 of 472 commands
  once served the height task alone);
* ``zero_task``: only the stale input counts as zero (its task held still), the others are
  served.

Stamps further ahead of this node's clock than ``timeout`` are refused at receipt
(``InputError``): no clock offset between hosts explains them, and they would stay fresh for
that long after their publisher died.  An input that arrives already older than ``timeout`` by
its stamp is kept (it is the newest word of its publisher) and counts as stale; the node is told
so, to log it.  Never imports rclpy: clocks are given as numbers.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

from robotics2_ros.ros.conversions import InputError

#: What a stale input does to the command (see the module docstring).
STALE_INPUT_POLICIES = ('halt', 'zero_task')


@dataclass
class TimedInput:
    """The latest value of one input, with its receipt time and header stamp."""

    name: str
    value: object = None
    received: float = -math.inf  # monotonic receipt time [s]
    stamp_ns: Optional[int] = None  # header stamp [ns] on the ROS clock; None: unstamped

    @property
    def published(self) -> bool:
        """Whether a value ever arrived."""
        return self.value is not None


@dataclass(frozen=True)
class Verdict:
    """What the rule says of the inputs for one command.

    Attributes:
        values: per input, its value if fresh, else None (absent or stale).
        stale: names of the inputs that were published and are not fresh now.
        stale_ages: the age [s] of each of ``stale``, same order.

    """

    values: Tuple
    stale: Tuple[str, ...] = ()
    stale_ages: Tuple[float, ...] = ()

    def describe(self) -> str:
        """'ee_velocity_desired (0.35 s old)', for logs and diagnostics."""
        return ', '.join(f'{n} ({a:.3g} s old)' for n, a in zip(self.stale, self.stale_ages))


class InputFreshness:
    """The freshness rule over a fixed list of named inputs.

    Args:
        names: the inputs, e.g. the desired-velocity topics, in the order values are wanted.
        timeout: the longest age [s] of a fresh input (``command_timeout``), > 0.
        policy: one of ``STALE_INPUT_POLICIES``.

    """

    def __init__(self, names: Sequence[str], timeout: float, policy: str = 'halt'):
        if policy not in STALE_INPUT_POLICIES:
            raise ValueError(f'stale_input {policy!r} is not one of '
                             f'{", ".join(STALE_INPUT_POLICIES)}')
        if not (math.isfinite(timeout) and timeout > 0.0):
            raise ValueError(f'timeout = {timeout!r} must be finite and > 0 s')
        self.inputs = [TimedInput(n) for n in names]
        self.timeout = timeout
        self.policy = policy

    @property
    def halts(self) -> bool:
        """Whether a stale input holds the whole command."""
        return self.policy == 'halt'

    def forget(self, index: int) -> None:
        """Make input ``index`` count as never published (its value means nothing any more)."""
        self.inputs[index] = TimedInput(self.inputs[index].name)

    def receive(self, index: int, value, mono: float, now_ns: int,
                stamp_ns: Optional[int] = None) -> Optional[float]:
        """Record ``value`` for input ``index``; return its stamp age [s] if already stale.

        Args:
            index: the input's position in ``names``.
            value: the new value (not None).
            mono: this node's monotonic time [s] now.
            now_ns: this node's ROS clock [ns] now.
            stamp_ns: the message's header stamp [ns], None when unstamped (a zero stamp).

        Raises:
            InputError: the stamp is more than ``timeout`` ahead of this node's clock (the
                value is dropped).

        """
        if stamp_ns is not None:
            ahead = (stamp_ns - now_ns) * 1e-9
            if ahead > self.timeout:
                raise InputError(f'stamp {ahead:.3f} s in the future (more than '
                                 f'command_timeout {self.timeout:g} s ahead of this clock)')
        slot = self.inputs[index]
        slot.value, slot.received, slot.stamp_ns = value, mono, stamp_ns
        if stamp_ns is not None:
            age = (now_ns - stamp_ns) * 1e-9
            if age > self.timeout:
                return age
        return None

    def age(self, index: int, mono: float, reference_ns: int) -> float:
        """Age [s] of input ``index``: the larger of receipt and stamp ages; inf if absent."""
        slot = self.inputs[index]
        if slot.value is None:
            return math.inf
        age = mono - slot.received
        if slot.stamp_ns is not None:
            age = max(age, (reference_ns - slot.stamp_ns) * 1e-9)
        return age

    def judge(self, mono: float, reference_ns: int) -> Verdict:
        """Return the verdict for a command answering a state stamped ``reference_ns``.

        Args:
            mono: this node's monotonic time [s] now.
            reference_ns: the joint_states stamp [ns], or this node's ROS clock when the state
                is unstamped: stamps are judged against it.

        """
        values, stale, stale_ages = [], [], []
        for k, slot in enumerate(self.inputs):
            age = self.age(k, mono, reference_ns)
            if age <= self.timeout:
                values.append(slot.value)
                continue
            values.append(None)
            if slot.value is not None:
                stale.append(slot.name)
                stale_ages.append(age)
        return Verdict(tuple(values), tuple(stale), tuple(stale_ages))

    def discount(self, seconds: float) -> None:
        """Age nothing received so far by a stall of ``seconds`` [s] of this process.

        Inputs queued during the stall are read only after it; a value received just before
        would otherwise look older than ``timeout`` by receipt when the queued states are
        answered.  Stamps are left alone: they are judged against the stamp of the state
        answered, which a stall of this process does not move.
        """
        if not seconds:
            return
        for slot in self.inputs:
            slot.received += seconds
