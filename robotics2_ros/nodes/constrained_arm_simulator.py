"""``constrained_arm_simulator``: a URDF arm whose link is held on a plane or a line, in real time.

A thin node over ``robotics2_ros.core.constrained`` (the model, the ``A_B^#`` elimination and
the RK4 integrator with drift control); every formula lives there.  The arm is a chain of
``robot_description`` (the parameter, else the transient-local topic; ``base_link``,
``tip_link``), its dynamics the URDF's inertias under ``gravity``; ``constraint.*`` hold the
origin of ``constraint.link`` (default tip_link) on a plane or a line
(``robotics2_ros.ros.constraint_parameters``).  Vectors are in base_link axes.

Timing, stamps, services
    As ``rp_simulator`` (both are ``robotics2_ros.ros.plant_node.FixedStepPlant``, timed by
    ``robotics2_ros.ros.plant_timing``): a steady-clock timer at
    ``publish_rate_hz`` advances the simulated time by the wall time elapsed times
    ``real_time_factor`` in whole steps of ``dt`` (0: as fast as possible), within half a tick
    period of compute; steps that do not fit are dropped and reported as ``lag``.  The effort
    is sampled once per tick (an effort older than ``command_timeout`` by receipt time counts
    as zero) and held over the tick's steps; a tick later than ``command_timeout`` is a stall
    of this process: one period is integrated, the rest dropped, and the effort does not age
    by it.  ``publish_clock`` true: ``/clock`` carries the simulated time (0 at start-up,
    frozen while paused or faulted) and stamps ``joint_states``.  ``~/pause``
    (std_srvs/SetBool) holds the state (still published) and resumes without catching up;
    ``~/reset`` (std_srvs/Trigger) goes back to the initial state, zero effort until a new
    command, fault cleared, the clock kept.

Initial state
    ``initial_positions`` (chain order; not given: the mid-point of each joint's URDF limits,
    0 for a joint without limits) and ``initial_velocities`` (not given: zeros), projected
    onto the constraint (``h = 0`` and ``A qdot = 0``, the least moves in the kinetic-energy
    metric), at start-up and at each ``~/reset``; the log says how far the projection moved
    them.

Refused at start-up (exit 2, one ERROR naming the cause)
    A singular mass matrix (a chain link without inertia: the joints whose links are
    massless are named), a normal or direction of zero length, an initial state that cannot
    be put on the constraint (a surface out of reach), a ``constraint.link`` off the chain,
    initial values of the wrong length.  A description from the topic is refused the same way
    (logged; the node keeps waiting or keeps its model); one accepted later replaces the model
    and starts again from the initial state.  Before the first, nothing is published but
    STALE on ``/diagnostics``.

Published data
    ``joint_states``: the chain's joints, position [rad or m], velocity and effort = the
    applied effort (zero once timed out).  ``constraint_state``: ``h.<row>`` [m],
    ``hdot.<row>`` [m/s], ``lambda.<row>`` [N] (the exact multiplier at the published state
    under the published effort, without drift-control terms; > 0 pushes the link along the
    row), ``kinetic_energy`` and ``potential_energy`` [J] (gravity's, zero at the URDF root's
    origin), and ``stamp``, the header stamp of the joint_states of the same tick
    (``sec + 1e-9 nanosec`` [s]), by which a subscriber pairs the two.  Rows: ``normal`` for a
    plane, ``normal_1, normal_2`` for a line.  ``markers``: the chain, the plane (a thin box)
    or the line, and the force arrow.

Bad input and faults
    An effort command of the wrong length or with a non-finite value is dropped with a
    throttled warning naming the problem (the previous command is kept, and ages).  A step
    that fails (the core refuses it, or the state is no longer finite: an effort of 1e308)
    keeps the last valid state, stops integrating and publishing the state (so nothing
    non-finite goes out), logs one ERROR and reports ERROR on ``/diagnostics`` until
    ``~/reset``.
"""

