"""arm_simulator with ``arm_model: urdf``: the installed executable on a real arm's URDF.

The oracles read the URDF text here with ElementTree (joint names, types and ``<limit>``),
never through the package's loader; the motion oracle is q0 + v t with t from the stamps.
"""

import math
import time
import xml.etree.ElementTree as ElementTree

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
import yaml

from executables import exit_code_and_log
from urdf_oracles import KINOVA

pytestmark = pytest.mark.integration
KINOVA_XML = KINOVA.read_text()
#: robot_state_publisher's robot_description QoS, written out here (not the package's).
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
TIMEOUT = 0.5  # s, the simulator's command_timeout: commands are resent far more often


def urdf_joints(xml):
    """[(name, type, lower, upper)] of the movable joints, in document order."""
    joints = []
    for joint in ElementTree.fromstring(xml).findall('joint'):
        if joint.get('type') in ('revolute', 'continuous', 'prismatic'):
            limit = joint.find('limit')
            bounded = joint.get('type') != 'continuous' and limit is not None
            lower = float(limit.get('lower')) if bounded else -math.inf
            upper = float(limit.get('upper')) if bounded else math.inf
            joints.append((joint.get('name'), joint.get('type'), lower, upper))
    return joints


JOINTS = urdf_joints(KINOVA_XML)
NAMES = [j[0] for j in JOINTS]
LOWER = np.array([j[2] for j in JOINTS])
UPPER = np.array([j[3] for j in JOINTS])


def params_file(tmp_path, **values):
    path = tmp_path / 'arm_simulator.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': dict(values)}}))
    return path


