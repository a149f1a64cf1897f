"""hybrid_force_controller, the installed executable, alone against states the test publishes.

The Panda's hand is held on a horizontal plane through it (normal +z).  The test publishes a
fixed moving state on that plane, the desired force and tangent velocity, and reads the
efforts the node sends.  Oracle: Pinocchio's KKT forward dynamics of the plant under that
effort at that state (``test_hybrid_force_control.kkt_plant``, the constraint rows built in the
test), which give the plane's force ``lambda`` and the hand's tangential acceleration: served,
``lambda = lambda_d`` and ``a_t = kd (v_d - v)``; halted, ``lambda = 0`` and ``a_t = -kd v``.
The in-the-loop test against ``constrained_arm_simulator`` (the issue's 1 kHz target) is
``test_hybrid_force_in_the_loop.py``.
"""

import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped
import numpy as np
import pinocchio as pin
import pytest
from sensor_msgs.msg import JointState
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, Float64MultiArray, String

from executables import exit_code_and_log, REPO
from test_hybrid_force_control import (
    CHAIN, constrained_model, hand_pose, HOME, JOINTS, kkt_plant, on_constraint_velocity,
    rows_and_drift, XML)

pytestmark = pytest.mark.integration

KD = 20.0  # the config's velocity_gain [1/s]
LAMBDA_D = 10.0  # [N]: pressing down on the table, which pushes the hand up along +normal
V_D = (0.05, -0.02, 0.3)  # [m/s]; the z part is not tangent and must be dropped
HALTED, SATURATED, HELD = 3.0, 1.0, 2.0
LIMITS = np.asarray(CHAIN.arm.model.effortLimit, dtype=float)
MODEL = constrained_model(HOME)
QDOT = on_constraint_velocity(MODEL, HOME, np.array([0.3, -0.2, 0.1, 0.2, -0.3, 0.1, 0.2]))


def _yaml_block(text, indent=6):
    return '|\n' + '\n'.join(' ' * indent + line for line in text.splitlines())


def params_file(tmp_path, **extra):
    point = [float(v) for v in hand_pose(HOME)[0]]
    lines = ['/**:', '  ros__parameters:', '    robot_description: ' + _yaml_block(XML),
             '    tip_link: panda_hand', '    constraint.type: plane',
             f'    constraint.point: [{point[0]!r}, {point[1]!r}, {point[2]!r}]',
             '    constraint.normal: [0.0, 0.0, 1.0]', '    predict_state: false',
             '    force_integral_gain: 0.0', '    command_timeout: 0.5']
    lines += [f'    {k}: {v}' for k, v in extra.items()]
    path = tmp_path / 'hfc.yaml'
    path.write_text('\n'.join(lines) + '\n')
    return path


def fixed_state():
    return JointState(name=list(JOINTS), position=HOME.tolist(), velocity=QDOT.tolist(),
                      effort=[0.0] * 7)


def twist(linear, frame_id=''):
    msg = TwistStamped()
    msg.header.frame_id = frame_id
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(v) for v in linear)
    return msg


class Streamer:
    """Publishes joint_states (100 Hz), the force and the twist (50 Hz) from a thread."""

    def __init__(self, probe, force=LAMBDA_D, velocity=V_D, frame_id=''):
        self.force, self.velocity, self.frame_id = force, velocity, frame_id
        self.state = fixed_state()
        self.pubs = {'contact_force_desired': probe.publisher('contact_force_desired', Float64),
                     'tangent_velocity_desired': probe.publisher('tangent_velocity_desired',
                                                                 TwistStamped),
                     'joint_states': probe.publisher('joint_states', JointState)}
        for pub in self.pubs.values():
            probe.wait_for_subscribers(pub, timeout=20)
        self.on = set(self.pubs)
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        tick = 0
        while self.running:
            if tick % 2 == 0:
                if 'contact_force_desired' in self.on:
                    self.pubs['contact_force_desired'].publish(Float64(data=float(self.force)))
                if 'tangent_velocity_desired' in self.on:
                    self.pubs['tangent_velocity_desired'].publish(
                        twist(self.velocity, self.frame_id))
            if 'joint_states' in self.on:
                self.pubs['joint_states'].publish(self.state)
            tick += 1
            time.sleep(0.01)

    def stop(self):
        self.running = False
        self.thread.join(2)