import time

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from robotics2_ros.core.constrained.dynamics import constrained_acceleration
from robotics2_ros.core.constrained.integration import (
    ConstrainedIntegrator, ProjectionError, STABILIZATION_MODES)
from robotics2_ros.ros.arm_model import DescriptionSource, urdf_specs
from robotics2_ros.ros.constraint_parameters import (
    build_constraint, build_model, constraint_specs, constraint_state_labels)
from robotics2_ros.ros.conversions import float64_array, InputError, read_array
from robotics2_ros.ros.parameters import (
    ConfigurationError, declare_parameters, given_names, ParameterSpec)
from robotics2_ros.ros.plant_node import FixedStepPlant, plant_timing_specs
from robotics2_ros.ros.runtime import create_publisher, executor_parameter, main_for
from robotics2_ros.ros.visualization import (
    constraint_markers, marker_specs, MarkerGate, publish_robot_description, serial_arm_markers)

QOS_DEPTH = 10
INITIAL_NAMES = ('initial_positions', 'initial_velocities')

PARAMETERS = urdf_specs() + constraint_specs() + [
    ParameterSpec('initial_positions', [0.0],
                  'start (and ~/reset) positions of the chain joints, base to tip, projected '
                  'onto the constraint; not given: the mid-point of each joint range of the '
                  'URDF (0 without limits)', unit='rad or m'),
    ParameterSpec('initial_velocities', [0.0],
                  'start (and ~/reset) joint velocities, projected onto A qdot = 0; not '
                  'given: zeros', unit='rad/s or m/s'),
    ParameterSpec('dt', 0.001, 'integration step (RK4)', unit='s', low=0.0, low_open=True,
                  high=0.1, read_only=True),
    ParameterSpec('stabilization', 'projection', 'constraint-drift control',
                  choices=STABILIZATION_MODES, read_only=True),
    ParameterSpec('baumgarte_alpha', 10.0,
                  'Baumgarte damping alpha (stabilization baumgarte only)', unit='1/s',
                  low=0.0, low_open=True, read_only=True),
    ParameterSpec('baumgarte_beta', 10.0,
                  'Baumgarte stiffness beta (stabilization baumgarte only)', unit='1/s',
                  low=0.0, low_open=True, read_only=True),
] + plant_timing_specs() + [
    ParameterSpec('frame_id', '', 'frame of markers; empty: base_link'),
] + marker_specs() + [executor_parameter('single_threaded')]


def mid_positions(chain) -> np.ndarray:
    """Return the mid-point of each chain joint's URDF limits (0 where it has none)."""
    return np.array([0.5 * (limit.min_position + limit.max_position)
                     if limit.has_position_limits else 0.0 for limit in chain.limits])


