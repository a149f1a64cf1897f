"""``scenario``: drive the suite from a YAML profile, no code needed.

    scenario algorithmic_singularity            # config/scenario_<name>.yaml from the install
    scenario my_profile.yaml --part arm3r --duration 5

Publishes, at the profile's ``rate_hz``, the 3R arm's desired velocities
(``arm3r/ee_velocity_desired`` TwistStamped, ``arm3r/second_link_height_rate_desired`` Float64)
and, with ``references: true``, position references integrated from them starting at the
arm's first reported position (``arm3r/ee_position_reference``,
``arm3r/second_link_height_reference``); the RP arm's ``rp/effort_commands``
(Float64MultiArray [tau1, f2]); and the references of rp_hybrid_controller
(``rp/line_velocity_desired``, ``rp/contact_force_desired``, Float64) and, with
``references: true`` in the ``rp_hybrid`` part, ``rp/line_position_reference`` (Float64): the
integral of the line velocity over the player's own clock, from the end-effector's ordinate
``y = q2 sin q1`` of the RP arm's first reported state (``rp/joint_states``), so that a late tick
of the player catches up instead of lagging.  Topic names are relative: run it in a namespace
or remap them.
It waits (``--wait`` s) for the subscribers, plays the profile once, sends zeros and exits 0.
"""

import argparse
import math
import os
import sys
import time

from ament_index_python.packages import get_package_share_directory

from geometry_msgs.msg import PointStamped, TwistStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from robotics2_ros.ros.parameters import ConfigurationError
from robotics2_ros.ros.runtime import run
from robotics2_ros.tools.scenario_format import load_scenario, ScenarioError
from robotics2_ros.ros.conversions import float64_array
from robotics2_ros.tools.cli import positive_float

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
    parser.add_argument('--part', choices=('arm3r', 'rp', 'rp_hybrid', 'all'), default='all',
                        help='which part of the profile to play (default: all)')
    parser.add_argument('--duration', type=positive_float, default=None,
                        help='play this long [s]: shorter truncates, longer holds the last '
                        'segment (default: the profile length)')
    parser.add_argument('--rate', type=positive_float, default=None,
                        help='publishing rate [Hz] (default: the profile rate_hz)')
    parser.add_argument('--wait', type=float, default=10.0,
                        help='wait up to this long [s] for subscribers before starting '
                        '(default 10; 0: start at once)')
    parser.add_argument('--subscribers', type=int, default=1,
                        help='start once every command topic has this many subscribers '
                        '(default 1; 2: the controller and a recorder, so that the bag holds '
                        'the whole profile)')
    return parser.parse_args(argv)


