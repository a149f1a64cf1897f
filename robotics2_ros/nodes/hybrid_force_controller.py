"""``hybrid_force_controller``: press a URDF arm's link on a plane (or slide it on a line).

Plumbing around ``robotics2_ros.core.constrained.hybrid_control.HybridForceLaw`` (the law and
its derivation: ``docs/hybrid-control.md``), beside ``constrained_arm_simulator``: the same
``robot_description`` (parameter, else topic), ``tip_link`` and ``constraint.*`` table, so one
params file serves both.  For every ``joint_states`` it hands the law the state (``predict_state``:
predicted one control step ahead; the newest state only), the fresh references and the fresh
measured multiplier, and publishes the effort on ``effort_commands`` (Float64MultiArray in the
chain's joint order, what ros2_control's JointGroupEffortController takes) and the labelled
``hybrid_control_state``.

Inputs: ``contact_force_desired`` (std_msgs/Float64, lambda_d [N]: the force of the plane on the
link along +constraint.normal, so pressing down on a table whose normal points up is > 0; a
line has two rows and no single normal, so there the topic is dropped with a warning and
lambda_d = 0 on both rows: the link slides along the line, pressing on nothing),
``tangent_velocity_desired`` (geometry_msgs/TwistStamped: its linear part [m/s] in base_link
axes, frame_id base_link or empty, projected onto the plane or line; its angular part is not
used, the link's orientation is held; any other frame is refused with a warning),
``constraint_state`` (Float64MultiArray labelled ``lambda.<row>`` and ``stamp``: the measured
multiplier of the force feedback, paired with the simulator's joint_states of the same tick by
that stamp; joint_states' effort is the effort applied there).

The orientation held is the link's rotation at the first joint_states answered (after each
model); the posture of the remaining redundancy is that state too (``hold_start_posture``) or
``posture``.  Safety rules are rp_hybrid_controller's (``robotics2_ros.ros.input_freshness``):
inputs older than ``command_timeout`` are stale (the twist by receipt and by stamp); with
``stale_input: halt`` one stale input halts the whole command (v_d = 0, lambda_d = 0, the
integral held: gravity compensated, the orientation and the posture held, no sliding, no
pressing; status halted), ``zero_task`` lets only the stale input count as absent.  A
``joint_states`` the node cannot use, or a state the law cannot answer, gives zero effort and a
throttled error; huge desired values give efforts clamped to the URDF's effort limits
(reported); while joint_states are missing for longer than ``command_timeout`` a watchdog sends
zero effort; a zero effort goes out on shutdown.  A normal or direction of zero length stops
the node at start-up (exit 2, naming it), with or without a description.
"""

import math
import re
import time
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped
import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from robotics2_ros.core.constrained.hybrid_control import (
    ForceControlSettings, HELD, HybridForceLaw, predicted_state, SATURATED, SINGULAR)
from robotics2_ros.ros.arm_model import DescriptionSource, urdf_specs
from robotics2_ros.ros.constraint_parameters import (
    build_constraint, build_model, constraint_specs)
from robotics2_ros.ros.control_timing import ControlStep, StallClock
from robotics2_ros.ros.conversions import (
    diagnostic_status, float64_array, InputError, JointStateReader, read_finite, stamp_ns)
from robotics2_ros.ros.force_feedback import stamp_seconds, TickPairing
from robotics2_ros.ros.input_freshness import InputFreshness, STALE_INPUT_POLICIES
from robotics2_ros.ros.link_frames import LinkFrames
from robotics2_ros.ros.parameters import ConfigurationError, declare_parameters, ParameterSpec
from robotics2_ros.ros.runtime import (
    create_publisher, create_side_subscription, EXECUTOR_PARAMETER, main_for, ThrottledLog)

#: Depth of every subscription: the newest message only (rp_hybrid_controller's reasons).
INPUT_DEPTH = 1
HALTED = 'halted'
#: ``status`` in hybrid_control_state.
STATUS_CODES = {'ok': 0.0, SATURATED: 1.0, HELD: 2.0, HALTED: 3.0, SINGULAR: 4.0}
INPUTS = ('tangent_velocity_desired', 'contact_force_desired', 'constraint_state')
VELOCITY, FORCE, MEASURED = range(len(INPUTS))
#: Longest time step [s] the force integral takes at once (after a stall).
MAX_INTEGRATION_STEP = 0.02

