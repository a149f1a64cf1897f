"""rp_hybrid_controller's inputs: one freshness rule, joint_states stopping, its own stalls.

The installed controller runs alone (or, in the last tests, against the installed rp_simulator).
Alone, it answers a fixed moving state the test publishes on joint_states, and reports what it
did on ``hybrid_control_state`` (the effort ``tau1, f2`` and the references it used).  Oracle:
the constrained dynamics of the plant model (``RPArm.acceleration``, the simulator's) under that
effort at that state, which give the line's force ``lambda`` and the line acceleration
``ydd = Jy qdd + Jydot qdot`` (written here): served, ``lambda = lambda_d`` and
``ydd = kd (v_d - ydot)``; halted, ``lambda = 0`` and ``ydd = -kd ydot`` (no pressing, no
sliding, gravity compensated: the plane here has gravity along -y0).
"""

import math
import signal
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from executables import REPO

pytestmark = pytest.mark.integration

CONFIG = REPO / 'config/rp_hybrid_controller.yaml'
SIM_CONFIG = REPO / 'config/rp_simulator.yaml'
NAMES = ['rp_joint1', 'rp_joint2']
#: Gravity of the plane here [m/s^2]: zero effort lets the end-effector slide down the line.
GRAVITY = (0.0, -2.0)
GRAVITY_PARAM = {'gravity': f'[{GRAVITY[0]}, {GRAVITY[1]}]'}
KD, KP = 20.0, 100.0  # the config's velocity_gain [1/s] and position_gain [1/s^2]
V_D, LAMBDA_D = 0.1, -5.0
Q1, Q1DOT = 0.3, 0.2  # the fixed state answered [rad, rad/s], on the line
HALTED, OK = 3.0, 0.0  # status codes of hybrid_control_state
#: Agreement of the oracle with an effort computed from the same state [N, m/s^2].
TIGHT = 1e-6


def arm():
    from robotics2_ros.core.rp_dynamics import RPArm, RPArmParams
    return RPArm(RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0, gravity=GRAVITY))


def fixed_state():
    q, qdot = arm().consistent_state(Q1, Q1DOT)
    return JointState(name=NAMES, position=q.tolist(), velocity=qdot.tolist())


def line(q, qdot):
    """(y [m], ydot [m/s]) of the end-effector, y = q2 sin q1."""
    return q[1] * math.sin(q[0]), q[1] * math.cos(q[0]) * qdot[0] + math.sin(q[0]) * qdot[1]


def response(effort, q, qdot):
    """(lambda [N], ydd [m/s^2]) of the plant model under ``effort`` at ``(q, qdot)``."""
    qdd1, qdd2, lam = arm().acceleration(q[0], q[1], qdot[0], qdot[1], *effort)
    q1, q2 = q
    dq1, dq2 = qdot
    ydd = (q2 * math.cos(q1) * qdd1 + math.sin(q1) * qdd2 + 2.0 * math.cos(q1) * dq1 * dq2
           - q2 * math.sin(q1) * dq1 * dq1)
    return lam, ydd


def samples(probe):
    """hybrid_control_state as dicts, in arrival order."""
    out = []
    for msg in probe.received('hybrid_control_state'):
        out.append(dict(zip(msg.layout.dim[0].label.split(','), msg.data)))
    return out


class Streamer:
    """Publishes joint_states (100 Hz) and the desired values (50 Hz) from a thread.

    ``on`` holds the topics being published; the test switches them off and on.
    """

    def __init__(self, probe, values, state=None):
        self.values = dict(values)
        self.state = state or fixed_state()
        self.pubs = {t: probe.publisher(t, Float64) for t in self.values}
        self.pubs['joint_states'] = probe.publisher('joint_states', JointState)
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
                for topic, value in self.values.items():
                    if topic in self.on:
                        self.pubs[topic].publish(Float64(data=float(value)))
            if 'joint_states' in self.on:
                self.pubs['joint_states'].publish(self.state)
            tick += 1
            time.sleep(0.01)

    def stop(self):
        self.running = False
        self.thread.join(2)


def served(s, q, qdot, v_d, lam_d):
    """Whether sample ``s`` is the law's answer to v_d and lambda_d (by the oracle)."""
    lam, ydd = response((s['tau1'], s['f2']), q, qdot)
    _, ydot = line(q, qdot)
    return abs(lam - lam_d) < TIGHT and abs(ydd - KD * (v_d - ydot)) < TIGHT


def start_alone(suite, probe, **params):
    # The law at the state as measured, which the oracle takes (test_predicted_state_* for
    # the prediction).
    suite.start('rp_hybrid_controller', params_file=CONFIG,
                params={**GRAVITY_PARAM, 'predict_state': 'false', **params})
    probe.subscribe('hybrid_control_state', Float64MultiArray, depth=10000)
    probe.subscribe('/diagnostics', DiagnosticArray, depth=1000)


