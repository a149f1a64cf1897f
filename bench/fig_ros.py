"""Figures 3 and 4: controller latency and sustained rate, against a raw rclpy echo.

Both use ``ros_driver.Driver`` in this process and the targets as their own processes: the
echo (``bench/echo_node.py``), the installed ``task_priority_controller``
(config/task_priority_controller.yaml: its default executor, ``events``), the same controller
with ``-p executor:=single_threaded`` (the what-if row), the same with a 3-level stack, and
``rp_hybrid_controller`` (config/rp_hybrid_controller.yaml, its default executor, answering the
RP arm's joint_states with effort_commands; figure 3 only).
"""

import collections
import gc
import re
import shutil
import statistics
import subprocess
import time
import timeit

import numpy as np
import psutil
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from common import (at_least, at_most, bench_script, Figure, Measure, paired_spread,
                    percentile, project_process, Ratio)
from robotics2_ros.core.solvers.velocity_ik import scale_to_limit, TaskPrioritySolver
from robotics2_ros.ros.conversions import float64_array
from ros_driver import configuration_cycle, controller_answers, Driver, DRIVER_PAUSE

ECHO, CONTROLLER = 'echo', 'controller'
SINGLE = 'controller, executor single_threaded (what-if)'
STACK3 = 'controller, 3-level stack'
HYBRID = 'rp_hybrid_controller'
PANDA = 'controller, Panda from its URDF (pose + posture)'
NAMESPACES = {ECHO: '/bench_echo', CONTROLLER: '/bench_ctl', SINGLE: '/bench_ctl_single',
              STACK3: '/bench_ctl3', HYBRID: '/bench_hybrid', PANDA: '/bench_panda'}
#: A third level below the exercise's two: the angle of link 3, held (no desired velocity).
STACK3_TASK = ('tool', 'orientation', 3)
STACK3_PARAMS = {'tasks': '[ee, height, tool]', 'tool.type': 'orientation', 'tool.link': 3,
                 'tool.desired_topic': 'tool_rate_desired', 'feedback_gains': '[0.0]'}
LATENCY_RATE_HZ = 1000.0
SUSTAINED_RATES_HZ = (500.0, 750.0, 1000.0, 1250.0, 1500.0, 2000.0, 3000.0, 4000.0)
#: Figure 3's targets against the echo (issue 16): p50 ratio, worst-latency ratio; drops are
#: judged against the echo's count.
P50_TARGET, WORST_TARGET = 1.2, 2.0
SUSTAINED_TARGET = 0.8


