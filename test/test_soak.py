"""Soak: the demo suite for ten minutes; memory must not grow and no message may be dropped.

Deselected by default (it takes minutes); run it with

    ./scripts/test.sh --run-soak -m soak -s                  # 600 s
    ROBOTICS2_SOAK_SECONDS=120 ./scripts/test.sh --run-soak -m soak -s

It prints the numbers the README reports.
"""

import os
import time

import psutil
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from executables import REPO

pytestmark = [pytest.mark.integration, pytest.mark.soak]
SECONDS = float(os.environ.get('ROBOTICS2_SOAK_SECONDS', '600'))
WARM_UP = min(30.0, SECONDS / 5)
NODES = {
    'kinematics_node': ('arm3r', 'kinematics.yaml'),
    'task_priority_controller': ('arm3r', 'task_priority_controller.yaml'),
    'arm_simulator': ('arm3r', 'arm_simulator.yaml'),
    'rp_simulator': ('rp', 'rp_simulator.yaml'),
}
RATES = {'arm3r/joint_states': 100.0, 'rp/joint_states': 100.0, 'rp/constraint_state': 100.0}


def count(probe, topic, since):
    with probe.lock:
        return sum(1 for t in probe.receipt_times[topic] if t >= since)


@pytest.mark.timeout(SECONDS + 300)
def test_soak_memory_flat_and_no_drops(probe, suite, namespace):
    procs = {}
    for name, (ns, config) in NODES.items():
        procs[name] = suite.start(name, namespace=f'{namespace}/{ns}',
                                  params_file=REPO / 'config' / config)
    for topic in RATES:
        probe.subscribe(topic, JointState if topic.endswith('joint_states')
                        else Float64MultiArray, depth=1000)
    probe.subscribe('arm3r/joint_velocity_commands', Float64MultiArray, depth=1000)
    probe.wait_for_messages('arm3r/joint_states', 10)
    suite.start('scenario', 'soak', '--duration', str(SECONDS + WARM_UP + 30))
    time.sleep(WARM_UP)
    rss0 = {n: psutil.Process(p.pid).memory_info().rss for n, p in procs.items()}
    t0 = time.monotonic()
    time.sleep(SECONDS)
    t1 = time.monotonic()
    rss1 = {n: psutil.Process(p.pid).memory_info().rss for n, p in procs.items()}
    elapsed = t1 - t0
    print(f'\nsoak: {elapsed:.0f} s after a {WARM_UP:.0f} s warm-up')
    for name in NODES:
        print(f'  {name:26s} RSS {rss0[name] / 1e6:7.1f} MB -> {rss1[name] / 1e6:7.1f} MB '
              f'({(rss1[name] - rss0[name]) / 1e6:+.2f} MB)')
    ratios = {}
    for topic, rate in RATES.items():
        got = count(probe, topic, t0)
        ratios[topic] = got / (rate * elapsed)
        print(f'  {topic:26s} {got} messages, {ratios[topic]:.4f} of {rate:g} Hz')
    js = count(probe, 'arm3r/joint_states', t0)
    cmds = count(probe, 'arm3r/joint_velocity_commands', t0)
    print(f'  controller answered {cmds} of {js} joint_states')
    for name in NODES:
        assert rss1[name] - rss0[name] < 5e6, f'{name} grew by {rss1[name] - rss0[name]} B'
    for topic, ratio in ratios.items():
        assert ratio > 0.99, f'{topic} ran at {ratio:.4f} of its rate'
    # Every joint_states answered: counts agree but for the messages in flight at the edges.
    assert abs(cmds - js) <= 5, (cmds, js)
