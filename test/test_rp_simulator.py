"""Integration: the installed rp_simulator as its own process, over real topics and services."""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger
import yaml

from executables import exit_code_and_log, REPO
from robotics2_ros.core.rp_dynamics import Q1_LIMIT, RPArm, RPArmParams
from robotics2_ros.core.rp_integration import RPIntegrator, Stabilization

pytestmark = pytest.mark.integration

CONFIG = REPO / 'config/rp_simulator.yaml'
NAMES = ['rp_joint1', 'rp_joint2']
LABELS = 'h,a_qdot,lambda,kinetic_energy,stamp'


def config_values():
    return yaml.safe_load(CONFIG.read_text())['/**/rp_simulator']['ros__parameters']


def config_arm():
    """Return the core model of the YAML's parameters (oracle for lambda and trajectory)."""
    v = config_values()
    return RPArm(RPArmParams(v['link1_inertia'], v['link2_inertia'], v['link2_mass'],
                             v['link2_com_offset'], v['line_x'], v['link1_mass'],
                             v['link1_com_distance'], tuple(v['gravity'])))


def start_simulator(suite, probe, **params):
    """Start rp_simulator from the YAML (plus ``params``); wait for its first joint_states."""
    suite.start('rp_simulator', params_file=CONFIG, params=params)
    probe.subscribe('joint_states', JointState, depth=2000)
    probe.subscribe('constraint_state', Float64MultiArray, depth=2000)
    effort = probe.publisher('effort_commands', Float64MultiArray)
    probe.wait_for_subscribers(effort)
    probe.wait_for_messages('joint_states', 1, timeout=15)
    return effort


def effort_msg(values):
    return Float64MultiArray(data=[float(v) for v in values])


def state_of(msg):
    return list(msg.position) + list(msg.velocity)


def all_finite(msgs):
    return all(math.isfinite(v) for m in msgs
               for v in (list(m.position) + list(m.velocity) + list(m.effort)
                         if isinstance(m, JointState) else list(m.data)))


def align(joints, constraints, arm):
    """Pair each joint_states with the constraint_state of the same tick (by kinetic energy)."""
    for offset in range(-2, 3):
        pairs = [(joints[i], constraints[i + offset]) for i in range(len(joints))
                 if 0 <= i + offset < len(constraints)]
        if len(pairs) > 10 and all(
                math.isclose(arm.kinetic_energy(j.position, j.velocity), c.data[3],
                             rel_tol=1e-12, abs_tol=1e-15) for j, c in pairs[:10]):
            return pairs
    raise AssertionError('joint_states and constraint_state do not pair up')


def steps_between(sim, prev, cur, limit=200):
    """Return how many core steps with ``cur``'s effort lead from ``prev`` to ``cur``."""
    state, target = state_of(prev), np.array(state_of(cur))
    for n in range(limit + 1):
        if np.allclose(state, target, rtol=1e-12, atol=1e-12):
            return n
        state = sim.step(state, cur.effort)
    raise AssertionError(f'{state_of(cur)} is not the core integration of {state_of(prev)} '
                         f'with u = {list(cur.effort)}')


def sim_status(probe, level=None):
    """Return the statuses of this test's rp_simulator on /diagnostics (of ``level``)."""
    name = f'{probe.namespace}/rp_simulator: constrained dynamics'
    return [s for a in probe.received('/diagnostics') for s in a.status
            if s.name == name and (level is None or s.level == level)]


def test_config_lists_every_parameter_with_doubles_written_as_floats():
    from robotics2_ros.nodes.rp_simulator import PARAMETERS
    values = config_values()
    assert set(values) == {s.name for s in PARAMETERS}
    for spec in PARAMETERS:
        value = values[spec.name]
        if spec.element_type is float:
            items = value if spec.is_array else [value]
            assert all(isinstance(v, float) for v in items), spec.name
        assert spec.check(value) is None, spec.name