class Targets:
    """The target processes and the driver's view of them.

    ``what_if``: also the controller on the SingleThreadedExecutor; ``hybrid``: also
    rp_hybrid_controller (an RP-arm target: its own cycle of states and references).
    """

    def __init__(self, log_dir, what_if=True, hybrid=True):
        cycle = configuration_cycle()
        fast_answers, law = controller_answers(cycle)
        self.fast_share = law.solver.fast_solves / len(cycle)
        self.driver = Driver(cycle)
        self.procs = {}
        labels = ([ECHO, CONTROLLER] + ([SINGLE] if what_if else []) + [STACK3]
                  + ([HYBRID] if hybrid else []) + [PANDA])
        stack3_answers, _ = controller_answers(cycle, extra_tasks=[STACK3_TASK])
        expected = {ECHO: cycle, CONTROLLER: fast_answers, SINGLE: fast_answers,
                    STACK3: stack3_answers}
        for label in labels:
            if label not in (HYBRID, PANDA):
                self.driver.add_target(label, NAMESPACES[label], expected[label],
                                       wants_desired=label != ECHO)
        self.procs[ECHO] = bench_script('echo_node.py', log_dir, namespace=NAMESPACES[ECHO])
        self.procs[CONTROLLER] = project_process(
            'task_priority_controller', log_dir, namespace=NAMESPACES[CONTROLLER],
            config='task_priority_controller.yaml')
        if what_if:
            self.procs[SINGLE] = project_process(
                'task_priority_controller', log_dir, namespace=NAMESPACES[SINGLE],
                config='task_priority_controller.yaml',
                params={'executor': 'single_threaded'}, label='controller_single_threaded')
        self.procs[STACK3] = project_process(
            'task_priority_controller', log_dir, namespace=NAMESPACES[STACK3],
            config='task_priority_controller.yaml', params=STACK3_PARAMS, label='controller3')
        if hybrid:
            import fig_hybrid
            states = fig_hybrid.state_cycle()
            fig_hybrid.add_rp_target(self.driver, HYBRID, NAMESPACES[HYBRID], states,
                                     fig_hybrid.law_answers(states), wants_desired=True)
            self.procs[HYBRID] = fig_hybrid.hybrid_process(log_dir, NAMESPACES[HYBRID])
        import urdf_target
        panda_cycle = urdf_target.panda_cycle()
        urdf_target.add_panda_target(self.driver, PANDA, NAMESPACES[PANDA], panda_cycle,
                                     urdf_target.panda_answers(panda_cycle))
        self.procs[PANDA] = urdf_target.panda_process(log_dir, NAMESPACES[PANDA])
        self.labels = labels

    def start(self):
        """Wait for every match; return None or why not."""
        return self.driver.wait_connected(list(self.driver.targets.values()), 30.0,
                                          self._dead)

    def _dead(self):
        for label, proc in self.procs.items():
            if not proc.running():
                return f'{label} exited {proc.proc.returncode}: {proc.log_tail(600)}'
        return None

    def stream(self, label, rate_hz, seconds):
        """Stream to one target; the result also carries its CPU share [% of a core]."""
        target = self.driver.targets[label]
        handle = psutil.Process(self.procs[label].pid)
        before, t0 = handle.cpu_times(), time.perf_counter()
        sent = self.driver.send(target, rate_hz, seconds)
        after, t1 = handle.cpu_times(), time.perf_counter()
        self.driver.spin_for(0.4)  # the last answers, the target's queue drained
        result = self.driver.collect(target, sent)
        result.cpu_percent = 100.0 * (after.user + after.system - before.user - before.system
                                      ) / (t1 - t0)
        return result

    def close(self):
        codes = {label: proc.stop() for label, proc in self.procs.items()}
        self.driver.close()
        return codes


def _config(name):
    from robotics2_ros.tools.processes import share_file
    return str(share_file('config', name))


