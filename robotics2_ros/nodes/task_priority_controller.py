"""``task_priority_controller``: desired task velocities -> joint velocity commands.

Plumbing around ``robotics2_ros.core.control_law.TaskPriorityControlLaw``: for every
``joint_states`` message it hands the law the configuration, the fresh desired velocities and
the fresh task errors, and publishes the law's command on ``joint_velocity_commands``
(Float64MultiArray in ``joint_names`` order, the ros2_control forward-command convention, so it
can be remapped onto ``/velocity_controller/commands``), and on demand its residuals and
per-level scale factors on ``command_residuals``.

The task stack comes from parameters (``robotics2_ros.ros.stack_parameters``: ``tasks``,
``<task>.type``, ``.link``, ``.desired_topic``), the same as kinematics_node's; the default is
the exercise's, on ``ee_velocity_desired`` and ``second_link_height_rate_desired``.  Joint
limits use ros2_control's ``joint_limits.<joint>.*`` names, in joint_states coordinates.

With ``arm_model: urdf`` the arm is any serial chain of a URDF (``robot_description``
parameter, else the transient-local topic; ``robotics2_ros.ros.arm_model``): nothing is
answered until a valid description arrives; spatial tasks take TwistStamped in base axes or in
a chain link's axes (rotated at the current state), a posture task sets its own velocity, the
URDF's limits hold (ros2_control's joint_limits override them), and ``command_interface:
position`` publishes q + qdot dt for a position-controlled arm (docs/urdf-arms.md).

Safety rules (``robotics2_ros.ros.input_freshness``): every input (each task's desired
velocity, and task_errors when a feedback gain is set) is judged by one rule: older than
``command_timeout`` by receipt, or by its header stamp against the joint_states answered, it
is stale.  With ``stale_input: halt`` (default) a stale input holds the whole command (the
velocities nearest zero the limits allow, status held, a throttled warning and a /diagnostics
WARN naming it); ``zero_task`` holds only its task.  A task whose topic was never published
counts as zero.  A stamp more than ``command_timeout`` ahead of this node's clock is refused;
malformed or non-finite input is dropped; a publisher of the wrong type on an input topic is
reported: each with a throttled warning that names it.  Whatever the law cannot answer
sensibly is commanded as zero with a throttled error; a watchdog publishes zeros while
joint_states are missing (a stall of this process does not count); a zero command goes out on
shutdown.

Joint limits (``robotics2_ros.core.limits``): position limits are velocity bounds over
``command_lifetime`` (the plant's command timeout, 0.1 s: a command held that long cannot carry
a joint past its limit, and can still brake there); acceleration limits bound the change from
the velocity in joint_states over the control step, the plant's period (the median interval of
joint_states stamps).
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped
import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from robotics2_ros.core.control_law import (
    ControlSettings, HELD, METHODS, SATURATIONS, TaskPriorityControlLaw)
from robotics2_ros.ros.arm_model import DescriptionSource, merged_limits, URDF
from robotics2_ros.ros.arm_parameters import check_arm_geometry
from robotics2_ros.ros.control_timing import ControlStep, StallClock
from robotics2_ros.ros.conversions import (
    diagnostic_status, float64_array, InputError, JointStateReader, read_finite, stamp_ns)
from robotics2_ros.ros.link_frames import LinkFrames
from robotics2_ros.ros.input_freshness import InputFreshness, STALE_INPUT_POLICIES
from robotics2_ros.ros.parameters import declare_parameters, given_names, ParameterSpec
from robotics2_ros.ros.runtime import (
    create_publisher, create_side_subscription, EXECUTOR_PARAMETER, main_for, ThrottledLog)
from robotics2_ros.ros.stack_parameters import (
    build_spatial_stack, build_stack, check_joint_limits, check_stack, documented_specs,
    documented_urdf_task_specs, joint_limits, limit_scope, stack_parameter_specs, task_topics)
from robotics2_ros.ros.task_errors import TaskErrorReader
from robotics2_ros.ros.topic_types import wrong_type_publishers

QOS_DEPTH = 10
#: Control step [s] assumed before two joint_states told the plant's period (1 kHz: the
#: smallest velocity change an acceleration limit allows at the rates the suite runs at).
FIRST_STEP = 1e-3
#: Topics this node subscribes or publishes: no task's desired_topic may take one of them.
OWN_TOPICS = ('joint_states', 'task_errors', 'joint_velocity_commands', 'command_residuals',
              'robot_description')
COMMAND_INTERFACES = ('velocity', 'position')

OWN_PARAMETERS = [
    ParameterSpec('method', 'task_priority',
                  'inverse kinematics: task_priority (eq. 4; the recursive formula for other '
                  'depths), task_priority_alpha (two levels, 1-D secondary), robust (damped, '
                  'bounded), extended (J_E inverse, for comparison), sns (saturation in the '
                  'null space: strict priorities inside the joint-limit box)', choices=METHODS),
    ParameterSpec('feedback_gains', [0.0],
                  'closed-loop gains K on task_errors: one for every component (but a '
                  "posture's, which has its own gain), or one per component in task_errors "
                  'order (ee.x, ee.y, height.y); 0 = feed-forward',
                  unit='1/s', low=0.0, high=1000.0),
    ParameterSpec('joint_velocity_limit', 2.0,
                  'max |joint velocity| of the joints without their own max_velocity; larger '
                  'commands are saturated (see saturation)', unit='rad/s', low=0.0,
                  low_open=True, high=100.0),
    ParameterSpec('saturation', 'uniform',
                  'how the joint bounds are enforced, once, by the methods other than sns: '
                  'uniform (whole command scaled, direction kept), priority (lowest levels '
                  'shrunk first, the primary task kept exact while it alone fits), clamp (each '
                  'joint clipped alone, as a joint-level limiter: the task path is left)',
                  choices=SATURATIONS),
    ParameterSpec('command_lifetime', 0.1,
                  'longest time the plant applies one command before dropping it (its command '
                  'timeout): position limits become velocity bounds over it, so a command '
                  'held that long cannot carry a joint past its limit',
                  unit='s', low=0.0, low_open=True, high=1.0),
    ParameterSpec('recover_into_limits', False,
                  'true: a joint past a position limit is driven back into its range, even '
                  'without a desired input (logged); false: it may only hold still or move back'),
    ParameterSpec('command_timeout', 0.1,
                  'inputs older than this (by receipt, or by header stamp against the '
                  'joint_states answered) are stale; stamps further ahead than this are '
                  'refused', unit='s', low=0.0, low_open=True, high=10.0),
    ParameterSpec('stale_input', 'halt',
                  'what a stale input does: halt (the whole command held, no task served) or '
                  'zero_task (its task held still, the others served)',
                  choices=STALE_INPUT_POLICIES),
    ParameterSpec('robust_threshold', 0.1,
                  'robust: sigma(J_k P_{k-1}) below which damping starts (damping max = '
                  'threshold)', unit='m/rad', low=0.0, low_open=True, high=10.0),
    ParameterSpec('watchdog_rate_hz', 20.0,
                  'rate at which zeros are sent while joint_states are missing (a stall of the '
                  'node itself does not count)', unit='Hz',
                  low=0.0, low_open=True, high=1000.0),
    ParameterSpec('diagnostics_rate_hz', 1.0, 'rate of /diagnostics updates', unit='Hz',
                  low=0.0, low_open=True, high=100.0),
    ParameterSpec('command_interface', 'velocity',
                  'what joint_velocity_commands carries: velocity (qdot, for '
                  'forward_velocity_controller) or position (q + qdot dt, dt the joint_states '
                  'period, for forward_position_controller; held at the last q when '
                  'joint_states stop)', choices=COMMAND_INTERFACES, read_only=True),
    EXECUTOR_PARAMETER,
]
#: The table for the default stack and a joint ``<joint>`` (README); the node builds its own.
PARAMETERS = documented_specs(OWN_PARAMETERS, ('desired',), with_limits=True)
#: A task's parameters with ``arm_model: urdf`` (README).
URDF_TASK_PARAMETERS = documented_urdf_task_specs(('desired',))


def _cross_check(values):
    urdf = values['arm_model'] == URDF
    reason = ((None if urdf else check_arm_geometry(values))
              or check_stack(values, ('desired',), OWN_TOPICS) or check_joint_limits(values))
    if reason or urdf:
        return reason  # a URDF stack is checked when its model arrives (_use_model)
    try:
        stack = build_stack(values)
    except ValueError as err:
        return str(err)
    return _check_law(values, stack, joint_limits(values))


def _check_law(values, stack, limits):
    gains = values['feedback_gains']
    if len(gains) not in (1, len(stack.labels)):
        return (f'feedback_gains has {len(gains)} entries: give one, or one per component '
                f'({", ".join(stack.labels)})')
    try:
        TaskPriorityControlLaw(stack, control_settings(values, stack, limits))
    except ValueError as err:
        return str(err)
    return None


def control_settings(params: dict, stack, limits=None) -> ControlSettings:
    """Return the control law's settings from the node's parameters, for ``stack``.

    ``limits``: one ``JointLimits`` per joint (a URDF arm's, merged with the parameters);
    None: from the ``joint_limits.<joint>.*`` parameters alone.
    """
    gains = list(params['feedback_gains'])
    if len(gains) == 1:
        # One gain for every component of the tasks fed back; a posture has its own gain
        # (its velocity is already gain (reference - q)): counted twice it would pull at both.
        gains = [0.0 if getattr(task, 'type', None) == 'posture' else gains[0]
                 for task in stack.tasks for _ in range(task.dim)]
    return ControlSettings(method=params['method'],
                           joint_velocity_limit=params['joint_velocity_limit'],
                           saturation=params['saturation'],
                           feedback_gains=tuple(gains),
                           robust_threshold=params['robust_threshold'],
                           joint_limits=joint_limits(params) if limits is None else limits,
                           command_lifetime=params['command_lifetime'],
                           recover_into_limits=params['recover_into_limits'])


class TaskPriorityController(Node):
    """Turns desired task velocities into joint velocity commands (one level per task)."""

    def __init__(self):
        super().__init__('task_priority_controller')
        specs = stack_parameter_specs(self, OWN_PARAMETERS, ('desired',), with_limits=True)
        self.chain = None
        self.params = declare_parameters(self, specs, self._cross_check,
                                         on_change=self._on_parameters_set)
        p = self.params
        self.urdf = p['arm_model'] == URDF
        self.given = given_names(self)
        self.log = ThrottledLog(self.get_logger())
        self.task_names = list(p['tasks'])
        self.levels = len(self.task_names)
        self.types = [p.get(f'{t}.type') for t in self.task_names]
        self.desired_topics = [t.desired for t in task_topics(p)]
        # Input index of each level's desired velocity (None: a posture sets its own), and
        # task_errors last.
        topics = [t for t, kind in zip(self.desired_topics, self.types) if kind != 'posture']
        self.level_input = []
        for kind in self.types:
            self.level_input.append(None if kind == 'posture' else
                                    sum(i is not None for i in self.level_input))
        self.freshness = InputFreshness(topics + ['task_errors'], p['command_timeout'],
                                        p['stale_input'])
        self.step = ControlStep(longest=p['command_lifetime'])
        self.last_joint_states = -math.inf
        self.watchdog_active = False
        self.last_command = None
        self.last_sent = (-math.inf, None)  # (monotonic time [s], qdot) of the last command
        self.last_q = None
        self.stale = ()
        self.stack = self.law = None
        self.twist_frames = {}  # level -> frame_id of its last twist (URDF arms)
        self.frames = None  # the frame rule of a URDF arm's twists (LinkFrames)

        self.pub_cmd = create_publisher(self, Float64MultiArray, 'joint_velocity_commands')
        self.pub_residuals = create_publisher(self, Float64MultiArray, 'command_residuals')
        self.pub_diag = create_publisher(self, DiagnosticArray, '/diagnostics')
        if self.urdf:
            self.source = DescriptionSource(self, p, self._use_model)
        else:
            stack = build_stack(p)
            self._install(stack, p['joint_names'], control_settings(p, stack))
        self.inputs = []  # (subscription, expected type) of every side input
        for level, (kind, topic) in enumerate(zip(self.types, self.desired_topics)):
            if kind == 'posture':
                continue
            if kind == 'position' or (self.urdf and kind in ('pose', 'orientation')):
                sub = create_side_subscription(self, TwistStamped, topic,
                                               self._twist_callback(level, topic))
            else:
                sub = create_side_subscription(self, Float64, topic,
                                               self._rate_callback(level, topic))
            self.inputs.append(sub)
        self.inputs.append(create_side_subscription(self, Float64MultiArray, 'task_errors',
                                                    self._on_task_errors))
        self.create_subscription(JointState, 'joint_states', self._on_joint_states, QOS_DEPTH)
        self.watchdog = self.create_timer(1.0 / p['watchdog_rate_hz'], self._on_watchdog)
        self.stall_clock = StallClock(1.0 / p['watchdog_rate_hz'], time.monotonic())
        self.diag_timer = self.create_timer(1.0 / p['diagnostics_rate_hz'],
                                            self._publish_diagnostics)
        if self.law is not None:
            self._log_ready()
        if p['recover_into_limits']:
            self.get_logger().warning(
                'recover_into_limits is on: a joint past a position limit will be driven back '
                'into its range even without a desired input')

    def _cross_check(self, values):
        """Check the values together; a URDF arm's law against its model too (error or None)."""
        reason = _cross_check(values)
        if reason or self.chain is None:
            return reason
        try:
            stack = build_spatial_stack(values, self.chain)
        except ValueError as err:
            return str(err)
        return _check_law(values, stack, merged_limits(self.chain, values, self.given))

    def _install(self, stack, joint_names, settings):
        """Run the law of ``stack`` on the joints ``joint_names`` (stack order)."""
        self.reader = JointStateReader(joint_names, self.params['strict_joint_names'])
        self.error_reader = TaskErrorReader(stack.labels, stack.dims)
        self.zero = [0.0] * stack.arm.num_joints
        self.law = TaskPriorityControlLaw(stack, settings)
        self.stack = stack
        self.residual_labels = tuple(f'{t}.residual' for t in self.task_names) + tuple(
            f'{t}.scale' for t in self.task_names)

    def _use_model(self, chain):
        """Take a URDF arm's chain (``DescriptionSource``); ValueError refuses it."""
        p = self.params
        if 'joint_names' in self.given and tuple(p['joint_names']) != chain.joint_names:
            raise ValueError(f'joint_names {p["joint_names"]} is not the chain '
                             f'{list(chain.joint_names)} (base to tip)')
        unknown = [j for j in limit_scope(self.given) if j not in chain.joint_names]
        if unknown:
            raise ValueError(f'joint_limits name joints off the chain: {unknown}')
        stack = build_spatial_stack(p, chain)
        limits = merged_limits(chain, p, self.given)
        reason = _check_law(p, stack, limits)
        if reason:
            raise ValueError(reason)
        first = self.law is None
        self.chain = chain
        self.frames = LinkFrames(chain.base_link, chain.links)
        self._install(stack, chain.joint_names, control_settings(p, stack, limits))
        # What came for the old model means nothing for this one: its last command and
        # position, and task errors labelled for its tasks (twists keep their frames).
        self.last_sent = (-math.inf, None)
        self.last_q = None
        self.freshness.forget(len(self.freshness.inputs) - 1)
        if not first:
            self._log_ready()

    def _log_ready(self):
        p = self.params
        limited = [j for j, lim in zip(self.reader.joint_names, self.law.settings.joint_limits)
                   if lim.has_position_limits or lim.has_velocity_limits
                   or lim.has_acceleration_limits]
        tasks = ', '.join(f'{n} ({k}) on {"its posture" if k == "posture" else t}'
                          for n, k, t in zip(self.task_names, self.types, self.desired_topics))
        self.get_logger().info(
            f'controller ready: method {p["method"]}, joints {list(self.reader.joint_names)} '
            f'({p["arm_model"]}{"" if self.urdf else ", " + p["joint_convention"]}), tasks '
            f'{tasks}, limit {p["joint_velocity_limit"]:g} rad/s, joint limits on '
            f'{", ".join(limited) or "no joint"}, command timeout {p["command_timeout"]:g} s, '
            f'stale input: {p["stale_input"]}, {p["command_interface"]} commands, executor '
            f'{p["executor"]}')

    def _on_parameters_set(self, names):
        law_params = {'method', 'robust_threshold', 'joint_velocity_limit', 'saturation',
                      'feedback_gains', 'command_lifetime', 'recover_into_limits'}
        if names & law_params and self.law is not None:
            limits = merged_limits(self.chain, self.params, self.given) if self.urdf else None
            self.law = TaskPriorityControlLaw(self.stack,
                                              control_settings(self.params, self.stack, limits))
            self.get_logger().info('control law updated: ' + ', '.join(
                f'{n} = {self.params[n]}' for n in sorted(names & law_params)))
        if names & {'command_timeout', 'stale_input'}:
            self.freshness.timeout = self.params['command_timeout']
            self.freshness.policy = self.params['stale_input']
        if 'watchdog_rate_hz' in names:
            self.watchdog.timer_period_ns = int(1e9 / self.params['watchdog_rate_hz'])
            self.stall_clock.period = 1.0 / self.params['watchdog_rate_hz']
        if 'diagnostics_rate_hz' in names:
            self.diag_timer.timer_period_ns = int(1e9 / self.params['diagnostics_rate_hz'])

    # Inputs -------------------------------------------------------------------------------

    def _receive(self, index, value, header=None):
        """Hand a checked input to the freshness rule (False: refused); say if it came stale."""
        topic = self.freshness.inputs[index].name
        stamp = stamp_ns(header) if header is not None else None
        try:
            old = self.freshness.receive(index, value, time.monotonic(),
                                         self.get_clock().now().nanoseconds, stamp)
        except InputError as err:
            self.log.warn(f'{topic} dropped: {err}', key=f'{topic} future')
            return False
        if old is not None:
            self.log.warn(f'{topic} arrived stamped {old:.3f} s old (command_timeout '
                          f'{self.freshness.timeout:g} s): it counts as stale',
                          key=f'{topic} old')
        return True

    def _twist_callback(self, level, topic):
        def on_twist(msg):
            t = msg.twist
            try:
                if not self.urdf:
                    self._receive(self.level_input[level],
                                  read_finite((t.linear.x, t.linear.y), topic), msg.header)
                    return
                v = read_finite((t.linear.x, t.linear.y, t.linear.z, t.angular.x,
                                 t.angular.y, t.angular.z), topic)
                frame = self._twist_frame(msg.header.frame_id)
            except InputError as err:
                self.log.warn(f'{topic} dropped: {err}', key=f'{topic} value')
                return
            if self._receive(self.level_input[level], v, msg.header):
                self.twist_frames[level] = frame  # with its value: a refused one changes neither
        return on_twist

    def _twist_frame(self, frame_id):
        """Return the chain link a twist is in, '' for base axes (InputError for another)."""
        if self.frames is None:
            raise InputError('no robot_description yet')
        return self.frames.link_of(frame_id) or ''

    def _desired(self, values, q):
        """Per level the desired task velocity in base axes (None: zero), at configuration q."""
        desired = []
        rotations = {}
        frames = [self.twist_frames.get(k, '') for k in range(self.levels)]
        links = self.chain.links
        for k, frame in enumerate(frames):
            if frame and frame not in links:
                # A twist in a link the new description lacks: no axes to read it in.
                self.log.warn(f'{self.desired_topics[k]}: frame_id {frame!r} is not a link '
                              'of the new robot_description: that task is held',
                              key=f'{k} frame gone')
                values = list(values)
                values[self.level_input[k]] = None
                frames[k] = ''
        wanted = [f for f in set(frames) if f]
        if wanted and any(values[i] is not None for i in self.level_input if i is not None):
            rotations = self.stack.arm.kinematics(q, wanted, True, jacobians=False).rotations
        for level, (kind, index) in enumerate(zip(self.types, self.level_input)):
            task = self.stack.tasks[level]
            if index is None:
                desired.append(task.velocity(q))
                continue
            v = values[index]
            if v is None or not self.urdf or v.size == 1:
                desired.append(v)
                continue
            if frames[level]:
                rotation = rotations[frames[level]]
                v = np.concatenate((rotation @ v[:3], rotation @ v[3:]))
            desired.append(v[:3] if kind == 'position' else v[3:] if kind == 'orientation'
                           else v)
        return desired

    def _rate_callback(self, level, topic):
        def on_rate(msg):
            try:
                v = read_finite((msg.data,), topic)
            except InputError as err:
                self.log.warn(f'{topic} dropped: {err}', key=f'{topic} value')
                return
            self._receive(self.level_input[level], v)
        return on_rate

    def _on_task_errors(self, msg):
        if self.law is None:
            return  # no model yet: nothing to read the labels against
        try:
            errors = self.error_reader.read(msg)
        except InputError as err:
            self.log.error(f'task_errors dropped: {err}')
            return
        self._receive(len(self.freshness.inputs) - 1, errors)

    # Control ------------------------------------------------------------------------------

    def _on_joint_states(self, msg):
        if self.law is None:
            return  # a URDF arm without its description yet (logged once by the source)
        try:
            q, velocity = self.reader.read(msg)
        except InputError as err:
            self.log.warn(f'joint_states dropped: {err}')
            return
        mono = time.monotonic()
        # The EventsExecutor may serve a joint_states queued during a stall of this process
        # before the watchdog timer notices the stall: look here too.
        self._discount_stall(mono)
        now_ns = self.get_clock().now().nanoseconds
        state_ns = stamp_ns(msg.header)
        step = self.step.update(mono if state_ns is None else state_ns * 1e-9)
        self.last_joint_states = mono
        self.watchdog_active = False
        verdict = self.freshness.judge(mono, now_ns if state_ns is None else state_ns)
        # task_errors matter only where a gain uses them.
        stale = tuple(n for n in verdict.stale
                      if n != 'task_errors' or any(self.law.settings.feedback_gains))
        self.stale = stale
        reference, step = self._acceleration_reference(mono, velocity, step)
        state_age = self._state_age(state_ns, now_ns)
        if stale and self.freshness.halts:
            command = self.law.hold(q, f'holding: stale input {verdict.describe()}',
                                    reference, step, state_age)
            self.log.warn(f'{command.message}; the whole command is held (stale_input: '
                          'halt)', key='stale')
        else:
            if stale:
                self.log.warn(f'stale input {verdict.describe()}: its task is held still '
                              '(stale_input: zero_task)', key='stale')
            errors = verdict.values[-1] or [None] * self.levels
            desired = self._desired(verdict.values, q) if self.urdf else verdict.values[:-1]
            command = self.law.compute(q, desired, errors, reference, step, state_age)
            if command.status == HELD:
                self.log.error(f'commanding zero: {command.message}', key='held')
        self.last_command = command
        self.last_sent = (mono, command.qdot)
        self.last_q = q
        self._publish(command.qdot, step)
        # The residuals cost a large share of the callback (bench/README.md): on demand only.
        if self.pub_residuals.get_subscription_count():
            self.pub_residuals.publish(float64_array(
                command.residuals() + tuple(command.level_scales), self.residual_labels))

    def _publish(self, qdot, step):
        """Publish a joint velocity command, or q + qdot dt (``command_interface: position``).

        dt is the plant's period (the median joint_states interval, ``FIRST_STEP`` before it
        is known): the position the joint reaches at qdot by the next command.
        """
        if self.params['command_interface'] == 'position':
            period = self.step.value if self.step.value is not None else FIRST_STEP
            self.pub_cmd.publish(float64_array(self.last_q + np.asarray(qdot) * period))
        else:
            self.pub_cmd.publish(float64_array(qdot))

    def _acceleration_reference(self, mono, velocity, step):
        """Return the velocity [rad/s] an acceleration limit counts from, and its step [s].

        The last command, while the plant may still apply it (younger than
        command_lifetime): that is what the plant runs at next, and bounding the change
        between successive commands bounds what the plant sees, however the answers bunch.
        The step is the plant's period, or the time since that command when shorter (two
        answers within one period share it).  Otherwise the measured velocity, over the
        plant's period.  Before the period is known, ``FIRST_STEP``: the smallest change.
        """
        step = FIRST_STEP if step is None else step
        sent_at, last = self.last_sent
        if last is not None and mono - sent_at <= self.params['command_lifetime']:
            return last, max(min(step, mono - sent_at), 1e-6)
        return velocity, step

    def _state_age(self, state_ns, now_ns) -> float:
        """Age [s] of a joint_states stamp on this node's clock, within [0, timeout].

        0 for an unstamped message; a stamp ahead of this clock (another host's) counts as
        new.  The law takes the joint-limit box at the position the plant has reached since.
        """
        if state_ns is None:
            return 0.0
        return min(max((now_ns - state_ns) * 1e-9, 0.0), self.params['command_timeout'])

    def _on_watchdog(self):
        now = time.monotonic()
        timeout = self.params['command_timeout']
        self._discount_stall(now)
        if now - self.last_joint_states <= timeout or self.law is None:
            return
        if not self.watchdog_active and self.last_joint_states > -math.inf:
            self.log.warn('joint_states stopped: '
                          + ('holding the last position' if self._by_position()
                             else 'commanding zero velocity'))
        self.watchdog_active = True
        if self._by_position():
            # Zeros would be positions: hold where the arm was last seen, or send nothing.
            if self.last_q is not None:
                self.pub_cmd.publish(float64_array(self.last_q))
            return
        # With acceleration limits, brake the last command at them rather than jump to zero.
        sent_at, last = self.last_sent
        qdot = self.zero
        if last is not None and self.law.settings.joint_limits:
            accel = np.array([lim.max_acceleration if lim.has_acceleration_limits else math.inf
                              for lim in self.law.settings.joint_limits])
            room = np.maximum(np.abs(last) - accel * (now - sent_at), 0.0)
            qdot = np.sign(last) * np.where(np.isfinite(room), room, 0.0)
            if not qdot.any():
                qdot = self.zero
        self.last_sent = (now, None if qdot is self.zero else qdot)
        self.pub_cmd.publish(float64_array(qdot))

    def _by_position(self) -> bool:
        return self.params['command_interface'] == 'position'

    def _discount_stall(self, now):
        """Age nothing received before a stall of this process (``StallClock.stall``)."""
        stall = self.stall_clock.stall(now, self.params['command_timeout'])
        self.freshness.discount(stall)
        self.last_joint_states += stall

    def _publish_diagnostics(self):
        for problem in wrong_type_publishers(self, self.inputs):
            self.log.warn(problem)
        stale = list(self.stale)
        if self.watchdog_active or self.last_joint_states == -math.inf:
            stale.insert(0, 'joint_states')
        command = self.last_command
        scale = command.scale if command is not None else 1.0
        values = {'method': self.params['method'], 'saturation': self.params['saturation'],
                  'stale_input': self.params['stale_input'],
                  'saturating': scale < 1.0, 'velocity_scale': float(scale),
                  'stale_inputs': ','.join(stale) or 'none'}
        if command is not None:
            values.update(zip((f'{t}.scale' for t in self.task_names), command.level_scales))
        if self.law is None:
            level, text = DiagnosticStatus.WARN, 'waiting for robot_description'
        elif 'joint_states' in stale:
            level, text = DiagnosticStatus.WARN, 'no joint_states: commanding zero'
        elif self.stale and self.freshness.halts:
            level, text = DiagnosticStatus.WARN, f'holding: stale {", ".join(self.stale)}'
        elif command is not None and command.status == HELD:
            level, text = DiagnosticStatus.ERROR, f'commanding zero: {command.message}'
        elif self.stale:
            level, text = DiagnosticStatus.WARN, f'task held: stale {", ".join(self.stale)}'
        elif scale < 1.0:
            level, text = DiagnosticStatus.WARN, 'saturating at the joint bounds'
        else:
            level, text = DiagnosticStatus.OK, f'running {self.params["method"]}'
        array = DiagnosticArray(status=[diagnostic_status(
            f'{self.get_fully_qualified_name()}: controller', self._hardware_id(), level, text,
            values)])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(array)

    def _hardware_id(self) -> str:
        if self.chain is None:
            return 'urdf_arm' if self.urdf else 'planar_arm'
        return f'{self.chain.base_link}->{self.chain.tip_link}'

    def on_shutdown(self):
        """Send one stop command (zero velocity, or the last position) and let it arrive."""
        if self.law is None:
            return
        if self._by_position():
            if self.last_q is None:
                return
            self.pub_cmd.publish(float64_array(self.last_q))
        else:
            self.pub_cmd.publish(float64_array(self.zero))
        self.pub_cmd.wait_for_all_acked(timeout=Duration(seconds=0.5))


main = main_for(TaskPriorityController, 'task_priority_controller')


if __name__ == '__main__':
    main()
