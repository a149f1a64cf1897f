"""Figure 7: rp_hybrid_controller latency, against the raw rclpy echo.

    python bench/fig_hybrid.py [--quick]          # alone; bench/run.py --only 7 in the suite

As figure 3 does for the 3R controller: ``ros_driver.Driver`` in this process streams
joint_states to each target, its own process, and times the answer. The targets are the
installed ``rp_hybrid_controller`` (config/rp_hybrid_controller.yaml, its ``effort_commands``
remapped onto the driver's answer topic) and the echo (``bench/echo_node.py``). Each message
carries a consistent state of the RP arm from a fixed cycle (``rp_joint1``, ``rp_joint2``:
position and velocity); the controller also gets ``line_velocity_desired`` and
``contact_force_desired`` at 50 Hz, so its answer is the law's effort for that state, known in
advance (``HybridForceMotionLaw`` with the node's defaults), and is matched by value. No
``constraint_state`` is sent: the force feedback holds at zero, as with an exact model.
"""

import statistics
import sys
import time

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from common import at_most, bench_script, Figure, Measure, percentile, project_process, Ratio
from robotics2_ros.core.rp_hybrid_control import HybridForceMotionLaw, OK
from robotics2_ros.nodes.rp_hybrid_controller import hybrid_settings, PARAMETERS
from robotics2_ros.ros.rp_parameters import build_model, RP_JOINT_NAMES
from ros_driver import Driver

ECHO, CONTROLLER = 'echo', 'rp_hybrid_controller'
NAMESPACES = {ECHO: '/bench_echo_rp', CONTROLLER: '/bench_hybrid'}
#: Stream rates [Hz]: the rate of the control loop in the integration test, and figure 3's.
RATES_HZ = (200.0, 1000.0)
#: The references of the stream: ydot along the line [m/s], lambda [N] (pressing).
LINE_VELOCITY, CONTACT_FORCE = 0.05, -5.0
P50_TARGET, P99_TARGET = 1.2, 1.5


def state_cycle(count=2000, seed=7):
    """Return ``count`` consistent states ``(q1, q2, q1dot, q2dot)`` of the default arm."""
    defaults = {s.name: s.default for s in PARAMETERS}
    arm = build_model(defaults)
    rng = np.random.default_rng(seed)
    rows = []
    for q1, rate in zip(rng.uniform(-0.8, 0.8, count), rng.uniform(-0.1, 0.1, count)):
        q, qdot = arm.consistent_state(q1, rate)
        rows.append([*q, *qdot])
    return np.array(rows)


def law_answers(cycle):
    """Return the efforts the node answers with for each state (defaults, no feedback)."""
    defaults = {s.name: s.default for s in PARAMETERS}
    law = HybridForceMotionLaw(build_model(defaults), hybrid_settings(defaults))
    answers = []
    for q1, q2, dq1, dq2 in cycle:
        command = law.compute((q1, q2), (dq1, dq2), LINE_VELOCITY, CONTACT_FORCE)
        if command.status != OK:
            raise RuntimeError(f'the law saturates or holds in the cycle: {command.message}')
        answers.append(command.effort)
    return np.array(answers)


def rp_message():
    """Return the joint_states message the RP targets are sent (positions and velocities)."""
    return JointState(name=list(RP_JOINT_NAMES), position=[0.0, 0.0], velocity=[0.0, 0.0],
                      effort=[0.0, 0.0])


def rp_fill(msg, row):
    """Put one state of the cycle into the joint_states message: positions, velocities."""
    msg.position = row[:2]
    msg.velocity = row[2:]


def rp_desired(node, namespace):
    """rp_hybrid_controller's references (``Driver.add_target``'s ``desired``)."""
    pubs = (node.create_publisher(Float64, f'{namespace}/line_velocity_desired', 10),
            node.create_publisher(Float64, f'{namespace}/contact_force_desired', 10))
    velocity, force = Float64(data=LINE_VELOCITY), Float64(data=CONTACT_FORCE)

    def publish(target):
        target.desired[0].publish(velocity)
        target.desired[1].publish(force)
    return pubs, publish


def add_rp_target(driver, label, namespace, cycle, expected, wants_desired):
    """Add an RP-arm target to ``driver``: message s is state s mod len(cycle)."""
    return driver.add_target(label, namespace, expected, wants_desired, cycle=cycle,
                             msg=rp_message(), fill=rp_fill, desired=rp_desired)


def hybrid_process(log_dir, namespace, label='rp_hybrid_controller'):
    """Start the installed rp_hybrid_controller, its answer on the driver's topic name."""
    return project_process(
        'rp_hybrid_controller', log_dir, namespace=namespace,
        config='rp_hybrid_controller.yaml',
        args=['--ros-args', '-r', 'effort_commands:=joint_velocity_commands'], label=label)


