"""``arm_simulator``: a velocity-controlled arm plant that closes the loop (planar or URDF arm).

It integrates q <- q + qdot dt at ``rate_hz`` with the last valid ``joint_velocity_commands``
over the time that really passed since its last step (a tick that comes late on a loaded
machine does not slow the arm down: a real arm keeps moving while its driver is late), each
command applied until its ``command_timeout``
(in ``joint_names`` order and in the configured ``joint_convention``, the same convention it
reports positions in), and publishes ``joint_states`` with positions and velocities.  A command
older than ``command_timeout`` counts as zero; a malformed or non-finite one is dropped with a
warning.  ``~/reset`` (std_srvs/Trigger) puts the arm back at ``initial_positions``.

``arm_model: urdf`` simulates any serial arm of a URDF (``robotics2_ros.ros.arm_model``: the
``robot_description`` parameter, else the topic; nothing is published until a valid one).
Commands carry one velocity per controlled joint in chain order (``UrdfChain.joint_names``;
``joint_names``, ``joint_convention`` and ``link_lengths`` are the planar arm's and are not
read).  The URDF's position limits are held: a joint driven into its limit stops there, is
reported with zero velocity, and /diagnostics says WARN naming it while a command pushes it
there; continuous joints have no limit and carry unwrapped angles.  The limits are the URDF's
alone (the simulator stands for the hardware, which does not read ros2_control's
``joint_limits`` parameters).  joint_states lists every movable joint of the description; the
joints off the chain stay at their rest position (0, moved into their range if it excludes 0).
The arm starts at ``initial_positions`` when given (chain order), else at that rest position.
A description from the parameter is republished on ``robot_description`` (transient local);
one read from the topic is not.  ``markers`` (URDF mode only, at most ``markers_rate_hz``) draw
the chain: a line through the links' origins, in base_link, with the joint_states' stamp.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from robotics2_ros.ros.arm_model import (
    arm_model_spec, DescriptionSource, URDF, urdf_specs)
from robotics2_ros.ros.arm_parameters import arm_geometry_specs, check_arm_geometry
from robotics2_ros.ros.conversions import diagnostic_status, InputError, read_array
from robotics2_ros.ros.parameters import declare_parameters, given_names, ParameterSpec
from robotics2_ros.ros.runtime import (
    create_publisher, EXECUTOR_PARAMETER, main_for, ThrottledLog)
from robotics2_ros.ros.urdf_generator import planar_arm_urdf
from robotics2_ros.ros.urdf_model import parse_tree, UrdfChain
from robotics2_ros.ros.visualization import (
    marker_specs, MarkerGate, publish_robot_description, serial_arm_markers)

QOS_DEPTH = 10
#: Period of the limit diagnostics besides their changes [s] (URDF mode).
DIAGNOSTICS_PERIOD = 1.0

PARAMETERS = arm_geometry_specs() + [arm_model_spec()] + urdf_specs() + [
    ParameterSpec('rate_hz', 100.0, 'integration and joint_states publishing rate', unit='Hz',
                  low=1.0, high=2000.0, read_only=True),
    ParameterSpec('command_timeout', 0.1, 'a command older than this counts as zero',
                  unit='s', low=0.0, low_open=True, high=10.0),
    # The exercise's absolute link angles (0.2, 0.9, -0.6) in the default relative convention.
    ParameterSpec('initial_positions', [0.2, 0.7, -1.5],
                  'start (and ~/reset) configuration in joint_convention; urdf: in chain '
                  'order, and when not given 0 moved into each joint range', unit='rad'),
    EXECUTOR_PARAMETER,
] + marker_specs()


def rest_positions(xml: str) -> dict:
    """Return {movable joint: 0 moved into its URDF range} (a continuous joint: 0)."""
    _, _, joints = parse_tree(xml)
    rest = {}
    for joint in joints.values():
        if joint.type == 'continuous':
            rest[joint.name] = 0.0
        elif joint.type in ('revolute', 'prismatic'):
            bounded = math.isfinite(joint.lower) and math.isfinite(joint.upper) and (
                joint.lower < joint.upper)
            rest[joint.name] = min(max(0.0, joint.lower), joint.upper) if bounded else 0.0
    return rest


class SimulatedArm:
    """What the plant needs of a URDF arm: its chain, position limits and rest positions.

    Attributes:
        chain: the controlled chain (its attributes read through: the description source
            logs ``base_link``, ``tip_link`` and ``joint_names``).
        lower, upper: position limits of the controlled joints [rad or m], -inf/inf where
            there is none (continuous joints).
        rest: every movable joint -> its rest position (``rest_positions``).

    """

    def __init__(self, chain: UrdfChain, rest: dict):
        self.chain = chain
        self.rest = rest
        self.lower = np.array([limit.min_position for limit in chain.limits])
        self.upper = np.array([limit.max_position for limit in chain.limits])

    def __getattr__(self, name):
        if name == 'chain':  # not set yet (copy, pickle): no endless recursion
            raise AttributeError(name)
        return getattr(self.chain, name)


class _Source(DescriptionSource):
    """``DescriptionSource`` handing ``on_model`` a ``SimulatedArm`` (made from the XML)."""

    def load(self, xml: str) -> SimulatedArm:
        return SimulatedArm(super().load(xml), rest_positions(xml))


class ArmSimulator(Node):
    """Velocity-controlled kinematic plant publishing joint_states."""

    def __init__(self):
        super().__init__('arm_simulator')
        self.arm = None  # SimulatedArm, URDF mode only
        self.initial_given = False
        self.params = declare_parameters(self, PARAMETERS, self._cross_check,
                                         self._on_change)
        p = self.params
        self.dt = 1.0 / p['rate_hz']
        self.command_time = -math.inf
        self.last_step = None
        self.log = ThrottledLog(self.get_logger())
        self.pub = create_publisher(self, JointState, 'joint_states')
        self.urdf = p['arm_model'] == URDF
        self.held = {}  # joint -> the limit it is held at [rad or m]
        self.pub_diag = None
        if self.urdf:
            self.initial_given = 'initial_positions' in given_names(self)
            self.names, self.n = [], 0
            self.pub_diag = create_publisher(self, DiagnosticArray, '/diagnostics')
            self.pub_markers = create_publisher(self, MarkerArray, 'markers')
            self.marker_gate = MarkerGate(p['markers_rate_hz'])
            self.source = _Source(self, p, self._on_model)
            if p['robot_description']:
                self.pub_description = publish_robot_description(self, p['robot_description'])
            self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        else:
            self.names = list(p['joint_names'])
            self.n = len(self.names)
            self.q = np.array(p['initial_positions'], dtype=float)
            self.qdot = np.zeros(self.n)
            self.command = np.zeros(self.n)
            self.pub_description = publish_robot_description(
                self, planar_arm_urdf(p['link_lengths'], p['joint_names']))
        self.create_subscription(Float64MultiArray, 'joint_velocity_commands', self._on_command,
                                 QOS_DEPTH)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.timer = self.create_timer(self.dt, self._on_step)
        if not self.urdf:
            self.get_logger().info(
                f'arm simulator ready: {self.n} joints {self.names} ({p["joint_convention"]}) '
                f'at {p["rate_hz"]:g} Hz from {self.q.tolist()} rad')

    def _cross_check(self, values):
        if values['arm_model'] == URDF:
            if self.arm is None:
                return None  # checked against the chain when it arrives
            return self._initial_positions_problem(values['initial_positions'],
                                                   self.arm.chain, self.arm.lower,
                                                   self.arm.upper)
        reason = check_arm_geometry(values)
        if reason:
            return reason
        if len(values['initial_positions']) != len(values['joint_names']):
            return (f'initial_positions has {len(values["initial_positions"])} entries, '
                    f'expected {len(values["joint_names"])} (one per joint)')
        return None

    def _on_change(self, names):
        if 'markers_rate_hz' in names and self.urdf:
            self.marker_gate.set_rate(self.params['markers_rate_hz'])
        if 'initial_positions' in names:
            self.initial_given = True  # ~/reset goes there from now on

    @staticmethod
    def _initial_positions_problem(initial, chain, lower, upper):
        if len(initial) != len(chain.joint_names):
            return (f'initial_positions has {len(initial)} entries, expected '
                    f'{len(chain.joint_names)} (one per joint of the chain: '
                    f'{", ".join(chain.joint_names)})')
        for name, value, lo, hi in zip(chain.joint_names, initial, lower, upper):
            if not lo <= value <= hi:
                return (f'initial_positions puts {name} at {value:g}, outside its limits '
                        f'[{lo:g}, {hi:g}]')
        return None

    def _on_model(self, arm: SimulatedArm):
        """Take a new description (raises ValueError to refuse it, keeping the old one)."""
        chain = arm.chain
        if self.initial_given:
            reason = self._initial_positions_problem(self.params['initial_positions'], chain,
                                                     arm.lower, arm.upper)
            if reason:
                raise ValueError(reason)
        previous = dict(zip(self.names, self._all_positions())) if self.arm else {}
        self.arm = arm
        self.names = list(chain.movable_joints)
        self.n = len(chain.joint_names)
        self.chain_index = [self.names.index(j) for j in chain.joint_names]
        self._reset_state()
        if previous:
            # A new description of the same arm keeps its state where it can.
            kept = [previous.get(j, q) for j, q in zip(chain.joint_names, self.q)]
            self.q = np.clip(kept, arm.lower, arm.upper)
        self.get_logger().info(
            f'arm simulator ready: chain {chain.base_link} -> {chain.tip_link}, joints '
            f'{list(chain.joint_names)} at {self.params["rate_hz"]:g} Hz from '
            f'{self.q.tolist()}; joint_states for {self.names}')

    def _reset_state(self):
        arm = self.arm
        if self.initial_given:
            self.q = np.array(self.params['initial_positions'], dtype=float)
        else:
            self.q = np.array([arm.rest.get(j, 0.0) for j in arm.chain.joint_names])
        self.extras = np.array([arm.rest.get(j, 0.0) for j in self.names])
        self.qdot = np.zeros(self.n)
        self.command = np.zeros(self.n)
        self.command_time = -math.inf
        self.held = {}

    def _all_positions(self):
        positions = self.extras.copy()
        positions[self.chain_index] = self.q
        return positions

    def _on_command(self, msg):
        if self.urdf and self.arm is None:
            self.log.warn('joint_velocity_commands dropped: no robot_description yet')
            return
        try:
            self.command = read_array(msg, self.n, 'joint_velocity_commands')
            self.command_time = time.monotonic()
        except InputError as err:
            self.log.warn(f'joint_velocity_commands dropped: {err}')

    def _on_step(self):
        if self.urdf and self.arm is None:
            return
        now = time.monotonic()
        timeout = self.params['command_timeout']
        last = now - self.dt if self.last_step is None else self.last_step
        self.last_step = now
        # The command moves the arm from the last step until now, or until it expired.
        moving = max(0.0, min(now, self.command_time + timeout) - last)
        fresh = now - self.command_time <= timeout
        self.q = self.q + self.command * moving
        self.qdot = self.command if fresh else np.zeros(self.n)
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = self.names
        if self.urdf:
            self._hold_limits(fresh)
            msg.position = self._all_positions().tolist()
            velocity = np.zeros(len(self.names))
            velocity[self.chain_index] = self.qdot
            msg.velocity = velocity.tolist()
            if self.marker_gate.due():
                self._publish_markers(msg.header.stamp)
        else:
            msg.position = self.q.tolist()
            msg.velocity = self.qdot.tolist()
        self.pub.publish(msg)

    def _hold_limits(self, fresh: bool):
        """Stop the joints at their limits; report the ones a fresh command pushes there."""
        arm = self.arm
        self.q = np.clip(self.q, arm.lower, arm.upper)
        pushed = fresh & (((self.q >= arm.upper) & (self.command > 0.0))
                          | ((self.q <= arm.lower) & (self.command < 0.0)))
        self.qdot = np.where(pushed, 0.0, self.qdot)
        held = {arm.chain.joint_names[i]: float(self.q[i]) for i in np.flatnonzero(pushed)}
        if held.keys() != self.held.keys():
            for joint in held.keys() - self.held.keys():
                self.log.warn(f'{joint} held at its limit {held[joint]:g}')
            self.held = held
            self._publish_diagnostics()

    def _publish_markers(self, stamp):
        chain = self.arm.chain
        origins = chain.arm.kinematics(self.q, chain.links, checked=True,
                                       jacobians=False).positions
        # The kinematics node's drawing of the chain, without task frames (the plant has none).
        self.pub_markers.publish(serial_arm_markers(
            [origins[link] for link in chain.links], (), 0, stamp, chain.base_link))

    def _publish_diagnostics(self):
        if self.arm is None:
            return
        if self.held:
            level = DiagnosticStatus.WARN
            text = 'held at a position limit: ' + ', '.join(
                f'{joint} at {value:g}' for joint, value in self.held.items())
        else:
            level, text = DiagnosticStatus.OK, 'within the position limits'
        values = {f'{joint}.position': float(q)
                  for joint, q in zip(self.arm.chain.joint_names, self.q)}
        array = DiagnosticArray(status=[diagnostic_status(
            f'{self.get_fully_qualified_name()}: joint limits', self.arm.chain.tip_link, level,
            text, values)])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(array)

    def _on_reset(self, _request, response):
        if self.urdf:
            if self.arm is None:
                response.success = False
                response.message = 'no robot_description yet'
                return response
            self._reset_state()
        else:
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