def diagnostics_say(probe, text, level=DiagnosticStatus.WARN):
    name = f'{probe.namespace}/rp_hybrid_controller: hybrid control'
    return any(s.name == name and s.level == level and text in s.message
               for a in probe.received('/diagnostics') for s in a.status)


# Inputs timing out ------------------------------------------------------------------------

@pytest.mark.parametrize('policy, stopped', [
    ('halt', 'contact_force_desired'), ('halt', 'line_velocity_desired'),
    ('zero_task', 'contact_force_desired'), ('zero_task', 'line_velocity_desired')])
def test_one_desired_input_timing_out(probe, suite, policy, stopped):
    # command_timeout 0.5 s: the test's 50 Hz thread shares a busy machine, and the input
    # left on must stay fresh; no timing is asserted.
    start_alone(suite, probe, command_timeout=0.5, stale_input=policy)
    state = fixed_state()
    q, qdot = state.position, state.velocity
    stream = Streamer(probe, {'line_velocity_desired': V_D, 'contact_force_desired': LAMBDA_D})
    try:
        # Both published: both served, status ok.
        assert probe.wait_for(lambda: any(
            s['status'] == OK and served(s, q, qdot, V_D, LAMBDA_D) for s in samples(probe)),
            timeout=20), 'the controller never served v_d and lambda_d'
        stream.on.discard(stopped)
        v_left = 0.0 if stopped == 'line_velocity_desired' else V_D
        lam_left = 0.0 if stopped == 'contact_force_desired' else LAMBDA_D
        if policy == 'halt':
            expected = (HALTED, 0.0, 0.0)  # status, v_d used, lambda_d used: nothing served
        else:
            expected = (OK, v_left, lam_left)  # only the stale input reverts
        before = len(samples(probe))

        def switched():
            return next((k for k, s in enumerate(samples(probe)[before:], before)
                         if (s['status'], s['ydot_desired'], s['lambda_desired']) == expected),
                        None)
        first = probe.wait_for(switched, timeout=20)
        assert first is not None, f'no answer {expected} after {stopped} stopped'
        time.sleep(1.0)  # the other input still published all along
        after = samples(probe)[first:]
    finally:
        stream.stop()
    assert len(after) > 20, len(after)
    status, v_used, lam_used = expected
    for s in after:
        assert (s['status'], s['ydot_desired'], s['lambda_desired']) == expected, s
        assert served(s, q, qdot, v_used, lam_used), s
    log = suite.log('rp_hybrid_controller')
    if policy == 'halt':
        assert probe.wait_for(lambda: 'halting: stale input' in suite.log(
            'rp_hybrid_controller'), timeout=5)
        assert f'{stopped} (' in suite.log('rp_hybrid_controller')
        assert probe.wait_for(lambda: diagnostics_say(probe, f'halted: stale {stopped}'),
                              timeout=10)
    else:
        assert 'halting' not in log
        assert probe.wait_for(lambda: diagnostics_say(probe, f'stale {stopped}'), timeout=10)


def test_a_position_reference_moves_on_at_v_d_between_samples(probe, suite):
    # y_r arrives at 2 Hz only; between two samples the reference the law uses moves at v_d.
    start_alone(suite, probe, command_timeout=1.0)
    state = fixed_state()
    q, qdot = state.position, state.velocity
    y, ydot = line(q, qdot)
    stream = Streamer(probe, {'line_velocity_desired': V_D, 'contact_force_desired': LAMBDA_D})
    reference = probe.publisher('line_position_reference', Float64)
    probe.wait_for_subscribers(reference, timeout=20)
    try:
        for _ in range(5):
            reference.publish(Float64(data=y))
            time.sleep(0.5)
    finally:
        stream.stop()
    used = [s for s in samples(probe) if s['y_reference'] == s['y_reference']]
    assert len(used) > 50, len(used)
    offsets = [s['y_reference'] - y for s in used]
    # v_d x the age of the sample: from 0 up to v_d x 0.5 s (late threads make it more).
    assert min(offsets) >= -1e-12
    assert max(offsets) - min(offsets) > 0.5 * V_D * 0.5, (min(offsets), max(offsets))
    assert max(offsets) <= V_D * 1.0  # never older than command_timeout
    for s in used:
        lam, ydd = response((s['tau1'], s['f2']), q, qdot)
        assert abs(lam - LAMBDA_D) < TIGHT
        assert abs(ydd - (KD * (s['ydot_desired'] - ydot) + KP * s['y_error'])) < TIGHT, s


# joint_states stopping, and stalls of the controller itself ------------------------------

