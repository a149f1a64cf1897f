"""The raw rclpy baselines of the ROS figures, as their own process.

    python bench/echo_node.py [--timer-hz RATE] [--ros-args ...]

Default (echo): subscribes sensor_msgs/JointState on ``joint_states`` and, in the callback,
publishes its positions as std_msgs/Float64MultiArray on ``joint_velocity_commands``: the least
any node answering joint_states can do, with the controller's QoS (reliable, volatile, depth 10)
and its executor (a SingleThreadedExecutor).

``--timer-hz RATE``: publishes a JointState of two joints on ``joint_states`` from a
steady-clock timer at RATE Hz instead, as rp_simulator does: the baseline of its step jitter.

Ctrl-C (SIGINT) or SIGTERM ends it with exit code 0.
"""

import argparse
import signal
import sys

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

QOS_DEPTH = 10


class Echo(Node):
    """JointState in, its positions out as Float64MultiArray, nothing else."""

    def __init__(self):
        super().__init__('bench_echo')
        self.pub = self.create_publisher(Float64MultiArray, 'joint_velocity_commands',
                                         QOS_DEPTH)
        self.create_subscription(JointState, 'joint_states', self._on_joint_states, QOS_DEPTH)

    def _on_joint_states(self, msg):
        self.pub.publish(Float64MultiArray(data=list(msg.position)))


class TimerPublisher(Node):
    """A JointState from a steady-clock timer at a fixed rate."""

    def __init__(self, rate_hz):
        super().__init__('bench_timer')
        self.pub = self.create_publisher(JointState, 'joint_states', QOS_DEPTH)
        self.msg = JointState(name=['a', 'b'], position=[0.0, 1.0], velocity=[0.0, 0.0],
                              effort=[0.0, 0.0])
        self.count = 0
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / rate_hz, self._on_tick, clock=steady)

    def _on_tick(self):
        self.count += 1
        self.msg.header.stamp = self.get_clock().now().to_msg()
        self.msg.position[0] = float(self.count)
        self.pub.publish(self.msg)


def main(argv=None):
    argv = sys.argv if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--timer-hz', type=float, default=0.0,
                        help='publish JointState at this rate instead of echoing')
    options = parser.parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    node = TimerPublisher(options.timer_hz) if options.timer_hz > 0.0 else Echo()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
