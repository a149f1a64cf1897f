"""``rp_hybrid_controller``: slide the RP arm's end-effector along x = k while pressing on it.

Plumbing around ``robotics2_ros.core.rp_hybrid_control.HybridForceMotionLaw`` (the law and its
derivation: ``docs/hybrid-control.md``), in the namespace of ``rp_simulator``. For every
``joint_states`` message it hands the law the state (``predict_state``: predicted one control
step ahead, where the plant samples what it reports; the newest state only, never a queue of
them), the fresh references and the fresh measured multiplier, and publishes the effort
``[tau1 N m, f2 N]`` on ``effort_commands`` (the topic rp_simulator listens to) and the
labelled ``hybrid_control_state`` for plots.

Inputs (std_msgs/Float64 unless said): ``line_velocity_desired`` (v_d [m/s], the desired
``ydot`` of the end-effector along the line, ``y = q2 sin q1``), ``line_position_reference``
(y_r [m], optional: position feedback while fresh; between two samples the reference moves on
at v_d), ``contact_force_desired`` (lambda_d [N],
the force of the line on the end-effector along +x0, rp_simulator's sign: pressing is < 0),
``constraint_state`` (Float64MultiArray, its ``lambda`` entry is the measured multiplier of the
force feedback: paired with the joint_states the simulator published on the same tick, by its
``stamp`` entry, the header stamp of that joint_states, and so with the state and the effort
``u`` of that tick, it gives the model's force error ``lambda_m - lambda^(q, qdot, u)``,
integrated once per measurement; a constraint_state without a ``stamp`` is not paired: no
force feedback, said once).

Safety rules (``robotics2_ros.ros.input_freshness``, the rule of task_priority_controller):
every input (v_d, y_r, lambda_d, and constraint_state while ``force_integral_gain > 0``) older
than ``command_timeout`` by receipt time is stale.  With ``stale_input: halt`` (default) one
stale input halts the whole command: the law is computed with v_d = 0, lambda_d = 0, no position
reference and the force integral held (gravity compensated, no sliding, no pressing; status
``halted`` in ``hybrid_control_state``, a throttled warning and a /diagnostics WARN naming the
stale inputs and their ages); ``zero_task`` lets only the stale input count as absent (v_d or
lambda_d 0, no position feedback, or the integral held), the others served.  An input never
published counts as absent (v_d and lambda_d 0, no position feedback).  A stall of this
process (a timer and the joint_states callback watch for it) does not age its inputs.
Non-finite desired values are dropped with a throttled warning that names them; huge finite
ones give an effort clamped to ``effort_limits``, reported (``saturated`` in
``hybrid_control_state``, WARN on /diagnostics). A ``joint_states`` the node cannot use (wrong
lengths or names, non-finite, no velocities, ``|q1|`` outside the domain) is answered with zero
effort and a throttled error saying why; so is whatever the law cannot answer.  While
joint_states are missing for longer than ``command_timeout`` (a stall of this process does not
count) a watchdog sends zero effort at ``watchdog_rate_hz``, the plant's own command timeout
answer, sooner: without a state there is nothing to compensate gravity with.  A zero effort
goes out on shutdown.

The pairing reads stamps carried in the messages, not the message info (source timestamps),
which rclpy Jazzy's EventsExecutor cannot pass to a callback (``SystemError: null argument to
internal routine``): the node runs on either executor, the EventsExecutor by default as the
other controllers.
"""

import math
import re
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from robotics2_ros.core.rp_hybrid_control import (
    HELD, HybridForceMotionLaw, HybridSettings, line_coordinates, predicted_state, SATURATED)
from robotics2_ros.ros.control_timing import ControlStep, StallClock
from robotics2_ros.ros.conversions import (
    diagnostic_status, float64_array, InputError, JointStateReader, read_finite, stamp_ns)
