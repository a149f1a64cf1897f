"""``kinematics_node``: task values, task errors and singularity monitoring of a planar arm.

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
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray
from visualization_msgs.msg import MarkerArray

from robotics2_ros.core.singularity import (
    analyze, analyze_levels, exercise_case_applies, FLAG_LABELS, level_flag_labels,
    level_margin_labels, levels_with_authority, MARGIN_LABELS)
from robotics2_ros.core.tasks.planar import is_exercise_stack, LinkTipPosition
from robotics2_ros.ros.arm_parameters import check_arm_geometry
from robotics2_ros.ros.conversions import (
    diagnostic_status, float64_array, InputError, JointStateReader, read_finite, uint8_array)
from robotics2_ros.ros.parameters import declare_parameters, ParameterSpec
from robotics2_ros.ros.runtime import (
    create_publisher, create_side_subscription, EXECUTOR_PARAMETER, main_for, ThrottledLog)
from robotics2_ros.ros.stack_parameters import (
    build_stack, check_stack, documented_specs, stack_parameter_specs, task_topics)
from robotics2_ros.ros.task_errors import task_errors_message
from robotics2_ros.ros.visualization import MarkerGate, marker_specs, planar_arm_markers

QOS_DEPTH = 10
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
    reason = (check_arm_geometry(values)
              or check_stack(values, ('reference',), OWN_TOPICS))
    if reason:
        return reason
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
        for task, ok in zip(tasks[1:], self.authority[1:]):
            if not ok:
                self.get_logger().warning(
                    f'task {task.name} has no authority in the null space of the tasks above '
                    'at any configuration: it is degenerate everywhere, no algorithmic '
                    'singularity is flagged for it')
        self.reader = JointStateReader(p['joint_names'], p['strict_joint_names'])
        self.log = ThrottledLog(self.get_logger())
        self.references = [None] * len(tasks)
        # The marker's end-effector reference: the position task on the tip of link n.
        self.ee_level = next((k for k, t in enumerate(tasks) if type(t) is LinkTipPosition
                              and t.link == arm.num_joints), None)
        self.last_report = None
        self.level = None

        self.pub_ee = create_publisher(self, PointStamped, 'ee_position')
        self.pub_height = (create_publisher(self, Float64, 'second_link_height')
                           if self.exercise else None)
        self.pub_values = create_publisher(self, Float64MultiArray, 'task_values')
        self.pub_errors = create_publisher(self, Float64MultiArray, 'task_errors')
        self.pub_flags = create_publisher(self, UInt8MultiArray, 'singularity_flags')
        self.pub_margins = create_publisher(self, Float64MultiArray, 'singularity_margins')
        self.pub_diag = create_publisher(self, DiagnosticArray, '/diagnostics')
        self.pub_markers = create_publisher(self, MarkerArray, 'markers')
        self.markers = MarkerGate(p['markers_rate_hz'])
        self.create_subscription(JointState, 'joint_states', self._on_joint_states, QOS_DEPTH)
        for level, (task, topics) in enumerate(zip(tasks, task_topics(p))):
            kind = PointStamped if task.dim == 2 else Float64
            create_side_subscription(self, kind, topics.reference,
                                     self._reference_callback(level, topics.reference))
        self.diag_timer = self.create_timer(1.0 / p['diagnostics_rate_hz'],
                                            self._publish_diagnostics)
        stack_text = ', '.join(f'{t.name} ({p[t.name + ".type"]} of link {t.link})'
                               for t in tasks)
        self.get_logger().info(
            f'kinematics ready: joints {list(self.reader.joint_names)} '
            f'({p["joint_convention"]}), link lengths {p["link_lengths"]} m, tasks '
            f'{stack_text}, singular below {p["singular_threshold"]:g}, warn below '
            f'{p["warn_threshold"]:g}')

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
        level = self._level(report)
        if self.level is not None and level < self.level:
            # Down only once the margins clear the band above the thresholds.
            relaxed = self._level(report, self.params['hysteresis_factor'])
            level = max(level, min(relaxed, self.level))
        if level != self.level:
            self.level = level
            self._publish_diagnostics()
        if self.markers.due():
            reference = None if self.ee_level is None else self.references[self.ee_level]
            self.pub_markers.publish(planar_arm_markers(
                stack.arm.joint_positions(q_abs), level, reference,
                msg.header.stamp, self.params['frame_id']))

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
        if report is None:
            status = diagnostic_status(name, 'planar_3r_arm', DiagnosticStatus.STALE,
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
            status = diagnostic_status(name, 'planar_3r_arm', level, text, values)
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(array)

    def on_shutdown(self):
        """Nothing to stop: the node only reports."""


main = main_for(KinematicsNode, 'kinematics')


if __name__ == '__main__':
    main()
