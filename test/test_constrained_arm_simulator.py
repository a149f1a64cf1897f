"""constrained_arm_simulator: the installed executable over real topics, against two oracles.

* The RP arm as a URDF (urdf/rp_arm.urdf) held on x = k reproduces rp_simulator, a separate
  implementation (closed forms, generated kernels), step for step at equal simulated stamps.
* The Panda held on a table: lambda is Pinocchio's KKT forwardDynamics, solved here from the
  published joint_states with a model and constraint rows built here.
"""

import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pinocchio as pin
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import Marker, MarkerArray
import yaml

from executables import REPO, start, stop, wait_until
from urdf_oracles import PANDA

pytestmark = pytest.mark.integration

NAME = 'constrained_arm_simulator'
CONFIG = REPO / 'config/constrained_arm_simulator.yaml'
RP_CONFIG = REPO / 'config/rp_simulator.yaml'
RP_URDF = (REPO / 'urdf/rp_arm.urdf').read_text()
PANDA_XML = PANDA.read_text()
PLANE_LABELS = 'h.normal,hdot.normal,lambda.normal,kinetic_energy,potential_energy,stamp'
DT_NS = 1_000_000  # dt = 1 ms, both simulators
#: The RP arm's state at the start: q1 [rad], q1dot [rad/s]; gravity (gx, gy) [m/s^2] along
#: -x0 makes it a pendulum about q1 = 0 on the line (bounded motion, away from q1 = pi/2).
Q1, Q1_RATE, GRAVITY = 0.5, 0.3, (-9.81, 0.0)
K = 1.0  # the line x = k of rp_arm.urdf and of rp_simulator's config


def config_values():
    return yaml.safe_load(CONFIG.read_text())[f'/**/{NAME}']['ros__parameters']


def params_file(tmp_path, name, **values):
    """Write the shipped config with ``values`` over it (the URDF as a block scalar)."""
    from robotics2_ros.tools.urdf_demo import write_params_file
    return write_params_file({**config_values(), **values}, tmp_path / f'{name}.yaml')


def rp_params(**values):
    """Parameters for the RP arm's URDF held on x = k, matching rp_simulator's config."""
    return {'robot_description': RP_URDF, 'tip_link': 'rp_end_effector',
            'constraint.point': [K, 0.0, 0.0], 'constraint.normal': [1.0, 0.0, 0.0],
            'gravity': [0.0, 0.0, 0.0], **values}


def stamp_ns(msg):
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def all_finite(msgs):
    return all(math.isfinite(v) for m in msgs
               for v in (list(m.position) + list(m.velocity) + list(m.effort)
                         if isinstance(m, JointState) else list(m.data)))


def sim_status(probe, level=None, prefix=''):
    name = f'{probe.namespace}{prefix}/{NAME}: constrained dynamics'
    return [s for a in probe.received('/diagnostics') for s in a.status
            if s.name == name and (level is None or s.level == level)]


def test_config_lists_every_parameter_but_the_arms_initial_state_with_doubles_as_floats():
    from robotics2_ros.nodes.constrained_arm_simulator import PARAMETERS
    values = config_values()
    # The initial state has one entry per joint of an arm the file does not know.
    assert set(values) == {s.name for s in PARAMETERS} - {'initial_positions',
                                                           'initial_velocities'}
    for spec in PARAMETERS:
        if spec.name not in values:
            continue
        value = values[spec.name]
        if spec.element_type is float:
            items = value if spec.is_array else [value]
            assert all(isinstance(v, float) for v in items), spec.name
        assert spec.check(value) is None, spec.name