from robotics2_ros.ros.force_feedback import stamp_seconds, TickPairing
from robotics2_ros.ros.input_freshness import InputFreshness, STALE_INPUT_POLICIES
from robotics2_ros.ros.parameters import ConfigurationError, declare_parameters, ParameterSpec
from robotics2_ros.ros.rp_parameters import build_model, RP_JOINT_NAMES, rp_model_specs
from robotics2_ros.ros.runtime import (
    create_publisher, create_side_subscription, EXECUTOR_PARAMETER, main_for, ThrottledLog)

#: Depth of every subscription: the newest message only.  Answered in order, a queue of states
#: keeps the loop a whole queue behind the plant once it formed (10 states, 0.1 s at 100 Hz,
#: measured on a loaded machine), and a velocity loop that late (kd x 0.1 s = 2 > pi / 2) is
#: unstable: it oscillated at 0.8 m/s.  Inputs are values, not events: the newest wins too.
INPUT_DEPTH = 1
#: The command of a stale input under ``stale_input: halt``: gravity compensated, no sliding,
#: no pressing (the law's answer to v_d = 0, lambda_d = 0, no position reference).
HALTED = 'halted'
#: Entries of ``hybrid_control_state``; NaN marks an absent one (no fresh position reference
#: or measured lambda). ``status``: 0 ok, 1 saturated, 2 held at zero, 3 halted (a stale input).
#: ``stamp``: the header stamp of the joint_states answered (``sec + 1e-9 nanosec`` [s], as in
#: rp_simulator's constraint_state), so a bag pairs each answer with the tick that applied it.
STATE_LABELS = ('y', 'ydot', 'y_reference', 'ydot_desired', 'y_error', 'ydot_error',
                'lambda_desired', 'lambda_command', 'lambda_measured', 'force_integral',
                'tau1', 'f2', 'status', 'stamp')
STATUS_CODES = {'ok': 0.0, SATURATED: 1.0, HELD: 2.0, HALTED: 3.0}
#: The inputs judged by the freshness rule, in this order.
INPUTS = ('line_velocity_desired', 'line_position_reference', 'contact_force_desired',
          'constraint_state')
VELOCITY, POSITION, FORCE, MEASURED = range(len(INPUTS))
#: Where ``lambda`` sits in an unlabelled constraint_state (rp_simulator's layout).
LAMBDA_INDEX = 2
#: Longest time step [s] the force integral takes at once: after a stall (a loaded machine,
#: a paused simulator) the error of one measurement must not count for the whole gap.
MAX_INTEGRATION_STEP = 0.02


PARAMETERS = rp_model_specs() + [
    ParameterSpec('velocity_gain', 20.0, 'kd, feedback gain on v_d - ydot along the line',
                  unit='1/s', low=0.0, high=1000.0),
    ParameterSpec('position_gain', 100.0,
                  'kp, feedback gain on y_r - y (only while line_position_reference is fresh)',
                  unit='1/s^2', low=0.0, high=100000.0),
    ParameterSpec('force_integral_gain', 20.0,
                  'ki, integral gain of the force feedback on the model force error (lambda '
                  'of constraint_state minus the model lambda); 0 = feed-forward only',
                  unit='1/s', low=0.0, high=1000.0),
    ParameterSpec('force_integral_limit', 20.0, 'bound on the integral force correction',
                  unit='N', low=0.0, high=10000.0),
    ParameterSpec('effort_limits', [20.0, 50.0],
                  'largest tau1 [N m] and f2 [N] in absolute value; larger efforts are '
                  'clamped and reported',
                  unit='N m, N', low=0.0, low_open=True, high=100000.0, length=2),
    ParameterSpec('command_timeout', 0.1,
                  'inputs older than this (by receipt) are stale: line_velocity_desired, '
                  'line_position_reference, contact_force_desired, and constraint_state while '
                  'force_integral_gain > 0; joint_states missing this long start the watchdog',
                  unit='s', low=0.0, low_open=True, high=10.0),
    ParameterSpec('stale_input', 'halt',
                  'what a stale input does: halt (the whole command halted: v_d = 0, lambda_d '
                  '= 0, no position reference, the force integral held) or zero_task (only the '
                  'stale input counts as absent, the others served)',
                  choices=STALE_INPUT_POLICIES),
    ParameterSpec('predict_state', True,
                  'true: the law answers the state predicted one control step ahead (the '
                  'plant applies the effort from the state answered to its next step, where it '
                  'samples the state and the force it reports; the step is the median interval '
                  'of joint_states stamps); false: the state as measured'),
    ParameterSpec('watchdog_rate_hz', 20.0,
                  'rate at which zero efforts are sent while joint_states are missing (a stall '
                  'of the node itself does not count)', unit='Hz',
                  low=0.0, low_open=True, high=1000.0),
    ParameterSpec('diagnostics_rate_hz', 1.0, 'rate of /diagnostics updates', unit='Hz',
                  low=0.0, low_open=True, high=100.0),
    EXECUTOR_PARAMETER,
]


