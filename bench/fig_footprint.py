"""Figure 6: CPU share and resident memory of each node of the suite at the demo's rates.

The demo's processes with config/*.yaml: kinematics_node, task_priority_controller and
arm_simulator in /arm3r, rp_simulator in /rp, and the ``scenario soak`` player driving both
arms; plus an idle raw rclpy node (``bench/echo_node.py``, nothing to echo) as the baseline: what
a Python process with rclpy and the message packages costs before it does anything.
"""

import statistics
import time

import psutil
from rclpy.node import Node
from sensor_msgs.msg import JointState

from common import bench_script, Figure, Measure, project_process, Ratio, wait_until
from ros_driver import make_executor

SUITE = [
    ('kinematics_node', '/arm3r', 'kinematics.yaml', ()),
    ('task_priority_controller', '/arm3r', 'task_priority_controller.yaml', ()),
    ('arm_simulator', '/arm3r', 'arm_simulator.yaml', ()),
    ('rp_simulator', '/rp', 'rp_simulator.yaml', ()),
    ('scenario', None, None, ('soak', '--duration', '120')),
]


def run(log_dir, quick=False):
    """Measure figure 6 and return it (rclpy must be initialised)."""
    start = time.monotonic()
    seconds = 8 if quick else 20
    fig = Figure(6, "Footprint at the demo's default rates",
                 'CPU share (% of one core, from the process CPU time over each 1 s window) '
                 'and resident memory (RSS) of each process, sampled with psutil for '
                 f'{seconds} s while the soak scenario plays. Baseline: an idle raw rclpy node.')
    procs = {}
    node = Node('bench_footprint')
    executor, _ = make_executor()
    executor.add_node(node)
    counts = {'/arm3r/joint_states': 0, '/rp/joint_states': 0}

    def counter(topic):
        def on_message(_msg):
            counts[topic] += 1
        return on_message

    for topic in counts:
        node.create_subscription(JointState, topic, counter(topic), 10)
    codes = {}
    try:
        procs['idle rclpy node (baseline)'] = bench_script('echo_node.py', log_dir,
                                                           namespace='/bench_idle',
                                                           label='idle_rclpy')
        for name, namespace, config, args in SUITE:
            label = f'{namespace}/{name}' if namespace else name
            procs[label] = project_process(name, log_dir, args=args, namespace=namespace,
                                           config=config, label=label)
        # The player waits for its subscribers; then both arms move.
        ok = wait_until(lambda: all(counts.values()), 40.0,
                        step=lambda: executor.spin_once(timeout_sec=0.05))
        dead = [label for label, p in procs.items() if not p.running()]
        if not ok or dead:
            fig.error = f'the suite did not come up (exited: {dead or "none"})'
            fig.seconds = time.monotonic() - start
            return fig
        _spin(executor, 3.0)
        handles = {label: psutil.Process(p.pid) for label, p in procs.items()}
        last = {label: (time.perf_counter(), _cpu(h)) for label, h in handles.items()}
        cpu = {label: [] for label in procs}
        rss = {label: [] for label in procs}
        counts_start = dict(counts)
        t_start = time.perf_counter()
        for _ in range(seconds):
            _spin(executor, 1.0)
            for label, handle in handles.items():
                now, used = time.perf_counter(), _cpu(handle)
                then, used_then = last[label]
                cpu[label].append(100.0 * (used - used_then) / (now - then))
                last[label] = (now, used)
                rss[label].append(handle.memory_info().rss / 1e6)
        elapsed = time.perf_counter() - t_start
        rates = {t: (counts[t] - counts_start[t]) / elapsed for t in counts}
    finally:
        for label, proc in procs.items():
            codes[label] = proc.stop()
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
    base = 'idle rclpy node (baseline)'
    for label in procs:
        fig.measures.append(Measure(f'{label}: CPU', '% of a core', cpu[label]))
        fig.measures.append(Measure(f'{label}: RSS', 'MB', rss[label]))
    base_rss = statistics.median(rss[base])
    for label in procs:
        if label != base:
            fig.ratios.append(Ratio(f'{label} RSS / idle rclpy node RSS',
                                    statistics.median(rss[label]) / base_rss))
    total = sum(statistics.median(cpu[label]) for label in procs if label != base)
    fig.ratios.append(Ratio('the suite (5 processes): median CPU, sum', total,
                            unit='% of a core'))
    fig.notes += [
        f'Message rates seen by the benchmark: /arm3r/joint_states '
        f'{rates["/arm3r/joint_states"]:.1f} Hz, /rp/joint_states {rates["/rp/joint_states"]:.1f}'
        " Hz (the configs' rate_hz and publish_rate_hz).",
        'Exit codes after Ctrl-C: ' + ', '.join(f'{k} {v}' for k, v in codes.items()) + '.',
    ]
    fig.seconds = time.monotonic() - start
    return fig


def _cpu(handle):
    times = handle.cpu_times()
    return times.user + times.system


def _spin(executor, seconds):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        executor.spin_once(timeout_sec=0.05)