def latency(targets, quick=False):
    """Figure 3; ``targets`` is a started ``Targets``."""
    start = time.monotonic()
    rounds, seconds = (2, 3.0) if quick else (6, 5.0)
    fig = Figure(3, f'Controller latency at {LATENCY_RATE_HZ:g} Hz',
                 'Time from publishing joint_states (driver) to receiving the '
                 'joint_velocity_commands that answers it, through each target process, '
                 f'reliable depth 10, {LATENCY_RATE_HZ:g} Hz. Rounds alternate between the '
                 f'targets ({rounds} rounds of {seconds:g} s each, {rounds * seconds:g} s per '
                 'target); per-round p50 / p99 give min / median / max, the ratios use all '
                 'messages of the run pooled. Baseline: the raw rclpy echo.')
    for label in targets.labels:  # warm-up, not recorded
        targets.stream(label, LATENCY_RATE_HZ, 1.0)
    results = {label: [] for label in targets.labels}
    for _ in range(rounds):
        for label in targets.labels:
            results[label].append(targets.stream(label, LATENCY_RATE_HZ, seconds))
    pooled = {}
    for label, runs in results.items():
        lat = sorted(x * 1e3 for r in runs for x in r.latencies)
        pooled[label] = {'p50': percentile(lat, 50), 'p90': percentile(lat, 90),
                         'p99': percentile(lat, 99), 'max': lat[-1] if lat else float('nan'),
                         'sent': sum(r.sent for r in runs),
                         'dropped': sum(r.dropped for r in runs),
                         'zeros': sum(r.zero_answers for r in runs),
                         'zeros_mid': sum(r.zeros_mid_stream for r in runs),
                         'zeros_paused': sum(r.zeros_send_gap for r in runs),
                         'gap': max(r.max_gap for r in runs) * 1e3,
                         'unmatched': sum(r.unmatched for r in runs),
                         'rate': statistics.median(r.achieved_rate_hz for r in runs)}
        unpaused = [x * 1e3 for r in runs for x in r.unpaused_latencies]
        pooled[label]['max_unpaused'] = max(unpaused) if unpaused else float('nan')
        pooled[label]['paused'] = len(lat) - len(unpaused)
        fig.measures.append(Measure(f'{label}: p50', 'ms', [
            percentile(sorted(r.latencies), 50) * 1e3 for r in runs if r.latencies]))
        fig.measures.append(Measure(f'{label}: p99', 'ms', [
            percentile(sorted(r.latencies), 99) * 1e3 for r in runs if r.latencies]))
        fig.measures.append(Measure(f'{label}: worst', 'ms', [
            max(r.latencies) * 1e3 for r in runs if r.latencies]))
        fig.measures.append(Measure(f'{label}: dropped per round', 'messages',
                                    [r.dropped for r in runs]))
        fig.measures.append(Measure(f'{label}: CPU while streaming', '% of a core',
                                    [r.cpu_percent for r in runs]))
    echo = pooled[ECHO]
    for label in targets.labels[1:]:
        mine = pooled[label]
        what_if = label == SINGLE
        p50, worst = mine['p50'] / echo['p50'], mine['max'] / echo['max']
        fig.ratios += [
            Ratio(f'{label} p50 / echo p50', p50, '' if what_if else f'<= {P50_TARGET:g}',
                  None if what_if else at_most(p50, P50_TARGET)),
            Ratio(f'{label} worst / echo worst', worst,
                  '' if what_if else f'<= {WORST_TARGET:g}',
                  None if what_if else at_most(worst, WORST_TARGET)),
            Ratio(f'{label} dropped messages', mine['dropped'],
                  '' if what_if else f"<= echo's {echo['dropped']}",
                  None if what_if else mine['dropped'] <= echo['dropped'],
                  unit='of ' + str(mine['sent'])),
            Ratio(f'{label} p99 / echo p99', mine['p99'] / echo['p99']),
            Ratio(f'{label} worst / echo worst, the driver not paused',
                  mine['max_unpaused'] / echo['max_unpaused']),
        ]
    fig.ratios.append(Ratio('echo dropped messages', echo['dropped'], unit=f'of {echo["sent"]}'))
    for label, stats in pooled.items():
        fig.notes.append(
            f'{label}, pooled: p50 {stats["p50"]:.3f} ms, p90 {stats["p90"]:.3f} ms, p99 '
            f'{stats["p99"]:.3f} ms, max {stats["max"]:.3f} ms; {stats["dropped"]} of '
            f'{stats["sent"]} unanswered, {stats["zeros"]} zero commands '
            f'({stats["zeros_mid"]} between two answers, {stats["zeros_paused"]} of them '
            'after a pause of the driver >= 0.1 s; the others the watchdog before or '
            f'after a stream), {stats["unmatched"]} unmatched answers, longest time between '
            f'two answers {stats["gap"]:.1f} ms; send rate achieved '
            f'{stats["rate"]:.0f} Hz; {stats["paused"]} answers crossed a pause of the driver '
            f'(> {DRIVER_PAUSE * 1e3:g} ms between two sends), the worst of the others '
            f'{stats["max_unpaused"]:.3f} ms.')
    fig.notes += [
        f'Driver: one rclpy node spun by an {targets.driver.executor_name} in the sending '
        'thread; the controller also gets ee_velocity_desired = (0.05, 0.03) m/s and '
        'second_link_height_rate_desired = 0.01 m/s at 50 Hz, so its command depends on '
        'every joint_states, and each answer is matched by value to the message it answers. '
        'Every message has a zero header stamp: inputs are judged fresh by receipt (a stale '
        'one would hold the whole command: zeros between two answers).',
        "Targets (issue 16): p50 <= 1.2x and worst <= 2x the echo's (all messages pooled), "
        "no more drops than the echo's. Without a target: p99 / echo p99, and the worst "
        'latency of the answers during whose flight the driver never paused (a receipt is '
        'timed when the driver runs its callback, so a pause of the driver, descheduled on a '
        'busy machine, adds to the latency of every answer in flight).',
        "The controller rows run on their default executor (events: rclpy's EventsExecutor); "
        f'the {SINGLE} row is the same installed controller with -p '
        'executor:=single_threaded (no target is judged on it).',
        f'The {STACK3} row is the same controller with a third level, the angle of link 3 '
        'held still (tasks [ee, height, tool], no desired velocity for tool): the recursive '
        'solver over three levels instead of the closed form.',
        'The controller answers method task_priority with the closed-form fast path '
        f"(closed_form_ik; it answers {100 * targets.fast_share:.0f} % of the cycle's "
        'configurations itself).',
    ]
    fig.notes.append(
        f'The {PANDA} row (issue 17): the installed controller with arm_model urdf on the '
        'Panda of example-robot-data (tip panda_hand_tcp; bench/urdf_target.py), a pose task '
        'with a posture below it, the URDF limits; sent a cycle of 2000 configurations of 7 '
        'joints and a twist at 50 Hz, each answer matched by value to the core law. Target: '
        f"p50 within {P50_TARGET:g}x the echo's (the echo answers 3 positions, the Panda 7 "
        'velocities: the same message sizes within a few bytes).')
    if HYBRID in targets.labels:
        fig.notes.append(
            f'The {HYBRID} row: the installed node (config/rp_hybrid_controller.yaml, its '
            'default executor single_threaded) sent joint_states of the RP arm (positions and '
            'velocities of a cycle of 2000 consistent states), line_velocity_desired 0.05 m/s '
            'and contact_force_desired -5 N at 50 Hz; its effort_commands (remapped onto the '
            "driver's topic) are matched by value to HybridForceMotionLaw's answers. Its "
            'baseline is the same 3R echo (a message of 2 joints with velocities instead of 3 '
            'positions). Figure 7 measures it at 200 Hz too, against an echo of its own.')
    if not quick and rounds * seconds < 30.0:
        fig.notes.append('Shortened from 30 s per target.')
    fig.seconds = time.monotonic() - start
    return fig


