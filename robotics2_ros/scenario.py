"""``scenario``: drive the suite from a YAML profile, no code needed.

    scenario algorithmic_singularity            # config/scenario_<name>.yaml from the install
    scenario my_profile.yaml --part arm3r --duration 5

Publishes, at the profile's ``rate_hz``, the 3R arm's desired velocities
(``arm3r/ee_velocity_desired`` TwistStamped, ``arm3r/second_link_height_rate_desired`` Float64)
and, with ``references: true``, position references integrated from them starting at the
arm's first reported position (``arm3r/ee_position_reference``,
``arm3r/second_link_height_reference``); and the RP arm's ``rp/effort_commands``
(Float64MultiArray [tau1, f2]).  Topic names are relative: run it in a namespace or remap them.
It waits (``--wait`` s) for the subscribers, plays the profile once, sends zeros and exits 0.
"""

import argparse
import os
import sys
import time

from ament_index_python.packages import get_package_share_directory

from geometry_msgs.msg import PointStamped, TwistStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from std_msgs.msg import Float64, Float64MultiArray

from robotics2_ros.node_params import ConfigurationError
from robotics2_ros.node_runtime import run
from robotics2_ros.profiles import load_scenario, ScenarioError
from robotics2_ros.ros_conversions import float64_array

QOS_DEPTH = 10


def resolve_scenario_path(name: str) -> str:
    """Return the path if it exists, else the installed ``config/scenario_<name>.yaml``."""
    if os.path.exists(name):
        return name
    share = get_package_share_directory('robotics2_ros')
    candidate = os.path.join(share, 'config', f'scenario_{name}.yaml')
    if os.path.exists(candidate):
        return candidate
    available = sorted(f[len('scenario_'):-5] for f in os.listdir(os.path.join(share, 'config'))
                       if f.startswith('scenario_') and f.endswith('.yaml'))
    raise ScenarioError(f'no scenario file {name!r}; installed scenarios: {available}')


def parse_args(argv):
    """Parse the command line (after rclpy removed --ros-args)."""
    parser = argparse.ArgumentParser(
        prog='scenario', description='Play a desired-velocity / effort profile from YAML.')
    parser.add_argument('scenario', help='scenario YAML file, or the name of an installed one '
                        '(config/scenario_<name>.yaml), e.g. algorithmic_singularity')
    parser.add_argument('--part', choices=('arm3r', 'rp', 'all'), default='all',
                        help='which part of the profile to play (default: all)')
    parser.add_argument('--duration', type=float, default=None,
                        help='play this long [s]: shorter truncates, longer holds the last '
                        'segment (default: the profile length)')
    parser.add_argument('--rate', type=float, default=None,
                        help='publishing rate [Hz] (default: the profile rate_hz)')
    parser.add_argument('--wait', type=float, default=10.0,
                        help='wait up to this long [s] for subscribers before starting')
    return parser.parse_args(argv)


