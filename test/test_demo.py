"""The main job: `demo` on a fresh output folder, checked from the bag it leaves."""

import json
import math
import subprocess

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pinocchio as pin
import pytest
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
import yaml

from executables import executable_path, REPO
from urdf_oracles import PANDA, UR5, UrdfForwardKinematics

pytestmark = pytest.mark.integration

SUITE_TOPICS = (
    '/arm3r/joint_states', '/arm3r/joint_velocity_commands', '/arm3r/command_residuals',
    '/arm3r/ee_velocity_desired', '/arm3r/second_link_height_rate_desired',
    '/arm3r/ee_position', '/arm3r/second_link_height', '/arm3r/task_errors',
    '/arm3r/singularity_flags', '/arm3r/singularity_margins', '/arm3r/ee_position_reference',
    '/arm3r/second_link_height_reference', '/rp/joint_states', '/rp/constraint_state',
    '/rp/effort_commands', '/arm3r/robot_description', '/arm3r/markers',
    '/rp/robot_description', '/rp/markers', '/diagnostics', '/demo/segment',
    '/rp/line_velocity_desired', '/rp/contact_force_desired', '/rp/line_position_reference',
    '/rp/hybrid_control_state')
#: |J1 qdot - v| of a command that keeps the primary task [m/s]: rounding is about 1e-15; a
#: command computed at the wrong state or with a sign error misses by 1e-4 and more.
TIGHT = 1e-9
PLOTS = ('task_errors', 'joint_velocity_commands', 'singularity_margins', 'arm_poses',
         'rp_arm', 'rp_hybrid', 'joint_limits', 'urdf_arms', 'wipe')
PANDA_JOINTS = [f'panda_joint{i}' for i in range(1, 8)]
UR5_JOINTS = ['shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
              'wrist_2_joint', 'wrist_3_joint']
#: panda_joint1's upper limit in the Panda's URDF [rad].
PANDA_JOINT1_MAX = 2.8973


def message_class(msgtype):
    package, _, name = msgtype.split('/')
    module = __import__(f'{package}.msg', fromlist=[name])
    return getattr(module, name)


def read_all(bag):
    """Every message of the bag as {topic: [(t_s, msg)]}, decoded by rclpy (an oracle)."""
    out = {}
    with Reader(bag) as reader:
        for conn, t_ns, raw in reader.messages():
            msg = deserialize_message(raw, message_class(conn.msgtype))
            out.setdefault(conn.topic, []).append((t_ns * 1e-9, msg))
    return out


def j1(q):
    """Return J1 of the unit-link 3R arm at absolute link angles q [rad] (the oracle)."""
    return np.array([[-math.sin(q[0]), -math.sin(q[1]), -math.sin(q[2])],
                     [math.cos(q[0]), math.cos(q[1]), math.cos(q[2])]])


def answered_states(states, commands, block=25):
    """Return {command index: index of the state it answered} where that is certain.

    The controller answers each joint_states with one command, in order, so command i
    answered state i + d; d changes only where a message was lost (or a watchdog zero came
    in between).  The plant reports in joint_states.velocity the command it applied, at the
    earliest on the step after the state it answered: per block of commands, the smallest
    such distance, minus one, is d.  Blocks whose d differs from a neighbour's hold a change
    and are left out.
    """
    first_index, repeated = {}, set()
    for i, (_, c) in enumerate(commands):
        if c in first_index:
            repeated.add(c)
        first_index.setdefault(c, i)
    first_applied = {}
    for k, (_, _, qdot) in enumerate(states):
        if any(qdot) and qdot in first_index and qdot not in repeated:
            first_applied.setdefault(first_index[qdot], k)
    starts = list(range(0, len(commands), block))
    floors = [min((first_applied[i] - i for i in range(b, b + block) if i in first_applied),
                  default=None) for b in starts]
    pairs = {}
    for n, b in enumerate(starts):
        neighbours = [floors[m] for m in (n - 1, n + 1) if 0 <= m < len(floors)]
        if floors[n] is None or any(f not in (None, floors[n]) for f in neighbours):
            continue
        pairs.update((i, i + floors[n] - 1) for i in range(b, min(b + block, len(commands))))
    return pairs


def absolute_angles(theta):
    """Link angles from x0 [rad] of the demo's joint positions (relative: the config's)."""
    return np.cumsum(theta)


def j1_relative(theta):
    """Return J1 [m/rad] with respect to relative joint angles: J1(q) T, q = T theta."""
    return j1(absolute_angles(theta)) @ np.tril(np.ones((3, 3)))


