"""What every node's ``main`` shares: clean start-up failure, Ctrl-C/SIGTERM, throttled logs.

rclpy's own signal handlers shut the context down at the first Ctrl-C, after which a node can
no longer publish; a controller must still send its final zero command.  So ``run`` installs
Python handlers for SIGINT and SIGTERM that only set a flag, spins in short slices, and when
the flag is set calls the node's ``on_shutdown()`` (publish zeros, close a bag) while the
context is still alive, then destroys the node and shuts rclpy down.  No traceback is printed.
"""

import gc
import signal
import sys
import time
from typing import Callable

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from robotics2_ros.ros.parameters import ConfigurationError, ParameterSpec

#: Longest time a stop request waits before the spin loop notices it [s].
SPIN_SLICE = 0.05
#: Reliable, volatile, keep-last depth of every topic of the suite (as ros2_control).
QOS_DEPTH = 10
_NO_PUBLISHER_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)


def create_publisher(node, msg_type, topic: str, depth: int = QOS_DEPTH):
    """``node.create_publisher`` without the default QoS event handlers.

    rclpy gives every publisher and subscription two default event handlers (incompatible
    QoS, incompatible type), each a waitable the executor polls on every wait.  An
    incompatible pair is reported on both sides, so subscriptions (all of them: see
    ``create_side_subscription``) keep theirs and publishers go without: less executor work
    per message (see bench/README.md).
    """
    return node.create_publisher(msg_type, topic, depth, event_callbacks=_NO_PUBLISHER_EVENTS)


def create_side_subscription(node, msg_type, topic: str, callback, depth: int = QOS_DEPTH):
    """``node.create_subscription`` for a secondary input, with rclpy's default event handlers.

    Publishers go without event handlers (``create_publisher``), so the subscription is the
    only side that reports a QoS mismatch: every subscription, side inputs (desired
    velocities, references, task errors) included, keeps the incompatible-QoS handler, which
    logs a warning naming the topic and the policy.  The incompatible-type handler is kept too:
    a side input published with the wrong message type is as silent a failure.
    """
    return node.create_subscription(msg_type, topic, callback, depth)


#: The executors a node can spin on (the ``executor`` parameter).
EXECUTORS = ('events', 'single_threaded')
#: Every node of the suite declares it: read once, before spinning.
EXECUTOR_PARAMETER = ParameterSpec(
    'executor', 'events',
    "rclpy executor: events (rclpy's EventsExecutor: callbacks in arrival order, the lowest "
    "latency and no drops at 1 kHz, see bench/README.md) or single_threaded (rclpy's "
    'SingleThreadedExecutor: serves ready entities in creation order, timers first)',
    choices=EXECUTORS, read_only=True)


def executor_parameter(default: str) -> ParameterSpec:
    """Return the ``executor`` parameter with another default (a node measured on that one)."""
    return ParameterSpec(EXECUTOR_PARAMETER.name, default, EXECUTOR_PARAMETER.description,
                         choices=EXECUTORS, read_only=True)


def make_executor(choice: str = 'events'):
    """Return a new executor of kind ``choice`` (one of ``EXECUTORS``)."""
    if choice == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if choice != 'single_threaded':
        raise ConfigurationError(f'executor = {choice!r} is not one of {", ".join(EXECUTORS)}')
    return SingleThreadedExecutor()


class StopRequested:
    """Set by SIGINT/SIGTERM; polled by the spin loop."""

    def __init__(self):
        self.signal = None

    def __call__(self, signum, _frame):
        self.signal = signum

    def __bool__(self):
        return self.signal is not None


