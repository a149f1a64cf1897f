"""``rp_simulator``: the RP arm with its end-effector on the line x = k, integrated in real time.

A thin node over ``robotics2_ros.core.rp_dynamics`` (the model) and
``robotics2_ros.core.rp_integration`` (the fixed-step integrator with drift control); every
formula lives there.

Timing
    A timer on the steady (wall) clock fires at ``publish_rate_hz``.  Each tick advances the
    simulated time by the wall time elapsed since the previous tick times ``real_time_factor``,
    as a whole number of ``dt`` steps; the fraction of a step left over is carried to the next
    tick.  The integration of one tick may use at most ``COMPUTE_BUDGET_FRACTION`` of the tick
    period of wall time: steps that do not fit are dropped (not carried), so a stall (a slow
    machine, a debugger, SIGSTOP) never makes the node spend ticks catching up.  The dropped
    simulated time is reported on ``/diagnostics`` (``lag``, WARN while it grows) together
    with the real-time factor achieved.  ``real_time_factor = 0`` means as fast as possible:
    every tick integrates for the whole budget, and the node still publishes once per tick,
    i.e. at ``publish_rate_hz`` of wall time.  The effort is sampled once per tick (by its
    receipt time) and held over the tick's steps.  A tick later than ``command_timeout`` means
    this process did not run (descheduled on a loaded machine, SIGSTOP): it integrates one
    period only.  Integrating the whole gap on one effort would run the plant open loop on a
    command computed for a state long gone (an effort is an acceleration command: 0.135 s of
    it once carried the RP arm 0.1 m/s off its controller's v_d).  The rest of the gap is
    dropped (``lag``), and the effort does not age by it, as a controller's inputs do not age
    by a stall of the controller.

Stamps
    With ``publish_clock`` true the node publishes rosgraph_msgs/Clock on ``/clock`` with the
    simulated time (0 at start-up, never reset, frozen while paused or faulted) and stamps
    ``joint_states`` with it, so nodes started with ``use_sim_time:=true`` see one consistent
    time.  With ``publish_clock`` false the stamps are the node's clock (system time) when the
    message is built.  Either way the stamps never decrease (a backward clock step is held).

Published data
    ``joint_states``: names ``rp_joint1``, ``rp_joint2``; position ``(q1 [rad], q2 [m])``,
    velocity ``(q1dot [rad/s], q2dot [m/s])`` and effort = the applied ``u = (tau1 [N m],
    f2 [N])`` (zero once the command timed out).  ``constraint_state`` (labels
    ``h,a_qdot,lambda,kinetic_energy,stamp``): ``h(q) = q2 cos q1 - k`` [m], ``A(q) qdot``
    [m/s], the multiplier ``lambda`` [N] of the exact constrained dynamics at the published
    state under the published effort (without the Baumgarte terms, which only steer the
    numerical drift), the kinetic energy [J], and the header stamp of the joint_states of the
    same tick (``sec + 1e-9 nanosec`` [s]): a subscriber pairs the two by it, with any executor
    (rclpy's EventsExecutor cannot pass the message info that would pair them otherwise).

Faults
    If a step leaves the domain where the constrained dynamics is defined (the core raises
    ``ConstraintDomainError``, near ``|q1| = pi/2`` or for a non-finite state) the node keeps
    the last valid state, stops integrating and stops publishing ``joint_states`` and
    ``constraint_state`` (so no NaN ever goes out), logs one ERROR and reports ERROR on
    ``/diagnostics`` until ``~/reset``.  Services, parameters and ``/clock`` keep working.

Services
    ``~/reset`` (std_srvs/Trigger): back to the consistent state of ``initial_q1`` and
    ``initial_q1_rate`` (their current values), zero effort until a new command arrives,
    fault cleared; the pause state and the simulated clock are kept.
    ``~/pause`` (std_srvs/SetBool): true pauses (the state is held and still published),
    false resumes without catching up on the paused time.
"""

import math

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from robotics2_ros.ros.parameters import ConfigurationError, declare_parameters, ParameterSpec
from robotics2_ros.ros.runtime import create_publisher, executor_parameter, main_for
from robotics2_ros.ros.conversions import float64_array, InputError, read_array
from robotics2_ros.ros.plant_node import FixedStepPlant, plant_timing_specs
from robotics2_ros.ros.urdf_generator import rp_arm_urdf
from robotics2_ros.core.rp_dynamics import ConstraintDomainError, Q1_LIMIT, RPArm
from robotics2_ros.ros.rp_parameters import build_model, RP_JOINT_NAMES, rp_model_specs
from robotics2_ros.ros.visualization import (
    MarkerGate, marker_specs, publish_robot_description, rp_arm_markers)
