"""Acceleration limits in closed loop: arm_simulator and task_priority_controller over DDS.

The simulator integrates q += qdot dt with the last command and reports that qdot in
joint_states, so the joint acceleration the plant saw is the change of reported velocity over
its fixed step dt = 1 / rate_hz.  Its command timeout is set long here (1 s), as a
forward_command_controller keeps its last command: only the controller's commands then shape
the velocity.  The desired end-effector velocity starts at once (a step), holds for a second
and stops (the freshness rule then holds the command, braking at the limit).

What is bounded, 1.05 a: the change of velocity over any 50 ms of joint_states stamps, divided
by the stamps' span (5 steps at 100 Hz, 50 at 1 kHz).  Not single steps: a Python simulator
on a shared 2-core machine fires its steps late and early (its physics advance dt per step
whatever time passed, while the controller sees the time that really passed), and an answer
can miss its step and land with the next one.  Over 50 ms the velocity still follows the
limit, against the time that really passed.
"""

import os
import time

from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

pytestmark = pytest.mark.integration
ACCEL = 2.0  # rad/s^2 on every joint
V = (-0.1, 0.08)  # m/s, desired end-effector velocity


def stamp(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


# 1 kHz passes alone (measured 2026-12-18, twice) but not reliably beside the rest of the
# suite on 2 shared cores: a Python plant at 1 kHz is then starved in bursts longer than 50 ms.
# ROBOTICS2_ACCEL_1KHZ=1 adds it, for a quiet machine; CI runs the 100 Hz case.
RATES = [100.0] + ([1000.0] if os.environ.get('ROBOTICS2_ACCEL_1KHZ') else [])


@pytest.mark.parametrize('rate_hz', RATES)
def test_joint_accelerations_stay_within_the_limit_at_the_plant_rate(probe, suite, rate_hz):
    suite.start('arm_simulator', params={'rate_hz': rate_hz, 'command_timeout': 1.0})
    limits = {}
    for joint in ('joint1', 'joint2', 'joint3'):
        limits[f'joint_limits.{joint}.has_acceleration_limits'] = True
        limits[f'joint_limits.{joint}.max_acceleration'] = ACCEL
    suite.start('task_priority_controller', params={'method': 'sns', **limits})
    probe.subscribe('joint_states', JointState, depth=20000)
    vel = probe.publisher('ee_velocity_desired', TwistStamped)
    rate = probe.publisher('second_link_height_rate_desired', Float64)
    probe.wait_for_subscribers(vel)
    probe.wait_for_subscribers(rate)
    probe.wait_for_messages('joint_states', 5)
    probe.clear()
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        twist = TwistStamped()
        twist.header.stamp = probe.node.get_clock().now().to_msg()
        twist.twist.linear.x, twist.twist.linear.y = V
        vel.publish(twist)
        rate.publish(Float64(data=0.0))
        time.sleep(0.02)
    # Stopped: held, braking.  Wait for the plant's state 1 s later (the probe may lag).
    stopped = probe.node.get_clock().now().nanoseconds * 1e-9
    assert probe.wait_for(lambda: stamp(probe.received('joint_states')[-1]) > stopped + 1.0,
                          timeout=30), 'no joint_states 1 s after the stop'
    states = probe.received('joint_states')
    assert len(states) > 200, f'only {len(states)} joint_states'
    qdot = np.array([s.velocity for s in states])
    t = np.array([stamp(s) for s in states])
    # For each sample, the first one at least 50 ms later.
    later = np.searchsorted(t, t + 0.05)
    ok = later < len(t)
    first, last = np.flatnonzero(ok), later[ok]
    peak = (np.abs(qdot[last] - qdot[first]).max(axis=1) / (t[last] - t[first])).max()
    where = '50 ms of stamps'
    assert peak <= 1.05 * ACCEL, f'{peak:.3f} rad/s^2 over {where} (limit {ACCEL})'
    # Not vacuous: the arm did speed up to a good share of what the task asked, and came
    # back to rest after the input stopped.
    speed = np.abs(qdot).max()
    assert speed > 0.05, f'the joints reached only {speed:.3f} rad/s'
    assert np.abs(qdot[-1]).max() < 1e-9, f'not at rest after the stop: {qdot[-1]}'
