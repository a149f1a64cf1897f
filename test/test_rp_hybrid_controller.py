"""Integration: rp_hybrid_controller against rp_simulator, both installed, over real topics.

Oracles: the force and the state the simulator publishes (``constraint_state``'s lambda,
``joint_states``), with ``ydot = q2 cos q1 q1dot + sin q1 q2dot`` written here, against the
references the test itself publishes.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
import yaml

from executables import exit_code_and_log, REPO

pytestmark = pytest.mark.integration

CONFIG = REPO / 'config/rp_hybrid_controller.yaml'
SIM_CONFIG = REPO / 'config/rp_simulator.yaml'
NAMES = ['rp_joint1', 'rp_joint2']
#: Piecewise-constant references (v_d [m/s], lambda_d [N], duration [s]): slide up pressing,
#: slide back pressing harder, then a slow slide pulling (lambda_d > 0, a bilateral line).
PHASES = [(0.1, -5.0, 2.5), (-0.1, -10.0, 2.5), (0.05, 3.0, 2.0)]
TRANSIENT = 0.5


def yaml_parameters(path, node):
    return yaml.safe_load(path.read_text())[f'/**/{node}']['ros__parameters']


def test_config_lists_every_parameter_and_the_model_is_the_simulators():
    from robotics2_ros.nodes.rp_hybrid_controller import PARAMETERS
    from robotics2_ros.nodes.rp_simulator import PARAMETERS as SIM_PARAMETERS
    values = yaml_parameters(CONFIG, 'rp_hybrid_controller')
    assert set(values) == {s.name for s in PARAMETERS}
    for spec in PARAMETERS:
        value = values[spec.name]
        if spec.element_type is float:
            items = value if spec.is_array else [value]
            assert all(isinstance(v, float) for v in items), spec.name
        assert spec.check(value) is None, spec.name
        assert value == spec.default, spec.name
    # The RPArmParams fields, by the simulator's names: same specs, same YAML values.
    ours = {s.name: s for s in PARAMETERS}
    sim = {s.name: s for s in SIM_PARAMETERS}
    sim_values = yaml_parameters(SIM_CONFIG, 'rp_simulator')
    for name in ('link1_inertia', 'link2_inertia', 'link2_mass', 'link2_com_offset', 'line_x',
                 'link1_mass', 'link1_com_distance', 'gravity'):
        assert ours[name] == sim[name], name
        assert values[name] == sim_values[name], name


def line_rate(msg):
    q1, q2 = msg.position
    dq1, dq2 = msg.velocity
    return q2 * math.cos(q1) * dq1 + math.sin(q1) * dq2


def stalled_times(probe):
    """Receipt times of joint_states reporting zero applied effort: the effort timed out.

    On a loaded machine the loop can stall for more than the simulator's command_timeout;
    the simulator then applies zero effort and the force on the line is released, which is
    the simulator's safety rule at work, not the controller's answer.
    """
    with probe.lock:
        pairs = list(zip(probe.receipt_times['joint_states'], probe.messages['joint_states']))
    return [t for t, m in pairs if len(m.effort) and not any(m.effort)]


def near(t, times, before=0.5, after=0.05):
    return any(t - before <= s <= t + after for s in times)


#: The plant at 200 Hz; its effort timeout 0.5 s, so that a late answer on a loaded CI machine
#: holds the last effort instead of releasing the force (a stall these tests leave out).
SIM_200HZ = {'publish_rate_hz': 200.0, 'command_timeout': 0.5}


def publish_for(pubs, v_d, lam_d, seconds, period=0.02):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pubs['v'].publish(Float64(data=float(v_d)))
        pubs['f'].publish(Float64(data=float(lam_d)))
        time.sleep(period)


def test_lambda_and_line_velocity_track_piecewise_constant_references(probe, suite):
    suite.start('rp_simulator', params_file=SIM_CONFIG, params=SIM_200HZ)
    # Input timeout 0.5 s: this test is about tracking, not staleness; the test's own
    # publisher thread shares the probe's process and can be late on a loaded machine.
    suite.start('rp_hybrid_controller', params_file=CONFIG, params={'command_timeout': 0.5})
    probe.subscribe('joint_states', JointState, depth=5000)
    probe.subscribe('constraint_state', Float64MultiArray, depth=5000)
    probe.subscribe('effort_commands', Float64MultiArray, depth=5000)
    probe.subscribe('hybrid_control_state', Float64MultiArray, depth=5000)
    pubs = {'v': probe.publisher('line_velocity_desired', Float64),
            'f': probe.publisher('contact_force_desired', Float64)}
    for pub in pubs.values():
        probe.wait_for_subscribers(pub, timeout=20)
    for topic in ('effort_commands', 'constraint_state', 'joint_states'):
        probe.wait_for_messages(topic, 1, timeout=20)
    spans = []
    for v_d, lam_d, duration in PHASES:
        start = time.monotonic()
        publish_for(pubs, v_d, lam_d, duration)
        spans.append((start + TRANSIENT, time.monotonic(), v_d, lam_d))
    with probe.lock:
        constraint = list(zip(probe.receipt_times['constraint_state'],
                              probe.messages['constraint_state']))
        joints = list(zip(probe.receipt_times['joint_states'], probe.messages['joint_states']))
    # Stalled ticks (a loaded machine) and their neighbours are left out of the grading.
    stalls = [t for t in stalled_times(probe) if t >= spans[0][0]]
    for t0, t1, v_d, lam_d in spans:
        lams = [m.data[2] for t, m in constraint if t0 <= t <= t1 and not near(t, stalls)]
        rates = [line_rate(m) for t, m in joints if t0 <= t <= t1 and not near(t, stalls)]
        # 200 Hz for 1.5 s at least; a loaded machine delivers fewer (and stalls leave more
        # out), never a handful.
        assert len(lams) > 20 and len(rates) > 20
        worst_force = max(abs(lam - lam_d) for lam in lams)
        worst_rate = max(abs(r - v_d) for r in rates)
        assert worst_force <= 0.02 * abs(lam_d), (v_d, lam_d, worst_force)
        assert worst_rate <= 0.01, (v_d, lam_d, worst_rate)
    # Same model as the plant: the force feedback finds no model error, so its correction
    # stays at rounding level (a measurement paired with the wrong tick would move it).
    states = probe.received('hybrid_control_state')
    labels = states[-1].layout.dim[0].label.split(',')
    corrections = [m.data[labels.index('force_integral')] for m in states]
    assert len(corrections) > 300
    assert max(abs(c) for c in corrections) < 1e-6


def joint_state(position, velocity, names=NAMES):
    return JointState(name=list(names), position=[float(v) for v in position],
                      velocity=[float(v) for v in velocity])


#: joint_states the node cannot use, and what its log must say about each.
BAD_STATES = [
    (joint_state([0.1, 1.0], [0.0, 0.0], ['rp_joint1', 'rp_joint1']), 'twice'),
    (JointState(name=NAMES, position=[0.1], velocity=[0.0, 0.0]), 'positions'),
    (joint_state([math.nan, 1.0], [0.0, 0.0]), 'position of rp_joint1 is not finite'),
    (joint_state([0.1, 1.0], [math.inf, 0.0]), 'velocity of rp_joint1 is not finite'),
    (joint_state([1.7, 1.0], [0.0, 0.0]), 'outside the domain'),
    (JointState(name=NAMES, position=[0.1, 1.0]), 'no velocities'),
]


def test_bad_input_gives_finite_efforts_within_the_limits_and_says_why(probe, suite):
    limits = (7.0, 9.0)
    suite.start('rp_hybrid_controller', params_file=CONFIG,
                params={'effort_limits': f'[{limits[0]}, {limits[1]}]'})
    probe.subscribe('effort_commands', Float64MultiArray, depth=1000)
    probe.subscribe('/diagnostics', DiagnosticArray, depth=1000)
    pubs = {name: probe.publisher(name, kind) for name, kind in (
        ('joint_states', JointState), ('line_velocity_desired', Float64),
        ('contact_force_desired', Float64), ('line_position_reference', Float64))}
    for pub in pubs.values():
        probe.wait_for_subscribers(pub, timeout=20)
    good = joint_state([0.2, 1.0 / math.cos(0.2)], [0.1, 1.0 / math.cos(0.2) * math.tan(0.2)
                                                     * 0.1])

    def answers(msg, count=1):
        before = len(probe.received('effort_commands'))
        pubs['joint_states'].publish(msg)
        probe.wait_for(lambda: len(probe.received('effort_commands')) >= before + count, 5)
        return probe.received('effort_commands')[before:]

    def logged(text):
        return probe.wait_for(lambda: text in suite.log('rp_hybrid_controller'), 5)

    for msg, reason in BAD_STATES:
        (effort,) = answers(msg)
        assert list(effort.data) == [0.0, 0.0], (msg, reason)
        assert logged(reason), reason
    # Desired values: non-finite ones are dropped and named, huge ones clamped and reported.
    for topic, value in (('line_velocity_desired', math.nan),
                         ('contact_force_desired', math.inf),
                         ('line_position_reference', -math.inf)):
        pubs[topic].publish(Float64(data=value))
        assert logged(f'{topic} dropped'), topic
    efforts = []
    for topic, value in (('line_velocity_desired', 1e300), ('contact_force_desired', -1e300),
                         ('line_position_reference', 1e308), ('line_velocity_desired', -1e308)):
        pubs[topic].publish(Float64(data=value))
        time.sleep(0.05)
        efforts += answers(good)
    assert logged('saturating')
    for effort in probe.received('effort_commands'):
        assert len(effort.data) == 2
        assert all(math.isfinite(v) for v in effort.data)
        assert abs(effort.data[0]) <= limits[0] and abs(effort.data[1]) <= limits[1]
    assert any(abs(e.data[0]) == limits[0] or abs(e.data[1]) == limits[1] for e in efforts)
    name = f'{probe.namespace}/rp_hybrid_controller: hybrid control'
    assert probe.wait_for(lambda: any(
        s.name == name and s.level in (DiagnosticStatus.WARN, DiagnosticStatus.ERROR)
        for a in probe.received('/diagnostics') for s in a.status), 5)
    # Still up and answering sensibly once the inputs are sane again.
    for topic, value in (('line_velocity_desired', 0.05), ('contact_force_desired', -2.0),
                         ('line_position_reference', math.tan(0.2))):
        pubs[topic].publish(Float64(data=value))
    time.sleep(0.05)
    (effort,) = answers(good)
    assert all(math.isfinite(v) for v in effort.data) and any(effort.data)


@pytest.mark.parametrize('executor', ['events', 'single_threaded'])
def test_force_feedback_corrects_a_wrong_model_through_ros(probe, suite, executor):
    # The controller believes in gravity along +x0 (1 m/s^2) that the plant does not have: its
    # feed-forward alone misses lambda_d, the force feedback, fed by constraint_state paired
    # with joint_states tick by tick (by the stamp both carry: either executor), brings lambda
    # back within 2 %.
    suite.start('rp_simulator', params_file=SIM_CONFIG, params=SIM_200HZ)
    # Inputs live for 0.5 s, as in the tracking test: about the model error, not staleness.
    suite.start('rp_hybrid_controller', params_file=CONFIG,
                params={'gravity': '[1.0, 0.0]', 'command_timeout': 0.5,
                        'executor': executor})
    probe.subscribe('constraint_state', Float64MultiArray, depth=5000)
    probe.subscribe('hybrid_control_state', Float64MultiArray, depth=5000)
    probe.subscribe('joint_states', JointState, depth=5000)
    pubs = {'v': probe.publisher('line_velocity_desired', Float64),
            'f': probe.publisher('contact_force_desired', Float64)}
    for pub in pubs.values():
        probe.wait_for_subscribers(pub, timeout=20)
    probe.wait_for_messages('hybrid_control_state', 1, timeout=20)
    publish_for(pubs, 0.1, -5.0, 1.5)
    probe.clear()
    # Stalled ticks and their neighbours are left out: on a loaded machine that can leave few
    # samples of 1.5 s, so the run goes on (up to 9 s) until 100 are clean.
    for _ in range(6):
        publish_for(pubs, 0.1, -5.0, 1.5)
        stalls = stalled_times(probe)
        with probe.lock:
            constraint = list(zip(probe.receipt_times['constraint_state'],
                                  probe.messages['constraint_state']))
        lams = [m.data[2] for t, m in constraint if not near(t, stalls)]
        if len(lams) > 100:
            break
    states = probe.received('hybrid_control_state')
    labels = states[-1].layout.dim[0].label.split(',')
    corrections = [m.data[labels.index('force_integral')] for m in states]
    assert len(lams) > 20  # of about 300: stalls and their neighbours are left out
    assert max(abs(lam + 5.0) for lam in lams) <= 0.02 * 5.0, max(abs(lam + 5.0) for lam in lams)
    assert min(abs(c) for c in corrections) > 0.05, min(abs(c) for c in corrections)


@pytest.mark.parametrize('override, named, accepted', [
    ('effort_limits:=[0.0, 5.0]', 'effort_limits', '> 0'),
    ('link2_mass:=-2.0', 'link2_mass', '> 0'),
    ('velocity_gain:=-1.0', 'velocity_gain', '>= 0')])
def test_out_of_range_parameter_at_start_up_exits_2_naming_it(tmp_path, namespace, override,
                                                              named, accepted):
    log = tmp_path / 'rp_hybrid_controller.log'
    ros_args = ['-r', f'__ns:={namespace}', '--params-file', str(CONFIG), '-p', override]
    code, text = exit_code_and_log('rp_hybrid_controller', ros_args, log)
    assert code == 2, text
    assert named in text and accepted in text
    assert 'Traceback' not in text


def test_parameters_refused_at_run_time_are_kept_and_gains_apply(probe, suite):
    suite.start('rp_hybrid_controller', params_file=CONFIG)
    probe.subscribe('effort_commands', Float64MultiArray, depth=100)
    node = f'{probe.namespace}/rp_hybrid_controller'
    for name, value in (('velocity_gain', -1.0), ('effort_limits', [1.0, 0.0]),
                        ('command_timeout', 0.0), ('link2_mass', 3.0)):
        (result,) = probe.set_parameters(node, {name: value})
        assert not result.successful and result.reason, name
    assert probe.get_parameters(node, ['velocity_gain', 'effort_limits', 'link2_mass']) == {
        'velocity_gain': 20.0, 'effort_limits': [20.0, 50.0], 'link2_mass': 2.0}
    # A smaller limit applies at once: the next effort is clamped to it.
    (ok,) = probe.set_parameters(node, {'effort_limits': [0.5, 0.5]})
    assert ok.successful
    pubs = {name: probe.publisher(name, kind) for name, kind in (
        ('joint_states', JointState), ('contact_force_desired', Float64))}
    for pub in pubs.values():
        probe.wait_for_subscribers(pub, timeout=20)
    # Until the controller's publisher has matched the probe's subscription answers are lost,
    # and a joint_states taken before the force desired is answered with lambda_d = 0.
    def clamped():
        return any(max(abs(v) for v in e.data) == 0.5 for e in probe.received('effort_commands'))

    for _ in range(50):
        pubs['contact_force_desired'].publish(Float64(data=-10.0))
        pubs['joint_states'].publish(joint_state([0.2, 1.0 / math.cos(0.2)], [0.0, 0.0]))
        if probe.wait_for(clamped, timeout=0.1):
            break
    efforts = probe.received('effort_commands')
    assert efforts and all(max(abs(v) for v in e.data) <= 0.5 for e in efforts)
    assert any(max(abs(v) for v in e.data) == 0.5 for e in efforts)