def test_a_lines_labels_and_markers_and_a_plane_facing_down():
    from builtin_interfaces.msg import Time
    from robotics2_ros.core.constrained.constraints import line, plane
    from robotics2_ros.ros.constraint_parameters import constraint_state_labels
    from robotics2_ros.ros.visualization import constraint_markers
    along_y = line((0.5, 0.0, 0.2), (0.0, 3.0, 0.0))
    assert ','.join(constraint_state_labels(along_y)) == (
        'h.normal_1,h.normal_2,hdot.normal_1,hdot.normal_2,lambda.normal_1,lambda.normal_2,'
        'kinetic_energy,potential_energy,stamp')
    link = np.array([0.6, 0.3, 0.1])
    drawn, arrow = constraint_markers(along_y, link, np.array([-2.0, 0.0, 4.0]), Time(), 'b')
    assert drawn.type == Marker.LINE_LIST and drawn.header.frame_id == 'b'
    ends = np.array([[p.x, p.y, p.z] for p in drawn.points])
    # Through the point of the line nearest the link, along y.
    np.testing.assert_allclose(ends.mean(axis=0), [0.5, 0.3, 0.2], atol=1e-15)
    assert ends[1, 1] - ends[0, 1] > 0.5 and np.allclose(ends[:, [0, 2]], [[0.5, 0.2]] * 2)
    np.testing.assert_allclose([[p.x, p.y, p.z] for p in arrow.points],
                               [link, link + 0.05 * np.array([-2.0, 0.0, 4.0])], atol=1e-15)
    # A ceiling (normal -z): the box's thin axis still along the normal.
    (box, _) = constraint_markers(plane((0.0, 0.0, 1.0), (0.0, 0.0, -2.0)), link, np.zeros(3),
                                  Time(), 'b')
    o = box.pose.orientation
    np.testing.assert_allclose(rotate((o.x, o.y, o.z, o.w), (0.0, 0.0, 1.0)), [0, 0, -1.0],
                               atol=1e-15)
    assert (box.pose.position.x, box.pose.position.y, box.pose.position.z) == (0.6, 0.3, 1.0)


