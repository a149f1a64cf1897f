"""Faults: kill -9 any node of a running loop, then start it again.

The 3R suite (with the RP simulator beside it), and the URDF arm's loop: constrained_arm_simulator
and hybrid_force_controller on the Panda, its hand held on a table.
"""

import math
import signal
import threading
import time

from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, UInt8MultiArray

from urdf_params import PANDA_START, panda_params_file

pytestmark = pytest.mark.integration
NODES = ('arm_simulator', 'task_priority_controller', 'kinematics_node', 'rp_simulator')
RP_NS_SUFFIX = '/rp'
URDF_LOOP = ('constrained_arm_simulator', 'hybrid_force_controller')
PRESS = 5.0  # [N], lambda_d: the controller's efforts are not zero while it serves it


class Driver:
    """Publishes a gentle oscillating desired velocity at 50 Hz from a thread."""

    def __init__(self, probe):
        self.vel = probe.publisher('ee_velocity_desired', TwistStamped)
        self.rate = probe.publisher('second_link_height_rate_desired', Float64)
        self.probe = probe
        self.running = True
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self):
        t0 = time.monotonic()
        while self.running:
            t = time.monotonic() - t0
            msg = TwistStamped()
            msg.header.stamp = self.probe.node.get_clock().now().to_msg()
            msg.twist.linear.x = 0.05 * math.sin(0.5 * t)
            msg.twist.linear.y = 0.05 * math.cos(0.5 * t)
            self.vel.publish(msg)
            self.rate.publish(Float64(data=0.0))
            time.sleep(0.02)

    def stop(self):
        self.running = False
        self.thread.join(2)


def recent(probe, topic, seconds):
    with probe.lock:
        times = list(probe.receipt_times[topic])
        msgs = list(probe.messages[topic])
    cutoff = time.monotonic() - seconds
    return [m for m, t in zip(msgs, times) if t >= cutoff]


def moving_commands(msgs):
    return [m for m in msgs if np.max(np.abs(m.data)) > 1e-6]


@pytest.mark.parametrize('victim', NODES)
def test_kill_9_one_node_then_restart_it(probe, suite, victim):
    for name in NODES:
        suite.start(name, namespace=probe.namespace + RP_NS_SUFFIX if name == 'rp_simulator'
                    else None)
    probe.subscribe('joint_states', JointState, depth=1000)
    probe.subscribe('rp/joint_states', JointState, depth=1000)
    probe.subscribe('joint_velocity_commands', Float64MultiArray, depth=1000)
    probe.subscribe('singularity_flags', UInt8MultiArray, depth=1000)
    driver = Driver(probe)
    probe.wait_for_subscribers(driver.vel)
    probe.wait_for_messages('singularity_flags', 5)
    probe.wait_for_messages('rp/joint_states', 5)
    driver.thread.start()
    try:
        assert probe.wait_for(lambda: moving_commands(recent(probe, 'joint_velocity_commands',
                                                             0.5)), 10), 'suite never moved'
        proc = suite.procs[victim][0]
        proc.send_signal(signal.SIGKILL)
        proc.wait(5)
        time.sleep(1.0)
        others = [n for n in NODES if n != victim]
        for name in others:
            assert suite.procs[name][0].poll() is None, f'{name} died with {victim}'
        assert recent(probe, 'rp/joint_states', 0.5) or victim == 'rp_simulator', \
            'the RP simulator stopped with another node'
        window = 0.5
        if victim == 'arm_simulator':
            # Inputs missing: the controller's output goes to zero (watchdog).
            cmds = recent(probe, 'joint_velocity_commands', window)
            assert cmds and not moving_commands(cmds), 'controller kept commanding motion'
        elif victim == 'task_priority_controller':
            # The plant keeps publishing, and holds still once commands time out.
            states = recent(probe, 'joint_states', window)
            assert len(states) > 20
            assert all(list(s.velocity) == [0.0, 0.0, 0.0] for s in states)
        elif victim == 'kinematics_node':
            # Monitoring gone, control goes on (feedback gains are zero by default).
            assert moving_commands(recent(probe, 'joint_velocity_commands', window))
            assert not recent(probe, 'singularity_flags', window)
        else:
            # The RP arm is gone; the 3R loop does not notice.
            assert not recent(probe, 'rp/joint_states', window)
            assert moving_commands(recent(probe, 'joint_velocity_commands', window))
        suite.start(victim, namespace=probe.namespace + RP_NS_SUFFIX
                    if victim == 'rp_simulator' else None)
        resumed = probe.wait_for(
            lambda: moving_commands(recent(probe, 'joint_velocity_commands', 0.3))
            and recent(probe, 'singularity_flags', 0.3)
            and recent(probe, 'rp/joint_states', 0.3)
            and any(np.max(np.abs(s.velocity)) > 0 for s in recent(probe, 'joint_states', 0.3)),
            timeout=15)
        assert resumed, f'the suite did not resume after restarting {victim}'
    finally:
        driver.stop()


