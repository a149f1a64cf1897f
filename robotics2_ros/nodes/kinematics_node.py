"""``kinematics_node``: task values, task errors and singularity monitoring of an arm.

``arm_model: planar`` (the default) is the planar arm described below.  ``arm_model: urdf``
is any serial arm from its URDF (``robotics2_ros.ros.arm_model.DescriptionSource``: the
``robot_description`` parameter, else the transient-local topic; the node answers nothing
until it has a valid model, and a later invalid description leaves the old one in place).
There joint_states are read by the chain's joint names, the tasks are the spatial ones
(``robotics2_ros.core.tasks.spatial``), ``ee_position`` is the origin of tip_link (x, y, z),
and every output is in base_link axes with frame_id base_link.  References:
geometry_msgs/PoseStamped for pose, position and orientation, with header.frame_id empty or
base_link (base axes) or another link of the chain (that link's frame, placed at the first
joint_states after the reference arrives); any other frame is refused with a throttled warning
naming it.  position_x/y/z take std_msgs/Float64 (base axes); a posture's reference is its
``reference_positions``.  Errors: the position difference and the rotation vector of
R_ref R^T, base axes.  Flags and margins per level as for any planar stack below; markers: a
LINE_STRIP through the chain's link origins and the axes of every task link.

The arm and its task stack come from parameters (``robotics2_ros.ros.stack_parameters``; the
default is the exercise's: end-effector position, then the height of the tip of link 2).  For
every ``joint_states`` message it publishes, stamped with the input stamp: the end-effector
position (tip of link n), the task values and the task errors (reference minus actual,
labelled ``<task>.<component>``), the singularity flags and margins, and, at
``diagnostics_rate_hz`` or at once when the level changes, a DiagnosticArray on /diagnostics:
OK, WARN when a margin is below ``warn_threshold``, ERROR when a flag is raised (margin below
``singular_threshold``).

Flags and margins: for the exercise's stack, the exercise's five flags and four margins (see
``robotics2_ros.core.singularity``; det J_E, in (m/rad)^3, is published but never
thresholded).  For any other stack, per level ``<task>.singular`` (the task alone lost rank)
and ``<task>.algorithmic`` (it has full rank, its projection on the null space of the levels
above does not), with the margins ``<task>.sigma`` and ``<task>.sigma_projected``.

Hysteresis: a level goes up at once, but comes down only when the margins clear the thresholds
multiplied by ``hysteresis_factor`` (1.2: a margin must exceed 1.2 warn_threshold to leave
WARN), so a margin hovering at a threshold changes the level once, not at every crossing.

The exercise's algorithmic case (third link vertical, first two links aligned) is computed only
for its own arm and pair (3 joints, height of the tip of link 2); any other pair reports case 0.
A level that has no null-space authority at any configuration (the height of the end
effector's own link under the end-effector task) is degenerate everywhere: the node says so
once at start-up and raises no algorithmic flag for it.
"""


from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray
from visualization_msgs.msg import MarkerArray

from robotics2_ros.core.singularity import (
    analyze, analyze_levels, exercise_case_applies, FLAG_LABELS, level_flag_labels,
    level_margin_labels, levels_with_authority, MARGIN_LABELS)
from robotics2_ros.core.tasks.planar import is_exercise_stack, LinkTipPosition
from robotics2_ros.ros.arm_model import DescriptionSource, URDF
from robotics2_ros.ros.arm_parameters import check_arm_geometry
from robotics2_ros.ros.conversions import (
    diagnostic_status, float64_array, InputError, JointStateReader, read_finite, uint8_array)
from robotics2_ros.ros.link_frames import LinkFrames, pose_in_base, read_pose
from robotics2_ros.ros.parameters import declare_parameters, given_names, ParameterSpec
from robotics2_ros.ros.runtime import (
    create_publisher, create_side_subscription, EXECUTOR_PARAMETER, main_for, ThrottledLog)
from robotics2_ros.ros.stack_parameters import (
    build_spatial_stack, build_stack, check_stack, documented_specs, stack_parameter_specs,
    task_topics)
from robotics2_ros.ros.task_errors import task_errors_message
from robotics2_ros.ros.visualization import (
    MarkerGate, marker_specs, planar_arm_markers, serial_arm_markers)

QOS_DEPTH = 10
#: URDF task types whose reference is one coordinate (std_msgs/Float64, base axes).
SCALAR_TYPES = ('position_x', 'position_y', 'position_z')
#: Topics this node publishes: no task's reference_topic may take one of them.
OWN_TOPICS = ('joint_states', 'ee_position', 'second_link_height', 'task_values', 'task_errors',
              'singularity_flags', 'singularity_margins', 'markers')

