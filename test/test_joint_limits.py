"""Joint limits to a joint-velocity box: each bound by hand, and a simulated plant as oracle.

The hand cases check each kind of limit at its own time step: position over the command's
lifetime (with braking), acceleration over the control step.  The property tests drive a
velocity-controlled plant that takes the box's extreme command every step (the most
aggressive controller the box allows) and check what the limits promise on the trajectory
itself: never past a position limit, never faster than the speed limit, never a larger change
of velocity per step than a * step, including while braking down to a limit.
"""

import math

from hypothesis import given
from hypothesis import strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

from robotics2_ros.core.joint_limits import JointLimits
from robotics2_ros.core.limits import JointLimitSet
from robotics2_ros.core.limits.position import safe_speed

LIFE = 0.1  # s, command lifetime
STEP = 0.01  # s, control step


def full(lo=-1.0, hi=1.0, v=5.0, a=2.0):
    return JointLimits(True, lo, hi, True, v, True, a)


def box(q, limits, lifetime=LIFE, velocity=None, step=None, recover=False, default=None):
    lower, upper = JointLimitSet(limits, default, recover).box(
        np.atleast_1d(np.asarray(q, float)), lifetime,
        None if velocity is None else np.atleast_1d(np.asarray(velocity, float)), step)
    return (float(lower[0]), float(upper[0])) if len(limits) == 1 else (lower, upper)


def test_velocity_limit_and_default_speed_and_unbounded():
    limits = [JointLimits(has_velocity_limits=True, max_velocity=0.7), JointLimits()]
    lower, upper = box([0.0, 0.0], limits)
    assert lower.tolist() == [-0.7, -math.inf] and upper.tolist() == [0.7, math.inf]
    lower, upper = box([0.0, 0.0], limits, default=2.0)
    # The default applies only where the joint has no velocity limit of its own.
    assert lower.tolist() == [-0.7, -2.0] and upper.tolist() == [0.7, 2.0]


def test_position_limits_over_the_lifetime_by_hand():
    limits = [JointLimits(has_position_limits=True, min_position=-1.0, max_position=1.0)]
    # q = 0.5: (1 - 0.5) / 0.1 = 5 rad/s up, (-1 - 0.5) / 0.1 = -15 rad/s down.
    assert_allclose(box(0.5, limits), (-15.0, 5.0), rtol=1e-12)
    # The control step does not enter the position bound.
    assert_allclose(box(0.5, limits, velocity=[0.0], step=1e-3), (-15.0, 5.0), rtol=1e-12)


def test_held_for_the_lifetime_then_braked_the_joint_stops_at_the_limit():
    # a = 2, room 0.25, tau 0.1: v tau + v^2 / (2 a) = 0.25 -> v^2 + 0.4 v - 1 = 0,
    # v = -0.2 + sqrt(0.04 + 1) = 0.81980 rad/s; down, room 1.75: v^2 + 0.4 v - 7 = 0.
    lower, upper = box(0.75, [full(v=5.0, a=2.0)])
    assert_allclose(upper, -0.2 + math.sqrt(1.04), rtol=1e-12)
    assert_allclose(lower, 0.2 - math.sqrt(7.04), rtol=1e-12)
    # Without an acceleration limit it is room / tau.
    assert_allclose(box(0.75, [JointLimits(True, -1.0, 1.0, True, 5.0)]), (-5.0, 2.5),
                    rtol=1e-12)


def test_safe_speed_is_room_over_lifetime_without_braking_and_braking_alone_without_lifetime():
    assert_allclose(safe_speed(np.array([0.3]), 0.1, np.array([math.inf])), [3.0], rtol=1e-15)
    assert_allclose(safe_speed(np.array([0.3]), 1e-12, np.array([2.0])), [math.sqrt(1.2)],
                    rtol=1e-9)


def test_acceleration_step_over_the_control_step_not_the_lifetime():
    # |qdot_new - 0.3| <= 2 * 0.01 at mid-range: the step, not the lifetime (0.2 rad/s).
    assert_allclose(box(0.0, [full(lo=-10, hi=10)], velocity=[0.3], step=STEP), (0.28, 0.32),
                    rtol=1e-12)
    assert_allclose(box(0.0, [full(lo=-10, hi=10)], velocity=[0.3], step=1e-3),
                    (0.298, 0.302), rtol=1e-12)
    # Without a velocity (or a step) the acceleration limit only enters through braking.
    assert box(0.0, [full(lo=-100, hi=100)]) == (-5.0, 5.0)
    assert box(0.0, [full(lo=-100, hi=100)], velocity=[0.3]) == (-5.0, 5.0)


def test_at_its_limit_a_joint_holds_or_moves_back():
    lower, upper = box(1.0, [full()])
    # Room 2 rad to min: v^2 / 4 + 0.1 v = 2 -> v = 0.2 - sqrt(0.04 + 8).
    assert upper == 0.0 and lower == pytest.approx(0.2 - math.sqrt(8.04), rel=1e-12)
    lower, upper = box(-1.0, [full()])
    assert lower == 0.0 and upper > 0.0


