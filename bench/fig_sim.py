"""Figure 5: rp_simulator in real time (factor 1, 1 kHz) and headless (factor 0).

The simulator reports its achieved real-time factor on /diagnostics once a second
(``real_time_factor_achieved``, ``simulated_time``, ``lag``); the driver also times the arrival
of every ``joint_states``.  Baselines: the same 1 kHz steady-clock timer in a raw rclpy node
(``bench/echo_node.py --timer-hz 1000``) for the jitter, and the core's own
``RPIntegrator.run`` in this process for the headless step rate.
"""

import math
import statistics
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState

from common import (at_least, bench_script, Figure, Measure, percentile, project_process,
                    Ratio, wait_until)
from fig_rp import suite_integrator, suite_parameters
from robotics2_ros.core.rp_integration import consistent_initial_state
from ros_driver import make_executor

RT_TARGET, HEADLESS_TARGET = 0.99, 100.0


class Listener:
    """Receipt times of joint_states in one namespace, and the simulator's diagnostics."""

    def __init__(self, node, namespace):
        self.arrivals = []
        self.diagnostics = []
        self.namespace = namespace
        perf = time.perf_counter
        node.create_subscription(JointState, f'{namespace}/joint_states',
                                 lambda _msg: self.arrivals.append(perf()), 10)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name.startswith(f'{self.namespace}/'):
                values = {kv.key: kv.value for kv in status.values}
                self.diagnostics.append((time.perf_counter(), values))

    def clear(self):
        self.arrivals.clear()
        self.diagnostics.clear()


def _float(values, key):
    try:
        return float(values[key])
    except (KeyError, ValueError):
        return math.nan


def _spin(executor, seconds):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        executor.spin_once(timeout_sec=0.05)


def _run_node(make_proc, listener, executor, seconds, settle=2.0):
    """Start a process, wait for its first message, record ``seconds``; return its exit code."""
    proc = make_proc()
    try:
        ok = wait_until(lambda: bool(listener.arrivals) or not proc.running(), 30.0,
                        step=lambda: executor.spin_once(timeout_sec=0.05))
        if not ok or not proc.running():
            raise RuntimeError(f'{proc.label} never published: {proc.log_tail(600)}')
        _spin(executor, settle)
        listener.clear()
        _spin(executor, seconds)
    finally:
        code = proc.stop()
    return code


def jitter(arrivals, period):
    """Return (inter-arrival times [ms], std [ms], p99 of |dt - period| [ms], max gap [ms])."""
    gaps = np.diff(np.asarray(arrivals)) * 1e3
    if gaps.size == 0:
        return gaps, math.nan, math.nan, math.nan
    deviation = sorted(np.abs(gaps - period * 1e3).tolist())
    return gaps, float(np.std(gaps)), percentile(deviation, 99), float(gaps.max())


