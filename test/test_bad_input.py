"""Bad input to the 3R nodes: each is logged, nothing unsafe is commanded, the node goes on."""

import math
import time

from geometry_msgs.msg import PointStamped, TwistStamped
from builtin_interfaces.msg import Time
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from executables import executable_path, start, stop, wait_until
from urdf_params import PANDA_START, panda_params_file

pytestmark = pytest.mark.integration
NAMES = ['joint1', 'joint2', 'joint3']
Q = (0.2, 0.9, -0.6)
NAN, INF = math.nan, math.inf


def joint_state(names=NAMES, positions=Q, velocities=()):
    msg = JointState()
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    msg.velocity = [float(v) for v in velocities]
    return msg


BAD_JOINT_STATES = [
    (joint_state(positions=(0.2, NAN, -0.6)), 'joint2 is not finite'),
    (joint_state(positions=(0.2, INF, -0.6)), 'joint2 is not finite'),
    (joint_state(velocities=(0.0, 0.0, NAN)), 'velocity of joint3 is not finite'),
    (joint_state(names=NAMES[:2], positions=Q[:2]), 'lacks joint(s) joint3'),
    (joint_state(names=['joint1', 'joint1', 'joint3']), "joint 'joint1' twice"),
    (joint_state(positions=Q[:2]), '3 names but 2 positions'),
    (joint_state(velocities=(0.0, 0.0)), '3 names but 2 velocities'),
]