def response(effort):
    """(lambda [N], tangential acceleration (3,) [m/s^2], v (3,)) of the plant at the state."""
    qdd, lam = kkt_plant(MODEL, HOME, QDOT, np.asarray(effort))
    _, drift, jac = rows_and_drift(MODEL, HOME, QDOT)
    # The hand's linear acceleration J_v qdd + Jdot_v qdot: Jdot_v qdot from the frame's
    # classical acceleration, whose normal part is the drift.
    data = MODEL.model.createData()
    frame = MODEL.model.getFrameId('panda_hand', pin.BODY)
    pin.forwardKinematics(MODEL.model, data, HOME, QDOT, np.zeros(7))
    bias = pin.getFrameClassicalAcceleration(MODEL.model, data, frame,
                                             pin.LOCAL_WORLD_ALIGNED).linear
    assert abs(bias[2] - drift[0]) < 1e-12
    acc = jac[:3] @ qdd + bias
    tangent = np.diag([1.0, 1.0, 0.0])
    return float(lam[0]), tangent @ acc, tangent @ (jac[:3] @ QDOT)


def served(effort, lam_d, v_d):
    lam, acc, v = response(effort)
    expected = KD * (np.diag([1.0, 1.0, 0.0]) @ np.asarray(v_d) - v)
    return abs(lam - lam_d) < 1e-6 and np.max(np.abs(acc - expected)) < 1e-6


def samples(probe):
    return [dict(zip(m.layout.dim[0].label.split(','), m.data))
            for m in probe.received('hybrid_control_state')]


def efforts(probe):
    return [np.array(m.data) for m in probe.received('effort_commands')]


def start(suite, probe, tmp_path, **extra):
    suite.start('hybrid_force_controller', params_file=params_file(tmp_path, **extra))
    probe.subscribe('hybrid_control_state', Float64MultiArray, depth=10000)
    probe.subscribe('effort_commands', Float64MultiArray, depth=10000)
    probe.subscribe('/diagnostics', DiagnosticArray, depth=1000)


def diagnostics_say(probe, text, level=DiagnosticStatus.WARN):
    name = f'{probe.namespace}/hybrid_force_controller: hybrid force control'
    return any(s.name == name and s.level == level and text in s.message
               for a in probe.received('/diagnostics') for s in a.status)


def test_served_the_plane_pushes_with_lambda_d_the_hand_slides_at_v_d_gains_change(
        probe, suite, tmp_path):
    start(suite, probe, tmp_path)
    stream = Streamer(probe)
    try:
        assert probe.wait_for(lambda: any(served(e, LAMBDA_D, V_D) for e in efforts(probe)),
                              timeout=30), 'the controller never served lambda_d and v_d'
        time.sleep(0.5)
        states = [s for s in samples(probe) if s['status'] == 0.0]
        # Gains apply at run time; read-only and out-of-range changes are refused.
        node = f'{probe.namespace}/hybrid_force_controller'
        (result,) = probe.set_parameters(node, {'velocity_gain': 5.0})
        assert result.successful, result.reason
        (refused,) = probe.set_parameters(node, {'constraint.type': 'line'})
        assert not refused.successful
        (out_of_range,) = probe.set_parameters(node, {'effort_limit_scale': 2.0})
        assert not out_of_range.successful

        def served_with_kd_5():
            lam, acc, v = response(efforts(probe)[-1])
            expected = 5.0 * (np.diag([1.0, 1.0, 0.0]) @ np.asarray(V_D) - v)
            return abs(lam - LAMBDA_D) < 1e-6 and np.max(np.abs(acc - expected)) < 1e-6
        assert probe.wait_for(served_with_kd_5, timeout=20), 'the new gain was not applied'
    finally:
        stream.stop()
    assert len(states) > 20
    for s in states:
        tau = [s[f'tau.{j}'] for j in JOINTS]
        assert served(tau, LAMBDA_D, V_D), s
        assert s['lambda_desired.normal'] == LAMBDA_D
        assert s['v_desired.z'] == 0.0 and s['v_desired.x'] == V_D[0]
        assert abs(s['h.normal']) < 1e-12