def pressing_efforts(msgs):
    return [m for m in msgs if np.max(np.abs(m.data)) > 1e-3]


def applied_efforts(states):
    return [s for s in states if np.max(np.abs(s.effort)) > 1e-3]


@pytest.mark.parametrize('victim', URDF_LOOP)
def test_kill_9_one_node_of_the_urdf_loop_then_restart_it(probe, suite, tmp_path, victim):
    params = panda_params_file(tmp_path / 'panda.yaml', initial_positions=PANDA_START)
    for name in URDF_LOOP:
        suite.start(name, params_file=params)
    probe.subscribe('joint_states', JointState, depth=1000)
    probe.subscribe('effort_commands', Float64MultiArray, depth=1000)
    force = probe.publisher('contact_force_desired', Float64)
    twist = probe.publisher('tangent_velocity_desired', TwistStamped)
    probe.wait_for_subscribers(force, timeout=20)
    probe.wait_for_subscribers(twist, timeout=20)
    running = threading.Event()
    running.set()

    def drive():  # lambda_d and a zero tangent velocity at 50 Hz: always fresh
        while running.is_set():
            force.publish(Float64(data=PRESS))
            twist.publish(TwistStamped())
            time.sleep(0.02)
    driver = threading.Thread(target=drive, daemon=True)
    driver.start()
    try:
        assert probe.wait_for(lambda: applied_efforts(recent(probe, 'joint_states', 0.5)), 20), \
            'the loop never pressed'
        proc = suite.procs[victim][0]
        proc.send_signal(signal.SIGKILL)
        proc.wait(5)
        time.sleep(1.0)
        (other,) = [n for n in URDF_LOOP if n != victim]
        assert suite.procs[other][0].poll() is None, f'{other} died with {victim}'
        window = 0.5
        if victim == 'constrained_arm_simulator':
            # joint_states missing: the controller's watchdog sends zero efforts.
            efforts = recent(probe, 'effort_commands', window)
            assert efforts and not pressing_efforts(efforts), 'the controller kept pressing'
            assert all(np.all(np.isfinite(m.data)) for m in efforts)
        else:
            # The plant keeps publishing, and applies zero effort once the last one timed out.
            states = recent(probe, 'joint_states', window)
            assert len(states) > 20
            assert not applied_efforts(states), 'the effort of a dead controller was kept'
            assert all(np.all(np.isfinite(s.position)) for s in states)
        suite.start(victim, params_file=params)
        resumed = probe.wait_for(
            lambda: pressing_efforts(recent(probe, 'effort_commands', 0.3))
            and applied_efforts(recent(probe, 'joint_states', 0.3)), timeout=20)
        assert resumed, f'the loop did not resume after restarting {victim}'
    finally:
        running.clear()
        driver.join(2)