def run(node_factory: Callable, name: str, args=None) -> int:
    """Build the node, spin until Ctrl-C/SIGTERM/shutdown, shut down cleanly; return exit code.

    Exit codes: 0 normal stop, 2 invalid configuration (logged as an error naming the
    parameter), 1 unexpected error.
    """
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as err:
        # A bad --ros-args (an unreadable params file, a malformed -p) is a configuration
        # error: say which, exit 2, no traceback.
        rclpy.logging.get_logger(name).error(f'invalid arguments: {err}')
        return 2
    stop = StopRequested()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    node = None
    code = 0
    executor = None
    try:
        node = node_factory()
        executor = make_executor(_executor_choice(node))
        # Python runs signal handlers only between bytecodes, never inside rcl_wait; a
        # periodic no-op timer makes every wait return within SPIN_SLICE.  (spin_once with a
        # timeout would do the same, but rclpy builds a new rcl timer for it on every call,
        # which costs the controller a tenth of its latency budget.)
        node.create_timer(SPIN_SLICE, _wake_up)
        executor.add_node(node)
        # Everything built so far (modules, message classes, the node) lives until exit: move
        # it out of the collector's reach, so that a full collection, triggered by the
        # allocations of the callbacks, scans only what they made (no multi-ms pauses).
        gc.collect()
        gc.freeze()
        # rclpy's EventsExecutor (C++) ignores the wake-up timer's return to Python: give it
        # its own timeout, which costs it nothing.
        slice_ = None if isinstance(executor, SingleThreadedExecutor) else SPIN_SLICE
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=slice_)
            if getattr(node, 'finished', False):
                break
        code = getattr(node, 'exit_code', 0)
    except ConfigurationError as err:
        rclpy.logging.get_logger(name).error(f'invalid configuration: {err}')
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            try:
                node.on_shutdown()
            except Exception as err:  # shutdown must go on whatever a hook does
                node.get_logger().error(f'shutdown hook failed: {err}')
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
    return code


def _executor_choice(node) -> str:
    """Return the node's ``executor`` parameter; single_threaded where it declares none.

    The tools' nodes (recorder, scenario player, demo) keep rclpy's default.  rclpy's
    EventsExecutor (Jazzy) fails on subscription callbacks that take the message info too
    ('SystemError: null argument to internal routine' from spin_once): a node with such a
    callback must not spin on it.
    """
    if node.has_parameter('executor'):
        return node.get_parameter('executor').value
    return 'single_threaded'


def _wake_up():
    """Do nothing: the timer's only job is to end the executor's wait."""


def main_for(node_class, name: str):
    """Return a console-script ``main(args=None)`` that runs ``node_class``."""
    def main(args=None):
        sys.exit(run(node_class, name, args=args))
    return main


class ThrottledLog:
    """Log a problem at once, then at most once per ``period`` per problem, counting repeats.

    rclpy's ``throttle_duration_sec`` throttles per call site, so two different problems
    logged from one place would hide each other; this keys on the problem (by default the
    message text itself).  At most ``max_keys`` problems are remembered, so a stream of
    ever-different messages cannot grow memory.
    """

    def __init__(self, logger, period: float = 2.0, max_keys: int = 256):
        self.logger = logger
        self.period = period
        self.max_keys = max_keys
        self._last = {}
        self._suppressed = {}

    def warn(self, message: str, key: str = None) -> None:
        """Warn with ``message`` unless the same problem was reported less than a period ago."""
        self._emit(False, key or message, message)

    def error(self, message: str, key: str = None) -> None:
        """Like ``warn`` at ERROR level."""
        self._emit(True, key or message, message)

    def _emit(self, is_error, key, message):
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        repeats = self._suppressed.pop(key, 0)
        suffix = f' ({repeats} more since the last report)' if repeats else ''
        # rclpy keys a logging context on the calling line and refuses another severity from
        # the same line later ('Logger severity cannot be changed'): one line per severity.
        if is_error:
            self.logger.error(message + suffix)
        else:
            self.logger.warning(message + suffix)
        if len(self._last) >= self.max_keys and key not in self._last:
            oldest = min(self._last, key=self._last.get)
            self._last.pop(oldest)
            self._suppressed.pop(oldest, None)
        self._last[key] = now