def sustained(targets, quick=False):
    """Figure 4; ``targets`` is a started ``Targets``."""
    # The 3-level stack and the RP controller are latency targets (figure 3); their rate
    # sweeps would add minutes.
    labels = [label for label in targets.labels if label not in (STACK3, HYBRID, PANDA)]
    start = time.monotonic()
    seconds, repetitions = (2.0, 1) if quick else (2.0, 2)
    rates = SUSTAINED_RATES_HZ[:5] if quick else SUSTAINED_RATES_HZ
    fig = Figure(4, 'Sustained joint_states rate',
                 f'The rate steps up ({", ".join(f"{r:g}" for r in rates)} Hz, {seconds:g} s '
                 'each, the targets alternating at every step); a target sustains a rate when '
                 'it answers every message sent at it, and is not tried further after two '
                 f'failed steps. The step-up is repeated {repetitions} times; min / median / '
                 'max are over the repetitions. Baseline: the raw rclpy echo.')
    best = {label: [] for label in labels}
    table = {label: [] for label in labels}
    for repetition in range(repetitions):
        reached = {label: 0.0 for label in labels}
        failures = {label: 0 for label in labels}
        rows = {label: [] for label in labels}
        for rate in rates:
            for label in labels:
                if failures[label] >= 2:
                    continue
                result = targets.stream(label, rate, seconds)
                ok = result.dropped == 0 and result.unmatched == 0
                if ok and rate > reached[label]:
                    reached[label] = rate
                failures[label] = 0 if ok else failures[label] + 1
                rows[label].append(f'{rate:g}: {result.answered}/{result.sent}')
        for label in labels:
            best[label].append(reached[label])
            table[label].append(f'run {repetition + 1}: ' + ', '.join(rows[label]))
    for label in labels:
        fig.measures.append(Measure(f'{label}: highest sustained rate', 'Hz', best[label]))
    echo = statistics.median(best[ECHO])
    for label in labels[1:]:
        value = statistics.median(best[label]) / echo if echo else float('nan')
        what_if = label == SINGLE
        fig.ratios.append(Ratio(f'{label} / echo (medians)', value,
                                '' if what_if else f'>= {SUSTAINED_TARGET:g}',
                                None if what_if else at_least(value, SUSTAINED_TARGET),
                                paired_spread(best[label], best[ECHO])))
    for label, rows in table.items():
        fig.notes.append(f'{label}, answered/sent per rate [Hz]: ' + '; '.join(rows) + '.')
    fig.seconds = time.monotonic() - start
    return fig