def test_a_stale_force_halts_the_whole_command_and_joint_states_stopping_zero_it(
        probe, suite, tmp_path):
    start(suite, probe, tmp_path)
    stream = Streamer(probe)
    try:
        assert probe.wait_for(lambda: any(served(e, LAMBDA_D, V_D) for e in efforts(probe)),
                              timeout=30)
        stream.on.discard('contact_force_desired')
        before = len(samples(probe))
        assert probe.wait_for(lambda: any(s['status'] == HALTED
                                          for s in samples(probe)[before:]), timeout=20)
        time.sleep(0.5)
        halted = [s for s in samples(probe)[before:] if s['status'] == HALTED]
        assert len(halted) > 10
        for s in halted:
            # Neither the force nor the sliding: lambda = 0 and the hand braked (v_d = 0).
            assert served([s[f'tau.{j}'] for j in JOINTS], 0.0, (0.0, 0.0, 0.0)), s
        assert 'halting: stale input contact_force_desired' in suite.log(
            'hybrid_force_controller')
        assert probe.wait_for(lambda: diagnostics_say(probe, 'halted: stale contact_force'),
                              timeout=10)
        stream.on.discard('joint_states')
        time.sleep(0.7)
        probe.clear('effort_commands')
        time.sleep(0.6)
        zeros = efforts(probe)
        assert len(zeros) >= 5 and all(not e.any() and e.size == 7 for e in zeros)
        assert 'joint_states stopped: commanding zero effort' in suite.log(
            'hybrid_force_controller')
    finally:
        stream.stop()


BAD_FORCES = [math.nan, math.inf, -math.inf]
BAD_TWISTS = [((math.nan, 0.0, 0.0), ''), ((0.0, math.inf, 0.0), ''), ((0.1, 0.0, 0.0), 'world'),
              ((0.1, 0.0, 0.0), 'panda_link3')]


