"""``arm_simulator``: a velocity-controlled planar arm plant that closes the 3R loop.

It integrates q <- q + qdot dt at ``rate_hz`` with the last valid ``joint_velocity_commands``
over the time that really passed since its last step (a tick that comes late on a loaded
machine does not slow the arm down: a real arm keeps moving while its driver is late), each
command applied until its ``command_timeout``
(in ``joint_names`` order and in the configured ``joint_convention``, the same convention it
reports positions in), and publishes ``joint_states`` with positions and velocities.  A command
older than ``command_timeout`` counts as zero; a malformed or non-finite one is dropped with a
warning.  ``~/reset`` (std_srvs/Trigger) puts the arm back at ``initial_positions``.
"""

import math
import time

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from robotics2_ros.ros.arm_parameters import arm_geometry_specs, check_arm_geometry
from robotics2_ros.ros.parameters import declare_parameters, ParameterSpec
from robotics2_ros.ros.runtime import (
    create_publisher, EXECUTOR_PARAMETER, main_for, ThrottledLog)
from robotics2_ros.ros.conversions import InputError, read_array
from robotics2_ros.ros.urdf_generator import planar_arm_urdf
from robotics2_ros.ros.visualization import publish_robot_description

QOS_DEPTH = 10

PARAMETERS = arm_geometry_specs() + [
    ParameterSpec('rate_hz', 100.0, 'integration and joint_states publishing rate', unit='Hz',
                  low=1.0, high=2000.0, read_only=True),
    ParameterSpec('command_timeout', 0.1, 'a command older than this counts as zero',
                  unit='s', low=0.0, low_open=True, high=10.0),
    # The exercise's absolute link angles (0.2, 0.9, -0.6) in the default relative convention.
    ParameterSpec('initial_positions', [0.2, 0.7, -1.5],
                  'start (and ~/reset) configuration in joint_convention', unit='rad'),
    EXECUTOR_PARAMETER,
]


def _cross_check(values):
    reason = check_arm_geometry(values)
    if reason:
        return reason
    if len(values['initial_positions']) != len(values['joint_names']):
        return (f'initial_positions has {len(values["initial_positions"])} entries, '
                f'expected {len(values["joint_names"])} (one per joint)')
    return None


class ArmSimulator(Node):
    """Velocity-controlled kinematic plant publishing joint_states."""

    def __init__(self):
        super().__init__('arm_simulator')
        self.params = declare_parameters(self, PARAMETERS, _cross_check)
        p = self.params
        self.names = list(p['joint_names'])
        self.n = len(self.names)
        self.dt = 1.0 / p['rate_hz']
        self.q = np.array(p['initial_positions'], dtype=float)
        self.qdot = np.zeros(self.n)
        self.command = np.zeros(self.n)
        self.command_time = -math.inf
        self.last_step = None
        self.log = ThrottledLog(self.get_logger())
        self.pub = create_publisher(self, JointState, 'joint_states')
        self.pub_description = publish_robot_description(
            self, planar_arm_urdf(p['link_lengths'], p['joint_names']))
        self.create_subscription(Float64MultiArray, 'joint_velocity_commands', self._on_command,
                                 QOS_DEPTH)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.timer = self.create_timer(self.dt, self._on_step)
        self.get_logger().info(
            f'arm simulator ready: {self.n} joints {self.names} ({p["joint_convention"]}) at '
            f'{p["rate_hz"]:g} Hz from {self.q.tolist()} rad')

    def _on_command(self, msg):
        try:
            self.command = read_array(msg, self.n, 'joint_velocity_commands')
            self.command_time = time.monotonic()
        except InputError as err:
            self.log.warn(f'joint_velocity_commands dropped: {err}')

    def _on_step(self):
        now = time.monotonic()
        timeout = self.params['command_timeout']
        last = now - self.dt if self.last_step is None else self.last_step
        self.last_step = now
        # The command moves the arm from the last step until now, or until it expired.
        moving = max(0.0, min(now, self.command_time + timeout) - last)
        self.q = self.q + self.command * moving
        fresh = now - self.command_time <= timeout
        self.qdot = self.command if fresh else np.zeros(self.n)
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = self.names
        msg.position = self.q.tolist()
        msg.velocity = self.qdot.tolist()
        self.pub.publish(msg)

    def _on_reset(self, _request, response):
        self.q = np.array(self.params['initial_positions'], dtype=float)
        self.command = np.zeros(self.n)
        self.command_time = -math.inf
        response.success = True
        response.message = f'reset to {self.q.tolist()} rad'
        self.get_logger().info(response.message)
        return response

    def on_shutdown(self):
        """Nothing to stop: the plant just stops publishing."""


main = main_for(ArmSimulator, 'arm_simulator')


if __name__ == '__main__':
    main()