def primary_residuals(messages, window, shift=0):
    """|J1 qdot - v| of every moving command, at the exact state it answered.

    The demo runs in the relative convention (config/*.yaml): states and commands are
    relative joint angles and rates.  ``shift`` pairs each command with a neighbouring state
    instead (to show the check can fail).  The first and last 0.2 s of the desired velocity
    are left out, where it switches on and off; inside, it is constant.
    """
    t0, t1 = window
    states = [(t, np.array(m.position), tuple(m.velocity))
              for t, m in messages['/arm3r/joint_states']]
    commands = [(t, tuple(m.data)) for t, m in messages['/arm3r/joint_velocity_commands']]
    pairs = answered_states(states, commands)
    desired = [(t, np.array([m.twist.linear.x, m.twist.linear.y]))
               for t, m in messages['/arm3r/ee_velocity_desired'] if t0 <= t <= t1]
    # The segment plays from its first desired velocity to the zeros that end it.
    end = next(t for t, dv in desired if not dv.any())
    v_start, v_end = desired[0][0] + 0.2, end - 0.2
    v = desired[0][1]
    assert all(np.array_equal(dv, v) for t, dv in desired if t < end)
    residuals, speeds = [], []
    for i, (t, qdot) in enumerate(commands):
        if not (t0 <= t <= t1 and any(qdot)):
            continue
        speeds.append(np.max(np.abs(qdot)))
        if v_start <= t <= v_end and i in pairs:
            q = states[pairs[i] + shift][1]
            residuals.append(np.linalg.norm(j1_relative(q) @ np.array(qdot) - v))
    return np.array(residuals), np.array(speeds)


@pytest.fixture(scope='module')
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('demo') / 'run'
    result = subprocess.run([str(executable_path('demo')), '--duration', '12', '--output',
                             str(out)], capture_output=True, text=True, timeout=240)
    return out, result


def test_demo_exits_0_and_prints_progress_summary_and_paths(demo_run):
    out, result = demo_run
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Traceback' not in result.stdout + result.stderr
    assert '[demo] t=' in result.stdout and 'segment robust' in result.stdout
    assert '| method |' in result.stdout and f'{out}/bag' in result.stdout
    assert f'output in {out}' in result.stdout
    for name in PLOTS:
        assert f'{name}.png' in result.stdout


def test_demo_records_the_arm_parameters_the_nodes_ran_with(demo_run):
    out, _ = demo_run
    run = json.loads((out / 'run.json').read_text())
    controller = yaml.safe_load((REPO / 'config/task_priority_controller.yaml').read_text())[
        '/**/task_priority_controller']['ros__parameters']
    for key in ('link_lengths', 'joint_convention', 'joint_names'):
        assert run['arm3r'][key] == controller[key], key
    assert run['arm3r']['height.link'] == controller['height']['link']
    scenario = yaml.safe_load((REPO / 'config/scenario_algorithmic_singularity.yaml')
                              .read_text())['scenario']
    # The scenario gives absolute link angles; the simulator ran in the config's relative ones.
    assert run['arm3r']['joint_convention'] == 'relative'
    np.testing.assert_allclose(absolute_angles(run['arm3r']['initial_positions']),
                               scenario['arm3r']['initial_positions'], rtol=0, atol=1e-12)
    assert run['controller']['joint_velocity_limit'] == 5.0  # the comparison's override
    # The summary judges the hybrid controller's inputs stale by the timeout it ran with.
    assert run['rp_hybrid_controller']['command_timeout'] == 0.5
    assert run['rp_hybrid_controller']['position_gain'] == 0.0  # y_r shown, not fed back


def test_demo_bag_has_every_suite_topic(demo_run):
    out, _ = demo_run
    messages = read_all(out / 'bag')
    missing = [t for t in SUITE_TOPICS if not messages.get(t)]
    assert not missing, f'empty or absent in the bag: {missing}'
    segments = [m.data for _, m in messages['/demo/segment']]
    assert segments == ['extended', 'task_priority', 'robust', 'done']


def test_demo_mcap_bag_read_by_the_mcap_projects_reader(demo_run):
    """Every message decodes with mcap_ros2 (not rosbags, not rclpy); counts as metadata."""
    out, _ = demo_run
    info = yaml.safe_load((out / 'bag/metadata.yaml').read_text())['rosbag2_bagfile_information']
    expected = {t['topic_metadata']['name']: t['message_count']
                for t in info['topics_with_message_count']}
    (path,) = [out / 'bag' / p for p in info['relative_file_paths']]
    assert path.suffix == '.mcap'
    counts, descriptions = {}, {}
    with path.open('rb') as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for schema, channel, _, decoded in reader.iter_decoded_messages():
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic.endswith('/robot_description'):
                descriptions[channel.topic] = decoded.data
    assert counts == expected
    assert sum(counts.values()) == info['message_count']
    # Each arm's model is in the bag, once, for a viewer to draw.
    assert counts['/arm3r/robot_description'] == counts['/rp/robot_description'] == 1
    assert pin.buildModelFromXML(descriptions['/arm3r/robot_description']).nq == 3
    assert pin.buildModelFromXML(descriptions['/rp/robot_description']).nq == 2


def test_demo_bag_markers_draw_the_recorded_states(demo_run):
    out, _ = demo_run
    messages = read_all(out / 'bag')
    for arm in ('/arm3r', '/rp'):
        states = {(m.header.stamp.sec, m.header.stamp.nanosec): m
                  for _, m in messages[f'{arm}/joint_states']}
        matched = 0
        for _, array in messages[f'{arm}/markers']:
            stamp = array.markers[0].header.stamp
            state = states.get((stamp.sec, stamp.nanosec))
            if state is None:
                continue
            matched += 1
            drawn = np.array([(p.x, p.y) for p in array.markers[0].points])
            if arm == '/arm3r':
                angles = absolute_angles(state.position)
                expected = np.vstack(([0.0, 0.0], np.cumsum(
                    np.column_stack((np.cos(angles), np.sin(angles))), axis=0)))
            else:
                q1, q2 = state.position
                expected = np.array([[0.0, 0.0], [q2 * math.cos(q1), q2 * math.sin(q1)]])
            np.testing.assert_allclose(drawn, expected, rtol=0, atol=1e-9)
        assert matched > 20, (arm, matched)


