"""hybrid_force_controller against constrained_arm_simulator, both installed executables at 1 kHz.

The issue's loop target: the Panda's hand pressed on a table (plane z = 0.40 m of the base,
normal up) with lambda_d = 10 N while it slides at v_d = 0.05 m/s along x: lambda within 2 %
of lambda_d and the tangent velocity within 0.01 m/s.  One params file serves both nodes (the
suite's wildcard section).  The simulator starts paused and runs once the controller answers
its held state.  Oracles: the plant's own lambda and h (constraint_state), and the hand's
velocity from the published joint_states by a numpy forward kinematics of the URDF (central
differences, no Pinocchio).  Graded: from 1 s after the start (kd = 20 1/s: the velocity step
settles in a quarter of that), except where the loop was interrupted, which a loaded machine
causes and which no controller can undo: an effort gap of more than 50 ms or a tick that
applied none, and the 0.5 s after.
"""

import threading
import time

from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import SetBool

from urdf_oracles import PANDA, UrdfForwardKinematics

pytestmark = pytest.mark.integration

START = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8)  # rad: the hand 0.41 m up, pointing down
TABLE_Z = 0.40
LAMBDA_D = 10.0           # N: the table pushes the hand up; pressing down
V_D = (0.05, 0.0, 0.0)    # m/s, base axes, tangent to the table
SETTLE = 1.0              # s
RUN = 3.0                 # s at least; on until GRADED samples (a loaded machine interrupts)
LONGEST = 20.0            # s at most
GRADED = 1000
STALL, RECOVERY = 0.05, 0.5
JOINTS = [f'panda_joint{i}' for i in range(1, 8)]


def shared_params_file(tmp_path):
    from robotics2_ros.tools.urdf_demo import write_params_file
    return write_params_file({
        'robot_description': PANDA.read_text(), 'base_link': 'panda_link0',
        'tip_link': 'panda_hand_tcp', 'constraint.type': 'plane',
        'constraint.point': [0.0, 0.0, TABLE_Z], 'constraint.normal': [0.0, 0.0, 1.0],
        'initial_positions': list(START), 'dt': 0.001, 'publish_rate_hz': 1000.0,
        'start_paused': True, 'command_timeout': 0.25}, tmp_path / 'wipe.yaml')


def labelled(msg):
    return dict(zip(msg.layout.dim[0].label.split(','), msg.data))


def graded_samples(stamps, start, end):
    """Return (constraint_state values, joint_states, interruptions) graded in [start, end].

    Interruptions: an effort gap over STALL, or a tick that applied no effort; none is graded
    from one to RECOVERY after it, nor in the first SETTLE.
    """
    efforts = [t for t, _ in list(stamps.get('effort_commands', [])) if t >= start]
    states = [(t, m) for t, m in list(stamps.get('joint_states', [])) if t >= start]
    spans = [(a, b) for a, b in zip(efforts, efforts[1:]) if b - a > STALL]
    spans += [(t, t) for t, m in states if not any(m.effort)]

    def graded(t):
        return (start + SETTLE <= t <= end - 0.05
                and not any(a <= t <= b + RECOVERY for a, b in spans))

    return ([labelled(m) for t, m in list(stamps.get('constraint_state', [])) if graded(t)],
            [m for t, m in states if graded(t)], spans)


def test_at_1_khz_the_force_is_lambda_d_within_2_percent_and_the_slide_within_1_cm_s(
        probe, suite, tmp_path):
    path = shared_params_file(tmp_path)
    suite.start('hybrid_force_controller', params_file=path)
    suite.start('constrained_arm_simulator', params_file=path)
    stamps = {}

    def timed(topic):
        # Receive times by the test's own clock: one clock for every topic.
        def callback(msg):
            stamps.setdefault(topic, []).append((time.monotonic(), msg))
        return callback

    for topic, kind in (('constraint_state', Float64MultiArray), ('joint_states', JointState),
                        ('effort_commands', Float64MultiArray)):
        probe.node.create_subscription(kind, topic, timed(topic), 1000)
    force = probe.publisher('contact_force_desired', Float64)
    twist = probe.publisher('tangent_velocity_desired', TwistStamped)
    for pub in (force, twist):
        probe.wait_for_subscribers(pub, timeout=30.0)
    running = threading.Event()
    running.set()

    def play():
        while running.is_set():
            msg = TwistStamped()
            msg.header.stamp = probe.node.get_clock().now().to_msg()
            msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = V_D
            twist.publish(msg)
            force.publish(Float64(data=LAMBDA_D))
            time.sleep(0.01)

    player = threading.Thread(target=play, daemon=True)
    player.start()
    try:
        # The plant holds its start until the controller answers it (gravity compensated).
        assert probe.wait_for(lambda: len(stamps.get('effort_commands', [])) > 5, 30.0), \
            suite.log('hybrid_force_controller')
        response = probe.call(SetBool, 'constrained_arm_simulator/pause',
                              SetBool.Request(data=False))
        assert response.success, response.message
        start = time.monotonic()
        time.sleep(SETTLE + RUN)
        while (time.monotonic() - start < LONGEST
               and len(graded_samples(stamps, start, time.monotonic())[0]) < GRADED):
            time.sleep(0.5)
        end = time.monotonic()  # the references still fresh (command_timeout 0.25 s)
    finally:
        running.clear()
        player.join(2.0)
    constraint, states, spans = graded_samples(stamps, start, end)
    # At 1 kHz: thousands in 3 s; a loaded machine interrupts stretches, and the run goes on.
    assert len(constraint) >= GRADED and len(states) >= GRADED, (len(constraint), len(spans))
    lam = np.array([c['lambda.normal'] for c in constraint])
    h = np.array([c['h.normal'] for c in constraint])
    assert np.abs(h).max() <= 1e-12
    assert np.abs(lam - LAMBDA_D).max() <= 0.02 * LAMBDA_D, (lam.min(), lam.max())
    fk = UrdfForwardKinematics(PANDA.read_text())
    errors = []
    for msg in states[::20]:
        index = {n: i for i, n in enumerate(msg.name)}
        q = np.array([msg.position[index[j]] for j in JOINTS])
        qdot = np.array([msg.velocity[index[j]] for j in JOINTS])
        v = fk.jacobian('panda_link0', 'panda_hand_tcp', JOINTS, q)[:3] @ qdot
        errors.append(np.linalg.norm(v[:2] - np.array(V_D[:2])))
        assert abs(v[2]) < 1e-6  # on the table: no normal velocity (the oracle's accuracy)
    assert max(errors) <= 0.01, max(errors)