OWN_PARAMETERS = [
    ParameterSpec('singular_threshold', 1e-3,
                  'a margin (exercise: sigma_min_j1, norm_j2, sigma_min(J_E), sigma_j2p1; any '
                  'other stack: the sigma and sigma_projected of each level) below this '
                  'raises its singularity flag (ERROR)', unit='m/rad', low=0.0, low_open=True,
                  high=1.0),
    ParameterSpec('warn_threshold', 0.05,
                  'a margin (the same, det J_E and sigma_min(J_E) excepted) below this is '
                  'reported as WARN', unit='m/rad', low=0.0, low_open=True, high=10.0),
    ParameterSpec('hysteresis_factor', 1.2,
                  'a /diagnostics level comes down only when the margins exceed the thresholds '
                  'times this (a level goes up at once)', low=1.0, high=10.0),
    ParameterSpec('diagnostics_rate_hz', 1.0, 'rate of /diagnostics updates', unit='Hz',
                  low=0.0, low_open=True, high=100.0),
    ParameterSpec('frame_id', 'base_link',
                  'frame of ee_position and markers (the arm base frame)'),
] + marker_specs() + [EXECUTOR_PARAMETER]
#: The table for the default stack (README, docs); the node builds its own from ``tasks``.
PARAMETERS = documented_specs(OWN_PARAMETERS, ('reference',), with_limits=False)


def _cross_check(values):
    urdf = values['arm_model'] == URDF
    # A URDF arm's joints and lengths come from its description, not link_lengths.
    reason = ((None if urdf else check_arm_geometry(values))
              or check_stack(values, ('reference',), OWN_TOPICS))
    if reason:
        return reason
    missing = [f'{name}.type' for name in values['tasks'] if urdf and not values[f'{name}.type']]
    if missing:
        return f'{", ".join(missing)} required with arm_model: urdf'
    if values['warn_threshold'] < values['singular_threshold']:
        return (f'warn_threshold = {values["warn_threshold"]} must be >= singular_threshold '
                f'= {values["singular_threshold"]}')
    return None


