"""command_watchdog between the controller and a plant that holds the last command forever.

The plant is arm_simulator with a command timeout of 10 s, standing for ros2_control's
forward_command_controller (which has none): without the relay, a controller killed mid-motion
leaves the arm moving.  Oracles: the controller's own commands (what may be forwarded), the
plant's joint_states (stamped by the plant: when its velocity really went to zero), and the
bad commands the test sends itself.  Deadlines are generous and the checks are on orders and
counts, so a loaded machine slows the test down but does not fail it.
"""

import math
import signal
import threading
import time

from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
import yaml

from executables import REPO, stop

pytestmark = pytest.mark.integration

TIMEOUT = 0.1  # s, the relay's command_timeout in the kill test (its default)
#: What the plant's velocity may lag behind TIMEOUT: the relay's and the plant's scheduling on
#: a loaded 2-core machine.  Without the relay's zero the plant moves on for 10 s.
MARGIN = 1.0  # s
PLANT_HOLDS = 10.0  # s, arm_simulator's command_timeout: "forever" for this test
V = (-0.05, 0.03)  # m/s, a gentle end-effector velocity from the simulator's default start


def after(probe, topic, t_mono):
    """Messages on ``topic`` received at or after monotonic time ``t_mono``, in order."""
    with probe.lock:
        pairs = list(zip(probe.receipt_times[topic], probe.messages[topic]))
    return [m for t, m in pairs if t >= t_mono]


def is_zero(msg):
    return len(msg.data) > 0 and not np.any(np.asarray(msg.data))


def stamp_s(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


class Driver:
    """Publishes the desired end-effector velocity V (stamped) and a zero height rate at 50 Hz."""

    def __init__(self, probe):
        self.probe = probe
        self.twist = probe.publisher('ee_velocity_desired', TwistStamped)
        self.rate = probe.publisher('second_link_height_rate_desired', Float64)
        self.running = True
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self):
        while self.running:
            msg = TwistStamped()
            msg.header.stamp = self.probe.node.get_clock().now().to_msg()
            msg.twist.linear.x, msg.twist.linear.y = V
            self.twist.publish(msg)
            self.rate.publish(Float64(data=0.0))
            time.sleep(0.02)

    def stop(self):
        self.running = False
        self.thread.join(2)


def test_killing_the_controller_mid_motion_zeros_the_plant_within_the_timeout(probe, suite):
    suite.start('arm_simulator', params={'command_timeout': PLANT_HOLDS},
                remaps=['joint_velocity_commands:=plant_commands'])
    suite.start('command_watchdog', params={'command_timeout': TIMEOUT},
                remaps=['commands_in:=joint_velocity_commands', 'commands_out:=plant_commands'])
    controller = suite.start('task_priority_controller')
    probe.subscribe('joint_velocity_commands', Float64MultiArray, depth=10000)
    probe.subscribe('plant_commands', Float64MultiArray, depth=10000)
    probe.subscribe('joint_states', JointState, depth=10000)
    driver = Driver(probe)
    probe.wait_for_subscribers(driver.twist)
    # The controller answers every joint_states (zeros until the driver starts) and the relay
    # forwards them: once all three arrive here, the probe has matched every publisher it
    # records (on a loaded machine its own discovery can lag behind the suite's).
    for topic in ('joint_states', 'joint_velocity_commands', 'plant_commands'):
        probe.wait_for_messages(topic, 5, timeout=30)
    driver.thread.start()
    try:
        def moving_now():
            recent = after(probe, 'joint_states', time.monotonic() - 0.5)
            return sum(bool(np.any(np.asarray(s.velocity))) for s in recent) >= 10
        assert probe.wait_for(moving_now, timeout=30), 'the plant never moved'
        time.sleep(0.5)
        kill_ros = probe.node.get_clock().now().nanoseconds * 1e-9
        kill_mono = time.monotonic()
        controller.send_signal(signal.SIGKILL)
        controller.wait(10)
        assert controller.returncode == -signal.SIGKILL
        suite.procs.pop('task_priority_controller')  # killed on purpose: no clean exit to check

        zeroed = probe.wait_for(lambda: any(is_zero(m) for m in after(
            probe, 'plant_commands', kill_mono)), timeout=5.0)
        assert zeroed, 'no zero command reached the plant within 5 s of the kill'
        # Stays zero: watch another second of the relay's output and of the plant.
        time.sleep(1.0)
    finally:
        driver.stop()

    sent = {tuple(m.data) for m in probe.received('joint_velocity_commands')}
    out = probe.received('plant_commands')
    moving = [m for m in out if not is_zero(m)]
    assert len(moving) > 20, f'only {len(moving)} commands forwarded before the kill'
    # Forwarded unchanged: every non-zero output is a command the controller sent.
    assert all(tuple(m.data) in sent for m in moving), 'the relay changed or made up a command'

    # After the kill: perhaps commands still in flight, then zeros only, repeated at rate_hz.
    late = after(probe, 'plant_commands', kill_mono)
    first_zero = next(i for i, m in enumerate(late) if is_zero(m))
    assert all(is_zero(m) for m in late[first_zero:]), 'motion commanded again after the zero'
    assert len(late) - first_zero >= 5, f'{len(late) - first_zero} zeros in over a second'
    assert all(len(m.data) == 3 for m in late), 'zeros of the wrong length'

    # The plant: its own stamps say when the last command stopped being applied.
    states = [s for s in probe.received('joint_states') if stamp_s(s) >= kill_ros]
    moving_states = [s for s in states if np.any(np.asarray(s.velocity))]
    last_moving = stamp_s(moving_states[-1]) if moving_states else kill_ros
    assert last_moving - kill_ros <= TIMEOUT + MARGIN, (
        f'the plant kept moving {last_moving - kill_ros:.3f} s after the kill')
    still = [s for s in states if stamp_s(s) > last_moving]
    assert len(still) > 20, f'only {len(still)} joint_states after the plant stopped'
    positions = np.array([s.position for s in still])
    assert np.all(positions == positions[0]), 'the plant moved after it stopped'