def profile(targets, log_dir, rate_hz=500.0, seconds=8.0, labels=(CONTROLLER, ECHO)):
    """Sample the targets with py-spy while streaming at ``rate_hz``; return the summary.

    Returns {label: (samples, [(share, function) inclusive], [(share, function) self])}, or a
    string saying why not (py-spy missing).
    """
    spy = shutil.which('py-spy')
    if spy is None:
        return 'py-spy is not installed (pip install -r bench/requirements.txt)'
    summary = {}
    for label in labels:
        out = log_dir / f'py-spy_{label.split()[0]}.txt'
        proc = targets.procs[label]
        recorder = subprocess.Popen(
            [spy, 'record', '--pid', str(proc.pid), '--duration', str(int(seconds)), '--rate',
             '250', '--nonblocking', '--format', 'raw', '--output', str(out)],
            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        targets.driver.spin_for(1.0)  # py-spy attached
        targets.stream(label, rate_hz, seconds - 1.5)
        try:
            recorder.wait(30)
        except subprocess.TimeoutExpired:
            recorder.kill()
        summary[label] = collapse(out) if out.is_file() else (0, [], [])
    return summary


def collapse(path, top=25):
    """Return (samples, inclusive, self) shares of a py-spy ``--format raw`` file."""
    inclusive, own = collections.Counter(), collections.Counter()
    total = 0
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        stack, count = line.rsplit(' ', 1)
        count = int(count)
        total += count
        frames = [re.sub(r':\d+\)$', ')', f) for f in stack.split(';')]
        for frame in set(frames):
            inclusive[frame] += count
        own[frames[-1]] += count
    share = (lambda counter: [(100.0 * n / total, f) for f, n in counter.most_common(top)]
             ) if total else (lambda counter: [])
    return total, share(inclusive), share(own)


def callback_costs(repeats=5, calls=2000):
    """Time the controller's joint_states callback and its parts in this process.

    Builds the installed ``TaskPriorityController`` (parameter defaults, the config's values)
    without spinning it, feeds it fresh desired velocities, and times ``_on_joint_states`` and
    the pieces it is made of, best of ``repeats`` runs of ``calls`` calls [us per call].  Its
    publishers have no subscribers here, so a publish costs less than in the running suite.
    """
    from robotics2_ros.nodes.task_priority_controller import TaskPriorityController
    node = TaskPriorityController()
    try:
        msg = JointState(name=['joint1', 'joint2', 'joint3'], position=[0.2, 0.9, -0.6])
        v, ydot = np.array([0.05, 0.03]), np.array([0.01])
        q = np.array(msg.position)
        j1, j2 = node.stack.jacobians(q)
        law = node.law
        fast, general = law.solver, TaskPrioritySolver()
        qdot = general.solve([j1, j2], [v, ydot]).qdot
        command = law.compute(q, [v, ydot], [None, None])

        clock = node.get_clock()

        def callback():
            now_ns = clock.now().nanoseconds
            node.freshness.receive(0, v, time.monotonic(), now_ns)
            node.freshness.receive(1, ydot, time.monotonic(), now_ns)
            node._on_joint_states(msg)

        def with_solver(solver):
            def run():
                law.solver = solver
                callback()
                law.solver = fast
            return run

        def residuals():
            node.pub_residuals.publish(float64_array(
                command.residuals() + tuple(command.level_scales), node.residual_labels))

        pieces = [
            ('whole callback, closed-form fast path (as shipped)', with_solver(fast)),
            ('whole callback, TaskPrioritySolver (SVDs) wired in', with_solver(general)),
            ('part: JointStateReader.read', lambda: node.reader.read(msg)),
            ('part: InputFreshness.judge + clock', lambda: node.freshness.judge(
                time.monotonic(), clock.now().nanoseconds)),
            ('part: TaskPriorityControlLaw.compute (as shipped)',
             lambda: law.compute(q, [v, ydot], [None, None])),
            ('part: TaskStack.jacobians', lambda: node.stack.jacobians(q)),
            ('part: TaskPrioritySolver.solve', lambda: general.solve([j1, j2], [v, ydot])),
            ('part: ClosedFormTaskPrioritySolver.solve', lambda: fast.solve([j1, j2], [v, ydot])),
            ('part: scale_to_limit', lambda: scale_to_limit(qdot, 2.0)),
            ('part: command: float64_array + publish', lambda: node.pub_cmd.publish(
                float64_array(qdot))),
            ('part: command_residuals: residuals + scales + float64_array + publish',
             residuals),
            ("the echo's callback body: Float64MultiArray + publish",
             lambda: node.pub_cmd.publish(Float64MultiArray(data=list(msg.position)))),
        ]
        costs = _time_pieces(pieces, repeats, calls)
    finally:
        node.destroy_node()
    return costs + kinematics_callback_costs(repeats, calls)


def _time_pieces(pieces, repeats, calls):
    """Return [(label, best time per call [us])] of ``pieces``, the collector off."""
    costs = []
    gc.disable()
    try:
        for label, fn in pieces:
            best = min(timeit.repeat(fn, number=calls, repeat=repeats)) / calls
            costs.append((label, best * 1e6))
    finally:
        gc.enable()
    return costs


def kinematics_callback_costs(repeats=5, calls=2000):
    """Time kinematics_node's joint_states callback with markers off, at their rate, always.

    The installed ``KinematicsNode`` (parameter defaults) in this process, not spun; the
    markers cases set its ``MarkerGate`` rate: 0 (off), the default 10 Hz (one array per
    100 ms: almost every call only reads the clock), and 1e9 Hz (an array on every call, the
    worst case the rate parameter prevents) [us per call].  A package without markers (before
    issue 10) times the plain callback only.
    """
    from robotics2_ros.nodes.kinematics_node import KinematicsNode
    node = KinematicsNode()
    try:
        msg = JointState(name=['joint1', 'joint2', 'joint3'], position=[0.2, 0.7, -1.5])
        gate = getattr(node, 'markers', None)

        def at_rate(rate_hz):
            def run():
                gate.set_rate(rate_hz)
                node._on_joint_states(msg)
            return run

        if gate is None:
            pieces = [('kinematics_node: whole callback (no markers in this package)',
                       lambda: node._on_joint_states(msg))]
        else:
            default = node.params['markers_rate_hz']
            pieces = [
                ('kinematics_node: whole callback, markers off (markers_rate_hz 0)',
                 at_rate(0.0)),
                (f'kinematics_node: whole callback, markers at {default:g} Hz (default)',
                 at_rate(default)),
                ('kinematics_node: whole callback, markers on every message', at_rate(1e9)),
            ]
        return _time_pieces(pieces, repeats, calls)
    finally:
        node.destroy_node()