# --------------------------------------------------------------- RP arm against rp_simulator
def by_step(messages, origin_ns):
    """Return {whole steps since origin: message} (stamps in simulated time, dt = 1 ms)."""
    steps = {}
    for msg in messages:
        ns = stamp_ns(msg) - origin_ns
        assert ns % DT_NS == 0, f'stamp {stamp_ns(msg)} ns is not a whole step'
        steps[ns // DT_NS] = msg
    return steps


def by_stamp(constraints):
    return {round(c.data[-1] * 1e9): c for c in constraints}


def compare_runs(probe, origins, effort, at_least=0.8):
    """Assert both simulators' states and lambdas agree at every step both published."""
    runs = {}
    for ns in ('rp', 'urdf'):
        joints = probe.received(f'{ns}/joint_states')
        runs[ns] = (by_step([m for m in joints if stamp_ns(m) >= origins[ns]], origins[ns]),
                    by_stamp(probe.received(f'{ns}/constraint_state')))
    (rp, rp_cs), (urdf, urdf_cs) = runs['rp'], runs['urdf']
    common = sorted(set(rp) & set(urdf))
    assert len(common) > 100 and common[-1] - common[0] >= at_least / 1e-3, (
        f'{len(common)} common steps in [{common[:1]}, {common[-1:]}]')
    worst = {'state': 0.0, 'lambda': 0.0}
    for step in common:
        a, b = rp[step], urdf[step]
        assert list(a.effort) == list(b.effort) == list(effort), (step, a.effort, b.effort)
        state = np.abs(np.subtract(list(a.position) + list(a.velocity),
                                   list(b.position) + list(b.velocity)))
        worst['state'] = max(worst['state'], float(state.max()))
        ca, cb = rp_cs.get(round(stamp_ns(a))), urdf_cs.get(round(stamp_ns(b)))
        if ca is None or cb is None:
            continue  # paired by its own stamp; a constraint_state lost in the probe
        h, a_qdot, lam, kinetic, _ = ca.data
        assert cb.data[:4] == pytest.approx([h, a_qdot, lam, kinetic], rel=1e-9, abs=1e-9)
        worst['lambda'] = max(worst['lambda'], abs(cb.data[2] - lam) / max(1.0, abs(lam)))
    assert worst['state'] <= 1e-9 and worst['lambda'] <= 1e-9, worst
    q1 = [rp[s].position[0] for s in common]
    assert max(q1) - min(q1) > 0.1, 'the arm did not move'
    return common


def last(probe, topic):
    msgs = probe.received(topic)
    return msgs[-1] if msgs else None


def call_both(probe, service, request):
    """Call ``~/pause`` (a SetBool request) or ``~/reset`` of both simulators."""
    kind = SetBool if service == 'pause' else Trigger
    for path in ('rp/rp_simulator', f'urdf/{NAME}'):
        response = probe.call(kind, f'{path}/{service}', request)
        assert response.success, response.message


def test_the_rp_urdf_on_x_equals_k_reproduces_rp_simulator_step_for_step(probe, suite, tmp_path):
    from robotics2_ros.core.rp_dynamics import RPArm, RPArmParams
    from robotics2_ros.core.rp_integration import consistent_initial_state
    arm = RPArm(RPArmParams(0.5, 0.2, 2.0, 0.3, K, 0.0, 0.0, GRAVITY))
    start_state = consistent_initial_state(arm, Q1, Q1_RATE)
    # One step per tick (250 Hz x 0.25 x 1 ms), in simulated time: the stamps of both cover
    # most steps, whatever the load.
    timing = {'publish_clock': True, 'real_time_factor': 0.25, 'publish_rate_hz': 250.0,
              'command_timeout': 1.0, 'markers_rate_hz': 0.0}
    suite.start('rp_simulator', namespace=f'{probe.namespace}/rp', params_file=RP_CONFIG,
                params={**{k: str(v).lower() if isinstance(v, bool) else v
                           for k, v in timing.items()},
                        'gravity': f'[{GRAVITY[0]},{GRAVITY[1]}]', 'initial_q1': Q1,
                        'initial_q1_rate': Q1_RATE})
    suite.start(NAME, namespace=f'{probe.namespace}/urdf', params_file=params_file(
        tmp_path, 'rp', **rp_params(
            gravity=[GRAVITY[0], GRAVITY[1], 0.0], initial_positions=list(start_state[:2]),
            initial_velocities=list(start_state[2:]), **timing)))
    publishers = {}
    for ns in ('rp', 'urdf'):
        probe.subscribe(f'{ns}/joint_states', JointState, depth=5000)
        probe.subscribe(f'{ns}/constraint_state', Float64MultiArray, depth=5000)
        publishers[ns] = probe.publisher(f'{ns}/effort_commands', Float64MultiArray)
    for ns in ('rp', 'urdf'):
        probe.wait_for_subscribers(publishers[ns], timeout=20)
        probe.wait_for_messages(f'{ns}/joint_states', timeout=20)
    assert last(probe, 'urdf/constraint_state').layout.dim[0].label == PLANE_LABELS

    # Free motion under gravity, then a constant effort, from the same state.
    origins = run_from_start(probe, publishers, start_state, (0.0, 0.0))
    compare_runs(probe, origins, (0.0, 0.0))
    # Paused: the state and its stamp held, still published.
    probe.clear()
    held = probe.wait_for_messages('urdf/joint_states', 20)
    assert len({(stamp_ns(m), tuple(m.position), tuple(m.velocity)) for m in held}) == 1
    u = (0.5, -3.0)
    compare_runs(probe, run_from_start(probe, publishers, start_state, u), u)


def run_from_start(probe, publishers, start_state, u, seconds=1.2):
    """Run both simulators from ``start_state`` under the effort ``u``; return the origins.

    Both are reset while paused, and ``u`` is published until both apply it
    (joint_states.effort), still paused; from the resume on, both integrate it from the start
    state (a fresh command: no tick samples zero).  The origin of each is the stamp [ns] it
    held while paused.
    """
    call_both(probe, 'pause', SetBool.Request(data=True))
    call_both(probe, 'reset', Trigger.Request())
    running = threading.Event()
    running.set()

    def stream():
        while running.is_set():
            for publisher in publishers.values():
                publisher.publish(Float64MultiArray(data=list(u)))
            time.sleep(0.02)

    def simulated_past(origins):
        return all(stamp_ns(last(probe, f'{ns}/joint_states')) >= origins[ns] + seconds * 1e9
                   for ns in ('rp', 'urdf'))

    def applied_at_start():
        msgs = [last(probe, f'{ns}/joint_states') for ns in ('rp', 'urdf')]
        return all(tuple(m.effort) == u
                   and np.allclose(m.position, start_state[:2], rtol=0, atol=1e-12)
                   for m in msgs) and msgs

    thread = threading.Thread(target=stream, daemon=True)
    if any(u):
        thread.start()
    try:
        msgs = probe.wait_for(applied_at_start, timeout=15)
        assert msgs, 'the effort was not applied at the start state'
        origins = {'rp': stamp_ns(msgs[0]), 'urdf': stamp_ns(msgs[1])}
        call_both(probe, 'pause', SetBool.Request(data=False))
        assert probe.wait_for(lambda: simulated_past(origins), timeout=30)
        call_both(probe, 'pause', SetBool.Request(data=True))
    finally:
        running.clear()
        if thread.is_alive():
            thread.join(2)
    return origins


# ------------------------------------------------------------------------- Panda on a table
Q_PANDA = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


class PandaOracle:
    """The Panda's chain (fingers locked) and the KKT dynamics of its hand on a plane."""

    def __init__(self, normal):
        full = pin.buildModelFromXML(PANDA_XML)
        fingers = [i for i in range(1, full.njoints) if 'finger' in full.names[i]]
        self.model = pin.buildReducedModel(full, fingers, pin.neutral(full))
        self.data = self.model.createData()
        self.frame = self.model.getFrameId('panda_hand', pin.BODY)
        self.normal = np.asarray(normal, dtype=float)

    def hand(self, q):
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q))
        return self.data.oMf[self.frame].translation.copy()

    def row(self, q):
        jac = pin.computeFrameJacobian(self.model, self.data, np.asarray(q), self.frame,
                                       pin.LOCAL_WORLD_ALIGNED)
        return self.normal @ jac[:3]

    def multiplier(self, q, v, tau):
        """Pinocchio's KKT: M a - J^T lambda = tau - b, J a = -gamma; return lambda [N]."""
        q, v = np.asarray(q), np.asarray(v)
        row = self.row(q)
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(self.model.nv))
        gamma = self.normal @ pin.getFrameClassicalAcceleration(
            self.model, self.data, self.frame, pin.LOCAL_WORLD_ALIGNED).linear
        pin.forwardDynamics(self.model, self.data, q, v, np.asarray(tau), row[None, :],
                            np.array([gamma]), 0.0)
        return float(self.data.lambda_c[0])

    def gravity_torque(self, q):
        zero = np.zeros(self.model.nv)
        return pin.rnea(self.model, self.data, np.asarray(q), zero, zero)