class ProfilePublisher:
    """The publishers of a scenario's parts on ``node``, and the playing of a profile.

    Publishers are created once, so repeated plays (the demo's segments) never race DDS
    discovery.  ``start(duration)`` begins a play (position references restart from the
    arm's latest reported position), ``tick()`` publishes one sample and returns False once
    the play is over (after sending zeros).
    """

    def __init__(self, node: Node, parts: dict, period: float):
        self.node = node
        self.parts = parts
        self.period = period
        self.pubs = {}
        self.t0 = None
        self.duration = 0.0
        self.latest_p = None
        self.latest_y = None
        self.ref_p = None
        self.ref_y = None
        self.latest_line = None  # y [m] of the RP arm's end-effector, last reported
        self.ref_line = None  # (player time [s], y_r [m], v_d [m/s]) last published
        arm = parts.get('arm3r')
        if arm is not None:
            self.pubs['v'] = node.create_publisher(
                TwistStamped, 'arm3r/ee_velocity_desired', QOS_DEPTH)
            self.pubs['ydot'] = node.create_publisher(
                Float64, 'arm3r/second_link_height_rate_desired', QOS_DEPTH)
            if arm.references:
                self.pubs['p_ref'] = node.create_publisher(
                    PointStamped, 'arm3r/ee_position_reference', QOS_DEPTH)
                self.pubs['y_ref'] = node.create_publisher(
                    Float64, 'arm3r/second_link_height_reference', QOS_DEPTH)
                node.create_subscription(PointStamped, 'arm3r/ee_position', self._on_ee,
                                         QOS_DEPTH)
                node.create_subscription(Float64, 'arm3r/second_link_height', self._on_height,
                                         QOS_DEPTH)
        if 'rp' in parts:
            self.pubs['effort'] = node.create_publisher(
                Float64MultiArray, 'rp/effort_commands', QOS_DEPTH)
        if 'rp_hybrid' in parts:
            self.pubs['line_velocity'] = node.create_publisher(
                Float64, 'rp/line_velocity_desired', QOS_DEPTH)
            self.pubs['contact_force'] = node.create_publisher(
                Float64, 'rp/contact_force_desired', QOS_DEPTH)
            if parts['rp_hybrid'].references:
                self.pubs['line_position'] = node.create_publisher(
                    Float64, 'rp/line_position_reference', QOS_DEPTH)
                node.create_subscription(JointState, 'rp/joint_states', self._on_rp_state,
                                         QOS_DEPTH)

    def _on_ee(self, msg):
        self.latest_p = [msg.point.x, msg.point.y]

    def _on_height(self, msg):
        self.latest_y = msg.data

    def _on_rp_state(self, msg):
        if len(msg.position) == 2 and all(math.isfinite(v) for v in msg.position):
            self.latest_line = msg.position[1] * math.sin(msg.position[0])

    @property
    def playing(self) -> bool:
        """True between ``start`` and the end of the play."""
        return self.t0 is not None

    def ready(self, subscribers: int = 1) -> bool:
        """Tell whether every command topic has ``subscribers`` and references can start."""
        connected = all(p.get_subscription_count() >= subscribers
                        for k, p in self.pubs.items()
                        if k in ('v', 'ydot', 'effort', 'line_velocity', 'contact_force',
                                 'line_position'))
        refs = 'p_ref' not in self.pubs or (self.latest_p is not None
                                             and self.latest_y is not None)
        line = 'line_position' not in self.pubs or self.latest_line is not None
        return connected and refs and line

    def start(self, duration: float) -> None:
        """Begin playing for ``duration`` seconds from now."""
        self.duration = duration
        self.ref_p = list(self.latest_p) if self.latest_p is not None else None
        self.ref_y = self.latest_y
        self.ref_line = None
        self.t0 = time.monotonic()

    def tick(self) -> bool:
        """Publish the sample for now; return False (after sending zeros) when done."""
        if self.t0 is None:
            return False
        t = time.monotonic() - self.t0
        if t >= self.duration:
            self.publish_zeros()
            self.t0 = None
            return False
        stamp = self.node.get_clock().now().to_msg()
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
            if 'p_ref' in self.pubs and self.ref_p is not None and self.ref_y is not None:
                self.ref_p = [self.ref_p[0] + v[0] * self.period,
                              self.ref_p[1] + v[1] * self.period]
                self.ref_y += ydot * self.period
                ref = PointStamped()
                ref.header.stamp = stamp
                ref.point.x, ref.point.y = float(self.ref_p[0]), float(self.ref_p[1])
                self.pubs['p_ref'].publish(ref)
                self.pubs['y_ref'].publish(Float64(data=float(self.ref_y)))
        if 'rp' in self.parts:
            self.pubs['effort'].publish(float64_array(self.parts['rp'].sample(t)['effort']))
        if 'rp_hybrid' in self.parts:
            sample = self.parts['rp_hybrid'].sample(t)
            for channel in ('line_velocity', 'contact_force'):
                self.pubs[channel].publish(Float64(data=float(sample[channel][0])))
            if 'line_position' in self.pubs:
                self._publish_line_position(t, sample['line_velocity'][0])
        return True

    def _publish_line_position(self, t: float, v_d: float) -> None:
        """Publish y_r at player time ``t`` [s]: the trapezoid integral of v_d since start."""
        if self.ref_line is None:
            if self.latest_line is None:
                return
            y_r = self.latest_line
        else:
            t_last, y_last, v_last = self.ref_line
            y_r = y_last + 0.5 * (v_last + v_d) * (t - t_last)
        self.ref_line = (t, y_r, v_d)
        self.pubs['line_position'].publish(Float64(data=float(y_r)))

    def publish_zeros(self) -> None:
        """Zero desired velocities and efforts (leave the arms at rest)."""
        if 'v' in self.pubs:
            twist = TwistStamped()
            twist.header.stamp = self.node.get_clock().now().to_msg()
            self.pubs['v'].publish(twist)
            self.pubs['ydot'].publish(Float64(data=0.0))
        if 'effort' in self.pubs:
            self.pubs['effort'].publish(float64_array([0.0, 0.0]))
        for channel in ('line_velocity', 'contact_force'):
            if channel in self.pubs:
                self.pubs[channel].publish(Float64(data=0.0))
        if 'line_position' in self.pubs and self.ref_line is not None:
            # Where the reference got to: with v_d = 0, hold there (0 m would pull the arm).
            self.pubs['line_position'].publish(Float64(data=float(self.ref_line[1])))

    def flush(self, timeout: float = 0.3) -> None:
        """Give the last messages a moment to be acknowledged by the subscribers."""
        for pub in self.pubs.values():
            pub.wait_for_all_acked(timeout=Duration(seconds=timeout))