def test_joint_states_stopping_gives_zero_effort_until_they_come_back(probe, suite):
    start_alone(suite, probe)  # command_timeout 0.1 s, watchdog 20 Hz
    probe.subscribe('effort_commands', Float64MultiArray, depth=10000)
    stream = Streamer(probe, {'line_velocity_desired': V_D, 'contact_force_desired': LAMBDA_D})
    try:
        assert probe.wait_for(lambda: any(any(m.data) for m in probe.received(
            'effort_commands')), timeout=20), 'no effort answered'
        stream.on.discard('joint_states')
        time.sleep(0.3)
        probe.clear('effort_commands')
        time.sleep(1.0)
        # 20 Hz nominal; a loaded machine delivers fewer, never none.
        efforts = probe.received('effort_commands')
        assert len(efforts) >= 5, len(efforts)
        assert all(list(m.data) == [0.0, 0.0] for m in efforts), efforts
        assert 'joint_states stopped: commanding zero effort' in suite.log(
            'rp_hybrid_controller')
        assert probe.wait_for(lambda: diagnostics_say(probe, 'no joint_states'), timeout=10)
        stream.on.add('joint_states')
        assert probe.wait_for(lambda: any(any(m.data) for m in probe.received(
            'effort_commands')), timeout=20), 'no effort after joint_states came back'
    finally:
        stream.stop()


def test_a_stall_of_the_controller_neither_halts_nor_zeroes_while_inputs_keep_coming(
        probe, suite):
    # SIGSTOP makes the stall exact: joint_states and desired values queue meanwhile; they
    # must not be taken for stale ones (nor the joint_states for missing) once it runs again.
    proc = suite.start('rp_hybrid_controller', params_file=CONFIG,
                       params={**GRAVITY_PARAM, 'command_timeout': 0.2})
    probe.subscribe('hybrid_control_state', Float64MultiArray, depth=10000)
    probe.subscribe('effort_commands', Float64MultiArray, depth=10000)
    stream = Streamer(probe, {'line_velocity_desired': V_D, 'contact_force_desired': LAMBDA_D})
    try:
        assert probe.wait_for(lambda: len(samples(probe)) >= 20, timeout=20)
        probe.clear()
        for _ in range(3):
            before = len(samples(probe))
            proc.send_signal(signal.SIGSTOP)
            time.sleep(0.6)  # three times command_timeout
            proc.send_signal(signal.SIGCONT)
            assert probe.wait_for(lambda b=before: len(samples(probe)) >= b + 40, timeout=20)
    finally:
        proc.send_signal(signal.SIGCONT)
        stream.stop()
    states = samples(probe)
    assert not [s for s in states if s['status'] != OK], 'halted or held after a stall'
    efforts = probe.received('effort_commands')
    assert not [m for m in efforts if not any(m.data)], 'zero effort after a stall'


def test_after_a_stall_the_controller_answers_the_newest_state_not_a_queue(probe, suite):
    # States queued during a stall, answered in order, would keep the loop a queue behind the
    # plant (0.1 s at 100 Hz, enough to make the velocity loop unstable): only the newest is.
    proc = suite.start('rp_hybrid_controller', params_file=CONFIG,
                       params={**GRAVITY_PARAM, 'command_timeout': 1.0})
    probe.subscribe('hybrid_control_state', Float64MultiArray, depth=10000)
    pub = probe.publisher('joint_states', JointState)
    probe.wait_for_subscribers(pub, timeout=20)
    published = []  # (monotonic time [s], y [m]) of every state sent
    running = threading.Event()
    running.set()

    def stream():
        k = 0
        while running.is_set():
            q, qdot = arm().consistent_state(0.1 + 1e-4 * k, Q1DOT)
            published.append((time.monotonic(), round(q[1] * math.sin(q[0]), 12)))
            pub.publish(JointState(name=NAMES, position=q.tolist(), velocity=qdot.tolist()))
            k += 1
            time.sleep(0.01)

    thread = threading.Thread(target=stream, daemon=True)
    thread.start()
    stalls = []
    try:
        assert probe.wait_for(lambda: len(samples(probe)) >= 20, timeout=20)
        for _ in range(3):
            before = len(samples(probe))
            proc.send_signal(signal.SIGSTOP)
            t0 = time.monotonic()
            time.sleep(0.6)
            stalls.append((t0, time.monotonic()))
            proc.send_signal(signal.SIGCONT)
            assert probe.wait_for(lambda b=before: len(samples(probe)) >= b + 20, timeout=20)
    finally:
        proc.send_signal(signal.SIGCONT)
        running.clear()
        thread.join(2)
    answered = {round(s['y'], 12) for s in samples(probe)}
    for t0, t1 in stalls:
        during = [y for t, y in published if t0 + 0.02 <= t <= t1 - 0.02]
        # 100 Hz for 0.6 s, fewer on a loaded machine; a queue of 10 would answer 6 of 6.
        assert len(during) >= 6, len(during)
        # The newest before the process ran again, perhaps one more in flight; not a queue.
        assert sum(y in answered for y in during) <= 2, sum(y in answered for y in during)