def segment_windows(messages):
    marks = [(t, m.data) for t, m in messages['/demo/segment']]
    return {name: (t0, t1) for (t0, name), (t1, _) in zip(marks, marks[1:])}


def test_demo_primary_task_exact_where_promised_and_extended_blows_up(demo_run):
    out, _ = demo_run
    messages = read_all(out / 'bag')
    windows = segment_windows(messages)
    speed = {}
    for method in ('extended', 'task_priority', 'robust'):
        residuals, speeds = primary_residuals(messages, windows[method])
        speed[method] = speeds.max()
        if method != 'extended':
            # Blocks whose pairing is ambiguous (a state lost under load) are left out; enough
            # exactly paired commands stay (about 200 on a quiet machine).
            assert len(residuals) > 50, method
            assert residuals.max() < TIGHT, f'{method}: primary residual {residuals.max():.3g}'
            # The check can fail: a command held against the state before or after the one
            # it answered misses the task by far more than the tolerance.
            for shift in (-1, 1):
                shifted, _ = primary_residuals(messages, windows[method], shift)
                assert shifted.max() > 1e3 * TIGHT, (method, shift, shifted.max())
    assert speed['extended'] > 5.0 * speed['robust'], speed
    summary = json.loads((out / 'summary.json').read_text())
    by_method = {s['method']: s for s in summary['segments']}
    for method in ('task_priority', 'robust'):
        # Of about 200: blocks whose pairing is in doubt (a state lost under load) are left out.
        assert by_method[method]['graded_commands'] > 40, by_method[method]
        assert by_method[method]['max_primary_error'] < TIGHT, by_method[method]
    assert by_method['extended']['max_primary_error'] > 1e-3
    assert (out / 'summary.md').read_text().count('|') > 20


def test_demo_rp_constraint_held_and_force_reported(demo_run):
    out, _ = demo_run
    messages = read_all(out / 'bag')
    states = [m for _, m in messages['/rp/joint_states']]
    h = [m.position[1] * math.cos(m.position[0]) - 1.0 for m in states]  # line_x = 1 m
    assert max(abs(v) for v in h) < 1e-9
    assert max(abs(m.position[0]) for m in states) > 0.1, 'the RP arm never moved'
    lam = [m.data[2] for _, m in messages['/rp/constraint_state']]
    assert max(abs(v) for v in lam) > 0.1


def line_rate(msg):
    """Return ydot [m/s] of the RP end-effector from a joint_states, y = q2 sin q1."""
    q1, q2 = msg.position
    dq1, dq2 = msg.velocity
    return q2 * math.cos(q1) * dq1 + math.sin(q1) * dq2


def steady_reference(series, t, settle=0.5):
    """Return the value of the last message before ``t`` if none changed it in ``settle`` s."""
    before = [(ts, m.data) for ts, m in series if ts <= t]
    if not before:
        return None
    value = before[-1][1]
    recent = [v for ts, v in before if ts >= t - settle]
    older = [v for ts, v in before if ts < t - settle]
    if not older or older[-1] != value or any(v != value for v in recent):
        return None
    return value


def test_demo_rp_segment_slides_along_the_line_and_back_pressing_as_asked(demo_run):
    # The oracle: the simulator's own lambda and joint_states against the references the
    # scenario published, where they held still for 0.5 s; and the summary's figures.
    out, _ = demo_run
    messages = read_all(out / 'bag')
    y = [m.position[1] * math.sin(m.position[0]) for _, m in messages['/rp/joint_states']]
    # 0.4 m asked; a loaded machine stalls the loop now and then (the force released, the
    # slide cut short), so the bound only proves the slide happened.
    assert max(y) > 0.15, 'the end-effector never slid up the line'
    # And back down: the slide is velocity-controlled (y_r is sent but not fed back in the
    # demo), so where it ends depends on the interruptions a loaded machine causes (the plant
    # drops a late effort: 0.136 m off 0 seen in CI); that it reversed and came down by most
    # of the way up does not.
    peak = int(np.argmax(y))
    assert max(y) - min(y[peak:]) > 0.15, 'the end-effector did not come back down'
    force = messages['/rp/contact_force_desired']
    velocity = messages['/rp/line_velocity_desired']
    # A stalled loop (the simulator's effort command timed out: zero applied effort, the force
    # released) is not graded, nor the 0.5 s after it; the summary counts these.
    zero_effort = [t for t, m in messages['/rp/joint_states'] if not any(m.effort)]
    # Nor a sample while a reference had not come for 0.4 s (the controller's command_timeout
    # 0.5 s, less the recorder's margin: it halts), nor the 0.5 s after.
    silent = [(a + 0.4, b + 0.5) for series in (force, velocity)
              for (a, _), (b, _) in zip(series, series[1:]) if b - a > 0.4]
    graded = {}
    for t, m in messages['/rp/constraint_state']:
        if any(t - 0.5 <= tz <= t + 0.05 for tz in zero_effort):
            continue
        if any(a <= t <= b for a, b in silent) or t > max(force[-1][0], velocity[-1][0]) + 0.4:
            continue
        lam_d = steady_reference(force, t)
        if lam_d is not None and lam_d != 0.0 and steady_reference(velocity, t) is not None:
            graded.setdefault(lam_d, []).append(abs(m.data[2] - lam_d))
    assert {-5.0, -10.0} <= set(graded), sorted(graded)
    for lam_d, errors in graded.items():
        # Only samples with both references steady for 0.5 s and no stall near them count:
        # about 100 per plateau on a quiet machine, fewer when the full suite loads it.
        assert len(errors) > 10, lam_d
        assert max(errors) < 0.02 * abs(lam_d), lam_d
    summary = json.loads((out / 'summary.json').read_text())['rp_tracking']
    assert summary['graded'] > 50
    # Issue 16's bounds, on the samples the summary grades (references steady, no input stale,
    # no interruption of the loop near them, the loop closed on schedule: a tick that applied
    # an older answer, or integrated off the period, shows the drift of those steps, 5.6e-3 N
    # seen in CI).
    assert summary['max_force_error'] <= 5e-3, summary
    # The loop closed on schedule for most answers (27 % off seen under three busy loops).
    assert summary['off_schedule'] < summary['graded'], summary
    assert summary['max_line_velocity_error'] <= 5e-3, summary
    assert 'RP hybrid control' in (out / 'summary.md').read_text()