def documented_initial_q1_range():
    """Return the (low, high) of initial_q1 as its descriptor's range text states them."""
    from robotics2_ros.nodes.rp_simulator import PARAMETERS
    spec = next(s for s in PARAMETERS if s.name == 'initial_q1')
    text = spec.descriptor().additional_constraints  # e.g. '>= -1.57079 and <= 1.57079'
    low, high = (float(part.split()[1]) for part in text.split(' and '))
    return spec, low, high


def test_initial_q1_range_in_the_descriptor_is_what_the_node_accepts():
    """The documented bounds are accepted, by the parameter check and by the core; beyond, not.

    The bound used to be Q1_LIMIT = pi/2 - 1e-6 itself, printed as 1.5708, which is refused.
    """
    from robotics2_ros.nodes.rp_simulator import check_configuration
    spec, low, high = documented_initial_q1_range()
    (numeric,) = spec.descriptor().floating_point_range
    assert (numeric.from_value, numeric.to_value) == (low, high)
    assert low == -high and 0.0 < high <= Q1_LIMIT
    assert high > Q1_LIMIT - 1e-5  # only rounded, not shrunk
    for q1 in (low, high):
        assert spec.check(q1) is None, q1
        assert check_configuration({**config_values(), 'initial_q1': q1}) is None, q1
    for q1 in (math.nextafter(low, -math.inf), math.nextafter(high, math.inf)):
        assert spec.check(q1) is not None, q1
    assert f'|q1| <= {high:g}' in CONFIG.read_text()  # the YAML's comment says the same


def test_constraint_holds_and_lambda_is_the_cores_along_an_effort_profile(probe, suite):
    effort = start_simulator(suite, probe)
    arm = config_arm()
    k = arm.params.line_x
    probe.clear()
    commanded = set()
    t0 = time.monotonic()
    while (t := time.monotonic() - t0) < 1.5:
        u = (1.5 * math.sin(3.0 * t) + 1.0, 4.0 * math.cos(2.0 * t))
        commanded.add(u)
        effort.publish(effort_msg(u))
        time.sleep(0.02)
    time.sleep(0.1)
    with probe.lock:
        joints = list(probe.messages['joint_states'])
        receipts = list(probe.receipt_times['joint_states'])
        constraints = list(probe.messages['constraint_state'])
    assert len(joints) > 80, f'only {len(joints)} joint_states in 1.6 s at 100 Hz'
    assert all(list(m.name) == NAMES for m in joints)
    assert constraints[0].layout.dim[0].label == LABELS
    q = np.array([m.position for m in joints])
    assert q[:, 0].max() - q[:, 0].min() > 0.05, 'the arm did not move'
    # h = q2 cos q1 - k from the published positions, and as published.
    assert np.max(np.abs(q[:, 1] * np.cos(q[:, 0]) - k)) < 1e-9
    pairs = align(joints, constraints, arm)
    lambdas = []
    for js, cs in pairs:
        h, a_qdot, lam, kinetic, stamp = cs.data
        assert abs(h) < 1e-9 and abs(a_qdot) < 1e-9
        # The stamp of the joint_states of the same tick, as the subscriber computes it.
        assert stamp == js.header.stamp.sec + 1e-9 * js.header.stamp.nanosec
        expected = arm.constrained_dynamics(js.position, js.velocity, js.effort).multiplier
        lambdas.append((lam, expected))
    lam, expected = np.array(lambdas).T
    np.testing.assert_allclose(lam, expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))
    assert np.max(np.abs(expected)) > 0.5, 'the line carried no force'
    # effort is the applied u: a commanded value (or zero after a timeout).
    applied = {tuple(m.effort) for m in joints}
    assert applied - commanded <= {(0.0, 0.0)} and len(applied & commanded) > 20
    # The trajectory is the core's integration, a whole number of dt steps per tick with the
    # published effort; the steps add up to the wall time elapsed (real_time_factor 1).
    values = config_values()
    sim = RPIntegrator(arm, values['dt'], values['integrator'], Stabilization(
        values['stabilization'], values['baumgarte_alpha'], values['baumgarte_beta']))
    steps = [steps_between(sim, prev, cur) for prev, cur in zip(joints, joints[1:])]
    simulated = sum(steps) * values['dt']
    wall = receipts[-1] - receipts[0]
    assert simulated == pytest.approx(wall, rel=0.15)
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in joints]
    assert all(b > a for a, b in zip(stamps, stamps[1:])), 'stamps must increase'