def test_past_its_limit_a_joint_is_not_pushed_back_unless_asked():
    # 0.02 rad past max.  By default it may hold (0) or move back: no motion nobody asked for.
    lower, upper = box(1.02, [full()])
    assert upper == 0.0 and lower < 0.0
    lower, upper = box(-1.02, [full()])
    assert lower == 0.0 and upper > 0.0
    # recover_into_limits: back within one lifetime, -0.02 / 0.1 = -0.2 rad/s at least.
    lower, upper = box(1.02, [full()], recover=True)
    assert_allclose(upper, -0.2, rtol=1e-12)
    assert lower < upper
    # 0.8 rad past: returning in one lifetime would take 8 rad/s > 5: back at full speed.
    assert box(1.8, [full(a=1e9)], recover=True) == (-5.0, -5.0)


def test_position_wins_when_the_joint_is_too_fast_to_brake():
    # 0.1 rad before max at 1 rad/s: the safe speed is -0.2 + sqrt(0.04 + 0.4) = 0.4633, the
    # acceleration step allows [0.98, 1.02]: the box is the safe speed alone.
    lower, upper = box(0.9, [full()], velocity=[1.0], step=STEP)
    assert_allclose((lower, upper), (-0.2 + math.sqrt(0.44),) * 2, rtol=1e-12)


limit_sets = st.builds(
    lambda lo, width, v, a, flags: JointLimits(flags[0], lo, lo + width, flags[1], v,
                                               flags[2], a),
    st.floats(-3.0, 3.0), st.floats(1e-2, 6.0), st.floats(1e-2, 10.0), st.floats(1e-2, 50.0),
    st.tuples(st.booleans(), st.booleans(), st.booleans()))


@given(limit_sets, st.floats(0.0, 1.0), st.sampled_from([1e-3, 1e-2]), st.booleans(),
       st.booleans())
def test_a_plant_driven_at_the_box_edge_keeps_every_limit(limits, where, step, up, fast):
    """The most aggressive controller the box allows, in closed loop with the exact plant."""
    lim = JointLimitSet([limits], default_max_velocity=3.0)
    lo = limits.min_position if limits.has_position_limits else -2.0
    hi = limits.max_position if limits.has_position_limits else 2.0
    q = lo + where * (hi - lo)
    speed = limits.max_velocity if limits.has_velocity_limits else 3.0
    accel = limits.max_acceleration if limits.has_acceleration_limits else math.inf
    # Start at rest, or already moving as fast as the box admits towards the target limit.
    lower, upper = lim.box(np.array([q]), LIFE)
    v = (upper[0] if up else lower[0]) if fast else 0.0
    for _ in range(int(round(1.5 / step))):
        lower, upper = lim.box(np.array([q]), LIFE, np.array([v]), step)
        new = float(upper[0] if up else lower[0])
        assert lower[0] <= upper[0]
        assert abs(new) <= speed * (1 + 1e-12)
        if math.isfinite(accel):
            assert abs(new - v) <= accel * step * (1 + 1e-9) + 1e-12, (q, v, new)
        # Held for a whole lifetime (the plant's timeout), it stays within the range.
        if limits.has_position_limits:
            assert lo - 1e-12 <= q + new * LIFE <= hi + 1e-12
        v = new
        q += v * step
        if limits.has_position_limits:
            assert lo - 1e-12 <= q <= hi + 1e-12


@pytest.mark.parametrize('kwargs, field', [
    ({'has_position_limits': True, 'min_position': 1.0, 'max_position': 1.0}, 'min_position'),
    ({'has_position_limits': True, 'min_position': 0.0, 'max_position': math.inf},
     'max_position'),
    ({'has_position_limits': True, 'min_position': math.nan, 'max_position': 1.0},
     'min_position'),
    ({'has_velocity_limits': True, 'max_velocity': 0.0}, 'max_velocity'),
    ({'has_velocity_limits': True, 'max_velocity': math.inf}, 'max_velocity'),
    ({'has_acceleration_limits': True, 'max_acceleration': -1.0}, 'max_acceleration'),
    ({'has_acceleration_limits': True, 'max_acceleration': math.nan}, 'max_acceleration'),
])
def test_invalid_limits_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        JointLimits(**kwargs)


def test_values_behind_a_false_flag_are_ignored():
    lim = JointLimits(min_position=2.0, max_position=1.0, max_velocity=-1.0,
                      max_acceleration=0.0)
    assert box(0.0, [lim], velocity=[0.5], step=STEP) == (-math.inf, math.inf)


def test_wrong_lengths_and_time_steps_are_refused():
    with pytest.raises(ValueError, match='joint limits'):
        box([0.0, 0.0], [full()])
    with pytest.raises(ValueError, match='velocity'):
        JointLimitSet([full()]).box(np.zeros(1), LIFE, np.zeros(2), STEP)
    with pytest.raises(ValueError, match='lifetime'):
        box(0.0, [full()], lifetime=0.0)
    with pytest.raises(ValueError, match='step'):
        box(0.0, [full()], velocity=[0.0], step=0.0)
    with pytest.raises(ValueError, match='default_max_velocity'):
        JointLimitSet([full()], default_max_velocity=-1.0)