def test_bad_input_never_raises_sends_nothing_unsafe_and_says_why(probe, suite, tmp_path):
    start(suite, probe, tmp_path)
    stream = Streamer(probe)
    force = stream.pubs['contact_force_desired']
    velocity = stream.pubs['tangent_velocity_desired']
    joints = stream.pubs['joint_states']
    try:
        assert probe.wait_for(lambda: any(served(e, LAMBDA_D, V_D) for e in efforts(probe)),
                              timeout=30)
        probe.clear('effort_commands')
        # Alone on their topics (the subscriptions keep the newest message only, and a good
        # one would replace a bad one not yet taken), within command_timeout: each bad one is
        # dropped, so every effort is still the answer to the good values.
        stream.on -= {'contact_force_desired', 'tangent_velocity_desired'}
        for value in BAD_FORCES:
            force.publish(Float64(data=value))
            time.sleep(0.05)
        for linear, frame in BAD_TWISTS:
            velocity.publish(twist(linear, frame))
            time.sleep(0.05)
        stream.on |= {'contact_force_desired', 'tangent_velocity_desired'}
        assert all(served(e, LAMBDA_D, V_D) for e in efforts(probe)), 'a bad value was used'
        # Huge finite values: efforts clamped to the URDF's limits (or held at zero).
        for huge in (1e308, -1e308, 1e6):
            stream.force = huge
            time.sleep(0.2)
        stream.force = LAMBDA_D
        stream.velocity = (1e308, 0.0, 0.0)
        time.sleep(0.2)
        stream.velocity = V_D
        # joint_states the node cannot use: zero effort, said why.
        stream.on.discard('joint_states')
        time.sleep(0.05)
        bad_states = [JointState(name=list(JOINTS[:6]), position=HOME[:6].tolist(),
                                 velocity=QDOT[:6].tolist()),
                      JointState(name=list(JOINTS), position=[math.nan] * 7,
                                 velocity=QDOT.tolist()),
                      JointState(name=list(JOINTS), position=HOME.tolist()),
                      JointState(name=list(JOINTS), position=HOME.tolist(),
                                 velocity=[1e308] * 7)]
        for msg in bad_states:
            joints.publish(msg)
            time.sleep(0.05)
        time.sleep(0.3)
    finally:
        stream.stop()
    sent = efforts(probe)
    assert sent and all(e.size == 7 and np.all(np.isfinite(e)) and np.all(np.abs(e) <= LIMITS)
                        for e in sent)
    assert any(np.isclose(np.abs(e), LIMITS).any() for e in sent), 'nothing was clamped'
    statuses = {s['status'] for s in samples(probe)}
    assert SATURATED in statuses or HELD in statuses
    log = suite.log('hybrid_force_controller')
    assert 'contact_force_desired dropped' in log and 'not finite' in log
    assert "frame_id 'world' is not base_link" in log
    assert "frame_id 'panda_link3' is not base_link" in log
    assert 'joint_states refused: joint_states lacks joint(s) panda_joint7' in log
    assert 'joint_states carries no velocities' in log
    assert 'saturating' in log


# In the loop, against a lock-step plant in the test -------------------------------------

class LockStepPlant:
    """The Panda on the plane, integrated here; the controller answers every tick.

    Each tick publishes ``joint_states`` (stamped with the plant's time, effort = the effort
    applied over the previous period) and ``constraint_state`` (``lambda.normal`` of that state
    under that effort, and that ``stamp``, as the simulator does), waits for the controller's
    answer to that very stamp (``hybrid_control_state``'s ``stamp`` and ``tau.<joint>``), and
    integrates one period under it (RK4 with projection, ``ConstrainedIntegrator``): the timing
    of a simulator whose answers always arrive within the period, whatever the machine's load.
    """

    def __init__(self, probe, plant, period):
        from robotics2_ros.core.constrained.integration import ConstrainedIntegrator
        self.probe, self.plant, self.period = probe, plant, period
        self.integrator = ConstrainedIntegrator(plant, period)
        self.answers = {}
        self.event = threading.Event()
        self.pub_js = probe.publisher('joint_states', JointState)
        self.pub_cs = probe.publisher('constraint_state', Float64MultiArray)
        self.pub_force = probe.publisher('contact_force_desired', Float64)
        self.pub_twist = probe.publisher('tangent_velocity_desired', TwistStamped)
        probe.node.create_subscription(Float64MultiArray, 'hybrid_control_state',
                                       self._on_state, 10)
        for pub in (self.pub_js, self.pub_cs, self.pub_force, self.pub_twist):
            probe.wait_for_subscribers(pub, timeout=20)

    def _on_state(self, msg):
        s = dict(zip(msg.layout.dim[0].label.split(','), msg.data))
        self.answers[s['stamp']] = s
        self.event.set()

    def run(self, q, qdot, ticks, force, velocity):
        from robotics2_ros.ros.conversions import float64_array
        applied = self.plant.terms(q, qdot).bias
        log = []
        for k in range(ticks):
            sec, nanosec = 100 + k // 1000, (k % 1000) * 1_000_000
            stamp = sec + 1e-9 * nanosec  # the node's and the simulator's form
            lam = float(self.integrator.multiplier(q, qdot, applied)[0])
            js = JointState(name=list(JOINTS), position=q.tolist(), velocity=qdot.tolist(),
                            effort=applied.tolist())
            js.header.stamp.sec, js.header.stamp.nanosec = sec, nanosec
            self.pub_force.publish(Float64(data=force))
            self.pub_twist.publish(twist(velocity))
            self.event.clear()
            self.pub_js.publish(js)
            self.pub_cs.publish(float64_array([0.0, 0.0, lam, 0.0, 0.0, stamp],
                                              ['h.normal', 'hdot.normal', 'lambda.normal',
                                               'kinetic_energy', 'potential_energy', 'stamp']))
            deadline = time.monotonic() + 5.0
            while stamp not in self.answers:
                assert self.event.wait(max(deadline - time.monotonic(), 0.0)), (
                    f'no answer to tick {k}')
                self.event.clear()
            answer = self.answers.pop(stamp)
            link = self.plant.arm.kinematics(q, ('panda_hand',)).jacobians['panda_hand']
            log.append((k * self.period, lam, link[:3] @ qdot, answer))
            applied = np.array([answer[f'tau.{j}'] for j in JOINTS])
            q, qdot = self.integrator.step(q, qdot, applied)
        return log