def _config_parameters():
    """Return the values of config/command_watchdog.yaml, for -p (the test has a namespace)."""
    text = (REPO / 'config/command_watchdog.yaml').read_text()
    return yaml.safe_load(text)['/**/command_watchdog']['ros__parameters']


def test_bad_commands_are_never_forwarded_and_do_not_hold_off_the_zeros(probe, suite):
    params = _config_parameters()
    assert params['num_joints'] == 3
    proc = suite.start('command_watchdog', params=params)
    probe.subscribe('commands_out', Float64MultiArray, depth=10000)
    pub = probe.publisher('commands_in', Float64MultiArray)
    probe.wait_for_subscribers(pub)
    # num_joints given: zeros of that length from start-up, before any command.
    zeros = probe.wait_for_messages('commands_out', 3, timeout=10)
    assert all(is_zero(m) and len(m.data) == 3 for m in zeros), [m.data for m in zeros]

    valid = [0.1, -0.2, 0.3]
    bad = {'[nan, 0.0, 0.0] is not finite': [math.nan, 0.0, 0.0],
           '[0.0, inf, 0.0] is not finite': [0.0, math.inf, 0.0],
           'has 2 entries, expected 3': [0.1, 0.2], 'has 4 entries, expected 3': [0.0] * 4,
           'has 0 entries, expected 3': []}
    # A valid stream with bad commands between its messages.
    start = time.monotonic()
    for _ in range(10):
        for data in [valid, *bad.values()]:
            pub.publish(Float64MultiArray(data=data))
            time.sleep(0.01)
    assert probe.wait_for(lambda: any(list(m.data) == valid for m in after(
        probe, 'commands_out', start)), timeout=10), 'the valid command was not forwarded'
    # Only bad ones for two seconds, then a valid marker: they must not count as commands, so
    # zeros go out between them (one writer and one reader keep the order).
    bad_only = time.monotonic()
    for _ in range(40):
        for data in bad.values():
            pub.publish(Float64MultiArray(data=data))
        time.sleep(0.05)
    marker = [0.0, 0.0, 0.01]
    pub.publish(Float64MultiArray(data=marker))
    assert probe.wait_for(lambda: any(list(m.data) == marker for m in after(
        probe, 'commands_out', bad_only)), timeout=10), 'the marker was not forwarded'
    stream = [list(m.data) for m in after(probe, 'commands_out', bad_only)]
    zeros_between = sum(d == [0.0] * 3 for d in stream[:stream.index(marker)])
    assert zeros_between >= 5, f'{zeros_between} zeros while only bad commands came'

    out = after(probe, 'commands_out', start)
    assert all(len(m.data) == 3 and np.isfinite(m.data).all() for m in out), 'bad one forwarded'
    assert all(list(m.data) in (valid, marker, [0.0] * 3) for m in out), 'made up a command'
    log = suite.log('command_watchdog')
    for reason in bad:
        assert reason in log, f'no warning saying {reason!r}:\n{log}'
    assert 'not forwarded' in log and 'publishing zeros' in log, log

    # Shutdown: with a command in force (a long timeout, set at run time), the last word is a
    # zero, sent by the shutdown and not by the timeout.
    (result,) = probe.set_parameters(f'{probe.namespace}/command_watchdog',
                                     {'command_timeout': 10.0})
    assert result.successful, result.reason
    pub.publish(Float64MultiArray(data=valid))
    assert probe.wait_for(lambda: list(probe.received('commands_out')[-1].data) == valid,
                          timeout=10), 'the last output is not the command in force'
    assert stop(proc, signal.SIGINT) == 0
    assert probe.wait_for(lambda: is_zero(probe.received('commands_out')[-1]), timeout=5)