class ScenarioPlayer(Node):
    """Plays one scenario file once, then sets ``finished``."""

    def __init__(self, options):
        super().__init__('scenario')
        try:
            self.scenario = load_scenario(resolve_scenario_path(options.scenario))
        except ScenarioError as err:
            raise ConfigurationError(str(err)) from err
        wanted = ('arm3r', 'rp') if options.part == 'all' else (options.part,)
        self.parts = {k: v for k, v in self.scenario.parts.items() if k in wanted}
        if not self.parts:
            raise ConfigurationError(
                f'{self.scenario.path} has no part {options.part!r} (it has '
                f'{", ".join(self.scenario.parts)})')
        self.duration = options.duration or max(p.duration for p in self.parts.values())
        if self.duration <= 0.0:
            raise ConfigurationError(f'--duration = {self.duration} must be > 0')
        rate = options.rate or self.scenario.rate_hz
        self.period = 1.0 / rate
        self.wait_deadline = time.monotonic() + options.wait
        self.finished = False
        self.exit_code = 0
        self.t0 = None
        self.ref_p = None
        self.ref_y = None
        self.pubs = {}
        arm = self.parts.get('arm3r')
        if arm is not None:
            self.pubs['v'] = self.create_publisher(
                TwistStamped, 'arm3r/ee_velocity_desired', QOS_DEPTH)
            self.pubs['ydot'] = self.create_publisher(
                Float64, 'arm3r/second_link_height_rate_desired', QOS_DEPTH)
            if arm.references:
                self.pubs['p_ref'] = self.create_publisher(
                    PointStamped, 'arm3r/ee_position_reference', QOS_DEPTH)
                self.pubs['y_ref'] = self.create_publisher(
                    Float64, 'arm3r/second_link_height_reference', QOS_DEPTH)
                self.create_subscription(PointStamped, 'arm3r/ee_position', self._on_ee,
                                         QOS_DEPTH)
                self.create_subscription(Float64, 'arm3r/second_link_height', self._on_height,
                                         QOS_DEPTH)
        if 'rp' in self.parts:
            self.pubs['effort'] = self.create_publisher(
                Float64MultiArray, 'rp/effort_commands', QOS_DEPTH)
        self.timer = self.create_timer(self.period, self._on_tick)
        self.get_logger().info(
            f'scenario {self.scenario.name!r} ({", ".join(self.parts)}): '
            f'{self.duration:g} s at {rate:g} Hz')

    def _on_ee(self, msg):
        if self.ref_p is None:
            self.ref_p = [msg.point.x, msg.point.y]

    def _on_height(self, msg):
        if self.ref_y is None:
            self.ref_y = msg.data

    def _ready(self):
        connected = all(p.get_subscription_count() > 0 for k, p in self.pubs.items()
                        if k in ('v', 'ydot', 'effort'))
        refs = 'p_ref' not in self.pubs or (self.ref_p is not None and self.ref_y is not None)
        return connected and refs

    def _on_tick(self):
        now = time.monotonic()
        if self.t0 is None:
            if not self._ready():
                if now < self.wait_deadline:
                    return
                self.get_logger().warning('starting without every subscriber connected')
            self.t0 = now
            self.get_logger().info('playing')
        t = now - self.t0
        if t >= self.duration:
            self._publish_zeros()
            self.get_logger().info(f'scenario done after {t:.2f} s')
            self.finished = True
            self.timer.cancel()
            return
        stamp = self.get_clock().now().to_msg()
        arm = self.parts.get('arm3r')
        if arm is not None:
            sample = arm.sample(t)
            v = sample['ee_velocity']
            ydot = sample['second_link_height_rate'][0]
            twist = TwistStamped()
            twist.header.stamp = stamp
            twist.twist.linear.x, twist.twist.linear.y = float(v[0]), float(v[1])
            self.pubs['v'].publish(twist)
            self.pubs['ydot'].publish(Float64(data=float(ydot)))
            if 'p_ref' in self.pubs and self.ref_p is not None:
                self.ref_p = [self.ref_p[0] + v[0] * self.period,
                              self.ref_p[1] + v[1] * self.period]
                self.ref_y = (self.ref_y or 0.0) + ydot * self.period
                ref = PointStamped()
                ref.header.stamp = stamp
                ref.point.x, ref.point.y = float(self.ref_p[0]), float(self.ref_p[1])
                self.pubs['p_ref'].publish(ref)
                self.pubs['y_ref'].publish(Float64(data=float(self.ref_y)))
        if 'rp' in self.parts:
            self.pubs['effort'].publish(float64_array(self.parts['rp'].sample(t)['effort']))

    def _publish_zeros(self):
        if 'v' in self.pubs:
            twist = TwistStamped()
            twist.header.stamp = self.get_clock().now().to_msg()
            self.pubs['v'].publish(twist)
            self.pubs['ydot'].publish(Float64(data=0.0))
        if 'effort' in self.pubs:
            self.pubs['effort'].publish(float64_array([0.0, 0.0]))

    def on_shutdown(self):
        """Leave the arms with zero commands, whatever stopped the player."""
        self._publish_zeros()
        for pub in self.pubs.values():
            pub.wait_for_all_acked(timeout=Duration(seconds=0.3))


def main(args=None):
    """Entry point of the ``scenario`` executable."""
    options = parse_args(remove_ros_args(args if args is not None else sys.argv)[1:])
    sys.exit(run(lambda: ScenarioPlayer(options), 'scenario', args=args))


if __name__ == '__main__':
    main()