def wait_log(suite, name, text, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in suite.log(name):
            return True
        time.sleep(0.05)
    return text in suite.log(name)


def test_kinematics_node_drops_bad_joint_states_and_references_then_goes_on(probe, suite):
    suite.start('kinematics_node')
    for topic, kind in (('singularity_flags', UInt8MultiArray),
                        ('task_errors', Float64MultiArray), ('ee_position', PointStamped)):
        probe.subscribe(topic, kind)
    js = probe.publisher('joint_states', JointState)
    ref = probe.publisher('ee_position_reference', PointStamped)
    href = probe.publisher('second_link_height_reference', Float64)
    for pub in (js, ref, href):
        probe.wait_for_subscribers(pub)
    for msg, reason in BAD_JOINT_STATES:
        probe.clear()
        js.publish(msg)
        assert wait_log(suite, 'kinematics_node', reason), reason
        # A valid one after it (same writer, so handled after it) is the only one answered.
        js.publish(joint_state())
        probe.wait_for_messages('ee_position')
        time.sleep(0.1)
        assert len(probe.received('ee_position')) == 1, f'published for a bad message: {reason}'
    # Bad references are dropped, a valid one far outside the workspace gives big finite errors.
    bad_ref = PointStamped()
    bad_ref.point.x = NAN
    ref.publish(bad_ref)
    href.publish(Float64(data=INF))
    assert wait_log(suite, 'kinematics_node', 'ee_position_reference')
    assert wait_log(suite, 'kinematics_node', 'second_link_height_reference')
    far = PointStamped()
    far.point.x, far.point.y = 1e6, -1e6
    ref.publish(far)
    time.sleep(0.3)
    probe.clear()
    js.publish(joint_state())
    msg = probe.wait_for_messages('task_errors')[0]
    # By the layout label when there is one (a component without a reference may be left out),
    # else all three in order.
    labels = (msg.layout.dim[0].label.split(',') if msg.layout.dim
              else ['ee.x', 'ee.y', 'height.y'])
    errors = dict(zip(labels, msg.data))
    assert errors['ee.x'] == pytest.approx(
        1e6 - (math.cos(0.2) + math.cos(0.9) + math.cos(-0.6)))
    assert math.isnan(errors.get('height.y', NAN)), 'the bad height reference must not be taken'
    assert list(probe.wait_for_messages('singularity_flags')[0].data) == [0, 0, 0, 0, 0]


COMMANDS = 'joint_velocity_commands'


def answers_to(probe, js, msg, settle=0.1):
    """Publish ``msg`` on joint_states; return every command that arrived after it.

    Waits for the first new command, then ``settle`` s more so that a second one would be seen.
    """
    before = len(probe.received(COMMANDS))
    js.publish(msg)
    probe.wait_for(lambda: len(probe.received(COMMANDS)) > before, timeout=5)
    time.sleep(settle)
    return [np.array(m.data) for m in probe.received(COMMANDS)[before:]]


def command(probe, js, q=Q):
    """Return the controller's one answer to a valid joint_states at ``q``."""
    new = answers_to(probe, js, joint_state(positions=q))
    assert len(new) == 1, f'{len(new)} commands for one joint_states: {new}'
    return new[0]


def answer_once_changed(probe, js, previous, timeout=5.0):
    """Return the first answer to a valid joint_states that differs from ``previous``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        answer = command(probe, js)
        if np.max(np.abs(answer - previous)) > 1e-12:
            return answer
    raise AssertionError(f'the answer stayed {previous.tolist()} for {timeout} s')


def twist(probe, vx, vy, stamp=None):
    msg = TwistStamped()
    msg.header.stamp = stamp if stamp is not None else probe.node.get_clock().now().to_msg()
    msg.twist.linear.x, msg.twist.linear.y = vx, vy
    return msg


# The watchdog's first tick comes after 100 s: in this test every command is an answer to a
# joint_states, so a watchdog zero can never be taken for one.
QUIET_WATCHDOG = {'watchdog_rate_hz': 0.01}


def test_controller_rejects_bad_input_and_commands_nothing_unsafe(probe, suite):
    suite.start('task_priority_controller', params={'command_timeout': 0.5, **QUIET_WATCHDOG})
    probe.subscribe(COMMANDS, Float64MultiArray)
    js = probe.publisher('joint_states', JointState)
    vel = probe.publisher('ee_velocity_desired', TwistStamped)
    rate = probe.publisher('second_link_height_rate_desired', Float64)
    errs = probe.publisher('task_errors', Float64MultiArray)
    for pub in (js, vel, rate, errs):
        probe.wait_for_subscribers(pub)
    assert np.all(command(probe, js) == 0.0)  # no desired velocity yet: hold still
    # Bad joint_states: logged, no command for them; a valid one after each is answered once
    # (one writer, so the controller saw the bad one first: any answer to it would be here).
    for msg, reason in BAD_JOINT_STATES:
        js.publish(msg)
        assert wait_log(suite, 'task_priority_controller', reason), reason
        new = answers_to(probe, js, joint_state())
        assert len(new) == 1, f'{len(new) - 1} command(s) for a bad message: {reason}'
    # A valid velocity, then a NaN one: the NaN is dropped, the valid one stays in force.
    vel.publish(twist(probe, 0.1, 0.05))
    time.sleep(0.1)
    good = command(probe, js)
    assert np.max(np.abs(good)) > 0.01
    vel.publish(twist(probe, NAN, 0.0))
    rate.publish(Float64(data=INF))
    errs.publish(Float64MultiArray(data=[INF, 0.0, 0.0]))
    errs.publish(Float64MultiArray(data=[0.0, 0.0]))
    for text in ('ee_velocity_desired dropped', 'second_link_height_rate_desired dropped',
                 'task_errors dropped'):
        assert wait_log(suite, 'task_priority_controller', text), text
    np.testing.assert_allclose(command(probe, js), good, atol=1e-12)
    # Stamps: older than command_timeout -> zero; in the future -> refused; zero -> by receipt.
    now = probe.node.get_clock().now()
    old = (now - rclpy_duration(1.0)).to_msg()
    vel.publish(twist(probe, 0.1, 0.05, stamp=old))
    time.sleep(0.1)
    assert np.all(command(probe, js) == 0.0), 'a stale desired velocity must count as zero'
    future = (now + rclpy_duration(5.0)).to_msg()
    vel.publish(twist(probe, 0.3, 0.0, stamp=future))
    assert wait_log(suite, 'task_priority_controller', 'in the future')
    assert np.all(command(probe, js) == 0.0)
    vel.publish(twist(probe, 0.1, 0.05, stamp=Time()))
    time.sleep(0.1)
    np.testing.assert_allclose(command(probe, js), good, atol=1e-12)
    time.sleep(0.6)  # without a stamp it ages by receipt time
    assert np.all(command(probe, js) == 0.0), 'an unstamped velocity outlived command_timeout'
    # Desired velocities that would exceed the limit are scaled, direction kept.
    vel.publish(twist(probe, 1e6, -2e6))
    time.sleep(0.1)
    huge = command(probe, js)
    assert np.max(np.abs(huge)) == pytest.approx(2.0, abs=1e-12)
    vel.publish(twist(probe, 1.0, -2.0))
    time.sleep(0.1)
    unit = command(probe, js)
    np.testing.assert_allclose(huge / np.max(np.abs(huge)), unit / np.max(np.abs(unit)),
                               atol=1e-9)
    # After command_timeout without desired velocities the command is zero again.
    time.sleep(0.6)
    assert np.all(command(probe, js) == 0.0)


def eq4(q, v, ydot):
    """Eq. (4) for the seed's unit-link arm, J1 and J2 written out, with numpy.linalg.pinv."""
    s, c = np.sin(q), np.cos(q)
    j1, j2 = np.array([-s, c]), np.array([[c[0], c[1], 0.0]])
    j1p = np.linalg.pinv(j1)
    p1 = np.eye(3) - j1p @ j1
    return j1p @ v + np.linalg.pinv(j2 @ p1) @ (np.atleast_1d(ydot) - j2 @ j1p @ v)


def test_controller_closes_the_loop_on_task_errors_and_drops_bad_ones(probe, suite):
    gains = [1.0, 2.0, 3.0]  # distinct: an index error in K e changes the answer
    # Its oracle is written in the exercise's absolute link angles: said to the node.  The
    # desired velocities and errors are published once: a timeout of 0.5 s let them go stale
    # on a loaded machine before the last check (seen on main too), which is not under test.
    suite.start('task_priority_controller', params={
        'command_timeout': 5.0, 'feedback_gains': str(gains), 'joint_convention': 'absolute',
        **QUIET_WATCHDOG})
    probe.subscribe(COMMANDS, Float64MultiArray)
    js = probe.publisher('joint_states', JointState)
    vel = probe.publisher('ee_velocity_desired', TwistStamped)
    rate = probe.publisher('second_link_height_rate_desired', Float64)
    errs = probe.publisher('task_errors', Float64MultiArray)
    for pub in (js, vel, rate, errs):
        probe.wait_for_subscribers(pub)
    v, ydot, e = np.array([0.1, 0.05]), 0.02, np.array([0.01, -0.02, 0.03])
    # On a loaded machine an input can take longer than any fixed sleep to arrive, and two
    # topics arrive in no set order: one input at a time, ask until the answer changes, then
    # check that the changed answer is exactly the right one.
    vel.publish(twist(probe, *v))
    ee_only = answer_once_changed(probe, js, np.zeros(3))
    np.testing.assert_allclose(ee_only, eq4(np.array(Q), v, 0.0), atol=1e-10)
    rate.publish(Float64(data=ydot))
    open_loop = answer_once_changed(probe, js, ee_only)
    np.testing.assert_allclose(open_loop, eq4(np.array(Q), v, ydot), atol=1e-10)
    errs.publish(Float64MultiArray(data=e.tolist()))
    closed = answer_once_changed(probe, js, open_loop)
    k = np.array(gains)
    # CLIK: task velocities v + K_p e_p and ydot + K_y e_y.
    np.testing.assert_allclose(closed, eq4(np.array(Q), v + k[:2] * e[:2], ydot + k[2] * e[2]),
                               atol=1e-10)
    assert np.max(np.abs(closed - open_loop)) > 0.01, 'the feedback must change the command'
    # Bad errors are dropped: the last valid ones stay in force.
    errs.publish(Float64MultiArray(data=[INF, 0.0, 0.0]))
    errs.publish(Float64MultiArray(data=[0.5, 0.5]))
    assert wait_log(suite, 'task_priority_controller', 'task_errors dropped')
    np.testing.assert_allclose(command(probe, js), closed, atol=1e-12)


def rclpy_duration(seconds):
    from rclpy.duration import Duration
    return Duration(nanoseconds=int(seconds * 1e9))


def test_arm_simulator_drops_bad_commands_and_times_out(probe, suite):
    timeout = 2.0  # long enough that the valid command is still in force after the bad ones
    suite.start('arm_simulator', params={'command_timeout': timeout})
    probe.subscribe('joint_states', JointState, depth=1000)
    cmd = probe.publisher('joint_velocity_commands', Float64MultiArray)
    probe.wait_for_subscribers(cmd)
    cmd.publish(Float64MultiArray(data=[0.1, 0.0, 0.0]))
    sent = time.monotonic()
    assert probe.wait_for(lambda: any(list(s.velocity) == [0.1, 0.0, 0.0]
                                      for s in probe.received('joint_states'))), \
        'the valid command was not applied'
    for bad, reason in (([0.1, NAN, 0.0], 'not finite'), ([0.1, 0.2], '2 entries, expected 3')):
        cmd.publish(Float64MultiArray(data=bad))
        assert wait_log(suite, 'arm_simulator', reason), reason
    probe.clear()
    after_bad = probe.wait_for_messages('joint_states', 5)
    assert time.monotonic() - sent < timeout, 'too slow to tell a drop from a timeout'
    assert all(np.all(np.isfinite(s.position)) for s in after_bad)
    assert all(list(s.velocity) == [0.1, 0.0, 0.0] for s in after_bad), \
        'a bad command changed what the simulator applies'
    time.sleep(max(0.0, sent + timeout + 0.3 - time.monotonic()))  # timed out: zero, held
    probe.clear()
    held = probe.wait_for_messages('joint_states', 5)
    assert all(list(s.velocity) == [0.0, 0.0, 0.0] for s in held)
    assert len({s.position[0] for s in held}) == 1


STARTUP_ERRORS = [
    ('task_priority_controller', ['-p', 'joint_velocity_limit:=-1.0'], 'joint_velocity_limit'),
    ('task_priority_controller', ['-p', 'method:=jacobian_transpose'], 'method'),
    ('task_priority_controller', ['-p', 'joint_velocity_limit:=fast'], 'joint_velocity_limit'),
    ('task_priority_controller', ['-p', 'feedback_gains:=[1.0, 2.0]'], 'feedback_gains'),
    ('kinematics_node', ['-p', 'link_lengths:=[1.0, 1.0]'], 'joint_names'),
    ('kinematics_node', ['-p', 'singular_threshold:=0.5', '-p', 'warn_threshold:=0.1'],
     'warn_threshold'),
    ('kinematics_node', ['-p', 'joint_convention:=dh'], 'joint_convention'),
    ('arm_simulator', ['-p', 'initial_positions:=[0.0]'], 'initial_positions'),
    ('arm_simulator', ['-p', 'rate_hz:=0.0'], 'rate_hz'),
    ('command_watchdog', ['-p', 'command_timeout:=0.0'], 'command_timeout'),
    ('command_watchdog', ['-p', 'num_joints:=-1'], 'num_joints'),
    # Without a robot_description: these need no arm, so the node does not wait for one.
    ('constrained_arm_simulator', ['-p', 'dt:=0.0'], 'dt'),
    ('hybrid_force_controller', ['-p', 'velocity_gain:=-1.0'], 'velocity_gain'),
    ('hybrid_force_controller', ['-p', 'constraint.normal:=[0.0, 0.0, 0.0]'],
     'constraint.normal'),
]


@pytest.mark.parametrize('name, args, parameter', STARTUP_ERRORS)
def test_invalid_parameters_at_startup_exit_2_naming_the_parameter(tmp_path, name, args,
                                                                   parameter):
    log = tmp_path / 'out.log'
    proc = start(name, ros_args=args, log_path=log)
    try:
        code = proc.wait(30)
    finally:
        stop(proc)
    text = log.read_text()
    assert code == 2, text
    assert parameter in text and 'invalid configuration' in text, text
    assert 'Traceback' not in text, text


def test_every_node_shuts_down_cleanly_on_sigterm_and_sigint(tmp_path):
    import signal
    urdf = ('--params-file', str(panda_params_file(tmp_path / 'panda.yaml',
                                                   initial_positions=PANDA_START)))
    # (label, executable, arguments, ROS arguments, log text to wait for: '' any).  The URDF
    # nodes twice: running on a model, and still waiting for one on the topic.
    for label, name, args, ros_args, until in (
            ('kinematics_node', 'kinematics_node', (), (), ''),
            ('task_priority_controller', 'task_priority_controller', (), (), ''),
            ('arm_simulator', 'arm_simulator', (), (), ''),
            ('rp_simulator', 'rp_simulator', (), (), ''),
            ('rp_hybrid_controller', 'rp_hybrid_controller', (), (), ''),
            ('constrained_arm_simulator', 'constrained_arm_simulator', (), urdf, 'ready'),
            ('constrained_arm_simulator_waiting', 'constrained_arm_simulator', (), (),
             'waiting for robot_description'),
            ('hybrid_force_controller', 'hybrid_force_controller', (), urdf, 'ready'),
            ('hybrid_force_controller_waiting', 'hybrid_force_controller', (), (),
             'waiting for robot_description'),
            ('command_watchdog', 'command_watchdog', (), (), ''),
            ('scenario', 'scenario', ('soak', '--wait', '60'), (), '')):
        for sig in (signal.SIGINT, signal.SIGTERM):
            log = tmp_path / f'{label}-{sig}.log'
            proc = start(name, *args, ros_args=['-r', f'__ns:=/sig_{label}', *ros_args],
                         log_path=log)
            # The node logs once it is built, after its signal handlers are in place; a fixed
            # sleep could signal a process still importing on a loaded machine.
            assert wait_until(lambda log=log, proc=proc, until=until: (
                until in log.read_text() and log.read_text().strip())
                or proc.poll() is not None, 30)
            assert proc.poll() is None, log.read_text()
            assert stop(proc, sig) == 0, log.read_text()
            assert 'Traceback' not in log.read_text()
    assert executable_path('kinematics_node').is_file()


def test_kinematics_and_arm_simulator_refuse_bad_parameters_at_run_time(probe, suite):
    suite.start('kinematics_node')
    suite.start('arm_simulator')
    kin = f'{probe.namespace}/kinematics'
    (r,) = probe.set_parameters(kin, {'warn_threshold': 1e-4})  # below singular_threshold
    assert not r.successful and 'warn_threshold' in r.reason
    (r,) = probe.set_parameters(kin, {'diagnostics_rate_hz': -1.0})
    assert not r.successful and 'diagnostics_rate_hz' in r.reason
    assert probe.get_parameters(kin, ['warn_threshold']) == {'warn_threshold': 0.05}
    sim = f'{probe.namespace}/arm_simulator'
    (r,) = probe.set_parameters(sim, {'initial_positions': [0.0, 0.0]})
    assert not r.successful and 'initial_positions' in r.reason
    (r,) = probe.set_parameters(sim, {'command_timeout': float('nan')})
    assert not r.successful and 'command_timeout' in r.reason
    assert probe.get_parameters(sim, ['command_timeout']) == {'command_timeout': 0.1}
