"""The measuring process of the ROS figures: streams joint_states, times the answers.

``Driver`` is one rclpy node in the benchmark process.  It publishes ``joint_states`` to a
target in its namespace at a fixed rate and records, in the subscription callback, the
``time.perf_counter()`` of every ``joint_velocity_commands`` that comes back.  Sends and receipts
are paired afterwards by value: message ``s`` carries configuration ``s mod M`` of a fixed cycle,
and the answer to it is known in advance (the positions for the echo, the controller's command
for the controller), so a lost message shows up as a skipped sequence number, never as a
shifted pairing.  It spins an ``EventsExecutor`` (``rclpy.experimental``) in the sending thread
itself: no second thread, no GIL hand-over inside a measured interval.

Each target has its own cycle, message and desired inputs (``add_target``'s ``cycle``,
``fill`` and ``desired`` arguments), so that one driver streams to the 3R targets and the RP
arm's in the same run.  Every message goes out with a zero header stamp (the controllers then
judge their inputs' ages by receipt, against this node's 50 Hz desired velocities, well inside
their 0.1 s ``command_timeout``): a stale input would hold the whole command, and show up as
all-zero answers between two answers (``zeros_mid_stream``).
"""

from dataclasses import dataclass, field
import math
import time
from typing import Callable, Optional, Sequence

from geometry_msgs.msg import TwistStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

QOS_DEPTH = 10
JOINT_NAMES = ('joint1', 'joint2', 'joint3')
#: The controller's desired velocities during a stream: end-effector [m/s], link-2 tip [m/s].
DESIRED_V = (0.05, 0.03)
DESIRED_YDOT = 0.01
#: Rate of the desired velocities [Hz], as the scenario player sends them.
DESIRED_RATE_HZ = 50.0
#: A longer time between two sends [s] (5 periods at 1 kHz) is a pause of this process: the
#: answers that arrived across one may have waited for this process rather than the target.
DRIVER_PAUSE = 5e-3
#: Answers are matched to the expected values within this [rad/s] (or rad for the echo).
MATCH_TOLERANCE = 1e-9
#: How far ahead of the next expected sequence number an answer is looked for first; one
#: found nowhere there is looked for among all the messages sent before it arrived (after a
#: long run of drops: a target stalled for more than MATCH_WINDOW messages must not lose the
#: pairing for the rest of the stream).
MATCH_WINDOW = 256