def test_demo_rp_plot_has_a_position_reference_and_no_line_velocity_spike(demo_run):
    # The scenario sends y_r (references: true); the references never step, so ydot never
    # runs far past them (a held effort after a step of v_d once gave -0.7 m/s against -0.2).
    out, _ = demo_run
    messages = read_all(out / 'bag')
    states = [dict(zip(m.layout.dim[0].label.split(','), m.data))
              for _, m in messages['/rp/hybrid_control_state']]
    used = [s for s in states if not math.isnan(s['y_reference'])]
    assert len(used) > 0.5 * len(states), (len(used), len(states))
    y_r = [m.data for _, m in messages['/rp/line_position_reference']]
    assert max(y_r) - min(y_r) > 0.3, 'y_r does not follow the slide'
    velocity = [m.data for _, m in messages['/rp/line_velocity_desired']]
    ydot = [line_rate(m) for _, m in messages['/rp/joint_states']]
    assert max(ydot) < max(velocity) + 0.05 and min(ydot) > min(velocity) - 0.05, (
        min(ydot), max(ydot))


def test_demo_joint_limit_part_sns_holds_the_limit_and_the_path_clamping_leaves_it(demo_run):
    out, _ = demo_run
    results = json.loads((out / 'limits.json').read_text())
    sns, clamp = results['sns'], results['clamp']
    # Both reached the limit.  SNS passed it by no more than a hair (1 mrad).  Clamping
    # holds the same box, but its arm swings fast and far off the path, chattering near a
    # singularity at the joint-speed limit, where a state answered late on a loaded machine
    # lets the plant run on (2.4 and 26 mrad seen): not graded, the table reports it.
    for name, r in results.items():
        assert r['at_limit_s'] > 0.5, (name, r)
    assert sns['overshoot'] <= 1e-3, sns
    # SNS kept the end effector on the commanded line and moving along it; clamping left it.
    assert sns['off_path'] < 0.01 and sns['travel'] > 0.2, sns
    assert clamp['off_path'] > 0.1, clamp
    assert 'Joint limit: joint2 <= 0.9 rad' in (out / 'summary.md').read_text()


def urdf_states(messages, name, joints):
    """(stamp [s], positions, velocities) in ``joints`` order of /urdf/<name>/joint_states."""
    out = []
    for _, m in messages[f'/urdf/{name}/joint_states']:
        index = {n: i for i, n in enumerate(m.name)}
        out.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                    np.array([m.position[index[j]] for j in joints]),
                    np.array([m.velocity[index[j]] for j in joints])))
    return out


def played_window(messages, name):
    """(first, last) header stamp [s] of a non-zero twist played into /urdf/<name>."""
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
              for _, m in messages[f'/urdf/{name}/tool_twist']
              if any((m.twist.linear.x, m.twist.linear.y, m.twist.linear.z, m.twist.angular.x,
                      m.twist.angular.y, m.twist.angular.z))]
    return min(stamps), max(stamps)