LAW_PARAMETERS = ('velocity_gain', 'orientation_gain', 'angular_velocity_gain', 'posture_gain',
                  'posture_damping', 'force_integral_gain', 'force_integral_limit',
                  'effort_limit_scale')

PARAMETERS = urdf_specs() + constraint_specs() + [
    ParameterSpec('velocity_gain', 20.0, 'kd, feedback gain on the tangent velocity error',
                  unit='1/s', low=0.0, high=1000.0),
    ParameterSpec('orientation_gain', 100.0,
                  'ko, gain on the rotation vector log(R_d R^T) of the link orientation held',
                  unit='1/s^2', low=0.0, high=100000.0),
    ParameterSpec('angular_velocity_gain', 20.0, 'kw, damping of the link angular velocity',
                  unit='1/s', low=0.0, high=1000.0),
    ParameterSpec('posture_gain', 25.0,
                  'kq, gain on posture - q in the dynamically consistent null space',
                  unit='1/s^2', low=0.0, high=100000.0),
    ParameterSpec('posture_damping', 10.0, 'kqd, damping of the joint rates in the posture',
                  unit='1/s', low=0.0, high=1000.0),
    ParameterSpec('hold_start_posture', True,
                  'true: the posture is the first joint_states answered; false: posture',
                  read_only=True),
    ParameterSpec('posture', [0.0],
                  'joint positions of the posture, base to tip (with hold_start_posture '
                  'false; one per joint)', unit='rad or m', read_only=True),
    ParameterSpec('force_integral_gain', 20.0,
                  'ki, integral gain of the force feedback on the model force error (lambda '
                  'of constraint_state minus the model lambda); 0 = feed-forward only',
                  unit='1/s', low=0.0, high=1000.0),
    ParameterSpec('force_integral_limit', 20.0, 'bound on each row of the integral correction',
                  unit='N', low=0.0, high=10000.0),
    ParameterSpec('effort_limit_scale', 1.0,
                  "the efforts are clamped to the URDF's <limit effort> times this (a joint "
                  'without one: not clamped), and reported', low=0.0, low_open=True, high=1.0),
    ParameterSpec('command_timeout', 0.1,
                  'inputs older than this are stale: tangent_velocity_desired (receipt or '
                  'stamp), contact_force_desired, and constraint_state while '
                  'force_integral_gain > 0; joint_states missing this long start the watchdog',
                  unit='s', low=0.0, low_open=True, high=10.0),
    ParameterSpec('stale_input', 'halt',
                  'what a stale input does: halt (the whole command halted: v_d = 0, lambda_d '
                  '= 0, the force integral held) or zero_task (only the stale input counts as '
                  'absent)', choices=STALE_INPUT_POLICIES),
    ParameterSpec('predict_state', True,
                  'true: the law answers the state predicted one control step ahead (the '
                  'median interval of joint_states stamps); false: the state as measured'),
    ParameterSpec('watchdog_rate_hz', 20.0,
                  'rate at which zero efforts are sent while joint_states are missing',
                  unit='Hz', low=0.0, low_open=True, high=1000.0),
    ParameterSpec('diagnostics_rate_hz', 1.0, 'rate of /diagnostics updates', unit='Hz',
                  low=0.0, low_open=True, high=100.0),
    EXECUTOR_PARAMETER,
]


def urdf_effort_limits(chain, scale: float) -> tuple:
    """Return the URDF's effort limits times ``scale`` (inf where the URDF gives none)."""
    limits = np.asarray(chain.arm.model.effortLimit, dtype=float)
    return tuple(float(v * scale) if math.isfinite(v) and v > 0.0 else math.inf
                 for v in limits)


def force_settings(params: dict, chain) -> ForceControlSettings:
    """Return the law's settings from the node's parameters and the chain's effort limits."""
    return ForceControlSettings(
        velocity_gain=params['velocity_gain'], orientation_gain=params['orientation_gain'],
        angular_velocity_gain=params['angular_velocity_gain'],
        posture_gain=params['posture_gain'], posture_damping=params['posture_damping'],
        force_integral_gain=params['force_integral_gain'],
        force_integral_limit=params['force_integral_limit'],
        effort_limits=urdf_effort_limits(chain, params['effort_limit_scale']))