class ScenarioPlayer(Node):
    """Plays one scenario file once, then sets ``finished``."""

    #: Extra time after the subscribers appear: the publisher side can see a match before the
    #: subscriber side has matched the new writer, and messages sent in between are lost.
    SETTLE = 0.5

    def __init__(self, options):
        super().__init__('scenario')
        try:
            self.scenario = load_scenario(resolve_scenario_path(options.scenario))
        except ScenarioError as err:
            raise ConfigurationError(str(err)) from err
        wanted = ('arm3r', 'rp', 'rp_hybrid') if options.part == 'all' else (options.part,)
        parts = {k: v for k, v in self.scenario.parts.items() if k in wanted}
        if not parts:
            raise ConfigurationError(
                f'{self.scenario.path} has no part {options.part!r} (it has '
                f'{", ".join(self.scenario.parts)})')
        # None is "not given": an explicit 0 was refused by the parser, never defaulted.
        self.duration = (options.duration if options.duration is not None
                         else max(p.duration for p in parts.values()))
        rate = options.rate if options.rate is not None else self.scenario.rate_hz
        self.player = ProfilePublisher(self, parts, 1.0 / rate)
        self.wait_deadline = time.monotonic() + options.wait
        self.subscribers = max(1, options.subscribers)
        self.ready_since = None
        self.t_start = None
        self.started = False
        self.finished = False
        self.exit_code = 0
        self.timer = self.create_timer(1.0 / rate, self._on_tick)
        self.get_logger().info(
            f'scenario {self.scenario.name!r} ({", ".join(parts)}): '
            f'{self.duration:g} s at {rate:g} Hz')

    def _on_tick(self):
        now = time.monotonic()
        if not self.started:
            if self.player.ready(self.subscribers):
                self.ready_since = self.ready_since or now
            if self.ready_since is None or now - self.ready_since < self.SETTLE:
                if now < self.wait_deadline:
                    return
                if self.ready_since is None:
                    self.get_logger().warning('starting without every subscriber connected')
            self.started = True
            self.t_start = now
            self.player.start(self.duration)
            self.get_logger().info('playing')
        if not self.player.tick():
            self.get_logger().info(f'scenario done after {now - self.t_start:.2f} s')
            self.finished = True
            self.timer.cancel()

    def on_shutdown(self):
        """Leave the arms with zero commands, whatever stopped the player."""
        self.player.publish_zeros()
        self.player.flush()


def main(args=None):
    """Entry point of the ``scenario`` executable."""
    options = parse_args(remove_ros_args(args if args is not None else sys.argv)[1:])
    sys.exit(run(lambda: ScenarioPlayer(options), 'scenario', args=args))


if __name__ == '__main__':
    main()