def test_demo_urdf_panda_sns_holds_joint1_and_the_line_clamping_leaves_it(demo_run):
    # The oracle: the bag's joint_states through the numpy forward kinematics of the URDF
    # (no Pinocchio, no robotics2_ros), the line from the tool's recorded start.
    out, _ = demo_run
    messages = read_all(out / 'bag')
    fk = UrdfForwardKinematics(PANDA.read_text())
    off, travel = {}, {}
    for name in ('sns', 'clamp'):
        states = urdf_states(messages, name, PANDA_JOINTS)
        first, last = played_window(messages, name)
        assert len(states) > 100, (name, len(states))
        q1 = [q[0] for _, q, _ in states]
        # The plant holds the URDF's limit, whatever the controller says: both stay inside.
        assert max(q1) <= PANDA_JOINT1_MAX + 1e-9, (name, max(q1))
        # Both reached it (from 2.8 rad: 0.097 rad below).
        assert max(q1) > PANDA_JOINT1_MAX - 1e-3, (name, max(q1))
        start = [q for t, q, _ in states if t <= first][-1]
        graded = [q for t, q, _ in states if first <= t <= last + 0.3]
        tip = np.array([fk.relative('panda_link0', 'panda_hand_tcp',
                                    dict(zip(PANDA_JOINTS, q)))[:3, 3] for q in graded])
        p0 = fk.relative('panda_link0', 'panda_hand_tcp', dict(zip(PANDA_JOINTS, start)))[:3, 3]
        direction = np.array([-p0[1], p0[0], 0.0]) / math.hypot(p0[0], p0[1])
        rel = tip - p0
        off[name] = np.linalg.norm(rel - np.outer(rel @ direction, direction), axis=1).max()
        travel[name] = rel[-1] @ direction
    # SNS moved the other joints to keep the line (1.7 mm seen, a one-step command latency
    # through ROS adds to the 0.7 mm of the offline design); clamping left it by 0.1 m.
    assert off['sns'] < 0.01 and travel['sns'] > 0.2, (off, travel)
    assert off['clamp'] > 0.02 and off['clamp'] > 3 * off['sns'], off
    results = json.loads((out / 'urdf.json').read_text())
    for name in ('sns', 'clamp'):
        assert results[name]['off_path'] == pytest.approx(off[name], abs=1e-6), name
        assert results[name]['max_position'] <= PANDA_JOINT1_MAX + 1e-9
    summary = (out / 'summary.md').read_text()
    assert 'Joint limit on the Panda: panda_joint1 <= 2.8973 rad (URDF)' in summary
    assert '| sns | 2.897' in summary


def test_demo_urdf_ur5_robust_passes_the_wrist_singularity_task_priority_races(demo_run):
    out, _ = demo_run
    messages = read_all(out / 'bag')
    speed, wrist = {}, {}
    for name in ('task_priority', 'robust'):
        states = urdf_states(messages, name, UR5_JOINTS)
        assert len(states) > 100, (name, len(states))
        # The plant reports the command it applied: the joint speeds the arm really ran.
        speed[name] = max(np.abs(v).max() for _, _, v in states)
        wrist[name] = states[-1][1][4]
    # The undamped solve runs into the URDF's velocity limits near wrist 2 = 0 (3.2 rad/s),
    # the damped one stays well below (0.66 seen) and passes through to the other side.
    assert speed['robust'] < 0.5 * speed['task_priority'], speed
    assert wrist['robust'] < -0.05 and wrist['task_priority'] > wrist['robust'] + 0.1, wrist
    # At the end both wrists are still (the play over): the table's numbers are final.
    results = json.loads((out / 'urdf.json').read_text())
    assert results['robust']['max_joint_speed'] == pytest.approx(speed['robust'])
    assert results['robust']['min_sigma'] < 0.05  # the pass went near the singular pose
    fk = UrdfForwardKinematics(UR5.read_text())
    q0 = urdf_states(messages, 'robust', UR5_JOINTS)[0][1]
    # The oracle's Jacobian rank at the start: regular, so the twist asked for was feasible.
    jac = fk.jacobian('base_link', 'tool0', UR5_JOINTS, q0)
    assert np.linalg.svd(jac, compute_uv=False).min() > 0.01
    assert 'Wrist singularity of the UR5' in (out / 'summary.md').read_text()


def test_demo_urdf_panda_pose_tracked_with_the_posture_in_its_null_space(demo_run):
    out, _ = demo_run
    messages = read_all(out / 'bag')
    fk = UrdfForwardKinematics(PANDA.read_text())
    states = urdf_states(messages, 'pose', PANDA_JOINTS)
    first, last = played_window(messages, 'pose')
    start = [q for t, q, _ in states if t <= first][-1]
    end = [q for t, q, _ in states if t <= last + 0.3][-1]
    # The twist was lin (0, 0.08, 0) m/s, ang (0, 0, 0.3) rad/s in base axes: the tool's
    # displacement and its rotation about base z over the play, from the oracle.
    pose0 = fk.relative('panda_link0', 'panda_hand_tcp', dict(zip(PANDA_JOINTS, start)))
    pose1 = fk.relative('panda_link0', 'panda_hand_tcp', dict(zip(PANDA_JOINTS, end)))
    duration = last - first
    moved = pose1[:3, 3] - pose0[:3, 3]
    np.testing.assert_allclose(moved, [0.0, 0.08 * duration, 0.0], rtol=0, atol=0.01)
    turned = pose1[:3, :3] @ pose0[:3, :3].T
    angle = math.atan2(turned[1, 0], turned[0, 0])
    assert angle == pytest.approx(0.3 * duration, abs=0.03)
    # The posture's reference turns joint 1 by 0.6 rad from the start; the pose alone would
    # leave it at 0.33 rad (urdf.json, the core's replay): the null space pulled it there.
    assert start[0] == pytest.approx(0.0, abs=0.02)
    assert end[0] == pytest.approx(0.6, abs=0.05), end
    results = json.loads((out / 'urdf.json').read_text())['pose']
    assert results['pose_alone_joint1_end'] < 0.45, results
    assert results['max_position_error'] < 0.01 and results['max_orientation_error'] < 0.03
    assert 'Pose with a posture below it (Panda' in (out / 'summary.md').read_text()