from robotics2_ros.core.rp_integration import (
    consistent_initial_state, DEFAULT_BAUMGARTE_ALPHA, DEFAULT_BAUMGARTE_BETA, INTEGRATORS,
    RPIntegrator, Stabilization, STABILIZATION_MODES)

QOS_DEPTH = 10
JOINT_NAMES = RP_JOINT_NAMES
CONSTRAINT_LABELS = ('h', 'a_qdot', 'lambda', 'kinetic_energy', 'stamp')

def _exactly_printed_bound(limit):
    """Return the largest float ``<= limit`` that the parameter range text prints exactly.

    ``ParameterSpec.accepted`` writes bounds with ``:g`` (6 significant digits), and the
    descriptor, ``ros2 param describe`` and the README show that text: the core's own
    ``Q1_LIMIT = pi/2 - 1e-6 = 1.5707953...`` would print as 1.5708, a value the core refuses.
    """
    decimals = 5 - math.floor(math.log10(limit))
    return math.floor(limit * 10 ** decimals) / 10 ** decimals


#: Accepted ``|initial_q1|`` [rad]: the core's domain ``|q1| <= Q1_LIMIT``, rounded down to the
#: 6 significant digits of the range text, so that the documented bound is itself accepted.
INITIAL_Q1_LIMIT = _exactly_printed_bound(Q1_LIMIT)

PARAMETERS = rp_model_specs() + [
    ParameterSpec('dt', 0.001, 'integration step', unit='s', low=0.0, low_open=True,
                  high=0.1, read_only=True),
    ParameterSpec('integrator', 'rk4', 'fixed-step integration scheme', choices=INTEGRATORS,
                  read_only=True),
    ParameterSpec('stabilization', 'projection', 'constraint-drift control',
                  choices=STABILIZATION_MODES, read_only=True),
    ParameterSpec('baumgarte_alpha', DEFAULT_BAUMGARTE_ALPHA,
                  'Baumgarte damping alpha (stabilization baumgarte only)', unit='1/s',
                  low=0.0, low_open=True, read_only=True),
    ParameterSpec('baumgarte_beta', DEFAULT_BAUMGARTE_BETA,
                  'Baumgarte stiffness beta (stabilization baumgarte only)', unit='1/s',
                  low=0.0, low_open=True, read_only=True),
    ParameterSpec('initial_q1', 0.0,
                  'start (and ~/reset) angle of joint 1; q2 = k / cos q1 follows from h = 0',
                  unit='rad', low=-INITIAL_Q1_LIMIT, high=INITIAL_Q1_LIMIT),
    ParameterSpec('initial_q1_rate', 0.0,
                  'start (and ~/reset) rate of joint 1; q2dot follows from A qdot = 0',
                  unit='rad/s'),
] + plant_timing_specs() + [
    ParameterSpec('frame_id', 'base_link', 'frame of markers (the arm base frame)'),
] + marker_specs() + [executor_parameter('single_threaded')]


def build_integrator(arm: RPArm, values: dict) -> RPIntegrator:
    """Return the core's ``RPIntegrator`` of ``arm`` for the parameter values (ValueError)."""
    stabilization = Stabilization(values['stabilization'], values['baumgarte_alpha'],
                                  values['baumgarte_beta'])
    return RPIntegrator(arm, values['dt'], values['integrator'], stabilization)


def initial_state(arm: RPArm, values: dict) -> tuple:
    """Return the consistent start state ``(q1, q2, q1dot, q2dot)`` for the parameter values."""
    return consistent_initial_state(arm, values['initial_q1'], values['initial_q1_rate'])


def check_configuration(values: dict):
    """Return why the core refuses the parameter values taken together, or None."""
    try:
        arm = build_model(values)
    except ValueError as err:
        return f'model parameters refused: {err}'
    try:
        build_integrator(arm, values)
    except ValueError as err:
        return f'dt, integrator, stabilization, baumgarte_alpha, baumgarte_beta refused: {err}'
    try:
        initial_state(arm, values)
    except ValueError as err:  # ConstraintDomainError is a ValueError too
        return f'initial_q1, initial_q1_rate refused: {err}'
    return None