def hybrid_settings(params: dict) -> HybridSettings:
    """Return the law's settings from the node's parameters."""
    return HybridSettings(position_gain=params['position_gain'],
                          velocity_gain=params['velocity_gain'],
                          force_integral_gain=params['force_integral_gain'],
                          force_integral_limit=params['force_integral_limit'],
                          effort_limits=tuple(params['effort_limits']))


def _describe(stale) -> str:
    """'line_velocity_desired (0.35 s old)' for (name, age [s]) pairs, as the rule says it."""
    return ', '.join(f'{n} ({a:.3g} s old)' for n, a in stale)


class RPHybridController(Node):
    """Hybrid force/motion controller of the constrained RP arm."""

    def __init__(self):
        super().__init__('rp_hybrid_controller')
        self.params = declare_parameters(self, PARAMETERS, on_change=self._on_parameters_set)
        p = self.params
        try:
            self.law = HybridForceMotionLaw(build_model(p), hybrid_settings(p))
        except ValueError as err:
            raise ConfigurationError(f'model parameters refused: {err}') from err
        self.reader = JointStateReader(RP_JOINT_NAMES)
        self.log = ThrottledLog(self.get_logger())
        self.freshness = InputFreshness(INPUTS, p['command_timeout'], p['stale_input'])
        self.step = ControlStep(longest=p['command_timeout'])
        self.integral = 0.0
        self.last_joint_states = -math.inf  # monotonic receipt time [s] of the last one
        self.watchdog_active = False
        self.pairing = TickPairing(lambda *pair: self.law.force_error(*pair),
                                   MAX_INTEGRATION_STEP)
        self.last_command = None
        self.last_status = None
        self.stale = ()  # (name, age [s]) of the inputs stale at the last command
        self.problem = None  # why the last joint_states got zero effort, or None

        self.pub_effort = create_publisher(self, Float64MultiArray, 'effort_commands')
        self.pub_state = create_publisher(self, Float64MultiArray, 'hybrid_control_state')
        self.pub_diag = create_publisher(self, DiagnosticArray, '/diagnostics')
        self.create_subscription(JointState, 'joint_states', self._on_joint_states,
                                 INPUT_DEPTH)
        for index in (VELOCITY, POSITION, FORCE):
            create_side_subscription(self, Float64, INPUTS[index],
                                     lambda m, k=index: self._on_scalar(m, k), INPUT_DEPTH)
        create_side_subscription(self, Float64MultiArray, 'constraint_state',
                                 self._on_constraint_state, INPUT_DEPTH)
        self.watchdog = self.create_timer(1.0 / p['watchdog_rate_hz'], self._on_watchdog)
        self.stall_clock = StallClock(1.0 / p['watchdog_rate_hz'], time.monotonic())
        self.diag_timer = self.create_timer(1.0 / p['diagnostics_rate_hz'],
                                            self._publish_diagnostics)
        self.get_logger().info(
            f'rp hybrid controller ready: k = {p["line_x"]:g} m, kd = '
            f'{p["velocity_gain"]:g} 1/s, kp = {p["position_gain"]:g} 1/s^2, ki = '
            f'{p["force_integral_gain"]:g} 1/s, limits {list(p["effort_limits"])}, command '
            f'timeout {p["command_timeout"]:g} s, stale input: {p["stale_input"]}, executor '
            f'{p["executor"]}')

    def _on_parameters_set(self, names):
        if names & {'velocity_gain', 'position_gain', 'force_integral_gain',
                     'force_integral_limit', 'effort_limits'}:
            self.law = self.law.with_settings(hybrid_settings(self.params))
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

    def _receive(self, index, value):
        # Unstamped (Float64, Float64MultiArray): judged by receipt time only.
        self.freshness.receive(index, value, time.monotonic(),
                               self.get_clock().now().nanoseconds)

    def _on_scalar(self, msg, index):
        topic = INPUTS[index]
        try:
            (value,) = read_finite((msg.data,), topic)
        except InputError as err:
            self.log.warn(f'{topic} dropped: {err}', key=topic)
            return
        self._receive(index, float(value))

    def _on_constraint_state(self, msg):
        labels = msg.layout.dim[0].label.split(',') if msg.layout.dim else []
        index = labels.index('lambda') if 'lambda' in labels else LAMBDA_INDEX
        stamp = None
        if 'stamp' in labels and labels.index('stamp') < len(msg.data):
            stamp = msg.data[labels.index('stamp')]
        elif self.law.settings.force_integral_gain > 0.0:
            self.log.warn('constraint_state carries no stamp entry: it cannot be paired with '
                          'its joint_states, no force feedback', key='constraint_state stamp')
        try:
            if len(msg.data) <= index:
                raise InputError(f'constraint_state has {len(msg.data)} entries, no lambda '
                                 f'at index {index}')
            (lam,) = read_finite((msg.data[index],), 'constraint_state lambda')
        except InputError as err:
            self.log.warn(f'constraint_state dropped: {err}', key='constraint_state')
            return
        self._receive(MEASURED, float(lam))
        # lambda is the plant's at the state and under the effort of the joint_states of the
        # same tick, which may arrive before or after it (or be lost: then it is not used).
        self.pairing.add_measurement(stamp, float(lam))

    # Control ------------------------------------------------------------------------------

    def _zero(self, reason):
        self.problem = reason
        # Throttled per kind of problem: the text up to its first number (or list), since the
        # numbers change with every message and two kinds must not hide each other.
        self.log.error(f'commanding zero effort: {reason}',
                       key=re.split(r'[-\d\[(]', reason, maxsplit=1)[0])
        self.pub_effort.publish(float64_array((0.0, 0.0)))

    def _on_joint_states(self, msg):
        mono = time.monotonic()
        # A joint_states queued during a stall of this process may be served before the
        # watchdog timer notices the stall: look here too.
        self._discount_stall(mono)
        self.last_joint_states = mono
        self.watchdog_active = False
        try:
            q, qdot = self.reader.read(msg)
        except InputError as err:
            self._zero(f'joint_states refused: {err}')
            return
        if qdot is None:
            self._zero('joint_states carries no velocities')
            return
        verdict = self.freshness.judge(mono, self.get_clock().now().nanoseconds)
        # The measured lambda matters only where the force feedback uses it.
        integrating = self.law.settings.force_integral_gain > 0.0
        self.stale = stale = tuple((n, a) for n, a in zip(verdict.stale, verdict.stale_ages)
                                   if n != 'constraint_state' or integrating)
        halting = bool(stale) and self.freshness.halts
        v_d, y_r, lam_d, lam_m = verdict.values
        if halting:
            v_d, y_r, lam_d = None, None, None
            self.log.warn(f'halting: stale input {_describe(stale)}: v_d = 0, lambda_d = 0, no '
                          'position reference, the force integral held (stale_input: halt)',
                          key='stale')
        elif stale:
            self.log.warn(f'stale input {_describe(stale)}: it counts as absent (stale_input: '
                          'zero_task)', key='stale')
        effort = list(msg.effort)
        if not (len(effort) == 2 and all(math.isfinite(v) for v in effort)):
            effort = None
        self.pairing.add_state(stamp_seconds(msg.header.stamp),
                               (q, qdot, effort) if effort is not None else None)
        state_ns = stamp_ns(msg.header)
        step = self.step.update(mono if state_ns is None else state_ns * 1e-9)
        horizon = step if step is not None and self.params['predict_state'] else 0.0
        q_law, qdot_law = q, qdot
        if horizon:
            try:
                q_law, qdot_law = predicted_state(self.law.arm, q, qdot, effort, horizon)
            except (ArithmeticError, ValueError):
                horizon = 0.0  # the law judges the state as measured
        # Each measurement is integrated once: joint_states can arrive in bursts with no new
        # constraint_state between them.  A halted command, or one without a fresh measured
        # lambda, holds the integral (the measurement is dropped).
        dt, error = self.pairing.take(mono, use=not halting and lam_m is not None)
        v_d = 0.0 if v_d is None else v_d
        lam_d = 0.0 if lam_d is None else lam_d
        if y_r is not None:
            # y_r is a sample of a trajectory that moves at v_d: between samples it moves on at
            # v_d (a first-order hold).  Held still instead, a publisher slower than this loop
            # or a late sample would pull the arm back by kp v_d x the sample's age (at kp =
            # 100 1/s^2, a 20 ms late sample at 0.2 m/s is a 0.4 m/s^2 pull).
            y_r += v_d * self.freshness.age(POSITION, mono, 0)
        command = self.law.compute(q_law, qdot_law, v_d, lam_d,
                                   position_reference=None if y_r is None else y_r + v_d * horizon,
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
            self.pub_effort.publish(float64_array(command.effort))
        # A fifth of the callback (bench/fig_hybrid.py): on demand only, as the 3R
        # controller's command_residuals.
        if not self.pub_state.get_subscription_count():
            return
        nan = math.nan
        # As measured: the state answered, not the one predicted.
        y, ydot = line_coordinates(q, qdot)
        self.pub_state.publish(float64_array((
            y, ydot, nan if y_r is None else y_r, v_d,
            nan if y_r is None else y_r - y, v_d - ydot, lam_d,
            command.lambda_command, nan if lam_m is None else lam_m, command.force_integral,
            command.effort[0], command.effort[1], STATUS_CODES[status],
            nan if self.pairing.state_stamp is None else self.pairing.state_stamp),
            STATE_LABELS))

    def _on_watchdog(self):
        now = time.monotonic()
        self._discount_stall(now)
        if now - self.last_joint_states <= self.params['command_timeout']:
            return
        if not self.watchdog_active and self.last_joint_states > -math.inf:
            self.log.warn('joint_states stopped: commanding zero effort')
        self.watchdog_active = True
        self.pub_effort.publish(float64_array((0.0, 0.0)))

    def _discount_stall(self, now):
        """Age nothing received before a stall of this process (``StallClock.stall``)."""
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
                  'force_integral': float(self.integral),
                  'saturating': command is not None and command.status == SATURATED}
        if command is not None:
            values.update(y=float(command.y), ydot=float(command.ydot),
                          lambda_command=float(command.lambda_command))
        if self.problem is not None:
            level, text = DiagnosticStatus.ERROR, f'commanding zero: {self.problem}'
        elif missing:
            level, text = DiagnosticStatus.WARN, 'no joint_states: commanding zero effort'
        elif self.stale and self.freshness.halts:
            level, text = DiagnosticStatus.WARN, f'halted: stale {_describe(self.stale)}'
        elif self.stale:
            level, text = (DiagnosticStatus.WARN,
                           f'stale {_describe(self.stale)}: counted as absent')
        elif command is not None and command.status == SATURATED:
            level, text = DiagnosticStatus.WARN, 'saturating at effort_limits'
        else:
            level, text = DiagnosticStatus.OK, 'running'
        array = DiagnosticArray(status=[diagnostic_status(
            f'{self.get_fully_qualified_name()}: hybrid control', 'rp_arm', level, text,
            values)])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(array)

    def on_shutdown(self):
        """Send one zero effort and give it a moment to reach the simulator."""
        self.pub_effort.publish(float64_array((0.0, 0.0)))
        self.pub_effort.wait_for_all_acked(timeout=Duration(seconds=0.5))


main = main_for(RPHybridController, 'rp_hybrid_controller')


if __name__ == '__main__':
    main()