# Against the simulator -------------------------------------------------------------------

def test_in_the_loop_a_stale_input_halts_the_arm_where_it_is_and_releases_the_force(
        probe, suite):
    # v_d stops, lambda_d goes on: the arm stops sliding and the force is released (halt),
    # with gravity compensated: zero effort would let the end-effector slide down the line.
    suite.start('rp_simulator', params_file=SIM_CONFIG,
                params={**GRAVITY_PARAM, 'publish_rate_hz': 200.0, 'command_timeout': 0.5})
    suite.start('rp_hybrid_controller', params_file=CONFIG,
                params={**GRAVITY_PARAM, 'command_timeout': 0.3})
    probe.subscribe('joint_states', JointState, depth=10000)
    probe.subscribe('constraint_state', Float64MultiArray, depth=10000)
    probe.subscribe('hybrid_control_state', Float64MultiArray, depth=10000)
    pubs = {t: probe.publisher(t, Float64) for t in ('line_velocity_desired',
                                                     'contact_force_desired')}
    for pub in pubs.values():
        probe.wait_for_subscribers(pub, timeout=20)
    probe.wait_for_messages('hybrid_control_state', 1, timeout=20)

    def publish_for(seconds, topics):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for t in topics:
                pubs[t].publish(Float64(data=V_D if t == 'line_velocity_desired'
                                        else LAMBDA_D))
            time.sleep(0.02)

    publish_for(2.0, pubs)
    # On a loaded machine the probe's joint_states reader may match late: slide on until 50
    # states have come in.
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and len(probe.received('joint_states')) < 50:
        publish_for(0.1, pubs)
    sliding = [line(m.position, m.velocity)[1] for m in probe.received('joint_states')[-50:]]
    assert len(sliding) == 50, f'{len(sliding)} joint_states in 22 s'
    assert min(sliding) > 0.5 * V_D, 'the arm did not slide up the line'
    before = len(samples(probe))
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and not any(
            s['status'] == HALTED for s in samples(probe)[before:]):
        publish_for(0.1, ['contact_force_desired'])
    assert any(s['status'] == HALTED for s in samples(probe)[before:]), 'never halted'
    publish_for(1.0, ['contact_force_desired'])  # the arm comes to rest
    probe.clear()
    publish_for(1.0, ['contact_force_desired'])
    states = probe.received('joint_states')
    lams = [m.data[2] for m in probe.received('constraint_state')]
    assert len(states) > 20 and len(lams) > 20
    ys = [line(m.position, m.velocity)[0] for m in states]
    # At rest where it halted: zero effort would have let it slide down by about 0.5 m.
    assert max(ys) - min(ys) < 0.02, (min(ys), max(ys))
    assert max(abs(line(m.position, m.velocity)[1]) for m in states) < 0.02
    # The force released although lambda_d was still published: nothing is served.
    assert max(abs(lam) for lam in lams) < 0.05, max(abs(lam) for lam in lams)
    # Not by a zero effort: it holds the arm against gravity.
    assert all(any(m.effort) for m in states)


def test_in_the_loop_the_force_is_lambda_d_where_the_plant_samples_it(probe, suite):
    # The plant applies each effort from the state it answered to its next step and reports the
    # force there: a law answering the state as measured is off by the force's drift over a
    # step (2.3e-3 N at 100 Hz sliding up from y = 0.2 m at 0.2 m/s, pressing with 10 N, in the
    # core's model); one answering the state predicted a step ahead is not (predict_state, the
    # default).
    suite.start('rp_simulator', params_file=SIM_CONFIG,
                params={'command_timeout': 0.5, 'initial_q1': 0.2})
    suite.start('rp_hybrid_controller', params_file=CONFIG, params={'command_timeout': 0.5})
    probe.subscribe('constraint_state', Float64MultiArray, depth=10000)
    pubs = {t: probe.publisher(t, Float64) for t in ('line_velocity_desired',
                                                     'contact_force_desired')}
    for pub in pubs.values():
        probe.wait_for_subscribers(pub, timeout=20)
    probe.wait_for_messages('constraint_state', 1, timeout=20)

    def publish_for(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            pubs['line_velocity_desired'].publish(Float64(data=0.2))
            pubs['contact_force_desired'].publish(Float64(data=-10.0))
            time.sleep(0.02)

    publish_for(0.5)  # transient
    probe.clear()
    publish_for(1.0)
    errors = sorted(abs(m.data[2] + 10.0) for m in probe.received('constraint_state'))
    assert len(errors) > 30, len(errors)  # 100 Hz for 1 s, fewer on a loaded machine
    # Late answers (the plant holding an effort longer) add to it now and then: the median.
    assert errors[len(errors) // 2] < 1e-3, errors[len(errors) // 2]
