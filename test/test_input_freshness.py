"""The one freshness rule (robotics2_ros.ros.input_freshness): unit, property and through ROS.

Oracle for the unit part: the rule's definition written out here (an input is fresh while its
receipt age and, when stamped, its stamp age against the state answered are at most the
timeout; published-and-not-fresh is stale).  Through ROS: the scenario of the defect, the
end-effector twist stamped 80 ms old (a remote or slow publisher) and the height rate
unstamped, both stopped at once: no command may serve one task and drop the other.
"""

import time

from geometry_msgs.msg import TwistStamped
from hypothesis import given, strategies as st
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from arm3r_oracles import jacobians
from robotics2_ros.ros.conversions import InputError
from robotics2_ros.ros.input_freshness import InputFreshness

T = 0.1


def test_absent_is_not_stale_and_a_value_goes_stale_by_receipt():
    rule = InputFreshness(['a', 'b'], T)
    rule.receive(0, 1.0, mono=10.0, now_ns=0)
    verdict = rule.judge(mono=10.05, reference_ns=0)
    assert verdict.values == (1.0, None) and verdict.stale == ()
    verdict = rule.judge(mono=10.15, reference_ns=0)
    assert verdict.values == (None, None) and verdict.stale == ('a',)
    assert 'a (0.15 s old)' in verdict.describe()


def test_a_stamped_value_is_judged_against_the_state_it_answers():
    rule = InputFreshness(['twist'], T)
    rule.receive(0, 'v', mono=0.0, now_ns=1_000_000_000, stamp_ns=900_000_000)
    # Answering a state stamped 1.05 s: the twist is 0.15 s older than it: stale.
    assert rule.judge(0.0, 1_050_000_000).stale == ('twist',)
    # A state stamped 0.95 s (queued behind the twist): fresh.
    assert rule.judge(0.0, 950_000_000).values == ('v',)


def test_a_stamp_from_the_future_is_refused_and_an_old_one_is_reported():
    rule = InputFreshness(['twist'], T)
    with pytest.raises(InputError, match='future'):
        rule.receive(0, 'v', mono=0.0, now_ns=0, stamp_ns=int(0.2e9))
    assert not rule.inputs[0].published
    assert rule.receive(0, 'v', mono=0.0, now_ns=int(1e9), stamp_ns=int(0.5e9)) == \
        pytest.approx(0.5)
    assert rule.judge(0.0, int(1e9)).stale == ('twist',)


def test_a_stall_of_this_process_does_not_age_by_receipt():
    rule = InputFreshness(['rate'], T)
    rule.receive(0, 2.0, mono=0.0, now_ns=0)
    rule.discount(0.4)
    assert rule.judge(0.45, 0).values == (2.0,)


def test_policies_are_checked():
    with pytest.raises(ValueError, match='stale_input'):
        InputFreshness(['a'], T, 'ignore')
    with pytest.raises(ValueError, match='timeout'):
        InputFreshness(['a'], 0.0)


events = st.lists(st.tuples(st.integers(0, 2), st.floats(0.0, 0.3), st.booleans(),
                            st.floats(-0.05, 0.3)), min_size=1, max_size=20)


@given(events, st.floats(0.0, 0.5), st.floats(-0.1, 0.5))
def test_the_verdict_is_the_definition(received, after, state_lag):
    """Random receipts and stamps; the verdict against the definition written out here."""
    rule = InputFreshness(['a', 'b', 'c'], T)
    mono, now = 0.0, 1.0
    last = {}
    for k, gap, stamped, stamp_age in received:
        mono += gap
        now += gap
        stamp = now - stamp_age if stamped else None
        try:
            rule.receive(k, (k, mono), mono, int(now * 1e9),
                         None if stamp is None else int(stamp * 1e9))
        except InputError:
            assert stamp is not None and stamp - now > T
            continue
        last[k] = (mono, stamp)
    mono += after
    reference = now + after - state_lag
    verdict = rule.judge(mono, int(reference * 1e9))
    for k in range(3):
        if k not in last:
            assert verdict.values[k] is None and 'abc'[k] not in verdict.stale
            continue
        got, stamp = last[k]
        # Rounding of the nanosecond stamps: 1e-8 s of slack around the boundary.
        ages = [mono - got] + ([] if stamp is None else [reference - stamp])
        if max(ages) <= T - 1e-8:
            assert verdict.values[k] is not None
        elif max(ages) > T + 1e-8:
            assert verdict.values[k] is None and 'abc'[k] in verdict.stale