def make_executor():
    """Return an EventsExecutor, or a SingleThreadedExecutor where rclpy has none."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(), 'EventsExecutor'
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(), 'SingleThreadedExecutor'


def controller_convention() -> str:
    """Return the ``joint_convention`` of config/task_priority_controller.yaml (installed)."""
    import yaml
    from robotics2_ros.tools.processes import share_file
    doc = yaml.safe_load(share_file('config', 'task_priority_controller.yaml').read_text())
    # The section is keyed '/**/task_priority_controller' (the node in any namespace).
    section = next(v for k, v in doc.items() if k.split('/')[-1] == 'task_priority_controller')
    return section['ros__parameters']['joint_convention']


def configuration_cycle(count: int = 10000) -> np.ndarray:
    """Return ``count`` distinct configurations [rad] on a closed loop around the soak start.

    The loop is the same arm motion whatever the convention: absolute link angles around
    (0.2, 0.9, -0.6), given in the controller's configured convention (relative by default).
    """
    from robotics2_ros.core.arms.planar import absolute_to_relative, RELATIVE
    theta = 2.0 * math.pi * np.arange(count) / count
    q0 = np.array([0.2, 0.9, -0.6])
    cycle = q0 + 0.3 * np.stack([np.sin(theta), np.sin(theta + 2.0), np.sin(theta + 4.0)], 1)
    return absolute_to_relative(cycle) if controller_convention() == RELATIVE else cycle


def controller_answers(cycle: np.ndarray, method: str = 'task_priority', extra_tasks=()):
    """Return what task_priority_controller (config defaults) commands, and the law used.

    The controller's own control law (``robotics2_ros.core.control_law``) with the settings of
    config/task_priority_controller.yaml: its joint convention, unit links, the exercise's
    two tasks, the desired velocities above, uniform scaling to 2 rad/s.  ``extra_tasks``:
    (name, type, link) of lower levels added below them, with no desired velocity (zero).
    """
    from robotics2_ros.core.control_law import ControlSettings, TaskPriorityControlLaw
    from robotics2_ros.core.arms.planar import PlanarArm
    from robotics2_ros.core.tasks.planar import ee_and_height_tasks, make_task, TaskStack
    arm = PlanarArm((1.0, 1.0, 1.0))
    tasks = list(ee_and_height_tasks(arm, 2)) + [make_task(arm, *t) for t in extra_tasks]
    law = TaskPriorityControlLaw(TaskStack(arm, tasks, controller_convention()),
                                 ControlSettings(method=method, joint_velocity_limit=2.0))
    v, ydot = np.array(DESIRED_V), np.array([DESIRED_YDOT])
    desired = [v, ydot] + [None] * len(extra_tasks)
    answers = np.array([law.compute(q, desired, [None] * len(tasks)).qdot for q in cycle])
    return answers, law


def controller_desired(node: Node, namespace: str):
    """task_priority_controller's desired velocities: (publishers, publish(target)).

    The twist goes out with a zero stamp (unstamped: judged by receipt only).
    """
    pubs = (node.create_publisher(TwistStamped, f'{namespace}/ee_velocity_desired', QOS_DEPTH),
            node.create_publisher(Float64, f'{namespace}/second_link_height_rate_desired',
                                  QOS_DEPTH))
    twist = TwistStamped()
    twist.twist.linear.x, twist.twist.linear.y = DESIRED_V
    rate = Float64(data=DESIRED_YDOT)

    def publish(target):
        target.desired[0].publish(twist)
        target.desired[1].publish(rate)
    return pubs, publish


@dataclass
class Target:
    """One node under test: its namespace, what it is sent, the expected answers, what came back.

    ``cycle`` (rows as lists) and ``fill(msg, row)`` make message ``s`` of ``msg``;
    ``publish_desired(target)`` sends the desired inputs on ``desired`` (publishers), at
    ``DESIRED_RATE_HZ`` while streaming, where ``wants_desired``.
    """

    label: str
    namespace: str
    expected: np.ndarray
    wants_desired: bool = False
    receipts: list = field(default_factory=list)
    pub: object = None
    sub: object = None
    desired: tuple = ()
    cycle: list = None
    msg: object = None
    fill: Callable = None
    publish_desired: Callable = None


@dataclass
class Sent:
    """What ``Driver.send`` sent: sequence numbers from ``first_seq``, send times [s]."""

    rate_hz: float
    first_seq: int
    sends: np.ndarray
    achieved: float


@dataclass
class StreamResult:
    """One stream to one target."""

    rate_hz: float
    sent: int
    achieved_rate_hz: float
    latencies: list            # seconds, of the answered messages, in sequence order
    answered: int
    zero_answers: int           # all-zero commands (watchdog or stale desired velocities)
    unmatched: int              # answers equal to no expected value in the window
    cpu_percent: float = math.nan   # of the target while sending, % of a core
    zeros_mid_stream: int = 0   # of zero_answers, those between the first and last answer
    zeros_send_gap: int = 0     # of those, the ones after a pause of the sender >= 0.1 s
    max_send_gap: float = 0.0   # longest time between two sends [s]
    max_gap: float = 0.0        # longest time between two consecutive answers [s]
    first_send: float = math.nan    # time.perf_counter of the first and last send [s]
    last_send: float = math.nan
    #: of ``latencies``, those of answers during whose flight this process never paused (no
    #: two sends more than DRIVER_PAUSE apart between the send and the next send after the
    #: receipt): what the target alone is responsible for.
    unpaused_latencies: list = field(default_factory=list)

    @property
    def dropped(self) -> int:
        return self.sent - self.answered


def _match_far(values, expected, first_seq, start, stop):
    """Return the first index in [start, stop) whose expected answer is ``values``, or None."""
    stop = min(stop, start + len(expected))  # one cycle: every expected answer once
    if start >= stop:
        return None
    rows = expected[(first_seq + np.arange(start, stop)) % len(expected)]
    hits = np.flatnonzero(np.max(np.abs(rows - values), axis=1) <= MATCH_TOLERANCE)
    return start + int(hits[0]) if len(hits) else None


class Driver:
    """Streams joint_states to targets and pairs their answers (see the module docstring)."""

    def __init__(self, cycle: np.ndarray):
        self.node = Node('bench_driver')
        self.executor, self.executor_name = make_executor()
        self.executor.add_node(self.node)
        self.cycle = cycle
        self.targets = {}
        self.seq = 0
        self._msg = JointState(name=list(JOINT_NAMES), position=[0.0, 0.0, 0.0])

    def add_target(self, label: str, namespace: str, expected: np.ndarray,
                   wants_desired: bool = False, cycle: Optional[np.ndarray] = None,
                   msg: Optional[JointState] = None, fill: Optional[Callable] = None,
                   desired: Optional[Callable] = None) -> Target:
        """Add a target in ``namespace``; its answer to message ``s`` is ``expected[s % M]``.

        Defaults: the driver's 3R cycle, positions only, and task_priority_controller's two
        desired velocities.  ``desired(node, namespace)`` returns ``(publishers,
        publish(target))`` for another node's desired inputs (used where ``wants_desired``).
        """
        cycle = self.cycle if cycle is None else cycle
        if len(cycle) != len(expected):
            raise ValueError(f'{label}: {len(cycle)} states but {len(expected)} answers')
        target = Target(label, namespace, np.asarray(expected), wants_desired,
                        cycle=np.asarray(cycle).tolist(),
                        msg=self._msg if msg is None else msg,
                        fill=self._fill if fill is None else fill)
        receipts = target.receipts
        perf = time.perf_counter

        def on_answer(msg, receipts=receipts):
            receipts.append((perf(), msg.data))

        target.pub = self.node.create_publisher(JointState, f'{namespace}/joint_states',
                                                QOS_DEPTH)
        target.sub = self.node.create_subscription(
            Float64MultiArray, f'{namespace}/joint_velocity_commands', on_answer, QOS_DEPTH)
        if wants_desired:
            target.desired, target.publish_desired = (desired or controller_desired)(
                self.node, namespace)
        self.targets[label] = target
        return target

    def spin_for(self, seconds: float):
        end = time.perf_counter() + seconds
        while True:
            left = end - time.perf_counter()
            if left <= 0.0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def connected(self, target: Target) -> bool:
        ok = (target.pub.get_subscription_count() > 0
              and self.node.count_publishers(f'{target.namespace}/joint_velocity_commands') > 0)
        if target.wants_desired:
            ok = ok and all(p.get_subscription_count() > 0 for p in target.desired)
        return ok

    def wait_connected(self, targets: Sequence[Target], timeout: float = 30.0,
                       alive: Callable[[], Optional[str]] = None) -> Optional[str]:
        """Wait until every target is matched both ways; return None or why not."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if alive is not None and alive():
                return alive()
            if all(self.connected(t) for t in targets):
                self.spin_for(0.5)  # both sides of every match settled
                return None
            self.spin_for(0.05)
        missing = [t.label for t in targets if not self.connected(t)]
        return f'no match with {", ".join(missing)} after {timeout:g} s'

    def send(self, target: Target, rate_hz: float, seconds: float) -> 'Sent':
        """Send joint_states at ``rate_hz`` for ``seconds`` (receipts keep being recorded)."""
        if target.wants_desired:  # fresh desired velocities before the first joint_states
            target.publish_desired(target)
            self.spin_for(0.05)
        period = 1.0 / rate_hz
        count = int(round(rate_hz * seconds))
        first_seq = self.seq
        sends = np.empty(count)
        target.receipts.clear()
        msg = target.msg
        cycle = target.cycle
        size = len(cycle)
        spin_once = self.executor.spin_once
        publish = target.pub.publish
        fill = target.fill
        perf = time.perf_counter
        desired_period = 1.0 / DESIRED_RATE_HZ
        next_desired = perf() + desired_period
        t0 = perf() + 0.01
        for i in range(count):
            deadline = t0 + i * period
            while True:
                now = perf()
                if now >= deadline:
                    break
                spin_once(timeout_sec=deadline - now)
            # The desired inputs that are due go out before the joint_states: after a pause of
            # this process longer than command_timeout, the target would otherwise answer the
            # first joint_states with stale desired inputs (a hold), an artefact of the driver.
            if target.wants_desired and now >= next_desired:
                target.publish_desired(target)
                next_desired = max(next_desired + desired_period, now)
            fill(msg, cycle[(first_seq + i) % size])
            sends[i] = perf()
            publish(msg)
        self.seq += count
        elapsed = sends[-1] - sends[0] if count > 1 else 0.0
        return Sent(rate_hz, first_seq, sends,
                    (count - 1) / elapsed if elapsed > 0 else math.nan)

    @staticmethod
    def _fill(msg, row):
        """Put one state of the cycle into the joint_states message (here: positions)."""
        msg.position = row

    def collect(self, target: Target, sent: 'Sent') -> StreamResult:
        """Pair what came back with what was sent (call after a drain)."""
        return self._pair(target, sent.first_seq, sent.sends, sent.rate_hz, sent.achieved)

    def stream(self, target: Target, rate_hz: float, seconds: float,
               drain: float = 0.4) -> StreamResult:
        """Send, wait ``drain`` seconds for the last answers, pair; return the result."""
        sent = self.send(target, rate_hz, seconds)
        self.spin_for(drain)
        return self.collect(target, sent)

    def _pair(self, target, first_seq, sends, rate_hz, achieved):
        expected = target.expected
        size = len(expected)
        count = len(sends)
        latencies = []
        spans = []  # (answered index, number of sends before its receipt)
        answered = zeros = unmatched = 0
        next_index = 0
        # A zero between two answers interrupts the stream (an arm would stutter); zeros
        # before the first or after the last answer are the watchdog between streams.
        zero_times, answer_times = [], []
        for received, data in list(target.receipts):
            values = np.asarray(data, dtype=float)
            if values.shape != expected.shape[1:]:
                unmatched += 1
                continue
            if not np.any(values):
                zeros += 1
                zero_times.append(received)
                continue
            found = None
            for index in range(next_index, min(count, next_index + MATCH_WINDOW)):
                if np.max(np.abs(values - expected[(first_seq + index) % size])) <= \
                        MATCH_TOLERANCE:
                    found = index
                    break
            # The messages sent before this answer arrived.
            causal = int(np.searchsorted(sends, received, side='right'))
            if found is None:
                found = _match_far(values, expected, first_seq, next_index + MATCH_WINDOW,
                                   causal)
            if found is None:
                unmatched += 1
                continue
            # After a run of drops longer than the cycle the same answer was due more than
            # once: the latest send before the receipt is the one answered (the others would
            # mean seconds in a queue of depth 10).
            found += max(0, (causal - 1 - found) // size) * size
            latencies.append(received - sends[found])
            answer_times.append(received)
            spans.append((found, causal))
            answered += 1
            next_index = found + 1
        mid = paused = 0
        send_gaps = np.diff(sends) if count > 1 else np.zeros(0)
        if answer_times:
            first, last = answer_times[0], answer_times[-1]
            for t in zero_times:
                if not first < t < last:
                    continue
                mid += 1
                # The sender itself paused for the controller's command_timeout (0.1 s) in
                # the 0.3 s before: the watchdog's zero was due (this process stalled).
                recent = (sends[1:] > t - 0.3) & (sends[:-1] < t)
                if np.any(send_gaps[recent] >= 0.1):
                    paused += 1
        gap = float(np.max(np.diff(answer_times))) if len(answer_times) > 1 else 0.0
        unpaused = []
        if spans and len(send_gaps):
            # paused_before[i]: pauses among the send gaps 0 .. i-1 (gap i: send i to i+1).
            # An answer to message k received between sends c-1 and c spans gaps k .. c-1,
            # the last one across its receipt (c = count: received in the drain).
            paused_before = np.concatenate(([0], np.cumsum(send_gaps > DRIVER_PAUSE)))
            last = len(send_gaps)
            unpaused = [lat for lat, (k, c) in zip(latencies, spans)
                        if paused_before[min(c, last)] == paused_before[min(k, last)]]
        return StreamResult(rate_hz, count, achieved, latencies, answered, zeros, unmatched,
                            zeros_mid_stream=mid, max_gap=gap, zeros_send_gap=paused,
                            max_send_gap=float(send_gaps.max()) if len(send_gaps) else 0.0,
                            first_send=float(sends[0]) if count else math.nan,
                            last_send=float(sends[-1]) if count else math.nan,
                            unpaused_latencies=unpaused)

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