def stamp_of(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def wait_log(suite, name, text, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in suite.log(name):
            return True
        time.sleep(0.05)
    return text in suite.log(name)


def command_for(probe, publisher, velocities, duration, period=0.02):
    """Publish ``velocities`` every ``period`` s for ``duration`` s."""
    msg = Float64MultiArray(data=[float(v) for v in velocities])
    end = time.monotonic() + duration
    while time.monotonic() < end:
        publisher.publish(msg)
        time.sleep(period)


def limit_status(probe):
    """Return the simulator's limit statuses on /diagnostics (this test's namespace)."""
    return [s for a in probe.received('/diagnostics') for s in a.status
            if s.name.startswith(f'{probe.namespace}/arm_simulator') and 'limits' in s.name]


def test_kinova_from_the_parameter_integrates_holds_its_limits_and_latches_the_description(
        probe, suite, tmp_path):
    assert len(NAMES) == 6 and [j[1] for j in JOINTS].count('continuous') == 3
    suite.start('arm_simulator', params_file=params_file(
        tmp_path, arm_model='urdf', robot_description=KINOVA_XML, command_timeout=TIMEOUT))
    probe.subscribe('joint_states', JointState, depth=1000)
    probe.subscribe('/diagnostics', DiagnosticArray)
    first = probe.wait_for_messages('joint_states')[0]
    assert list(first.name) == NAMES
    # At rest: 0, moved into the range of joints 2, 3 and 5, which exclude it.
    rest = np.clip(0.0, LOWER, UPPER)
    assert rest[1] == LOWER[1] > 0.8 and rest[0] == 0.0
    np.testing.assert_array_equal(first.position, rest)
    np.testing.assert_array_equal(first.velocity, np.zeros(6))

    # A subscriber that joins late still gets the description (transient local).
    got = []
    probe.node.create_subscription(String, 'robot_description', got.append, LATCHED)
    assert probe.wait_for(lambda: got, 10.0), 'no robot_description for a late subscriber'
    assert got[0].data == KINOVA_XML

    # Constant velocities, joint 1 (continuous) far past pi: it carries an unwrapped angle.
    cmd = probe.publisher('joint_velocity_commands', Float64MultiArray)
    probe.wait_for_subscribers(cmd)
    v = np.array([3.0, 0.4, 0.3, -0.5, 0.2, 0.6])
    probe.clear('joint_states')
    command_for(probe, cmd, v, 1.5)
    moving = [m for m in probe.received('joint_states') if list(m.velocity) == v.tolist()]
    assert len(moving) > 20, f'only {len(moving)} joint_states moving at the command'
    start, end = moving[0], moving[-1]
    t = stamp_of(end) - stamp_of(start)
    # The plant integrates over the time between its steps, and stamps each step within that
    # step: the stamps' offset from the integration instants is less than one step, so the
    # tolerance is the largest step the stamps show, times the speed.
    stamps = np.array([stamp_of(m) for m in probe.received('joint_states')])
    step = float(np.max(np.diff(stamps)))
    expected = np.array(start.position) + v * t
    assert t > 1.0 and step < 0.25 * t
    deviation = np.abs(np.subtract(end.position, expected))
    assert np.all(deviation <= step * np.abs(v)), (deviation, step)
    assert end.position[0] > math.pi, 'joint 1 is continuous: no wrap-around'
    for previous, current in zip(moving, moving[1:]):  # each step on the line, too
        dt = stamp_of(current) - stamp_of(previous)
        np.testing.assert_allclose(np.subtract(current.position, previous.position), v * dt,
                                   rtol=0, atol=2.0 * step * np.max(np.abs(v)))
    assert not [s for s in limit_status(probe) if s.level != DiagnosticStatus.OK]

    # The command expired: the arm stands still.
    time.sleep(TIMEOUT + 0.2)
    probe.clear()
    standing = probe.wait_for_messages('joint_states', 3)
    assert all(not any(m.velocity) and m.position == standing[0].position for m in standing)
    # Joint 2 driven down into its lower limit stops exactly there; the others hold still.
    held_from = np.array(standing[-1].position)
    push = np.array([0.0, -1.0, 0.0, 0.0, 0.0, 0.0])
    room = held_from[1] - LOWER[1]
    assert room > 0.3
    probe.clear()
    command_for(probe, cmd, push, room / 1.0 + 0.8)
    states = probe.received('joint_states')
    last = states[-1]
    assert abs(last.position[1] - LOWER[1]) <= 1e-9, (last.position[1], LOWER[1])
    assert all(m.position[1] >= LOWER[1] - 1e-9 for m in states), 'joint 2 went past its limit'
    np.testing.assert_allclose(np.delete(last.position, 1), np.delete(held_from, 1), atol=1e-12)
    assert last.velocity[1] == 0.0, 'a joint held at its limit does not move'
    warned = probe.wait_for(lambda: [s for s in limit_status(probe)
                                     if s.level == DiagnosticStatus.WARN], 5.0)
    assert warned and 'j2s6s200_joint_2' in warned[-1].message
    assert all(f'j2s6s200_joint_{i}' not in warned[-1].message for i in (1, 3, 4, 5, 6))
    # The command gone, the warning is lifted and the arm stays at the limit.
    time.sleep(TIMEOUT + 0.2)
    probe.clear()
    assert probe.wait_for(lambda: [s for s in limit_status(probe)
                                   if s.level == DiagnosticStatus.OK], 5.0)
    assert probe.wait_for_messages('joint_states')[-1].position[1] == last.position[1]


def test_the_description_from_the_topic_starts_the_plant_and_is_not_republished(
        probe, suite, tmp_path):
    suite.start('arm_simulator', params={'arm_model': 'urdf'})
    probe.subscribe('joint_states', JointState, depth=1000)
    assert wait_log(suite, 'arm_simulator', 'waiting for robot_description')
    time.sleep(1.0)
    assert probe.received('joint_states') == [], 'joint_states before any description'
    description = probe.node.create_publisher(String, 'robot_description', LATCHED)
    description.publish(String(data=KINOVA_XML))
    first = probe.wait_for_messages('joint_states', timeout=15.0)[0]
    assert list(first.name) == NAMES
    np.testing.assert_array_equal(first.position, np.clip(0.0, LOWER, UPPER))
    topic = f'{probe.namespace}/robot_description'
    assert probe.node.count_publishers(topic) == 1, 'the simulator republished the topic'
    # A malformed description later is refused; the plant keeps its arm.
    description.publish(String(data='<robot name="broken"><link name="a"></robot>'))
    assert wait_log(suite, 'arm_simulator', 'robot_description refused')
    probe.clear()
    assert list(probe.wait_for_messages('joint_states', 5)[-1].name) == NAMES


@pytest.mark.parametrize('values, named', [
    ({'robot_description': '<robot name="broken"><link name="a"></robot>'},
     'robot_description'),
    ({'robot_description': KINOVA_XML, 'initial_positions': [0.0, 1.0, 1.0]},
     'initial_positions'),
    ({'robot_description': KINOVA_XML, 'initial_positions': [0.0, 0.0, 1.0, 0.0, 1.0, 0.0]},
     'j2s6s200_joint_2'),
])
def test_a_bad_description_or_start_exits_2_naming_it(tmp_path, values, named):
    path = params_file(tmp_path, arm_model='urdf', **values)
    code, log = exit_code_and_log('arm_simulator', ['--params-file', str(path)],
                                  tmp_path / 'out.log')
    assert code == 2, log
    assert 'invalid configuration' in log and named in log, log
    assert 'Traceback' not in log


def test_bad_commands_are_refused_and_the_plant_stays_up(probe, suite, tmp_path):
    start = [0.5, 1.0, 1.0, -0.5, 1.0, 2.0]
    suite.start('arm_simulator', params_file=params_file(
        tmp_path, arm_model='urdf', robot_description=KINOVA_XML, initial_positions=start))
    probe.subscribe('joint_states', JointState, depth=1000)
    assert probe.wait_for_messages('joint_states')[0].position.tolist() == start
    cmd = probe.publisher('joint_velocity_commands', Float64MultiArray)
    probe.wait_for_subscribers(cmd)
    for bad, reason in (([0.1, math.nan, 0.0, 0.0, 0.0, 0.0], 'not finite'),
                        ([0.1] * 5, '5 entries, expected 6'),
                        ([0.1] * 3, '3 entries, expected 6')):
        cmd.publish(Float64MultiArray(data=bad))
        assert wait_log(suite, 'arm_simulator', reason), reason
    probe.clear()
    after = probe.wait_for_messages('joint_states', 5)
    assert all(m.position.tolist() == start and not any(m.velocity) for m in after)
    # Still a working plant: a valid command moves it.
    command_for(probe, cmd, [0.0, 0.0, 0.0, 0.0, 0.0, 0.5], 0.3)
    assert probe.wait_for(lambda: probe.received('joint_states')[-1].position[5] > start[5])


#: A 2-joint chain (base -> link2) with a gripper finger and a spinner off it: the tree
#: branches at base, so tip_link is given.  The finger's range excludes 0.
BRANCHED = """<robot name="branched">
  <link name="base"/><link name="link1"/><link name="link2"/>
  <link name="finger_link"/><link name="spinner_link"/>
  <joint name="finger" type="prismatic"><parent link="base"/><child link="finger_link"/>
    <axis xyz="0 1 0"/><limit lower="0.02" upper="0.04" velocity="1" effort="1"/></joint>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="link1"/><child link="link2"/>
    <origin xyz="0.5 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0.1" upper="0.5" velocity="1" effort="1"/></joint>
  <joint name="spinner" type="continuous"><parent link="link2"/><child link="spinner_link"/>
    <axis xyz="0 0 1"/></joint>
</robot>"""


def test_joints_off_the_chain_are_published_at_rest_and_never_move(probe, suite, tmp_path):
    joints = urdf_joints(BRANCHED)
    names = [j[0] for j in joints]
    rest = np.clip(0.0, [j[2] for j in joints], [j[3] for j in joints])
    assert names == ['finger', 'j1', 'j2', 'spinner'] and rest.tolist() == [0.02, 0, 0.1, 0]
    suite.start('arm_simulator', params_file=params_file(
        tmp_path, arm_model='urdf', robot_description=BRANCHED, tip_link='link2',
        command_timeout=TIMEOUT))
    probe.subscribe('joint_states', JointState, depth=1000)
    first = probe.wait_for_messages('joint_states')[0]
    assert list(first.name) == names
    np.testing.assert_array_equal(first.position, rest)
    cmd = probe.publisher('joint_velocity_commands', Float64MultiArray)
    probe.wait_for_subscribers(cmd)
    command_for(probe, cmd, [0.5, 0.2], 0.6)  # chain order: j1, j2
    last = probe.received('joint_states')[-1]
    assert last.velocity.tolist() == [0.0, 0.5, 0.2, 0.0]
    assert last.position[1] > 0.1 and last.position[2] > 0.12
    assert (last.position[0], last.position[3]) == (0.02, 0.0)


def test_markers_draw_the_chain_through_the_links_origins(probe, suite, tmp_path):
    from urdf_oracles import UrdfForwardKinematics
    from visualization_msgs.msg import Marker, MarkerArray
    start = [0.5, 1.0, 2.0, -0.5, 1.5, 2.0]
    suite.start('arm_simulator', params_file=params_file(
        tmp_path, arm_model='urdf', robot_description=KINOVA_XML, initial_positions=start))
    probe.subscribe('markers', MarkerArray)
    array = probe.wait_for_messages('markers')[0]
    line = next(m for m in array.markers if m.type == Marker.LINE_STRIP)
    assert line.header.frame_id == 'base'
    # The chain's links, base to tip, followed from the tip up in the XML.
    parent_of = {j.find('child').get('link'): (j.find('parent').get('link'))
                 for j in ElementTree.fromstring(KINOVA_XML).findall('joint')}
    links = ['j2s6s200_link_6']
    while links[-1] != 'base':
        links.append(parent_of[links[-1]])
    links.reverse()
    fk = UrdfForwardKinematics(KINOVA_XML)
    expected = [fk.relative('base', link, dict(zip(NAMES, start)))[:3, 3] for link in links]
    drawn = [[p.x, p.y, p.z] for p in line.points]
    np.testing.assert_allclose(drawn, expected, atol=1e-9)