class KinematicsNode(Node):
    """Publishes task values, errors, singularity flags/margins and diagnostics of the arm."""

    def __init__(self):
        super().__init__('kinematics')
        specs = stack_parameter_specs(self, OWN_PARAMETERS, ('reference',), with_limits=False)
        self.params = declare_parameters(self, specs, _cross_check,
                                         on_change=self._on_parameters_set)
        p = self.params
        self.urdf = p['arm_model'] == URDF
        self.log = ThrottledLog(self.get_logger())
        self.last_report = None
        self.level = None
        self.stack = None

        self.pub_ee = create_publisher(self, PointStamped, 'ee_position')
        self.pub_values = create_publisher(self, Float64MultiArray, 'task_values')
        self.pub_errors = create_publisher(self, Float64MultiArray, 'task_errors')
        self.pub_flags = create_publisher(self, UInt8MultiArray, 'singularity_flags')
        self.pub_margins = create_publisher(self, Float64MultiArray, 'singularity_margins')
        self.pub_diag = create_publisher(self, DiagnosticArray, '/diagnostics')
        self.pub_markers = create_publisher(self, MarkerArray, 'markers')
        self.markers = MarkerGate(p['markers_rate_hz'])
        if self.urdf:
            self._start_urdf()
        else:
            self._start_planar()
        self.diag_timer = self.create_timer(1.0 / p['diagnostics_rate_hz'],
                                            self._publish_diagnostics)

    def _start_planar(self):
        p = self.params
        self.stack = stack = build_stack(p)
        arm, tasks = stack.arm, stack.tasks
        self.exercise = is_exercise_stack(tasks)
        names = [t.name for t in tasks]
        if self.exercise:
            ee_task, height_task = tasks
            self.case_applies = exercise_case_applies(arm.num_joints, ee_task.link,
                                                      height_task.link)
            self.flag_labels, self.margin_labels = FLAG_LABELS, MARGIN_LABELS
        else:
            self.case_applies = False
            self.flag_labels = level_flag_labels(names)
            self.margin_labels = level_margin_labels(names)
        # Jacobians in absolute angles: the margins keep the exercise's meaning whatever the
        # joint convention (the convention only changes the joint-space metric).
        self.authority = levels_with_authority(
            lambda q: [t.jacobian(q) for t in tasks], arm.num_joints)
        self.has_authority = all(self.authority[1:])
        self._warn_degenerate(tasks)
        self.reader = JointStateReader(p['joint_names'], p['strict_joint_names'])
        self.references = [None] * len(tasks)
        # The marker's end-effector reference: the position task on the tip of link n.
        self.ee_level = next((k for k, t in enumerate(tasks) if type(t) is LinkTipPosition
                              and t.link == arm.num_joints), None)
        self.pub_height = (create_publisher(self, Float64, 'second_link_height')
                           if self.exercise else None)
        self.create_subscription(JointState, 'joint_states', self._on_joint_states, QOS_DEPTH)
        for level, (task, topics) in enumerate(zip(tasks, task_topics(p))):
            kind = PointStamped if task.dim == 2 else Float64
            create_side_subscription(self, kind, topics.reference,
                                     self._reference_callback(level, topics.reference))
        stack_text = ', '.join(f'{t.name} ({p[t.name + ".type"]} of link {t.link})'
                               for t in tasks)
        self.get_logger().info(
            f'kinematics ready: joints {list(self.reader.joint_names)} '
            f'({p["joint_convention"]}), link lengths {p["link_lengths"]} m, tasks '
            f'{stack_text}, singular below {p["singular_threshold"]:g}, warn below '
            f'{p["warn_threshold"]:g}')

    def _warn_degenerate(self, tasks, num_joints=None):
        above = 0
        for task, ok in zip(tasks, self.authority):
            left = None if num_joints is None else num_joints - above
            above += task.dim
            if ok or task is tasks[0]:
                continue
            if left is not None and task.dim > left:
                # A posture below a pose: more rows than freedom left, so sigma(J_k P) is 0
                # by construction; it is served in part (least squares), not degenerate.
                self.get_logger().info(
                    f'task {task.name} has {task.dim} components and at most {max(left, 0)} '
                    'joint directions left by the tasks above: it is served in part, in the '
                    'least-squares sense; no algorithmic singularity is flagged for it')
            else:
                self.get_logger().warning(
                    f'task {task.name} has no authority in the null space of the tasks above '
                    'at any configuration: it is degenerate everywhere, no algorithmic '
                    'singularity is flagged for it')

    def _start_urdf(self):
        """Subscribe by task type now; the stack waits for a model (DescriptionSource)."""
        p = self.params
        names = list(p['tasks'])
        self.exercise = self.case_applies = False
        self.flag_labels = level_flag_labels(names)
        self.margin_labels = level_margin_labels(names)
        self.chain = None
        self.topics = [t.reference for t in task_topics(p)]
        # Link-frame references wait here (frame_id, position, rotation) for the next state.
        self.pending = [None] * len(names)
        self.references = [None] * len(names)
        self.create_subscription(JointState, 'joint_states', self._on_joint_states_urdf,
                                 QOS_DEPTH)
        for level, (name, topic) in enumerate(zip(names, self.topics)):
            kind = p[f'{name}.type']
            if kind == 'posture':
                continue  # its reference is its parameter
            scalar = kind in SCALAR_TYPES
            create_side_subscription(self, Float64 if scalar else PoseStamped, topic,
                                     self._urdf_reference_callback(level, topic, scalar))
        self.joint_names_given = 'joint_names' in given_names(self)
        self.source = DescriptionSource(self, p, self._on_model)

    def _on_model(self, chain):
        """Take a new chain, or raise ValueError (naming the cause) to keep the old one."""
        p = self.params
        if self.joint_names_given and set(p['joint_names']) != set(chain.joint_names):
            raise ValueError(f'joint_names {list(p["joint_names"])} are not the chain\'s '
                             f'movable joints {list(chain.joint_names)}')
        stack = build_spatial_stack(p, chain)
        self.authority = levels_with_authority(stack.jacobians, chain.arm.num_joints)
        self.has_authority = all(self.authority[1:])
        self._warn_degenerate(stack.tasks, chain.arm.num_joints)
        self.reader = JointStateReader(chain.joint_names, p['strict_joint_names'])
        self.frames = LinkFrames(chain.base_link, chain.links)
        self.kinematic_links = tuple(dict.fromkeys(stack.links + (chain.tip_link,)))
        self.chain, self.stack = chain, stack
        stack_text = ', '.join(f'{t.name} ({t.type}' + (f' of {t.link})' if t.link else ')')
                               for t in stack.tasks)
        self.get_logger().info(
            f'kinematics ready: chain {chain.base_link} -> {chain.tip_link}, joints '
            f'{list(chain.joint_names)}, tasks {stack_text}, singular below '
            f'{p["singular_threshold"]:g}, warn below {p["warn_threshold"]:g}')

    def _on_parameters_set(self, names):
        if 'diagnostics_rate_hz' in names:
            self.diag_timer.timer_period_ns = int(1e9 / self.params['diagnostics_rate_hz'])
        if 'markers_rate_hz' in names:
            self.markers.set_rate(self.params['markers_rate_hz'])

    def _reference_callback(self, level, topic):
        point = self.stack.tasks[level].dim == 2

        def on_reference(msg):
            try:
                values = (msg.point.x, msg.point.y) if point else (msg.data,)
                self.references[level] = read_finite(values, topic)
            except InputError as err:
                self.log.warn(f'{topic} dropped: {err}')
        return on_reference

    def _on_joint_states(self, msg):
        try:
            q, _ = self.reader.read(msg)
        except InputError as err:
            self.log.warn(f'joint_states dropped: {err}')
            return
        stack = self.stack
        q_abs = stack.absolute(q)
        tasks = stack.tasks
        values = [t.value(q_abs) for t in tasks]
        jacobians = [t.jacobian(q_abs) for t in tasks]
        threshold = self.params['singular_threshold']
        if self.exercise:
            report = analyze(jacobians[0], jacobians[1], q_abs if self.case_applies else None,
                             threshold, self.has_authority)
        else:
            report = analyze_levels(jacobians, threshold, self.authority)
        self.last_report = report

        point = PointStamped()
        point.header.stamp = msg.header.stamp
        point.header.frame_id = self.params['frame_id']
        tip = stack.arm.link_tip_positions(q_abs)[-1]
        point.point.x, point.point.y = float(tip[0]), float(tip[1])
        self.pub_ee.publish(point)
        if self.pub_height is not None:
            self.pub_height.publish(Float64(data=float(values[1][0])))
        self.pub_values.publish(float64_array(
            [float(v) for value in values for v in value], stack.labels))
        # A component without a reference is left out (labels say which are there), so that a
        # NaN downstream always means a fault, never "no reference yet".
        errors = []
        for reference, value in zip(self.references, values):
            errors += ([None] * value.size if reference is None
                       else (reference - value).tolist())
        self.pub_errors.publish(task_errors_message(stack.labels, errors))
        self.pub_flags.publish(uint8_array(report.flags(), self.flag_labels))
        self.pub_margins.publish(float64_array(report.margins(), self.margin_labels))
        self._update_level(report)
        level = self.level
        if self.markers.due():
            reference = None if self.ee_level is None else self.references[self.ee_level]
            self.pub_markers.publish(planar_arm_markers(
                stack.arm.joint_positions(q_abs), level, reference,
                msg.header.stamp, self.params['frame_id']))

    def _urdf_reference_callback(self, level, topic, scalar):
        def on_reference(msg):
            try:
                if scalar:
                    self.references[level] = read_finite((msg.data,), topic)
                else:
                    position, rotation = read_pose(msg.pose, topic)
                    # Placed in base axes at the next joint_states: its frame may be a link,
                    # whose pose needs a state (and a model).
                    self.pending[level] = (msg.header.frame_id, position, rotation)
            except InputError as err:
                self.log.warn(f'{topic} dropped: {err}')
        return on_reference

    def _place_pending(self, q):
        """Put the references that arrived since the last state in base axes, at q."""
        for level, pending in enumerate(self.pending):
            if pending is None:
                continue
            self.pending[level] = None
            frame_id, position, rotation = pending
            try:
                link = self.frames.link_of(frame_id)
            except InputError as err:
                self.log.warn(f'{self.topics[level]} dropped: {err}', key=self.topics[level])
                continue
            if link is not None:
                kin = self.stack.arm.kinematics(q, (link,), checked=True, jacobians=False)
                position, rotation = pose_in_base(kin.positions[link], kin.rotations[link],
                                                  position, rotation)
            self.references[level] = (position, rotation)

    def _on_joint_states_urdf(self, msg):
        stack = self.stack
        if stack is None:
            return  # no model yet: DescriptionSource said once that it waits
        try:
            q, _ = self.reader.read(msg)
        except InputError as err:
            self.log.warn(f'joint_states dropped: {err}')
            return
        self._place_pending(q)
        arm = stack.arm
        kin = arm.kinematics(q, self.kinematic_links, checked=True)
        if not all(np.isfinite(j).all() for j in kin.jacobians.values()):
            # Finite but huge positions (1e308 m on a prismatic joint) overflow the chain.
            self.log.warn(f'joint_states {q.tolist()} give a non-finite kinematics: dropped',
                          key='overflow')
            return
        values, jacobians, errors = [], [], []
        for task, reference in zip(stack.tasks, self.references):
            if task.link is None:  # posture: its reference is its parameter
                values.append(q)
                jacobians.append(np.eye(arm.num_joints))
                errors += (np.asarray(task.reference) - q).tolist()
                continue
            position, rotation = kin.positions[task.link], kin.rotations[task.link]
            value = task.value(position, rotation)
            values.append(value)
            jacobians.append(task.jacobian(kin.jacobians[task.link]))
            if reference is None:
                # Left out (labels say which are there): a NaN downstream is always a fault.
                errors += [None] * task.dim
            elif task.dim == 1:
                errors += (reference - value).tolist()
            else:
                errors += task.error(position, rotation, *reference).tolist()
        report = analyze_levels(jacobians, self.params['singular_threshold'], self.authority)
        self.last_report = report

        frame_id = self.chain.base_link
        point = PointStamped()
        point.header.stamp = msg.header.stamp
        point.header.frame_id = frame_id
        tip = kin.positions[self.chain.tip_link]
        point.point.x, point.point.y, point.point.z = (float(v) for v in tip)
        self.pub_ee.publish(point)
        self.pub_values.publish(float64_array(
            [float(v) for value in values for v in value], stack.labels))
        self.pub_errors.publish(task_errors_message(stack.labels, errors))
        self.pub_flags.publish(uint8_array(report.flags(), self.flag_labels))
        self.pub_margins.publish(float64_array(report.margins(), self.margin_labels))
        self._update_level(report)
        if self.markers.due():
            links = arm.kinematics(q, self.chain.links, checked=True, jacobians=False)
            points = [links.positions[link] for link in self.chain.links]
            frames = [(links.positions[link], links.rotations[link]) for link in stack.links]
            self.pub_markers.publish(serial_arm_markers(points, frames, self.level,
                                                        msg.header.stamp, frame_id))

    def _update_level(self, report):
        """Move the /diagnostics level (up at once, down past the hysteresis band)."""
        level = self._level(report)
        if self.level is not None and level < self.level:
            # Down only once the margins clear the band above the thresholds.
            relaxed = self._level(report, self.params['hysteresis_factor'])
            level = max(level, min(relaxed, self.level))
        if level != self.level:
            self.level = level
            self._publish_diagnostics()

    def _watched(self, report):
        """Return the margins that decide the level (m/rad)."""
        if self.exercise:
            watched = [report.sigma_min_j1, report.norm_j2]
            if self.has_authority:
                watched.append(report.sigma_j2p1)
            return watched
        watched = list(report.sigma)
        watched += [s for k, s in enumerate(report.sigma_projected)
                    if k > 0 and self.authority[k]]
        return watched

    def _level(self, report, factor=1.0):
        """Level of ``report`` with both thresholds multiplied by ``factor`` (1: the flags)."""
        singular = self.params['singular_threshold'] * factor
        watched = self._watched(report)
        # The same predicate as the flags: a task singular, or (tasks regular) algorithmic.
        if min(watched) < singular:
            return DiagnosticStatus.ERROR
        if min(watched) < self.params['warn_threshold'] * factor:
            return DiagnosticStatus.WARN
        return DiagnosticStatus.OK

    def _publish_diagnostics(self):
        report = self.last_report
        name = f'{self.get_fully_qualified_name()}: singularities'
        hardware = 'planar_3r_arm'
        if self.urdf:
            chain = self.chain
            hardware = 'urdf_arm' if chain is None else f'{chain.base_link}->{chain.tip_link}'
        if self.stack is None:
            status = diagnostic_status(name, hardware, DiagnosticStatus.STALE,
                                       'waiting for a valid robot_description', {})
        elif report is None:
            status = diagnostic_status(name, hardware, DiagnosticStatus.STALE,
                                       'no joint_states received yet', {})
        else:
            level = self.level
            flags = report.flags()
            # The exercise's last flag is the case number, not a flag.
            named = self.flag_labels[:4] if self.exercise else self.flag_labels
            raised = [label for label, flag in zip(named, flags) if flag]
            text = {DiagnosticStatus.OK: 'no singularity near',
                    DiagnosticStatus.WARN: 'close to a singularity',
                    DiagnosticStatus.ERROR: ('singular: ' + ', '.join(raised) if raised else
                                             'leaving a singularity (within the hysteresis '
                                             'band)')}[level]
            values = dict(zip(self.margin_labels, report.margins()))
            if self.exercise:
                values['sigma_min_je'] = report.sigma_min_je
            values.update(zip(self.flag_labels, flags))
            values['algorithmic_monitored'] = int(self.has_authority)
            status = diagnostic_status(name, hardware, level, text, values)
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(array)

    def on_shutdown(self):
        """Nothing to stop: the node only reports."""


main = main_for(KinematicsNode, 'kinematics')


if __name__ == '__main__':
    main()