@pytest.mark.parametrize('mismatch, gain, within', [(0.0, 0.0, True), (0.03, 0.0, False),
                                                    (0.03, 20.0, True)])
def test_in_the_loop_at_1_khz_lambda_within_2_percent_and_v_within_1_cm_s(
        probe, suite, tmp_path, mismatch, gain, within):
    # The plant's links are heavier than the controller's URDF says by ``mismatch``: without
    # force feedback lambda misses lambda_d by far more than 2 % (a gravity error the plane
    # takes), with it lambda is within 2 %: the feedback pairs constraint_state with its
    # joint_states by stamp through ROS.
    from robotics2_ros.tools.force_mismatch_study import scaled_model
    start(suite, probe, tmp_path, predict_state='true', force_integral_gain=gain)
    plant = scaled_model(MODEL, 1.0 + mismatch)
    velocity = (0.05, -0.03, 0.0)
    loop = LockStepPlant(probe, plant, 0.001)
    log = loop.run(HOME.copy(), np.zeros(7), 500, LAMBDA_D, velocity)
    kept = [(lam, v, s) for t, lam, v, s in log if t >= 0.35]
    assert all(s['status'] == 0.0 for _, _, s in kept)
    force_error = max(abs(lam - LAMBDA_D) for lam, _, _ in kept)
    velocity_error = max(float(np.linalg.norm(v - np.array(velocity))) for _, v, _ in kept)
    orientation_error = max(s['orientation_error'] for _, _, s in kept)
    print(f'mismatch {mismatch:.0%}, ki {gain:g}: max |lambda - lambda_d| {force_error:.2e} N, '
          f'max |v - v_d| {velocity_error:.2e} m/s, max |log(R_d R^T)| '
          f'{orientation_error:.2e} rad')
    # The hand stays on the plane (the plant's projection) and keeps its orientation (the
    # law's task; a wrong model disturbs it as it disturbs the tangent motion).
    assert all(abs(s['h.normal']) < 1e-9 for _, _, s in kept)
    assert orientation_error < (1e-4 if mismatch == 0.0 else 5e-2), orientation_error
    if within:
        assert force_error <= 0.02 * LAMBDA_D, force_error
        assert velocity_error <= 0.01, velocity_error
    else:
        assert force_error > 0.1 * LAMBDA_D, force_error