def run(log_dir, quick=False):
    """Figure 7 (rclpy must be initialised)."""
    start = time.monotonic()
    rounds, seconds = (2, 2.0) if quick else (6, 5.0)
    cycle = state_cycle()
    driver = Driver(cycle)
    add_rp_target(driver, ECHO, NAMESPACES[ECHO], cycle, cycle[:, :2], wants_desired=False)
    add_rp_target(driver, CONTROLLER, NAMESPACES[CONTROLLER], cycle, law_answers(cycle),
                  wants_desired=True)
    procs = {
        ECHO: bench_script('echo_node.py', log_dir, namespace=NAMESPACES[ECHO],
                           label='echo_rp'),
        # The driver listens on the echo's topic name: the controller's answer is remapped.
        CONTROLLER: hybrid_process(log_dir, NAMESPACES[CONTROLLER]),
    }
    fig = Figure(7, 'rp_hybrid_controller latency',
                 'Time from publishing joint_states (driver) to receiving the effort_commands '
                 'that answers it, through each target process, reliable depth 10, at '
                 f'{" and ".join(f"{r:g}" for r in RATES_HZ)} Hz; rounds alternate between the '
                 f'targets ({rounds} rounds of {seconds:g} s per rate). Per-round p50 / p99 give '
                 'min / median / max, the ratios use all messages pooled. Baseline: the raw '
                 'rclpy echo.')
    results = {(label, rate): [] for label in procs for rate in RATES_HZ}
    try:
        why = driver.wait_connected(list(driver.targets.values()), 30.0, lambda: next(
            (f'{label} exited: {p.log_tail(600)}' for label, p in procs.items()
             if not p.running()), None))
        if why:
            raise RuntimeError(why)
        for label in procs:  # warm-up, not recorded
            driver.stream(driver.targets[label], RATES_HZ[0], 1.0)
        for rate in RATES_HZ:
            for _ in range(rounds):
                for label in procs:
                    results[(label, rate)].append(
                        driver.stream(driver.targets[label], rate, seconds))
    finally:
        codes = {label: proc.stop() for label, proc in procs.items()}
        driver.close()
    pooled = {}
    for (label, rate), runs in results.items():
        lat = sorted(x * 1e3 for r in runs for x in r.latencies)
        pooled[(label, rate)] = {
            'p50': percentile(lat, 50), 'p99': percentile(lat, 99),
            'sent': sum(r.sent for r in runs), 'dropped': sum(r.dropped for r in runs),
            'unmatched': sum(r.unmatched for r in runs),
            'rate': statistics.median(r.achieved_rate_hz for r in runs)}
        name = f'{label} at {rate:g} Hz'
        fig.measures.append(Measure(f'{name}: p50', 'ms', [
            percentile(sorted(r.latencies), 50) * 1e3 for r in runs if r.latencies]))
        fig.measures.append(Measure(f'{name}: p99', 'ms', [
            percentile(sorted(r.latencies), 99) * 1e3 for r in runs if r.latencies]))
        fig.measures.append(Measure(f'{name}: dropped per round', 'messages',
                                    [r.dropped for r in runs]))
    for rate in RATES_HZ:
        echo, mine = pooled[(ECHO, rate)], pooled[(CONTROLLER, rate)]
        p50, p99 = mine['p50'] / echo['p50'], mine['p99'] / echo['p99']
        fig.ratios += [
            Ratio(f'{rate:g} Hz: rp_hybrid_controller p50 / echo p50', p50,
                  f'<= {P50_TARGET:g}', at_most(p50, P50_TARGET)),
            Ratio(f'{rate:g} Hz: rp_hybrid_controller p99 / echo p99', p99,
                  f'<= {P99_TARGET:g}', at_most(p99, P99_TARGET)),
            Ratio(f'{rate:g} Hz: rp_hybrid_controller dropped messages', mine['dropped'], '0',
                  mine['dropped'] == 0, unit=f'of {mine["sent"]}'),
            Ratio(f'{rate:g} Hz: echo dropped messages', echo['dropped'],
                  unit=f'of {echo["sent"]}'),
        ]
    for (label, rate), stats in pooled.items():
        fig.notes.append(
            f'{label} at {rate:g} Hz, pooled: p50 {stats["p50"]:.3f} ms, p99 '
            f'{stats["p99"]:.3f} ms; {stats["dropped"]} of {stats["sent"]} unanswered, '
            f'{stats["unmatched"]} unmatched answers; send rate achieved {stats["rate"]:.0f} '
            'Hz.')
    fig.notes.append(f'Target exit codes: {codes}. No subscriber on hybrid_control_state: '
                     'the node publishes it on demand only. rp_simulator publishes at 100 Hz '
                     'by default, 200 Hz in the integration test.')
    fig.seconds = time.monotonic() - start
    return fig


def main(argv):
    """Run figure 7 alone and print it."""
    import tempfile
    from pathlib import Path

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from common import isolate_dds, machine_info, render
    isolate_dds()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        fig = run(Path(tempfile.mkdtemp(prefix='robotics2_bench_hybrid_')),
                  quick='--quick' in argv)
    finally:
        rclpy.try_shutdown()
    print(render([fig], machine_info(), 'python bench/fig_hybrid.py', fig.seconds,
                 'quick run' if '--quick' in argv else 'full run'))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