def test_the_panda_on_a_table_holds_h_to_1e_12_and_lambda_is_pinocchios_kkt(
        probe, suite, tmp_path):
    oracle = PandaOracle((0.0, 0.0, 1.0))
    table = oracle.hand(Q_PANDA)
    # Gravity held at the start, the hand pressed down with 10 N, joint 1 turning at 0.2 rad/s:
    # the hand slides on the table, and after 1.5 s the wrist whirls (up to 30 rad/s).
    tau = oracle.gravity_torque(Q_PANDA) - 10.0 * oracle.row(Q_PANDA)
    suite.start(NAME, params_file=params_file(
        tmp_path, 'panda', robot_description=PANDA_XML, tip_link='panda_hand',
        **{'constraint.point': table.tolist()}, initial_positions=Q_PANDA.tolist(),
        initial_velocities=[0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], publish_clock=True,
        real_time_factor=0.01, command_timeout=5.0, markers_rate_hz=0.0))
    probe.subscribe('joint_states', JointState, depth=5000)
    probe.subscribe('constraint_state', Float64MultiArray, depth=5000)
    effort = probe.publisher('effort_commands', Float64MultiArray)
    probe.wait_for_subscribers(effort, timeout=20)
    probe.wait_for_messages('joint_states', timeout=20)
    # Paused at the start with the effort applied, then as fast as possible (headless).
    assert probe.call(SetBool, f'{NAME}/pause', SetBool.Request(data=True)).success
    assert probe.call(Trigger, f'{NAME}/reset', Trigger.Request()).success

    def applied():
        effort.publish(Float64MultiArray(data=tau.tolist()))
        return np.array_equal(last(probe, 'joint_states').effort, tau)
    assert probe.wait_for(applied, 10, period=0.05)
    (result,) = probe.set_parameters(f'{probe.namespace}/{NAME}', {'real_time_factor': 0.0})
    assert result.successful, result.reason
    probe.clear()  # the states before the reset had the same (paused) stamp
    origin = stamp_ns(probe.wait_for_messages('joint_states')[-1])
    assert probe.call(SetBool, f'{NAME}/pause', SetBool.Request(data=False)).success
    assert probe.wait_for(lambda: stamp_ns(last(probe, 'joint_states')) >= origin + 3e9, 60)
    assert probe.call(SetBool, f'{NAME}/pause', SetBool.Request(data=True)).success
    joints = [m for m in probe.received('joint_states') if stamp_ns(m) >= origin]
    constraints = by_stamp(probe.received('constraint_state'))
    assert constraints[max(constraints)].layout.dim[0].label == PLANE_LABELS
    assert all(abs(c.data[0]) <= 1e-12 for c in constraints.values()), max(
        abs(c.data[0]) for c in constraints.values())
    checked = []
    for js in joints:
        cs = constraints.get(stamp_ns(js))
        if cs is None:
            continue
        assert np.array_equal(js.effort, tau), 'the effort was not held'
        checked.append((cs.data[2], oracle.multiplier(js.position, js.velocity, js.effort)))
        # The hand is on the table by the oracle's kinematics too (rounding of metres).
        assert abs(oracle.hand(js.position)[2] - table[2]) <= 1e-12
    lam, expected = np.array(checked).T
    assert len(checked) > 30, f'only {len(checked)} states paired over 3 s'
    np.testing.assert_allclose(lam, expected, rtol=1e-9, atol=1e-9)
    slid = max(np.linalg.norm(oracle.hand(m.position) - table) for m in joints)
    assert slid > 0.1 and np.ptp(expected) > 10.0, (slid, np.ptp(expected))