def test_on_a_line_the_force_topic_is_dropped_and_the_hand_slides_pressing_on_nothing(
        probe, suite, tmp_path):
    # A line along x through the hand: two normal rows, no single normal for a Float64.
    model = constrained_model(HOME, 'line', (1.0, 0.0, 0.0))
    qdot = on_constraint_velocity(model, HOME, np.array([0.3, -0.2, 0.1, 0.2, -0.3, 0.1, 0.2]))
    path = params_file(tmp_path, **{'constraint.type': 'line',
                                    'constraint.direction': '[1.0, 0.0, 0.0]'})
    suite.start('hybrid_force_controller', params_file=path)
    probe.subscribe('hybrid_control_state', Float64MultiArray, depth=10000)
    stream = Streamer(probe)
    stream.state = JointState(name=list(JOINTS), position=HOME.tolist(),
                              velocity=qdot.tolist(), effort=[0.0] * 7)
    try:
        assert probe.wait_for(lambda: len(samples(probe)) > 30, timeout=30)
    finally:
        stream.stop()
    _, _, jac = rows_and_drift(model, HOME, qdot)
    v = jac[:3] @ qdot
    for s in samples(probe)[-20:]:
        assert s['lambda_desired.normal_1'] == 0.0 and s['lambda_desired.normal_2'] == 0.0
        qdd, lam = kkt_plant(model, HOME, qdot, [s[f'tau.{j}'] for j in JOINTS])
        assert np.max(np.abs(lam)) < 1e-6, lam
        assert s['v_desired.x'] == V_D[0] and s['v_desired.y'] == 0.0
        # Along the line: a_x = kd (v_d,x - v_x) (the plant's, from J qdd + Jdot qdot).
        data = model.model.createData()
        frame = model.model.getFrameId('panda_hand', pin.BODY)
        pin.forwardKinematics(model.model, data, HOME, qdot, qdd)
        acc = pin.getFrameClassicalAcceleration(model.model, data, frame,
                                                pin.LOCAL_WORLD_ALIGNED).linear
        assert abs(acc[0] - KD * (V_D[0] - v[0])) < 1e-6
    assert 'a line has two normal rows' in suite.log('hybrid_force_controller')


@pytest.mark.parametrize('extra, cause', [
    ({'constraint.normal': '[0.0, 0.0, 0.0]'}, 'constraint.normal refused'),
    ({'constraint.link': 'no_such_link'}, "constraint.link 'no_such_link' is not on the chain"),
    ({'hold_start_posture': 'false', 'posture': '[0.0, 0.1]'}, 'posture has 2 entries'),
    ({'velocity_gain': '-1.0'}, 'velocity_gain'),
])
def test_a_configuration_it_cannot_run_stops_it_at_start_up_naming_the_cause(
        tmp_path, extra, cause):
    code, log = exit_code_and_log('hybrid_force_controller',
                                  ['--params-file', str(params_file(tmp_path, **extra))],
                                  tmp_path / 'hfc.log', timeout=30)
    assert code == 2, log
    assert cause in log, log
    assert 'Traceback' not in log


def test_the_config_file_waits_for_the_description_on_the_topic_then_answers(probe, suite):
    # The Panda's tree branches at the hand (two fingers): tip_link names the chain's end.
    suite.start('hybrid_force_controller',
                params_file=REPO / 'config/hybrid_force_controller.yaml',
                params={'tip_link': 'panda_hand'})
    probe.subscribe('effort_commands', Float64MultiArray, depth=1000)
    assert probe.wait_for(lambda: 'waiting for robot_description' in suite.log(
        'hybrid_force_controller'), timeout=30)
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    description = probe.node.create_publisher(String, 'robot_description', qos)
    description.publish(String(data='<robot name="broken"><link name="a"/>'))
    assert probe.wait_for(lambda: 'robot_description refused' in suite.log(
        'hybrid_force_controller'), timeout=20)
    description.publish(String(data=XML))
    assert probe.wait_for(lambda: 'robot_description accepted' in suite.log(
        'hybrid_force_controller'), timeout=20)
    joints = probe.publisher('joint_states', JointState)
    probe.wait_for_subscribers(joints, timeout=20)

    def answered():
        joints.publish(fixed_state())
        return any(len(m.data) == 7 and any(m.data) for m in probe.received('effort_commands'))
    assert probe.wait_for(answered, timeout=20, period=0.05)