class ConstrainedArmSimulator(FixedStepPlant):
    """Real-time plant of a URDF arm held on a plane or a line: effort in, joint_states out."""

    def __init__(self):
        super().__init__('constrained_arm_simulator')
        self.chain = None           # UrdfChain, once a description is accepted
        params = declare_parameters(self, PARAMETERS, self._cross_check, self._on_change)
        given = given_names(self)
        self.initial_given = {name: name in given for name in INITIAL_NAMES}
        self.start_plant(params, params['dt'], None, '')
        self.pub_joints = create_publisher(self, JointState, 'joint_states')
        self.pub_constraint = create_publisher(self, Float64MultiArray, 'constraint_state')
        self.pub_markers = create_publisher(self, MarkerArray, 'markers')
        self.markers = MarkerGate(params['markers_rate_hz'])
        self.source = DescriptionSource(self, params, self._on_model)
        if params['robot_description']:
            self.pub_description = publish_robot_description(self, params['robot_description'])
        self.create_subscription(Float64MultiArray, 'effort_commands', self._on_command,
                                 QOS_DEPTH)

    # ------------------------------------------------------------------ model
    def plant_ready(self):
        """Tell whether a description was accepted."""
        return self.chain is not None

    def _on_model(self, chain):
        """Take a chain (raises ValueError naming the cause to refuse it)."""
        p = self.params
        try:
            model = build_model(chain, p)
        except ConfigurationError as err:
            raise ValueError(str(err)) from None
        integrator = ConstrainedIntegrator(model, p['dt'], p['stabilization'],
                                           (p['baumgarte_alpha'], p['baumgarte_beta']))
        q, qdot = self._initial_state(chain, model, integrator)
        self.chain, self.model, self.integrator = chain, model, integrator
        self.labels = constraint_state_labels(model.constraint)
        self.hardware_id = chain.tip_link
        self.q, self.qdot = q, qdot
        self.zero_effort = np.zeros(q.size)
        self.clear_command()
        self.fault = None
        self.clock.restart(time.monotonic())  # the wait for a description is no lag
        c = model.constraint
        vector = c.rows[0] if c.kind == 'plane' else c.direction
        self.get_logger().info(
            f'constrained arm simulator ready: chain {chain.base_link} -> {chain.tip_link} '
            f'({", ".join(chain.joint_names)}), {model.link} held on the {c.kind} through '
            f'{c.point.tolist()} m along {vector.tolist()}, RK4 with {p["stabilization"]}, '
            f'dt = {p["dt"]:g} s, real-time factor {p["real_time_factor"]:g}, publishing at '
            f'{p["publish_rate_hz"]:g} Hz from q = {q.tolist()}')

    def _initial_state(self, chain, model, integrator):
        """Return the initial state put on the constraint (ValueError naming the cause)."""
        p, n = self.params, len(chain.joint_names)
        start = {'initial_positions': mid_positions(chain),
                 'initial_velocities': np.zeros(n)}
        for name in INITIAL_NAMES:
            if self.initial_given[name]:
                start[name] = np.array(p[name], dtype=float)
            if start[name].shape != (n,):
                raise ValueError(f'{name} has {start[name].size} entries, expected {n} (one '
                                 f'per joint of the chain: {", ".join(chain.joint_names)})')
        q0, qdot0 = start['initial_positions'], start['initial_velocities']
        model.check_inertia(q0)
        residual = float(np.max(np.abs(model.position_terms(q0).residual)))
        try:
            q, qdot = integrator.project(q0, qdot0)
        except ProjectionError as err:
            raise ValueError(f'the initial state q = {q0.tolist()} cannot be put on the '
                             f'{model.constraint.kind} of constraint.*: {err}') from None
        moved = np.abs(q - q0)
        self.get_logger().info(
            f'initial state projected onto the {model.constraint.kind}: |h| {residual:.3g} m '
            f'-> {float(np.max(np.abs(model.position_terms(q).residual))):.3g} m; q moved by '
            f'{float(np.max(moved)):.3g} at most ({chain.joint_names[int(np.argmax(moved))]}), '
            f'qdot by {float(np.max(np.abs(qdot - qdot0))):.3g} at most')
        return q, qdot

    def reset_state(self):
        """Go back to the initial state (ValueError: it cannot be put on the constraint)."""
        if self.chain is None:
            raise ValueError('no robot_description yet')
        self.q, self.qdot = self._initial_state(self.chain, self.model, self.integrator)
        return f'reset to q = {self.q.tolist()}, qdot = {self.qdot.tolist()}'

    # -------------------------------------------------------------- callbacks
    def _cross_check(self, values):
        try:
            build_constraint(values)  # read-only: in effect a start-up check
        except ConfigurationError as err:
            return str(err)
        if self.chain is None:
            return None  # the rest is checked against the chain when it arrives
        n = len(self.chain.joint_names)
        for name in INITIAL_NAMES:
            given = self.initial_given[name] or values[name] != self.params[name]
            if given and len(values[name]) != n:
                return (f'{name} has {len(values[name])} entries, expected {n} (one per joint '
                        f'of the chain: {", ".join(self.chain.joint_names)})')
        return None

    def _on_change(self, names):
        if 'publish_rate_hz' in names:
            self.set_publish_rate(self.params['publish_rate_hz'])
        if 'markers_rate_hz' in names:
            self.markers.set_rate(self.params['markers_rate_hz'])
        for name in INITIAL_NAMES:
            if name in names:
                self.initial_given[name] = True  # ~/reset goes there from now on

    def _on_command(self, msg):
        if self.chain is None:
            self.log.warn('effort command dropped: no robot_description yet', key='effort_model')
            return
        n = self.zero_effort.size
        try:
            effort = read_array(msg, n, 'effort_commands')
        except InputError as err:
            kind = 'length' if len(msg.data) != n else 'value'
            self.log.warn(f'effort command dropped: {err} (the previous command is kept)',
                          key=f'effort_{kind}')
            return
        self.receive_command(effort)

    # ------------------------------------------------------------- simulation
    def integrate(self, count):
        """Integrate ``count`` steps; return how many (fewer: the fault was entered)."""
        q, qdot, effort = self.q, self.qdot, self.applied
        reason, done = None, 0
        # An overflow shows as a non-finite state or a refused step, reported below.
        with np.errstate(all='ignore'):
            while done < count:
                try:
                    q_next, qdot_next = self.integrator.step(q, qdot, effort)
                except (ArithmeticError, ValueError) as err:  # ProjectionError, singular A
                    reason = str(err)
                    break
                if not (np.all(np.isfinite(q_next)) and np.all(np.isfinite(qdot_next))):
                    reason = 'the step gave a non-finite state'
                    break
                q, qdot = q_next, qdot_next
                done += 1
        self.q, self.qdot = q, qdot
        if reason is not None:
            self.enter_fault(reason, done)
        return done

    def constraint_values(self):
        """Return h, hdot, lambda per row, T and U at the state under the applied effort."""
        with np.errstate(all='ignore'):
            terms = self.model.terms(self.q, self.qdot)
            _, lam = constrained_acceleration(terms, self.applied)
            return (terms.residual.tolist() + terms.rate.tolist() + lam.tolist()
                    + [self.model.kinetic_energy(self.q, self.qdot),
                       self.model.potential_energy(self.q)])

    def state_values(self):
        """Return the positions and velocities."""
        return self.q.tolist() + self.qdot.tolist()

    def publish_state(self, values):
        """Publish joint_states, constraint_state (``values`` and the stamp), the markers."""
        msg = JointState()
        msg.header.stamp = self.stamp()
        msg.name = list(self.chain.joint_names)
        msg.position = self.q.tolist()
        msg.velocity = self.qdot.tolist()
        msg.effort = self.applied.tolist()
        self.pub_joints.publish(msg)
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self.pub_constraint.publish(float64_array(values + [stamp], self.labels))
        if self.markers.due():
            self._publish_markers(values, msg.header.stamp)

    def _publish_markers(self, values, stamp):
        chain, model = self.chain, self.model
        origins = chain.arm.kinematics(self.q, chain.links, checked=True,
                                       jacobians=False).positions
        frame_id = self.params['frame_id'] or chain.base_link
        size = model.constraint.size
        force = model.constraint.rows.T @ np.array(values[2 * size:3 * size])
        array = serial_arm_markers([origins[link] for link in chain.links], (), 0, stamp,
                                   frame_id)
        array.markers += constraint_markers(model.constraint, origins[model.link], force, stamp,
                                            frame_id)
        self.pub_markers.publish(array)

    # ------------------------------------------------------------ diagnostics
    def diagnostic_values(self):
        """Return the last constraint_state by label."""
        return dict(zip(self.labels, self.last_values or ()))

    def diagnostic_settings(self):
        """Return the drift control."""
        return {'stabilization': self.params['stabilization']}


main = main_for(ConstrainedArmSimulator, 'constrained_arm_simulator')


if __name__ == '__main__':
    main()