class RPSimulator(FixedStepPlant):
    """Real-time plant of the constrained RP arm: effort in, joint_states out."""

    FAULT_TEXT = 'state left the valid domain, integration stopped (~/reset)'
    FAULT_CLEARED = ', domain error cleared'

    def __init__(self):
        super().__init__('rp_simulator')
        params = declare_parameters(self, PARAMETERS, on_change=self._on_parameters_set)
        # The core's joint checks involve read-only parameters and initial_q1(_rate), whose
        # ranges keep them valid at run time: one start-up check here, naming the parameters.
        reason = check_configuration(params)
        if reason:
            raise ConfigurationError(reason)
        p = params
        self.arm = build_model(p)
        self.integrator = build_integrator(self.arm, p)
        self.dt = self.integrator.dt
        self.state = initial_state(self.arm, p)
        self.start_plant(p, self.dt, (0.0, 0.0), 'rp_arm')

        self.pub_joints = create_publisher(self, JointState, 'joint_states')
        self.pub_constraint = create_publisher(self, Float64MultiArray, 'constraint_state')
        self.pub_markers = create_publisher(self, MarkerArray, 'markers')
        self.markers = MarkerGate(p['markers_rate_hz'])
        self.pub_description = publish_robot_description(self, rp_arm_urdf(self.arm.params))
        self.create_subscription(Float64MultiArray, 'effort_commands', self._on_command,
                                 QOS_DEPTH)
        self.get_logger().info(
            f'rp simulator ready: k = {p["line_x"]:g} m, {p["integrator"]} with '
            f'{p["stabilization"]}, dt = {self.dt:g} s, real-time factor '
            f'{p["real_time_factor"]:g}, publishing at {p["publish_rate_hz"]:g} Hz from '
            f'q = ({self.state[0]:g} rad, {self.state[1]:g} m)')

    # ------------------------------------------------------------- callbacks
    def _on_parameters_set(self, names):
        if 'publish_rate_hz' in names:
            self.set_publish_rate(self.params['publish_rate_hz'])
        if 'markers_rate_hz' in names:
            self.markers.set_rate(self.params['markers_rate_hz'])

    def _on_command(self, msg):
        try:
            tau1, f2 = read_array(msg, 2, 'effort_commands [tau1, f2]')
        except InputError as err:
            kind = 'length' if len(msg.data) != 2 else 'value'
            self.log.warn(message=f'effort command dropped: {err}', key=f'effort_{kind}')
            return
        self.receive_command((float(tau1), float(f2)))

    def reset_state(self):
        """Go back to the consistent state of initial_q1 and initial_q1_rate (ValueError)."""
        state = initial_state(self.arm, self.params)
        self.state = state
        return (f'reset to q = ({state[0]:g} rad, {state[1]:g} m), '
                f'qdot = ({state[2]:g} rad/s, {state[3]:g} m/s)')

    # ------------------------------------------------------------ simulation
    def integrate(self, count):
        """Integrate ``count`` steps; return how many (fewer: the fault was entered)."""
        start = self.state
        try:
            self.state = self.integrator.run(start, self.applied, count)
        except ConstraintDomainError:
            return self._replay(start, count)
        return count

    def _replay(self, start, count):
        """Redo a failed chunk step by step: keep the last valid state, enter the fault."""
        self.state = start
        for done in range(count):
            try:
                self.state = self.integrator.step(self.state, self.applied)
            except ConstraintDomainError as err:
                self.enter_fault(str(err))
                return done
        return count

    def constraint_values(self):
        """Return ``[h, A qdot, lambda, T]`` at the current state under the applied effort."""
        q1, q2, dq1, dq2 = self.state
        q, qdot = (q1, q2), (dq1, dq2)
        a_qdot = float(self.arm.constraint_jacobian(q)[0] @ qdot)
        lam = self.arm.acceleration(q1, q2, dq1, dq2, *self.applied)[2]
        return [self.arm.constraint(q), a_qdot, float(lam), self.arm.kinetic_energy(q, qdot)]

    def state_values(self):
        """Return ``(q1, q2, q1dot, q2dot)``."""
        return self.state

    def publish_state(self, values):
        """Publish joint_states, constraint_state (``values`` and the stamp), the markers."""
        msg = JointState()
        msg.header.stamp = self.stamp()
        msg.name = list(JOINT_NAMES)
        msg.position = [float(self.state[0]), float(self.state[1])]
        msg.velocity = [float(self.state[2]), float(self.state[3])]
        msg.effort = [float(v) for v in self.applied]
        self.pub_joints.publish(msg)
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self.pub_constraint.publish(float64_array(values + [stamp], CONSTRAINT_LABELS))
        if self.markers.due():
            # The line's force on the end-effector is (lambda, 0): normal to x = k.
            self.pub_markers.publish(rp_arm_markers(
                self.arm.end_effector_position(self.state[:2]), self.arm.params.line_x,
                (values[2], 0.0), msg.header.stamp, self.params['frame_id']))

    # ----------------------------------------------------------- diagnostics
    def diagnostic_values(self):
        """Return the last constraint_state by label."""
        return dict(zip(CONSTRAINT_LABELS, self.last_values or ()))

    def diagnostic_settings(self):
        """Return the integrator and the drift control."""
        return {'integrator': self.integrator.integrator,
                'stabilization': self.integrator.stabilization.mode}


main = main_for(RPSimulator, 'rp_simulator')


if __name__ == '__main__':
    main()