# ------------------------------------------------------------------------------ refusals
def without_inertial(xml, link):
    """Return ``xml`` with the <inertial> of ``link`` removed."""
    head, rest = xml.split(f'<link name="{link}">', 1)
    body, tail = rest.split('</link>', 1)
    start, end = body.index('<inertial>'), body.index('</inertial>') + len('</inertial>')
    return f'{head}<link name="{link}">{body[:start]}{body[end:]}</link>{tail}'


REFUSALS = {
    'massless link': (rp_params(robot_description=without_inertial(RP_URDF, 'rp_link2')),
                      ('rp_joint2', 'have no inertia')),
    'zero normal': (rp_params(**{'constraint.normal': [0.0, 0.0, 0.0]}),
                    ('constraint.normal', 'zero length')),
    'zero direction': (rp_params(**{'constraint.type': 'line',
                                    'constraint.direction': [0.0, 0.0, 0.0]}),
                       ('constraint.direction', 'zero length')),
    'out of reach': ({'robot_description': PANDA_XML, 'tip_link': 'panda_hand',
                      'constraint.point': [0.0, 0.0, 5.0]},
                     ('cannot be put on the plane', 'Newton steps')),
    'unknown link': (rp_params(**{'constraint.link': 'no_such_link'}),
                     ('constraint.link', 'no_such_link', 'is not on the chain')),
    'wrong length': (rp_params(initial_positions=[0.1]),
                     ('initial_positions has 1 entries, expected 2', 'rp_joint1, rp_joint2')),
}


def test_start_up_refusals_exit_2_with_one_error_naming_the_cause(tmp_path, namespace):
    procs = {}
    for i, (case, (values, _)) in enumerate(REFUSALS.items()):
        path = params_file(tmp_path, f'refused{i}', **values)
        log = tmp_path / f'refused{i}.log'
        procs[case] = (start(NAME, ros_args=['-r', f'__ns:={namespace}_{i}', '--params-file',
                                             str(path)], log_path=log), log)
    try:
        for case, (proc, _) in procs.items():
            assert wait_until(lambda p=proc: p.poll() is not None, 60), f'{case}: still running'
    finally:
        for proc, _ in procs.values():
            stop(proc)
    for case, (proc, log) in procs.items():
        text = log.read_text(errors='replace')
        assert proc.returncode == 2, f'{case}: exit {proc.returncode}\n{text}'
        errors = [line for line in text.splitlines() if '[ERROR]' in line]
        assert len(errors) == 1 and 'invalid configuration' in errors[0], f'{case}:\n{text}'
        for named in REFUSALS[case][1]:
            assert named in errors[0], f'{case}: {named!r} not in {errors[0]}'
        assert 'Traceback' not in text and 'ready' not in text, f'{case}:\n{text}'