def run(log_dir, quick=False):
    """Measure figure 5 and return it (rclpy must be initialised)."""
    start = time.monotonic()
    seconds = 5.0 if quick else 10.0
    fig = Figure(5, 'rp_simulator in real time and headless',
                 'rp_simulator with config/rp_simulator.yaml (dt 1 ms, RK4, projection). Real '
                 'time: real_time_factor 1, publish_rate_hz 1000; the achieved factor is the '
                 "simulator's own 1 s report on /diagnostics, the jitter that of the "
                 'joint_states inter-arrival times at the driver, against a raw rclpy 1 kHz '
                 'steady timer publishing JointState. Headless: real_time_factor 0 at the '
                 "config's publish_rate_hz; steps per second = achieved factor / dt, against "
                 "the core's RPIntegrator.run in the benchmark process.")
    node = Node('bench_sim_listener')
    executor, _ = make_executor()
    executor.add_node(node)
    listen_rt = Listener(node, '/bench_rp')
    listen_timer = Listener(node, '/bench_timer')
    listen_headless = Listener(node, '/bench_rp0')
    try:
        # Real time at 1 kHz.
        code_rt = _run_node(lambda: project_process(
            'rp_simulator', log_dir, namespace='/bench_rp', config='rp_simulator.yaml',
            params={'real_time_factor': 1.0, 'publish_rate_hz': 1000.0, 'dt': 0.001},
            label='rp_simulator_rt'), listen_rt, executor, seconds)
        rt_arrivals = list(listen_rt.arrivals)
        rt_diag = list(listen_rt.diagnostics)
        # Baseline timer at 1 kHz.
        _run_node(lambda: bench_script('echo_node.py', log_dir, args=['--timer-hz', '1000'],
                                       namespace='/bench_timer', label='timer_1khz'),
                  listen_timer, executor, seconds)
        timer_arrivals = list(listen_timer.arrivals)
        # Headless.
        code_headless = _run_node(lambda: project_process(
            'rp_simulator', log_dir, namespace='/bench_rp0', config='rp_simulator.yaml',
            params={'real_time_factor': 0.0, 'dt': 0.001}, label='rp_simulator_headless'),
            listen_headless, executor, seconds)
        headless_diag = list(listen_headless.diagnostics)
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()

    rtf = [_float(v, 'real_time_factor_achieved') for _, v in rt_diag]
    rtf = [x for x in rtf if x == x]
    overall_rt = _overall_factor(rt_diag)
    _, std_sim, dev_sim, max_sim = jitter(rt_arrivals, 1e-3)
    _, std_timer, dev_timer, max_timer = jitter(timer_arrivals, 1e-3)
    rate_sim = (len(rt_arrivals) - 1) / (rt_arrivals[-1] - rt_arrivals[0]) if len(
        rt_arrivals) > 1 else math.nan
    rate_timer = (len(timer_arrivals) - 1) / (timer_arrivals[-1] - timer_arrivals[0]) if len(
        timer_arrivals) > 1 else math.nan
    headless = [_float(v, 'real_time_factor_achieved') for _, v in headless_diag]
    headless = [x for x in headless if x == x]
    overall_headless = _overall_factor(headless_diag)

    # The core alone: RPIntegrator.run, same parameters as the config.
    p = suite_parameters()
    arm, integrator = suite_integrator(p)
    state = consistent_initial_state(arm, 0.0, 0.0)
    core = []
    for _ in range(5):
        t0 = time.perf_counter()
        integrator.run(state, (0.0, -2.0), 20000)
        core.append(20000 / (time.perf_counter() - t0))

    fig.measures += [
        Measure('real time: achieved factor (1 s diagnostics windows)', '', rtf),
        Measure('real time: joint_states inter-arrival std per 1 s window', 'ms',
                window_std(rt_arrivals)),
        Measure('baseline 1 kHz rclpy timer: inter-arrival std per 1 s window', 'ms',
                window_std(timer_arrivals)),
        Measure('real time: joint_states per 1 s window', 'messages', window_counts(rt_arrivals)),
        Measure('baseline 1 kHz rclpy timer: messages per 1 s window', 'messages',
                window_counts(timer_arrivals)),
        Measure('headless: achieved factor (1 s diagnostics windows)', '', headless),
        Measure('headless: steps per second', 'steps/s', [x / p['dt'] for x in headless]),
        Measure('core RPIntegrator.run in-process', 'steps/s', core),
    ]
    rt_value = overall_rt if overall_rt == overall_rt else (statistics.median(rtf) if rtf
                                                            else math.nan)
    headless_value = overall_headless if overall_headless == overall_headless else (
        statistics.median(headless) if headless else math.nan)
    fig.ratios += [
        Ratio('real time: achieved real-time factor over the run', rt_value,
              f'>= {RT_TARGET:g}', at_least(rt_value, RT_TARGET), unit=''),
        Ratio('real time: inter-arrival std, simulator / rclpy timer', std_sim / std_timer
              if std_timer else math.nan),
        Ratio('real time: joint_states rate, simulator / rclpy timer', rate_sim / rate_timer),
        Ratio('headless: achieved real-time factor over the run', headless_value,
              f'>= {HEADLESS_TARGET:g}', at_least(headless_value, HEADLESS_TARGET), unit=''),
        Ratio('headless: node steps/s / core steps/s',
              headless_value / p['dt'] / statistics.median(core)),
    ]
    fig.notes += [
        f'Real time: {len(rt_arrivals)} joint_states in {seconds:g} s ({rate_sim:.1f} Hz); '
        f'inter-arrival std {std_sim:.3f} ms, p99 of |dt - 1 ms| {dev_sim:.3f} ms, largest gap '
        f'{max_sim:.2f} ms. Rclpy timer: {rate_timer:.1f} Hz, std {std_timer:.3f} ms, p99 '
        f'|dt - 1 ms| {dev_timer:.3f} ms, largest gap {max_timer:.2f} ms.',
        f'"over the run" = simulated_time advance / wall time between the first and last '
        f'diagnostics of the {seconds:g} s window; the simulator gives at most half of each tick '
        'to integration (COMPUTE_BUDGET_FRACTION), hence the headless node / core ratio.',
        f'Exit codes: real time {code_rt}, headless {code_headless}.',
    ]
    fig.seconds = time.monotonic() - start
    return fig


def _windows(arrivals, width=1.0):
    """Split arrival times into consecutive windows of ``width`` seconds."""
    if not arrivals:
        return []
    windows, current, edge = [], [], arrivals[0] + width
    for t in arrivals:
        if t >= edge:
            windows.append(current)
            current, edge = [], edge + width
        current.append(t)
    return windows  # the last, partial window is left out


def window_std(arrivals):
    """Return the std [ms] of the inter-arrival times in each full 1 s window."""
    return [float(np.std(np.diff(w))) * 1e3 for w in _windows(arrivals) if len(w) > 2]


def window_counts(arrivals):
    """Return the number of arrivals in each full 1 s window."""
    return [len(w) for w in _windows(arrivals)]


def _overall_factor(diagnostics):
    """Return the simulated time advance / wall time over a list of (wall, values)."""
    points = [(t, _float(v, 'simulated_time')) for t, v in diagnostics]
    points = [(t, s) for t, s in points if s == s]
    if len(points) < 2 or points[-1][0] <= points[0][0]:
        return math.nan
    return (points[-1][1] - points[0][1]) / (points[-1][0] - points[0][0])