@pytest.mark.integration
@pytest.mark.parametrize('policy', ['halt', 'zero_task'])
def test_inputs_stopping_together_never_leave_one_task_served_alone(probe, suite, policy):
    suite.start('task_priority_controller', params={'stale_input': policy})
    commands = 'joint_velocity_commands'
    probe.subscribe(commands, Float64MultiArray, depth=10000)
    js = probe.publisher('joint_states', JointState)
    vel = probe.publisher('ee_velocity_desired', TwistStamped)
    rate = probe.publisher('second_link_height_rate_desired', Float64)
    for pub in (js, vel, rate):
        probe.wait_for_subscribers(pub)
    q = [0.2, 0.9, -0.6]
    state = JointState(name=['joint1', 'joint2', 'joint3'], position=q)
    twist = TwistStamped()
    twist.twist.linear.x, twist.twist.linear.y = 0.05, 0.03
    clock = probe.node.get_clock()
    j1, j2 = jacobians(np.cumsum(q))
    rounds = 6
    for _ in range(rounds):
        # 0.5 s of both inputs at 50 Hz (the twist stamped 80 ms old), joint_states at 100 Hz,
        # then both stop together and joint_states go on for 0.3 s.
        start = time.monotonic()
        tick = 0
        while time.monotonic() - start < 0.8:
            streaming = time.monotonic() - start < 0.5
            if streaming and tick % 2 == 0:
                twist.header.stamp = (clock.now() - rclpy_duration(0.08)).to_msg()
                vel.publish(twist)
                rate.publish(Float64(data=0.01))
            js.publish(state)
            tick += 1
            time.sleep(0.01)
    assert probe.wait_for(lambda: len(probe.received(commands)) >= 100, timeout=10)
    served = {'both': 0, 'ee only': 0, 'height only': 0, 'none': 0}
    for msg in probe.received(commands):
        rates = np.cumsum(msg.data)
        ee = np.allclose(j1 @ rates, (0.05, 0.03), atol=1e-9)
        height = np.allclose(j2 @ rates, [0.01], atol=1e-9)
        ee_still = np.allclose(j1 @ rates, 0.0, atol=1e-9)
        height_still = np.allclose(j2 @ rates, 0.0, atol=1e-9)
        if ee and height:
            served['both'] += 1
        elif ee and height_still:
            served['ee only'] += 1
        elif height and ee_still:
            served['height only'] += 1
        else:
            assert not any(msg.data), f'a command serving neither task exactly: {msg.data}'
            served['none'] += 1
    assert served['both'] >= 10 * rounds, served
    assert served['none'] >= 5 * rounds, served  # the pauses: held
    if policy == 'halt':
        # The twist goes stale 20 ms before the rate: halt holds everything meanwhile.
        assert served['height only'] == 0 and served['ee only'] == 0, served
    else:
        # zero_task serves the height alone in that window: the behaviour halt prevents.
        assert served['height only'] > 0 and served['ee only'] == 0, served


def rclpy_duration(seconds):
    from rclpy.duration import Duration
    return Duration(nanoseconds=int(seconds * 1e9))



@pytest.mark.integration
def test_a_publisher_of_the_wrong_type_on_an_input_topic_is_named_in_the_log(probe, suite):
    # A Twist where a TwistStamped is expected (what teleop tools send by default): DDS never
    # delivers it, so only the graph can tell.
    from geometry_msgs.msg import Twist
    suite.start('task_priority_controller', params={'diagnostics_rate_hz': 5.0})
    _proc, log = suite.procs['task_priority_controller']
    teleop = probe.publisher('ee_velocity_desired', Twist)
    for _ in range(50):
        teleop.publish(Twist())
        if 'geometry_msgs/msg/Twist (node' in log.read_text():
            break
        time.sleep(0.2)
    text = log.read_text()
    assert ('ee_velocity_desired has a publisher of geometry_msgs/msg/Twist' in text
            and 'takes geometry_msgs/msg/TwistStamped' in text), text


def test_the_stall_clock_tells_a_stall_from_a_late_tick():
    from robotics2_ros.ros.control_timing import StallClock
    clock = StallClock(period=0.05, now=0.0)
    assert clock.stall(0.06, T) == 0.0  # 10 ms late: jitter, not a stall
    assert clock.stall(0.07, T) == 0.0  # checked from a callback between ticks
    assert clock.stall(0.52, T) == pytest.approx(0.40)  # 0.45 s since the check, 0.05 due
    assert clock.stall(0.57, T) == 0.0  # re-armed: the same stall is not counted twice