# ------------------------------------------------- description topic, bad input, fault, clock
def rotate(quaternion, vector):
    """Rotate ``vector`` by the unit quaternion (x, y, z, w)."""
    x, y, z, w = quaternion
    u = np.array([x, y, z])
    v = np.asarray(vector, dtype=float)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def check_markers(probe):
    """Check the RP arm's markers: the chain to the end-effector, the plane, the force."""
    def paired():
        constraints = by_stamp(probe.received('constraint_state'))
        for array in reversed(probe.received('markers')):
            stamp = stamp_ns(array.markers[0])
            joints = [m for m in probe.received('joint_states') if stamp_ns(m) == stamp]
            if stamp in constraints and joints and abs(constraints[stamp].data[2]) > 0.1:
                return array, joints[-1], constraints[stamp]
        return None
    found = probe.wait_for(paired, timeout=10)
    assert found, 'no markers paired with a joint_states and a constraint_state (lambda != 0)'
    array, js, cs = found
    chain, _, plane, arrow = array.markers
    q1, q2 = js.position
    ee = np.array([q2 * math.cos(q1), q2 * math.sin(q1), 0.0])
    assert chain.type == Marker.LINE_STRIP and chain.header.frame_id == 'base_link'
    np.testing.assert_allclose([[p.x, p.y, p.z] for p in chain.points[-2:]], [ee, ee],
                               atol=1e-12)
    assert plane.type == Marker.CUBE and plane.scale.z < 0.05 < plane.scale.x
    o, c = plane.pose.orientation, plane.pose.position
    np.testing.assert_allclose(rotate((o.x, o.y, o.z, o.w), (0.0, 0.0, 1.0)), [1.0, 0.0, 0.0],
                               atol=1e-12)  # the box's thin axis along the normal
    np.testing.assert_allclose([c.x, c.y, c.z], ee, atol=1e-12)
    lam = cs.data[2]
    assert arrow.type == Marker.ARROW
    np.testing.assert_allclose([[p.x, p.y, p.z] for p in arrow.points],
                               [ee, ee + [0.05 * lam, 0.0, 0.0]], atol=1e-12)


LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_bad_efforts_are_dropped_once_per_kind_an_overflow_faults_and_reset_recovers(
        probe, suite, tmp_path):
    values = rp_params(publish_clock=True, command_timeout=0.3, initial_positions=[0.2, 1.0])
    del values['robot_description']  # from the topic, as robot_state_publisher gives it
    suite.start(NAME, params_file=params_file(tmp_path, 'bad', **values))
    for topic, kind in (('joint_states', JointState), ('constraint_state', Float64MultiArray)):
        probe.subscribe(topic, kind, depth=5000)
    probe.subscribe('/diagnostics', DiagnosticArray)
    probe.subscribe('/clock', Clock, depth=5000)
    probe.subscribe('markers', MarkerArray)
    description = probe.node.create_publisher(String, 'robot_description', LATCHED)
    description.publish(String(data=RP_URDF))
    start_state = probe.wait_for_messages('joint_states', 1, timeout=20)[0]
    assert list(start_state.name) == ['rp_joint1', 'rp_joint2']
    # Projected onto x = 1 from (0.2, 1.0): the least move in the kinetic-energy metric.
    q1, q2 = start_state.position
    assert abs(q2 * math.cos(q1) - K) <= 1e-12 and abs(q1 - 0.2) < 0.05
    assert 'initial state projected onto the plane' in suite.log(NAME)
    effort = probe.publisher('effort_commands', Float64MultiArray)
    probe.wait_for_subscribers(effort)
    time.sleep(0.5)  # matched on our side may be before the node's side: one message counts

    # A valid effort, then bad ones: the valid one stays applied until it times out.
    valid = [0.5, -1.0]
    effort.publish(Float64MultiArray(data=valid))
    for _ in range(5):
        for bad in ([math.nan, 1.0], [math.inf, 0.0], [1.0, 2.0, 3.0], [1.0], []):
            effort.publish(Float64MultiArray(data=bad))
        time.sleep(0.02)
    time.sleep(0.6)
    joints = probe.received('joint_states')
    held = [stamp_ns(m) for m in joints if list(m.effort) == valid]
    assert held, 'the valid effort was not applied'
    assert (held[-1] - held[0]) * 1e-9 < 0.3 + 0.08, 'the effort outlived command_timeout'
    after = [m for m in joints if stamp_ns(m) > held[-1]]
    assert len(after) > 10 and all(list(m.effort) == [0.0, 0.0] for m in after)
    assert all(list(m.effort) in (valid, [0.0, 0.0]) for m in joints)
    log = suite.log(NAME)
    assert log.count('effort command dropped') == 2, log  # once per kind in the burst
    assert 'is not finite' in log and 'entries, expected 2' in log

    # Stamps are the simulated time of /clock.
    clocks = {c.clock.sec * 10**9 + c.clock.nanosec for c in probe.received('/clock')}
    assert len({stamp_ns(m) for m in joints} & clocks) > 20

    # The markers, while an effort makes the plane push.
    running = threading.Event()
    running.set()

    def stream():
        while running.is_set():
            effort.publish(Float64MultiArray(data=[0.0, -2.0]))
            time.sleep(0.02)

    thread = threading.Thread(target=stream, daemon=True)
    thread.start()
    try:
        check_markers(probe)
    finally:
        running.clear()
        thread.join(2)

    # 1e308 is finite: the first step overflows, the last valid state is kept, nothing is
    # published but ERROR, the clock stops.
    effort.publish(Float64MultiArray(data=[1e308, 0.0]))
    assert probe.wait_for(lambda: sim_status(probe, DiagnosticStatus.ERROR), timeout=10)
    time.sleep(0.3)
    count = len(probe.received('joint_states'))
    probe.clear('/clock')
    time.sleep(1.2)
    assert len(probe.received('joint_states')) == count, 'a faulted plant publishes its state'
    assert len({c.clock.nanosec + 10**9 * c.clock.sec for c in probe.received('/clock')}) == 1
    assert sim_status(probe)[-1].level == DiagnosticStatus.ERROR
    assert all_finite(probe.received('joint_states'))
    assert all_finite(probe.received('constraint_state'))
    assert suite.log(NAME).count('integration stopped') == 1
    # ~/reset: the start state again, zero effort, OK.
    probe.clear()
    response = probe.call(Trigger, f'{NAME}/reset', Trigger.Request())
    assert response.success and 'fault cleared' in response.message, response.message
    joints = probe.wait_for_messages('joint_states', 10)
    # At rest without gravity nor effort: it stays at the start state.
    assert all(list(m.effort) == [0.0, 0.0] and m.position == start_state.position
               and not any(m.velocity) for m in joints)
    assert probe.wait_for(lambda: sim_status(probe, DiagnosticStatus.OK), timeout=5)

    # Run time: initial_positions of another length is refused, a read-only one too; an
    # accepted start is where the next ~/reset goes.
    node = f'{probe.namespace}/{NAME}'
    (short,) = probe.set_parameters(node, {'initial_positions': [0.0]})
    assert not short.successful and 'initial_positions has 1 entries, expected 2' in short.reason
    (fixed,) = probe.set_parameters(node, {'constraint.normal': [0.0, 1.0, 0.0]})
    assert not fixed.successful and 'constraint.normal' in fixed.reason
    (ok,) = probe.set_parameters(node, {'initial_positions': [0.0, 1.0]})
    assert ok.successful, ok.reason
    assert probe.call(Trigger, f'{NAME}/reset', Trigger.Request()).success
    time.sleep(0.1)
    probe.clear()
    assert list(probe.wait_for_messages('joint_states', 3)[-1].position) == [0.0, 1.0]