def state_labels(row_names, joint_names) -> tuple:
    """Return the labels of ``hybrid_control_state`` for these constraint rows and joints."""
    rows = [f'{kind}.{r}' for kind in ('h', 'lambda_desired', 'lambda_command',
                                       'lambda_measured', 'force_integral') for r in row_names]
    return tuple(rows + ['v.x', 'v.y', 'v.z', 'v_desired.x', 'v_desired.y', 'v_desired.z',
                         'v_error', 'orientation_error']
                 + [f'tau.{j}' for j in joint_names] + ['status', 'stamp'])


def _describe(stale) -> str:
    return ', '.join(f'{n} ({a:.3g} s old)' for n, a in stale)


def _constraint_problem(values) -> Optional[str]:
    """Return why the plane or line of ``values`` is refused, or None.

    It needs no arm: checked before the description arrives, so a zero normal stops the node
    at start-up instead of refusing every description to come (as constrained_arm_simulator).
    """
    try:
        build_constraint(values)
    except ConfigurationError as err:
        return str(err)
    return None


class HybridForceController(Node):
    """Hybrid force/motion controller of a URDF arm whose link is held on a plane or line."""

    def __init__(self):
        super().__init__('hybrid_force_controller')
        self.params = declare_parameters(self, PARAMETERS, _constraint_problem,
                                         self._on_parameters_set)
        p = self.params
        self.log = ThrottledLog(self.get_logger())
        self.freshness = InputFreshness(INPUTS, p['command_timeout'], p['stale_input'])
        self.step = ControlStep(longest=p['command_timeout'])
        self.law = self.chain = self.reader = self.frames = None
        self.pairing = TickPairing(lambda *pair: self.law.force_error(*pair),
                                   MAX_INTEGRATION_STEP)
        self._reset_state()
        self.last_joint_states = -math.inf
        self.watchdog_active = False
        self.last_command = None
        self.last_status = None
        self.stale = ()
        self.problem = None

        self.pub_effort = create_publisher(self, Float64MultiArray, 'effort_commands')
        self.pub_state = create_publisher(self, Float64MultiArray, 'hybrid_control_state')
        self.pub_diag = create_publisher(self, DiagnosticArray, '/diagnostics')
        self.source = DescriptionSource(self, p, self._use_model)
        self.create_subscription(JointState, 'joint_states', self._on_joint_states,
                                 INPUT_DEPTH)
        create_side_subscription(self, TwistStamped, INPUTS[VELOCITY], self._on_twist,
                                 INPUT_DEPTH)
        create_side_subscription(self, Float64, INPUTS[FORCE], self._on_force, INPUT_DEPTH)
        create_side_subscription(self, Float64MultiArray, INPUTS[MEASURED],
                                 self._on_constraint_state, INPUT_DEPTH)
        self.watchdog = self.create_timer(1.0 / p['watchdog_rate_hz'], self._on_watchdog)
        self.stall_clock = StallClock(1.0 / p['watchdog_rate_hz'], time.monotonic())
        self.diag_timer = self.create_timer(1.0 / p['diagnostics_rate_hz'],
                                            self._publish_diagnostics)

    def _reset_state(self):
        """Forget what belonged to the previous model (rows, references held, pairing)."""
        self.integral = None
        self.rotation_hold = None
        self.pairing.reset()

    def _use_model(self, chain):
        """Take a chain (``DescriptionSource``); ValueError refuses it, naming the cause."""
        p = self.params
        try:
            model = build_model(chain, p)
        except ConfigurationError as err:
            raise ValueError(str(err)) from None
        model.check_inertia(np.zeros(model.num_joints))
        posture = None
        if not p['hold_start_posture']:
            posture = np.asarray(p['posture'], dtype=float)
            if posture.shape != (model.num_joints,):
                raise ValueError(f'posture has {posture.size} entries for the '
                                 f'{model.num_joints} joints {list(chain.joint_names)}')
        law = HybridForceLaw(model, force_settings(p, chain), posture)
        unlimited = [j for j, v in zip(chain.joint_names, law.settings.effort_limits)
                     if not math.isfinite(v)]
        if unlimited:
            self.get_logger().warning(f'no <limit effort> in the URDF for {unlimited}: their '
                                      'efforts are not clamped')
        self.law, self.chain = law, chain
        self.reader = JointStateReader(chain.joint_names)
        self.frames = LinkFrames(chain.base_link, chain.links)
        self.labels = state_labels(model.constraint.row_names, chain.joint_names)
        self._reset_state()
        self.integral = np.zeros(model.constraint.size)
        if model.constraint.size != 1:
            # A force received for a plane (or before any model) means nothing on a line.
            self.freshness.forget(FORCE)
        self.get_logger().info(
            f'hybrid force controller ready: {model.link} on the {model.constraint.kind} '
            f'(rows {", ".join(model.constraint.row_names)}), joints '
            f'{", ".join(chain.joint_names)}, effort limits '
            f'{[round(v, 6) for v in law.settings.effort_limits]}, kd = '
            f'{p["velocity_gain"]:g} 1/s, ki = {p["force_integral_gain"]:g} 1/s, stale input: '
            f'{p["stale_input"]}, executor {p["executor"]}')

    def _on_parameters_set(self, names):
        if names & set(LAW_PARAMETERS) and self.law is not None:
            self.law = self.law.with_settings(force_settings(self.params, self.chain))
        if names & {'command_timeout', 'stale_input'}:
            self.freshness.timeout = self.params['command_timeout']
            self.step.longest = self.params['command_timeout']
            self.freshness.policy = self.params['stale_input']
        if 'watchdog_rate_hz' in names:
            self.watchdog.timer_period_ns = int(1e9 / self.params['watchdog_rate_hz'])
            self.stall_clock.period = 1.0 / self.params['watchdog_rate_hz']
        if 'diagnostics_rate_hz' in names:
            self.diag_timer.timer_period_ns = int(1e9 / self.params['diagnostics_rate_hz'])

    # Inputs -------------------------------------------------------------------------------

    def _receive(self, index, value, header=None):
        try:
            old = self.freshness.receive(index, value, time.monotonic(),
                                         self.get_clock().now().nanoseconds,
                                         None if header is None else stamp_ns(header))
        except InputError as err:
            self.log.warn(f'{INPUTS[index]} dropped: {err}', key=f'{INPUTS[index]} stamp')
            return
        if old is not None:
            self.log.warn(f'{INPUTS[index]} arrived {old:.3g} s old by its stamp (more than '
                          f'command_timeout {self.freshness.timeout:g} s): it counts as stale',
                          key=f'{INPUTS[index]} old')

    def _on_twist(self, msg):
        topic = INPUTS[VELOCITY]
        if self.chain is None:
            self.log.warn(f'{topic} dropped: no robot_description yet (no base_link to read '
                          'it in)', key=f'{topic} model')
            return
        frame = msg.header.frame_id
        base = self.chain.base_link
        if frame not in ('', base):
            self.log.warn(f'{topic} dropped: frame_id {frame!r} is not base_link {base!r} (or '
                          'empty): the linear velocity must be in base_link axes',
                          key=f'{topic} frame {frame[:64]}')
            return
        t = msg.twist.linear
        try:
            value = read_finite((t.x, t.y, t.z), topic)
        except InputError as err:
            self.log.warn(f'{topic} dropped: {err}', key=f'{topic} value')
            return
        self._receive(VELOCITY, value, msg.header)

    def _on_force(self, msg):
        topic = INPUTS[FORCE]
        if self.law is not None and self.law.size != 1:
            self.log.warn(f'{topic} dropped: a line has two normal rows and no single normal '
                          'to press along; lambda_d = 0 on both', key=f'{topic} line')
            return
        try:
            (value,) = read_finite((msg.data,), topic)
        except InputError as err:
            self.log.warn(f'{topic} dropped: {err}', key=topic)
            return
        self._receive(FORCE, np.array([float(value)]))

    def _on_constraint_state(self, msg):
        if self.law is None:
            return
        labels = msg.layout.dim[0].label.split(',') if msg.layout.dim else []
        names = [f'lambda.{r}' for r in self.law.model.constraint.row_names]
        try:
            missing = [n for n in names + ['stamp'] if n not in labels]
            if missing or len(labels) != len(msg.data):
                raise InputError(f'constraint_state lacks {missing or "a value per label"} '
                                 f'(labels {labels})')
            lam = read_finite([msg.data[labels.index(n)] for n in names],
                              'constraint_state lambda')
            stamp = float(msg.data[labels.index('stamp')])
        except InputError as err:
            self.log.warn(f'constraint_state dropped: {err}', key='constraint_state')
            return
        self._receive(MEASURED, lam)
        self.pairing.add_measurement(stamp if math.isfinite(stamp) else None, lam)

    # Control ------------------------------------------------------------------------------

    def _zero(self, reason):
        self.problem = reason
        self.log.error(f'commanding zero effort: {reason}',
                       key=re.split(r'[-\d\[(]', reason, maxsplit=1)[0])
        if self.law is not None:
            self.pub_effort.publish(float64_array([0.0] * self.law.model.num_joints))

    def _on_joint_states(self, msg):
        mono = time.monotonic()
        self._discount_stall(mono)
        self.last_joint_states = mono
        self.watchdog_active = False
        if self.law is None:
            return  # no model yet: DescriptionSource said once that it waits
        law = self.law
        try:
            q, qdot = self.reader.read(msg)
        except InputError as err:
            self._zero(f'joint_states refused: {err}')
            return
        if qdot is None:
            self._zero('joint_states carries no velocities')
            return
        verdict = self.freshness.judge(mono, stamp_ns(msg.header)
                                       or self.get_clock().now().nanoseconds)
        integrating = law.settings.force_integral_gain > 0.0
        self.stale = stale = tuple((k, a) for k, a in zip(verdict.stale, verdict.stale_ages)
                                   if k != 'constraint_state' or integrating)
        halting = bool(stale) and self.freshness.halts
        v_d, lam_d, lam_m = verdict.values
        if halting:
            v_d = lam_d = None
            self.log.warn(f'halting: stale input {_describe(stale)}: v_d = 0, lambda_d = 0, '
                          'the force integral held (stale_input: halt)', key='stale')
        elif stale:
            self.log.warn(f'stale input {_describe(stale)}: it counts as absent (stale_input: '
                          'zero_task)', key='stale')
        effort = None
        if len(msg.effort) == len(msg.name):
            effort = np.asarray(msg.effort, dtype=float)[
                [list(msg.name).index(j) for j in self.chain.joint_names]]
            if not np.all(np.isfinite(effort)):
                effort = None
        self.pairing.add_state(stamp_seconds(msg.header.stamp),
                               None if effort is None else (q, qdot, effort))
        state_ns = stamp_ns(msg.header)
        step = self.step.update(mono if state_ns is None else state_ns * 1e-9)
        horizon = step if step is not None and self.params['predict_state'] else 0.0
        q_law, qdot_law = q, qdot
        if horizon:
            try:
                q_law, qdot_law = predicted_state(law.model, q, qdot, effort, horizon)
            except (ArithmeticError, ValueError):
                horizon = 0.0
        if self.rotation_hold is None:
            try:
                self.rotation_hold = law.link_rotation(q)
            except (ArithmeticError, ValueError) as err:
                self._zero(f'the link pose cannot be computed: {err}')
                return
            if law.posture is None and self.params['hold_start_posture']:
                self.law = law = HybridForceLaw(law.model, law.settings, q)
        dt, error = self.pairing.take(mono, use=not halting and lam_m is not None)
        size = law.size
        v_d = np.zeros(3) if v_d is None else v_d
        lam_d = np.zeros(size) if lam_d is None else lam_d
        command = law.compute(q_law, qdot_law, lam_d, v_d, self.rotation_hold,
                              force_error=error, force_integral=self.integral, dt=dt)
        self.integral = command.force_integral
        self.last_command = command
        status = HALTED if halting and command.status != HELD else command.status
        self.last_status = status
        if command.status == HELD:
            self._zero(command.message)
        else:
            self.problem = None
            if command.status == SATURATED:
                self.log.warn(f'saturating: {command.message}', key='saturated')
            elif command.status == SINGULAR:
                self.log.warn(command.message, key='singular')
            self.pub_effort.publish(float64_array(command.effort))
        if not self.pub_state.get_subscription_count():
            return
        # The law's own figures (at the predicted state with predict_state); NaN: absent.
        nan = math.nan
        rows = np.full(size, nan)

        def row(values):
            return rows if values is None else np.asarray(values, dtype=float)

        velocity = np.full(3, nan) if command.velocity is None else command.velocity
        tangent = (np.full(3, nan) if command.velocity_desired is None
                   else command.velocity_desired)
        error_r = (nan if command.orientation_error is None
                   else float(np.linalg.norm(command.orientation_error)))
        values = np.concatenate((
            row(command.residual), lam_d, row(command.lambda_command),
            rows if lam_m is None else lam_m, row(command.force_integral), velocity, tangent,
            [float(np.linalg.norm(velocity - tangent)), error_r], command.effort,
            [STATUS_CODES[status],
             nan if self.pairing.state_stamp is None else self.pairing.state_stamp]))
        self.pub_state.publish(float64_array(values.tolist(), self.labels))

    def _on_watchdog(self):
        now = time.monotonic()
        self._discount_stall(now)
        if now - self.last_joint_states <= self.params['command_timeout'] or self.law is None:
            return
        if not self.watchdog_active and self.last_joint_states > -math.inf:
            self.log.warn('joint_states stopped: commanding zero effort')
        self.watchdog_active = True
        self.pub_effort.publish(float64_array([0.0] * self.law.model.num_joints))

    def _discount_stall(self, now):
        stall = self.stall_clock.stall(now, self.params['command_timeout'])
        self.freshness.discount(stall)
        self.last_joint_states += stall

    def _publish_diagnostics(self):
        missing = self.watchdog_active or self.last_joint_states == -math.inf
        command = self.last_command
        stale = [name for name, _ in self.stale]
        if missing:
            stale.insert(0, 'joint_states')
        values = {'stale_inputs': ','.join(stale) or 'none',
                  'stale_input': self.params['stale_input'],
                  'saturating': command is not None and command.status == SATURATED}
        if self.integral is not None:
            values['force_integral'] = ','.join(f'{v:.6g}' for v in self.integral)
        if command is not None and command.lambda_command is not None:
            values['lambda_command'] = ','.join(f'{v:.6g}' for v in command.lambda_command)
        if self.law is None:
            level, text = DiagnosticStatus.WARN, 'waiting for robot_description'
        elif self.problem is not None:
            level, text = DiagnosticStatus.ERROR, f'commanding zero: {self.problem}'
        elif missing:
            level, text = DiagnosticStatus.WARN, 'no joint_states: commanding zero effort'
        elif self.stale and self.freshness.halts:
            level, text = DiagnosticStatus.WARN, f'halted: stale {_describe(self.stale)}'
        elif self.stale:
            level, text = (DiagnosticStatus.WARN,
                           f'stale {_describe(self.stale)}: counted as absent')
        elif command is not None and command.status == SATURATED:
            level, text = DiagnosticStatus.WARN, 'saturating at the effort limits'
        elif command is not None and command.status == SINGULAR:
            level, text = DiagnosticStatus.WARN, 'tasks singular: dropped, the force kept'
        else:
            level, text = DiagnosticStatus.OK, 'running'
        hardware = self.chain.tip_link if self.chain is not None else 'urdf arm'
        array = DiagnosticArray(status=[diagnostic_status(
            f'{self.get_fully_qualified_name()}: hybrid force control', hardware, level, text,
            values)])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(array)

    def on_shutdown(self):
        """Send one zero effort and give it a moment to reach the simulator."""
        if self.law is None:
            return
        self.pub_effort.publish(float64_array([0.0] * self.law.model.num_joints))
        self.pub_effort.wait_for_all_acked(timeout=Duration(seconds=0.5))


main = main_for(HybridForceController, 'hybrid_force_controller')


if __name__ == '__main__':
    main()