def test_demo_wipe_presses_as_asked_on_the_table_and_traces_the_circle(demo_run):
    # Oracles: the plant's own lambda and h, the references the demo published, and the hand
    # from joint_states by a numpy forward kinematics of the URDF (no Pinocchio).
    out, _ = demo_run
    messages = read_all(out / 'bag')
    forces = messages['/wipe/contact_force_desired']
    lam = [(t, dict(zip(m.layout.dim[0].label.split(','), m.data)))
           for t, m in messages['/wipe/constraint_state']]
    assert max(abs(v['h.normal']) for _, v in lam) <= 1e-12
    # Per plateau of lambda_d held 0.5 s: the median of lambda, robust to the stretches a
    # loaded machine interrupts (which the summary leaves out, and counts).
    for value in (10.0, 20.0):
        times = [t for t, m in forces if m.data == value]
        held = [v['lambda.normal'] for t, v in lam if times and times[0] + 0.5 <= t <= times[-1]]
        assert len(held) > 200, value
        assert np.median(held) == pytest.approx(value, rel=0.01)
    results = json.loads((out / 'wipe.json').read_text())
    for value in ('10', '20'):
        assert results['force'][value]['graded'] > 100, results
        assert results['force'][value]['max_relative_error'] <= 0.05, results
    fk = UrdfForwardKinematics(PANDA.read_text())
    hand = []
    for _, m in messages['/wipe/joint_states'][::25]:
        index = {n: i for i, n in enumerate(m.name)}
        pose = fk.relative('panda_link0', 'panda_hand_tcp',
                           {j: m.position[index[j]] for j in PANDA_JOINTS})
        hand.append(pose[:3, 3])
    hand = np.array(hand)
    assert np.abs(hand[:, 2] - 0.40).max() < 1e-9  # on the table
    # Two turns of a 0.08 m circle: the hand spans about its diameter both ways.
    span = hand[:, :2].max(axis=0) - hand[:, :2].min(axis=0)
    assert np.all((span > 0.12) & (span < 0.24)), span
    assert 'Wiping (Panda on the table' in (out / 'summary.md').read_text()


def test_demo_plots_exist_and_are_not_trivial(demo_run):
    out, _ = demo_run
    for name in PLOTS:
        path = out / 'plots' / f'{name}.png'
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name
        assert path.stat().st_size > 10_000, name


