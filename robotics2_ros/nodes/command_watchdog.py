"""``command_watchdog``: a relay that zeros a joint command once its publisher goes quiet.

ros2_control's forward_command_controller (and so velocity_controllers/
JointGroupVelocityController) applies the last command it received at every update, for as long
as it stays active: if task_priority_controller dies, the arm keeps the last joint velocities.
The controller's joint-limit argument assumes the opposite, that a command lives at most
``command_lifetime`` (docs/ros2-control.md).  This node sits between the two:

* every valid ``commands_in`` (std_msgs/Float64MultiArray, joint velocities [rad/s]) is
  republished at once on ``commands_out``;
* when no valid command has arrived for ``command_timeout`` [s], zeros go out on
  ``commands_out``, then again at ``rate_hz`` while it stays so (a throttled warning says when
  zeroing starts); the next valid command is forwarded at once and ends it;
* a command that is not finite, empty or of the wrong length is dropped with a throttled
  warning naming the problem, never forwarded, and does not count as a command;
* a zero command goes out on shutdown.

The length is ``num_joints`` when given, otherwise the first valid command's.  The first zero
goes out ``command_timeout`` after the last valid command, not at the next ``rate_hz`` tick: a
one-shot deadline timer is restarted by each command.  Both timers run on the steady clock, so
neither a jump of the system clock nor a simulated ``/clock`` can postpone a zero.  A relay
bounds a command's life only while it runs itself: a stall of this process is a stall of the
bound (the hardware's own watchdog has no such gap).
"""

import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from robotics2_ros.ros.conversions import float64_array, InputError, read_array
from robotics2_ros.ros.parameters import declare_parameters, ParameterSpec
from robotics2_ros.ros.runtime import (
    create_publisher, create_side_subscription, EXECUTOR_PARAMETER, main_for, ThrottledLog)

PARAMETERS = [
    ParameterSpec('command_timeout', 0.1,
                  'a command older than this (by receipt) is replaced by zeros on '
                  "commands_out; keep it below the controller's command_lifetime minus one "
                  'update of the velocity controller', unit='s', low=0.0, low_open=True,
                  high=10.0),
    ParameterSpec('rate_hz', 20.0, 'rate at which zeros are repeated while no valid command '
                  'comes', unit='Hz', low=0.0, low_open=True, high=1000.0),
    ParameterSpec('num_joints', 0,
                  "length of a valid command (the velocity controller's joints); 0 = the "
                  'length of the first valid command', low=0, high=1000, read_only=True),
    EXECUTOR_PARAMETER,
]


class CommandWatchdog(Node):
    """Forwards valid joint commands and zeros the output when they stop."""

    def __init__(self):
        super().__init__('command_watchdog')
        self.params = declare_parameters(self, PARAMETERS, on_change=self._on_parameters_set)
        p = self.params
        self.length = p['num_joints'] or None
        # From start-up: with num_joints given, silence counts from here.
        self.last_valid = time.monotonic()
        self.zeroing = False
        self.log = ThrottledLog(self.get_logger())
        self.pub = create_publisher(self, Float64MultiArray, 'commands_out')
        # With the default QoS event handlers: a best-effort publisher on commands_in would
        # otherwise be silence that looks like a dead controller.
        self.sub = create_side_subscription(self, Float64MultiArray, 'commands_in',
                                            self._on_command)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.deadline = self.create_timer(p['command_timeout'], self._on_deadline, clock=steady)
        self.repeat = self.create_timer(1.0 / p['rate_hz'], self._on_repeat, clock=steady)
        self.get_logger().info(
            f'command watchdog ready: {self.sub.topic_name} -> {self.pub.topic_name}, zeros '
            f'after {p["command_timeout"]:g} s without a valid command, repeated at '
            f'{p["rate_hz"]:g} Hz; command length '
            f'{self.length or "from the first valid command"}')

    def _on_parameters_set(self, names):
        if 'command_timeout' in names:
            self.deadline.timer_period_ns = int(self.params['command_timeout'] * 1e9)
        if 'rate_hz' in names:
            self.repeat.timer_period_ns = int(1e9 / self.params['rate_hz'])

    def _read(self, msg) -> np.ndarray:
        if self.length is not None:
            return read_array(msg, self.length, 'commands_in')
        if not len(msg.data):
            raise InputError('commands_in is empty')
        return read_array(msg, len(msg.data), 'commands_in')

    def _on_command(self, msg):
        try:
            data = self._read(msg)
        except InputError as err:
            self.log.warn(f'{err}: dropped, not forwarded')
            return
        self.pub.publish(msg)
        self.length = data.size
        self.last_valid = time.monotonic()
        self.deadline.reset()
        if self.zeroing:
            self.zeroing = False
            self.get_logger().info(f'valid commands again on {self.sub.topic_name}: forwarding')

    def _stale(self) -> bool:
        return (self.length is not None
                and time.monotonic() - self.last_valid >= self.params['command_timeout'])

    def _on_deadline(self):
        # One shot, command_timeout after the last valid command (each one restarts it): the
        # first zero is not left to the next repeat tick, which zeros anything it misses.
        self.deadline.cancel()
        if self._stale():
            self._publish_zero()

    def _on_repeat(self):
        if self._stale():
            self._publish_zero()

    def _publish_zero(self):
        if not self.zeroing:
            self.zeroing = True
            age = time.monotonic() - self.last_valid
            self.log.warn(f'no valid command on {self.sub.topic_name} for {age:.3f} s: '
                          f'publishing zeros on {self.pub.topic_name}', key='stale')
        self.pub.publish(float64_array([0.0] * self.length))

    def on_shutdown(self):
        """Send one zero command (once a length is known) and give it time to arrive."""
        if self.length is None:
            return
        self.pub.publish(float64_array([0.0] * self.length))
        self.pub.wait_for_all_acked(timeout=Duration(seconds=0.5))


main = main_for(CommandWatchdog, 'command_watchdog')


if __name__ == '__main__':
    main()
