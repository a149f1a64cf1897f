"""task_priority_controller after a stall of its own process, with stamped inputs.

A controller descheduled on a loaded machine wakes up with joint_states and desired velocities
queued.  The stall is made exact here with SIGSTOP / SIGCONT while a probe keeps streaming
stamped joint_states (200 Hz, as a plant stamps them) and stamped desired velocities (50 Hz).
Every command must be a hold (exactly zero) or serve both tasks exactly: a command that serves
one task and drops the other is the defect the freshness rule exists to prevent.  Holds may
follow a stall, for the backlog only: the queues keep the last 10 messages of each topic, so
the newest queued joint_states can be read before the desired velocities published with it,
and until those are read the state is newer than the desired velocity by more than
command_timeout (by their stamps): that answer is a hold.  Motion must resume after each
stall, and the holds of one stall must not outlast its backlog (10 joint_states, and the
answers until the 10 queued twists are read, one per four joint_states: 50 answers).  Oracle:
the exercise's Jacobians written out by hand (arm3r_oracles), in absolute link angles.
"""

import signal
import threading
import time

from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from arm3r_oracles import jacobians

pytestmark = pytest.mark.integration
COMMANDS = 'joint_velocity_commands'
STALL = 0.4  # s: four times command_timeout, eight watchdog periods
STALLS = 3
#: Holds one stall may cause at most (see the module docstring).
BACKLOG = 50
Q = [0.2, 0.9, -0.6]  # relative joint angles (the default convention)
V, YDOT = (0.05, 0.03), 0.01


def is_zero(msg):
    return not any(msg.data)


def task_velocities(qdot_relative):
    j1, j2 = jacobians(np.cumsum(Q))
    rates = np.cumsum(qdot_relative)  # absolute link-angle rates
    return j1 @ rates, j2 @ rates


def test_after_a_stall_every_command_serves_both_tasks_or_holds_for_the_backlog(probe, suite):
    proc = suite.start('task_priority_controller')  # command_timeout 0.1 s, watchdog 20 Hz
    probe.subscribe(COMMANDS, Float64MultiArray, depth=10000)
    js = probe.publisher('joint_states', JointState)
    vel = probe.publisher('ee_velocity_desired', TwistStamped)
    rate = probe.publisher('second_link_height_rate_desired', Float64)
    for pub in (js, vel, rate):
        probe.wait_for_subscribers(pub)
    running = threading.Event()
    running.set()
    clock = probe.node.get_clock()

    def stream():
        state = JointState(name=['joint1', 'joint2', 'joint3'], position=Q)
        twist = TwistStamped()
        twist.twist.linear.x, twist.twist.linear.y = V
        tick = 0
        while running.is_set():
            now = clock.now().to_msg()
            if tick % 4 == 0:
                twist.header.stamp = now
                vel.publish(twist)
                rate.publish(Float64(data=YDOT))
            state.header.stamp = now
            js.publish(state)
            tick += 1
            time.sleep(0.005)

    thread = threading.Thread(target=stream, daemon=True)
    thread.start()
    try:
        def moving():
            return sum(1 for m in probe.received(COMMANDS) if not is_zero(m))
        assert probe.wait_for(lambda: moving() >= 20, timeout=10), 'no motion commanded'
        probe.clear()
        for _ in range(STALLS):
            before = moving()
            proc.send_signal(signal.SIGSTOP)
            time.sleep(STALL)
            proc.send_signal(signal.SIGCONT)
            assert probe.wait_for(lambda b=before: moving() >= b + 40, timeout=10), \
                'no motion after the stall'
    finally:
        running.clear()
        thread.join(2)
        proc.send_signal(signal.SIGCONT)
    msgs = probe.received(COMMANDS)
    answers = [i for i, m in enumerate(msgs) if not is_zero(m)]
    # Runs of holds between two answers: each stall may cause one, no longer than its backlog.
    runs, run = [], 0
    for i in range(answers[0], answers[-1] + 1):
        if is_zero(msgs[i]):
            run += 1
        elif run:
            runs.append(run)
            run = 0
    assert len(runs) <= STALLS and all(r <= BACKLOG for r in runs), (
        f'holds between answers in runs of {runs} among {len(msgs)} commands: more than the '
        f'{STALLS} stalls and their backlog of at most {BACKLOG} answers explain')
    for i in answers:
        ee, height = task_velocities(np.array(msgs[i].data))
        np.testing.assert_allclose(ee, V, atol=1e-9, err_msg=f'command {i}: ee task')
        np.testing.assert_allclose(height, [YDOT], atol=1e-9, err_msg=f'command {i}: height')