def stamp_s(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_effort_returns_to_zero_after_command_timeout(probe, suite):
    # Stamps in simulated time: a stall of the simulator does not count (next test).
    effort = start_simulator(suite, probe, publish_clock='true')  # command_timeout 0.1 s
    probe.clear()
    effort.publish(effort_msg([1.0, 0.5]))
    time.sleep(0.6)
    joints = probe.received('joint_states')
    held = [stamp_s(m) for m in joints if list(m.effort) == [1.0, 0.5]]
    assert len(held) >= 3, 'the command was not applied'
    assert held[-1] - held[0] < 0.1 + 0.08, 'the effort outlived command_timeout'
    after = [m for m in joints if stamp_s(m) > held[-1]]
    assert len(after) > 20 and all(list(m.effort) == [0.0, 0.0] for m in after)
    assert all(list(m.effort) in ([1.0, 0.5], [0.0, 0.0]) for m in joints)


def test_a_stall_of_the_simulator_is_dropped_not_integrated_open_loop(probe, suite):
    # SIGSTOP for 0.8 s while the effort keeps coming: the plant must not integrate the gap on
    # the effort it had (open loop), nor count that effort stale because of its own stall.
    import signal
    import threading
    proc = suite.start('rp_simulator', params_file=CONFIG,
                       params={'publish_clock': 'true', 'command_timeout': 0.3})
    probe.subscribe('joint_states', JointState, depth=5000)
    effort = probe.publisher('effort_commands', Float64MultiArray)
    probe.wait_for_subscribers(effort)
    probe.wait_for_messages('joint_states', 1, timeout=15)
    running = threading.Event()
    running.set()

    def stream():
        while running.is_set():
            effort.publish(effort_msg([0.2, 0.1]))
            time.sleep(0.02)

    thread = threading.Thread(target=stream, daemon=True)
    thread.start()
    walls = []
    try:
        assert probe.wait_for(lambda: any(list(m.effort) == [0.2, 0.1]
                                          for m in probe.received('joint_states')), 15)
        probe.clear()
        for _ in range(3):
            before = len(probe.received('joint_states'))
            time.sleep(0.3)
            proc.send_signal(signal.SIGSTOP)
            t0 = time.monotonic()
            time.sleep(0.8)
            proc.send_signal(signal.SIGCONT)
            walls.append(time.monotonic() - t0)
            assert probe.wait_for(lambda b=before: len(probe.received('joint_states')) > b + 60,
                                  timeout=15)
    finally:
        proc.send_signal(signal.SIGCONT)
        running.clear()
        thread.join(2)
    with probe.lock:
        joints = list(probe.messages['joint_states'])
        receipts = list(probe.receipt_times['joint_states'])
    stamps = [stamp_s(m) for m in joints]
    across = [(b - a, sb - sa) for a, b, sa, sb in zip(receipts, receipts[1:], stamps,
                                                       stamps[1:]) if b - a > 0.6]
    # Each stall: 0.8 s of wall time without a message, one period (10 ms) simulated.
    assert min(walls) >= 0.8 and len(across) == 3, across
    assert all(simulated < 0.05 for _, simulated in across), across
    # The effort stays applied across the stalls (the thread keeps it fresh otherwise).
    assert all(list(m.effort) == [0.2, 0.1] for m in joints), [
        list(m.effort) for m in joints if list(m.effort) != [0.2, 0.1]][:3]


def test_bad_effort_commands_are_dropped_and_the_last_valid_one_stays(probe, suite):
    effort = start_simulator(suite, probe, command_timeout=5.0)
    effort.publish(effort_msg([0.5, 1.0]))
    assert probe.wait_for(lambda: any(list(m.effort) == [0.5, 1.0]
                                      for m in probe.received('joint_states')), timeout=5)
    probe.clear()
    for _ in range(5):
        effort.publish(effort_msg([math.nan, 1.0]))
        effort.publish(effort_msg([1.0, 2.0, 3.0]))
        effort.publish(effort_msg([math.inf]))
        time.sleep(0.05)
    time.sleep(0.2)
    joints = probe.received('joint_states')
    constraints = probe.received('constraint_state')
    assert len(joints) > 20 and len(constraints) > 20, 'the node stopped publishing'
    assert all(list(m.effort) == [0.5, 1.0] for m in joints)
    assert all_finite(joints) and all_finite(constraints)
    log = suite.log('rp_simulator')
    assert 'effort command dropped' in log
    assert 'has 3 entries, expected 2' in log
    assert 'is not finite' in log


def test_out_of_range_parameters_are_refused_at_run_time_and_kept(probe, suite):
    start_simulator(suite, probe)
    node = f'{probe.namespace}/rp_simulator'
    bad = {'real_time_factor': -1.0, 'command_timeout': 0.0, 'publish_rate_hz': 0.0,
           'initial_q1': 2.0}
    for name, value in bad.items():
        (result,) = probe.set_parameters(node, {name: value})
        assert not result.successful, name
        assert name in result.reason, result.reason
    (ro,) = probe.set_parameters(node, {'line_x': 2.0})
    assert not ro.successful and 'line_x' in ro.reason  # structural: read-only
    assert probe.get_parameters(node, list(bad) + ['line_x']) == {
        'real_time_factor': 1.0, 'command_timeout': 0.1, 'publish_rate_hz': 100.0,
        'initial_q1': 0.0, 'line_x': 1.0}
    # The documented bound of initial_q1 is accepted and used; just beyond it is refused.
    _, _, high = documented_initial_q1_range()
    (beyond,) = probe.set_parameters(node, {'initial_q1': math.nextafter(high, math.inf)})
    assert not beyond.successful and 'initial_q1' in beyond.reason
    (edge,) = probe.set_parameters(node, {'initial_q1': high})
    assert edge.successful, edge.reason
    response = probe.call(Trigger, 'rp_simulator/reset', Trigger.Request())
    assert response.success, response.message
    time.sleep(0.1)
    probe.clear()
    js = probe.wait_for_messages('joint_states', 3)[-1]
    assert list(js.position) == pytest.approx([high, 1.0 / math.cos(high)], rel=1e-12)
    # An accepted initial_q1 is used at the next reset.
    (ok,) = probe.set_parameters(node, {'initial_q1': 0.4})
    assert ok.successful
    assert probe.call(Trigger, 'rp_simulator/reset', Trigger.Request()).success
    time.sleep(0.1)
    probe.clear()
    js = probe.wait_for_messages('joint_states', 3)[-1]
    assert list(js.position) == pytest.approx([0.4, 1.0 / math.cos(0.4)], abs=1e-12)


def test_out_of_range_parameter_at_start_up_exits_2_naming_it(tmp_path, namespace):
    log = tmp_path / 'rp_simulator.log'
    code, text = exit_code_and_log('rp_simulator', ['-r', f'__ns:={namespace}', '--params-file',
                                                    str(CONFIG), '-p', 'line_x:=-1.0'], log)
    assert code == 2, text
    assert 'line_x' in text and '> 0' in text
    assert 'Traceback' not in text


def test_domain_exit_reports_error_publishes_no_nan_and_reset_recovers(probe, suite):
    probe.subscribe('/diagnostics', DiagnosticArray)
    effort = start_simulator(suite, probe, real_time_factor=0.0, command_timeout=1.0)
    # Along the line the end-effector runs off to y -> infinity: q1 -> pi/2 (tens of
    # simulated seconds, well under a wall second as fast as possible).
    deadline = time.monotonic() + 20
    while not sim_status(probe, DiagnosticStatus.ERROR) and time.monotonic() < deadline:
        effort.publish(effort_msg([100.0, 2000.0]))
        time.sleep(0.05)
    errors = sim_status(probe, DiagnosticStatus.ERROR)
    assert errors, 'no ERROR on /diagnostics'
    assert 'domain' in errors[0].message
    joints = probe.received('joint_states')
    assert max(m.position[0] for m in joints) > 1.5
    time.sleep(0.3)  # stopped: nothing more is published, the ERROR stays
    count = len(probe.received('joint_states'))
    time.sleep(1.2)
    assert len(probe.received('joint_states')) == count
    assert sim_status(probe)[-1].level == DiagnosticStatus.ERROR
    assert all_finite(probe.received('joint_states'))
    assert all_finite(probe.received('constraint_state'))
    assert suite.log('rp_simulator').count('integration stopped') == 1
    # ~/reset: back to the initial state (at rest, zero effort), OK again.
    probe.clear()
    response = probe.call(Trigger, 'rp_simulator/reset', Trigger.Request())
    assert response.success, response.message
    joints = probe.wait_for_messages('joint_states', 10)
    assert all(list(m.position) == [0.0, 1.0] and list(m.effort) == [0.0, 0.0]
               for m in joints)
    assert probe.wait_for(lambda: sim_status(probe, DiagnosticStatus.OK), timeout=3)
    assert all_finite(probe.received('constraint_state'))


def test_pause_holds_the_state_and_unpause_resumes(probe, suite):
    effort = start_simulator(suite, probe, command_timeout=5.0)
    effort.publish(effort_msg([1.0, 0.0]))
    time.sleep(0.3)
    response = probe.call(SetBool, 'rp_simulator/pause', SetBool.Request(data=True))
    assert response.success
    time.sleep(0.1)
    probe.clear()
    time.sleep(0.5)
    paused = probe.received('joint_states')
    assert len(paused) > 20, 'a paused simulator still publishes its state'
    assert all(m.position == paused[0].position for m in paused)
    assert paused[0].velocity[0] > 0.1  # held in motion, not stopped
    response = probe.call(SetBool, 'rp_simulator/pause', SetBool.Request(data=False))
    assert response.success
    time.sleep(0.1)
    probe.clear()
    resumed = probe.wait_for_messages('joint_states', 20)
    assert resumed[-1].position[0] > resumed[0].position[0] > paused[0].position[0]


def test_publish_clock_advances_simulated_time(probe, suite):
    probe.subscribe('/clock', Clock, depth=1000)
    start_simulator(suite, probe, publish_clock='true', real_time_factor=2.0)
    probe.wait_for_messages('/clock', 5)
    probe.clear()
    time.sleep(1.0)
    with probe.lock:
        clocks = list(probe.messages['/clock'])
        receipts = list(probe.receipt_times['/clock'])
        joints = list(probe.messages['joint_states'])
    ns = [c.clock.sec * 10**9 + c.clock.nanosec for c in clocks]
    assert len(ns) > 50
    assert all(b > a for a, b in zip(ns, ns[1:])), 'simulated time must advance'
    rate = (ns[-1] - ns[0]) * 1e-9 / (receipts[-1] - receipts[0])
    assert rate == pytest.approx(2.0, rel=0.2)
    # joint_states carry the simulated time of their tick.
    stamps = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in joints}
    assert len(stamps & set(ns)) > 40