def test_demo_help_and_bad_options(tmp_path):
    exe = str(executable_path('demo'))
    helped = subprocess.run([exe, '--help'], capture_output=True, text=True, timeout=60)
    assert helped.returncode == 0
    for option in ('--duration', '--scenario', '--output', '--storage', '--no-plots',
                   '--no-limits', '--no-urdf'):
        assert option in helped.stdout
    bad = subprocess.run([exe, '--scenario', 'no_such_scenario', '--output',
                          str(tmp_path / 'x')], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and 'no_such_scenario' in bad.stderr


def test_default_output_is_outside_the_checkout_and_printed(monkeypatch, tmp_path):
    from robotics2_ros.tools.demo import Demo, parse_args
    home = tmp_path / 'ros_home'
    monkeypatch.setenv('ROS_HOME', str(home))
    monkeypatch.chdir(REPO)  # started from the checkout, as scripts/demo.sh does
    first, second = Demo(parse_args([])), Demo(parse_args([]))
    assert REPO not in first.bag.parents, first.bag
    assert home / 'robotics2_ros' / 'demo' in first.bag.parents, first.bag
    assert first.bag != second.bag
    assert not first.bag.exists(), 'the bag folder must be left to the recorder'


def test_in_repo_output_folders_are_ignored_by_git():
    for path in ('robotics2_demo_20260101-000000/bag/bag_0.mcap',
                 'rosbag2_2026_01_01-00_00_00/metadata.yaml'):
        result = subprocess.run(['git', 'check-ignore', '-q', path], cwd=REPO, timeout=30)
        assert result.returncode == 0, f'{path} is not ignored by git'


def _synthetic_geometry():
    from robotics2_ros.tools.suite import ArmGeometry
    return ArmGeometry(joint_convention='absolute')


#: The synthetic run's states are absolute link angles (its oracle is j1 above): said so.
SYNTHETIC = _synthetic_geometry()


def synthetic_run(wrong_state=False, offset=2, lost_at=None, steps=300, dt=0.01,
                  twist_stops_at=None):
    """Return a model suite's demo segment as bag records (topic, type, t_ns, message).

    The controller answers each joint_states with J1(q)^+ v (exact primary task), or, with
    ``wrong_state``, with J1 of the state before (a plausible bug); either way it reports a
    zero residual on command_residuals, as a controller grading itself would.  The recorder
    missed its first ``offset`` commands; the controller never received state ``lost_at``;
    the plant applies a command on the next step, or on the one after (every 7th step).
    With ``twist_stops_at``, the end-effector velocity is no longer published from that step
    on, and the controller goes on answering as if it were wanted (graded, its answers would
    look like the primary task kept exact).
    """
    from geometry_msgs.msg import TwistStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, String
    from robotics2_ros.ros.conversions import float64_array
    v = np.array([0.1, -0.05])
    records = [('/demo/segment', 'std_msgs/msg/String', 0, String(data='task_priority'))]
    q = np.array([0.2, 0.9, -0.6])
    previous_q, answered = q.copy(), []  # (index of the state answered, command)
    for k in range(steps):
        t_ns = 5_000_000 + k * round(dt * 1e9)
        reached = [c for j, c in answered if j <= k - (2 if k % 7 == 0 else 1)]
        applied = reached[-1] if reached else np.zeros(3)
        q = q + applied * dt
        js = JointState(name=['joint1', 'joint2', 'joint3'], position=q.tolist(),
                        velocity=applied.tolist())
        records.append(('/arm3r/joint_states', 'sensor_msgs/msg/JointState', t_ns, js))
        if k % 2 == 0 and (twist_stops_at is None or k < twist_stops_at):
            twist = TwistStamped()
            twist.twist.linear.x, twist.twist.linear.y = v
            records.append(('/arm3r/ee_velocity_desired', 'geometry_msgs/msg/TwistStamped',
                            t_ns, twist))
            records.append(('/arm3r/second_link_height_rate_desired', 'std_msgs/msg/Float64',
                            t_ns, Float64(data=0.0)))
        if k == lost_at:
            continue
        qdot = np.linalg.pinv(j1(previous_q if wrong_state else q)) @ v
        previous_q = q
        answered.append((k, qdot))
        if len(answered) > offset:
            records.append(('/arm3r/joint_velocity_commands', 'std_msgs/msg/Float64MultiArray',
                            t_ns + 1_000_000, float64_array(qdot)))
            records.append(('/arm3r/command_residuals', 'std_msgs/msg/Float64MultiArray',
                            t_ns + 1_000_000, float64_array([0.0, 0.0, 1.0])))
    records.append(('/demo/segment', 'std_msgs/msg/String', steps * round(dt * 1e9) + 10**7,
                    String(data='done')))
    return sorted(records, key=lambda r: r[2])


def test_summary_recomputes_the_primary_error_at_the_state_each_command_answered():
    from robotics2_ros.tools.demo_summary import summarize
    (honest,) = summarize(synthetic_run(), geometry=SYNTHETIC).segments
    (wrong,) = summarize(synthetic_run(wrong_state=True), geometry=SYNTHETIC).segments
    assert honest.graded_commands > 250, honest
    assert honest.max_primary_error < 1e-12, honest
    # The controller said 0 both times; the recomputation sees the wrong commands.
    assert wrong.controller_max_primary_residual == 0.0
    assert wrong.max_primary_error > 1e-4, wrong


def test_summary_grades_no_command_answered_while_an_input_had_stopped():
    from robotics2_ros.tools.demo_summary import summarize
    (full,) = summarize(synthetic_run(), geometry=SYNTHETIC).segments
    (stopped,) = summarize(synthetic_run(twist_stops_at=150), geometry=SYNTHETIC).segments
    # The twist stopped half-way: only the commands answered while it kept coming are graded
    # (about half; a stale twist graded as if wanted would count 300).
    assert 100 < stopped.graded_commands < 150 < full.graded_commands, (stopped, full)


def test_summary_pairs_exactly_across_a_lost_state():
    from robotics2_ros.tools.demo_summary import summarize
    (lost,) = summarize(synthetic_run(lost_at=150), geometry=SYNTHETIC).segments
    assert lost.max_primary_error < 1e-12, lost
    assert 200 < lost.graded_commands < 297, lost  # only the blocks around the loss left out


def test_rp_tracking_grades_steady_references_and_leaves_out_interruptions():
    from robotics2_ros.tools.demo_summary import rp_tracking
    # 4 s at 100 Hz: v_d steps at 2 s; the plant misses lambda_d by 10 mN, except one sample
    # at 3.0 s where the simulator's effort timed out (zero effort reported just before).
    records = []
    for k in range(400):
        t = k * 0.01
        records.append((t, {'ydot': 0.1 if t < 2.0 else -0.1, 'ydot_desired': 0.1 if t < 2.0
                            else -0.1, 'lambda_desired': -5.0,
                            'lambda_measured': 0.0 if k == 300 else -5.01,
                            'y_reference': math.nan, 'status': 0.0, 'tau1': 0.1, 'f2': 1.0}))
    clean = rp_tracking(records, [2.995])
    assert clean.interruptions == 1
    assert clean.graded == 400 - 50 - 50 - 50  # start, the step at 2 s, the interruption
    assert clean.max_force_error == pytest.approx(0.01)
    unaware = rp_tracking(records, [])
    assert unaware.max_force_error == pytest.approx(5.0)  # the check can fail


def test_rp_tracking_grades_the_force_at_the_tick_that_applied_the_answer_on_schedule():
    from robotics2_ros.tools.demo_summary import rp_tracking, RPTick
    # 3 s of ticks every 10 ms; answer k (to tick k) has a distinct effort, and tick k + 1
    # applies it and reports lambda = lambda_d, except: tick 150 applied answer 148's effort
    # (two ticks late) and reports 7 mN off; tick 200 came 5 ms late (12 ms of drift) and
    # reports 4 mN off; answer 250 was never applied (lost): tick 251 applied answer 249's.
    lam_d, records, ticks = -5.0, [], []
    for k in range(300):
        stamp = 100.0 + 0.01 * k + (0.005 if k == 200 else 0.0)
        records.append((stamp + 0.002, {
            'ydot': 0.1, 'ydot_desired': 0.1, 'lambda_desired': lam_d, 'y_reference': math.nan,
            'lambda_measured': lam_d + 1.0,  # what the controller had: not graded with ticks
            'status': 0.0, 'tau1': 0.01 * k, 'f2': 1.0, 'stamp': stamp}))
        source = {150: 148, 251: 249}.get(k, k - 1)
        lam = lam_d + {150: 7e-3, 200: 4e-3, 251: 2e-3}.get(k, 0.0)
        ticks.append(RPTick(stamp, (0.01 * source, 1.0), lam))
    graded = rp_tracking(records, [], ticks=ticks)
    # Answers 149 (tick 150 applied an older one), 199 (tick 200 off the period), 200 (the
    # interval after tick 200 is 5 ms), 250 (lost) and 299 (no next tick).
    assert graded.off_schedule == 5, graded
    assert graded.max_force_error < 1e-12, graded
    # Reported beside: the two-tick-late effort's 7 mN.
    assert graded.max_force_error_with_off_schedule == pytest.approx(7e-3)
    assert graded.graded == 300 - 50 - 5
    unaware = rp_tracking(records, [])  # the check can fail: the controller's own lambda
    assert unaware.max_force_error == pytest.approx(1.0)
    assert unaware.off_schedule == 0


def test_rp_tracking_leaves_out_samples_answered_while_an_input_was_stale():
    from robotics2_ros.tools.demo_summary import rp_tracking
    # 4 s at 100 Hz; v_d published at 50 Hz except between 2.0 and 2.6 s.  The controller's
    # samples say v_d = 0.1 throughout (it does not, but the grader judges from the bag), and
    # ydot misses it by 0.2 m/s while the input is stale and for 0.3 s after.
    records, inputs = [], {'line_velocity_desired': [], 'contact_force_desired': []}
    for k in range(400):
        t = k * 0.01
        if k % 2 == 0:
            inputs['contact_force_desired'].append(t)
            if not 2.0 <= t < 2.6:
                inputs['line_velocity_desired'].append(t)
        ydot = -0.1 if 2.2 <= t < 2.9 else 0.1
        records.append((t + 0.005, {'ydot': ydot, 'ydot_desired': 0.1, 'lambda_desired': -5.0,
                                    'lambda_measured': -5.0, 'y_reference': math.nan,
                                    'status': 0.0, 'tau1': 0.1, 'f2': 1.0}))
    aware = rp_tracking(records, [], inputs, timeout=0.2)
    # Stale from 2.1 s (0.2 s less the margin of 0.1 s) to the first v_d again at 2.6 s, then
    # 0.5 s to settle.
    assert 45 <= aware.stale <= 55, aware
    assert aware.max_line_velocity_error < 1e-12, aware
    assert aware.graded == pytest.approx(400 - 50 - aware.stale - 50, abs=2)
    unaware = rp_tracking(records, [])
    assert unaware.max_line_velocity_error == pytest.approx(0.2)  # the check can fail
    assert unaware.stale == 0


def test_rp_tracking_grades_a_position_reference_moving_with_v_d():
    from robotics2_ros.tools.demo_summary import rp_tracking
    # y_r moves at v_d (the scenario's integral): its value changing is no change of the
    # references; appearing is.
    records = []
    for k in range(300):
        t = k * 0.01
        y_r = 0.1 * t if t >= 1.0 else math.nan
        records.append((t, {'ydot': 0.1, 'ydot_desired': 0.1, 'lambda_desired': -5.0,
                            'lambda_measured': -5.0, 'y_reference': y_r, 'status': 0.0,
                            'tau1': 0.1, 'f2': 1.0}))
    tracking = rp_tracking(records, [])
    assert tracking.graded == 300 - 50 - 50  # the start, and y_r appearing at 1 s


def test_wipe_references_trace_two_closed_turns_and_ramp_the_force():
    from robotics2_ros.tools import wipe_demo
    dt = 1e-3
    times = np.arange(0.0, wipe_demo.play_seconds(), dt)
    refs = [wipe_demo.references(t) for t in times]
    force = np.array([f for f, _ in refs])
    velocity = np.array([v for _, v in refs])
    path = np.cumsum(velocity, axis=0) * dt
    # The circle of the oracle: the hand starts on it, at its +x point, and comes back.
    center = np.array([-wipe_demo.RADIUS, 0.0])
    radius = np.linalg.norm(path[:, :2] - center, axis=1)
    assert np.abs(radius - wipe_demo.RADIUS).max() < 1e-3
    assert np.linalg.norm(path[-1]) < 1e-9 and np.all(velocity[:, 2] == 0.0)
    angle = np.unwrap(np.arctan2(path[:, 1] - center[1], path[:, 0] - center[0]))
    assert angle[-1] - angle[0] == pytest.approx(4.0 * math.pi, abs=1e-2)  # two turns
    # Still while it settles, no step in v_d anywhere (half-cosine ramps).
    assert np.all(velocity[times < wipe_demo.SETTLE] == 0.0)
    assert np.abs(np.diff(velocity, axis=0)).max() / dt < 1.0  # m/s^2
    assert force[0] == wipe_demo.FORCES[0] and force[-1] == wipe_demo.FORCES[1]
    assert np.all(np.diff(force) >= 0.0)
