"""ros/force_feedback.py: a measurement pairs with the state of its tick, once, either order."""

from types import SimpleNamespace

import pytest

from robotics2_ros.ros.force_feedback import stamp_seconds, TickPairing


def pairing():
    # The "model": the error is lambda_m minus the effort's first entry, visibly per pair.
    return TickPairing(lambda q, qdot, effort, lam: lam - effort[0], max_step=0.02)


def test_a_measurement_pairs_with_its_own_tick_whichever_comes_first():
    p = pairing()
    p.add_state(1.000, ((0.0,), (0.0,), (4.0,)))
    p.add_measurement(0.999, 5.0)                  # the tick before: not this state's
    assert p.take(10.0, use=True) == (0.0, None)
    p.add_measurement(1.000, 5.0)
    assert p.take(10.0, use=True) == (0.0, 1.0)    # the first integration has no step yet
    p.add_measurement(1.001, 7.0)                  # before its joint_states
    p.add_state(1.001, ((0.0,), (0.0,), (6.5,)))
    assert p.take(10.005, use=True) == pytest.approx((0.005, 0.5))
    assert p.take(10.006, use=True) == (0.0, None)  # handed out once


def test_a_repeated_stamp_pairs_once_and_an_unused_error_is_dropped():
    p = pairing()
    p.add_state(2.0, ((0.0,), (0.0,), (1.0,)))
    p.add_measurement(2.0, 3.0)
    p.add_measurement(2.0, 9.0)                    # a paused clock repeats its stamp
    assert p.take(1.0, use=False) == (0.0, None)   # halted: the integral holds
    assert p.take(1.1, use=True) == (0.0, None)
    p.add_state(2.5, None)                         # a state without a usable effort
    p.add_measurement(2.5, 3.0)
    assert p.take(1.2, use=True) == (0.0, None)
    p.add_state(3.0, ((0.0,), (0.0,), (1.0,)))
    p.add_measurement(3.0, 2.0)
    assert p.take(1.3, use=True) == (0.0, 1.0)
    p.add_state(4.0, ((0.0,), (0.0,), (1.0,)))
    p.add_measurement(4.0, 2.0)
    assert p.take(5.0, use=True) == (0.02, 1.0)    # after a stall: at most max_step
    assert p.state_stamp == 4.0


def test_unstamped_messages_never_pair_and_a_zero_stamp_is_none():
    assert stamp_seconds(SimpleNamespace(sec=0, nanosec=0)) is None
    assert stamp_seconds(SimpleNamespace(sec=3, nanosec=500_000_000)) == 3.5
    p = pairing()
    p.add_state(None, ((0.0,), (0.0,), (1.0,)))
    p.add_measurement(None, 2.0)
    assert p.take(1.0, use=True) == (0.0, None)
