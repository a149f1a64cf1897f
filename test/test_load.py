"""Load: a 10 kHz flood of desired velocities must not delay the controller or grow it."""

import os
import statistics
import subprocess
import sys
import threading
import time

import psutil
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from executables import REPO

pytestmark = pytest.mark.integration


class PingPong:
    """Publish joint_states one at a time and time the controller's answer."""

    def __init__(self, probe):
        self.pub = probe.publisher('joint_states', JointState)
        self.event = threading.Event()
        self.received = 0.0
        probe.node.create_subscription(Float64MultiArray, 'joint_velocity_commands',
                                       self._on_command, 10)
        self.msg = JointState()
        self.msg.name = ['joint1', 'joint2', 'joint3']
        self.msg.position = [0.2, 0.9, -0.6]

    def _on_command(self, _msg):
        self.received = time.monotonic()
        self.event.set()

    def sample(self, count, period=0.01):
        latencies = []
        for _ in range(count):
            self.event.clear()
            sent = time.monotonic()
            self.pub.publish(self.msg)
            if self.event.wait(1.0):
                latencies.append(self.received - sent)
            time.sleep(period)
        return latencies


def test_flood_of_desired_velocities_neither_delays_nor_grows_the_controller(probe, suite):
    proc = suite.start('task_priority_controller', params={'watchdog_rate_hz': 1.0})
    ping = PingPong(probe)
    probe.wait_for_subscribers(ping.pub)
    time.sleep(0.5)
    ping.sample(50)  # warm-up
    unloaded = ping.sample(300)
    controller = psutil.Process(proc.pid)
    rss_before = controller.memory_info().rss
    flood = subprocess.Popen(
        [sys.executable, str(REPO / 'test/flood_publisher.py'),
         f'{probe.namespace}/ee_velocity_desired', '10000', '10'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    time.sleep(1.0)  # the flood is on
    loaded = ping.sample(600)
    out, _ = flood.communicate(timeout=60)
    rss_after = controller.memory_info().rss
    published = int(out.split('published ')[-1].split()[0])
    assert published >= 95000, f'the flood reached only {published} messages in 10 s'
    assert len(unloaded) >= 295 and len(loaded) >= 590, 'the controller missed joint_states'
    p50_idle, p50_load = statistics.median(unloaded), statistics.median(loaded)
    print(f'latency p50 unloaded {p50_idle * 1e3:.3f} ms, under flood {p50_load * 1e3:.3f} ms; '
          f'RSS growth {(rss_after - rss_before) / 1e6:.2f} MB')
    assert p50_load <= 2.0 * p50_idle, (p50_idle, p50_load)
    assert rss_after - rss_before < 5e6
    assert proc.poll() is None
