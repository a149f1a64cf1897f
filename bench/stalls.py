#!/usr/bin/env python3
"""The controller's stalls: figure 3 in small, with every zero command and long gap explained.

    bash scripts/setup.sh && source scripts/env.sh
    python bench/stalls.py [--rounds 4] [--seconds 5] [--rate 1000] [--no-trace]

Streams joint_states at ``--rate`` Hz to the echo (``bench/echo_node.py``), the installed
``task_priority_controller`` and (unless ``--no-trace``) the same controller with its
callbacks timed (``bench/controller_traced.py``), rounds alternating between the targets as in
figure 3 (the controllers also get their desired velocities at 50 Hz).  Prints per target,
pooled: unanswered, zero commands (all, and those *between* two answers, i.e. while fresh
desired velocities kept arriving), p50 / p99 / max latency, the longest time between two
answers.  For the traced controller it then lists its longest gaps between two joint_states
callbacks during the streams and what ran inside each (callbacks, garbage collections, and
the time in none of them: the executor and the wait), and the cost of each callback kind.
Writes nothing into the repository; nothing is asserted.
"""

import argparse
import collections
import json
import os
from pathlib import Path
import sys
import tempfile

from common import bench_script, isolate_dds, percentile


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--rounds', type=int, default=4)
    parser.add_argument('--seconds', type=float, default=5.0)
    parser.add_argument('--rate', type=float, default=1000.0)
    parser.add_argument('--no-trace', action='store_true',
                        help='do not run the traced controller')
    parser.add_argument('--domain-id', type=int, default=None)
    parser.add_argument('--gaps', type=int, default=8, help='how many gaps to explain')
    parser.add_argument('--before', action='append', default=[],
                        help='a copy of an earlier task_priority_controller.py (e.g. git show '
                        'REV:robotics2_ros/nodes/task_priority_controller.py > FILE), run '
                        'as one more target for a before/after comparison in one run '
                        '(repeatable; labelled by the file name)')
    return parser.parse_args(argv)


def main(argv=None):
    options = parse_args(sys.argv[1:] if argv is None else argv)
    domain = isolate_dds(options.domain_id)
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    import fig_ros
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    log_dir = Path(tempfile.mkdtemp(prefix='stalls_'))
    trace_path = log_dir / 'trace.json'
    traced = 'controller (traced)'
    windows = []
    try:
        targets = fig_ros.Targets(log_dir, what_if=False, hybrid=False)
        if not options.no_trace:
            os.environ['STALLS_TRACE'] = str(trace_path)
            from ros_driver import controller_answers, configuration_cycle
            answers, _ = controller_answers(configuration_cycle())
            targets.driver.add_target(traced, '/bench_ctl_traced', answers, wants_desired=True)
            targets.procs[traced] = bench_script(
                'controller_traced.py', log_dir, label='controller_traced',
                args=['--ros-args', '-r', '__ns:=/bench_ctl_traced', '--params-file',
                      fig_ros._config('task_priority_controller.yaml')])
            targets.labels.append(traced)
        for number, path in enumerate(options.before):
            from ros_driver import controller_answers, configuration_cycle
            from common import BenchProcess
            answers, _ = controller_answers(configuration_cycle())
            label, ns = f'{Path(path).stem}', f'/bench_ctl_before{number}'
            targets.driver.add_target(label, ns, answers, wants_desired=True)
            targets.procs[label] = BenchProcess(
                label, [sys.executable, path, '--ros-args', '-r', f'__ns:={ns}',
                        '--params-file', fig_ros._config('task_priority_controller.yaml')],
                log_dir / f'{label}.log')
            targets.labels.insert(1 + number, label)
        why = targets.start()
        if why:
            raise RuntimeError(why)
        print(f'[stalls] domain {domain}, logs in {log_dir}; {options.rounds} rounds of '
              f'{options.seconds:g} s at {options.rate:g} Hz per target', flush=True)
        for label in targets.labels:
            targets.stream(label, options.rate, 1.0)
        results = {label: [] for label in targets.labels}
        for _ in range(options.rounds):
            for label in targets.labels:
                result = targets.stream(label, options.rate, options.seconds)
                results[label].append(result)
                if label == traced:
                    windows.append((result.first_send, result.last_send))
    finally:
        codes = targets.close()
        rclpy.try_shutdown()
    print(f'[stalls] exit codes {codes}')
    report(results)
    if not options.no_trace and trace_path.is_file():
        explain(json.loads(trace_path.read_text()), windows, options.gaps)
    return 0


def report(results):
    print('| target | unanswered | zero commands (between answers; of those after a sender '
          'pause >= 0.1 s) | p50 [ms] | p99 [ms] | max [ms] | longest gap between answers / '
          'sends [ms] |')
    print('|---|---|---|---|---|---|---|')
    for label, runs in results.items():
        lat = sorted(x * 1e3 for r in runs for x in r.latencies)
        print(f'| {label} | {sum(r.dropped for r in runs)} of {sum(r.sent for r in runs)} | '
              f'{sum(r.zero_answers for r in runs)} ({sum(r.zeros_mid_stream for r in runs)}; '
              f'{sum(r.zeros_send_gap for r in runs)}) '
              f'| {percentile(lat, 50):.3f} | {percentile(lat, 99):.3f} | {lat[-1]:.2f} | '
              f'{max(r.max_gap for r in runs) * 1e3:.2f} / '
              f'{max(r.max_send_gap for r in runs) * 1e3:.2f} |')
    print('per round, unanswered: ' + '; '.join(
        f'{label} {[r.dropped for r in runs]}' for label, runs in results.items()))


def explain(events, windows, count):
    """Print the traced controller's longest joint_states gaps and what filled them."""
    events.sort(key=lambda e: e[1])
    inside = [e for e in events if any(a <= e[1] <= b + 0.05 for a, b in windows)]
    kinds = collections.defaultdict(list)
    queued = collections.defaultdict(list)
    transport = collections.defaultdict(list)
    for what, t0, t1, *delays in inside:
        kinds[what].append((t1 - t0) * 1e3)
        if delays:
            queued[what.split('_zero')[0]].append(delays[0])
            transport[what.split('_zero')[0]].append(delays[1])
    print('\ntraced controller, callbacks during the streams [ms]:')
    for what, costs in sorted(kinds.items()):
        costs.sort()
        print(f'  {what:20s} n={len(costs):6d} p50 {percentile(costs, 50):.3f} '
              f'p99 {percentile(costs, 99):.3f} max {costs[-1]:.3f} sum {sum(costs):.1f}')
    print('subscriptions: time in the queue (DDS receipt -> callback) and in transport '
          '(source -> DDS receipt) [ms] (nan: the EventsExecutor hands over no message info):')
    for what in sorted(queued):
        q, t = sorted(queued[what]), sorted(transport[what])
        print(f'  {what:12s} queue p50 {percentile(q, 50):.3f} p99 {percentile(q, 99):.3f} '
              f'max {q[-1]:.2f}; transport p50 {percentile(t, 50):.3f} p99 '
              f'{percentile(t, 99):.3f} max {t[-1]:.2f}')
    for zero in (e for e in inside if e[0] == 'watchdog_zero'):
        last = [e for e in events if e[1] < zero[1] and e[0].startswith('joint_states')]
        prior = [e for e in events if e[1] < zero[1]][-4:]
        print(f'  watchdog zero at {zero[1]:.3f}: last joint_states callback '
              f'{(zero[1] - last[-1][1]) * 1e3 if last else float("inf"):.1f} ms before; '
              'just before: ' + ', '.join(f'{e[0]} at -{(zero[1] - e[1]) * 1e3:.1f} ms'
                                         for e in prior))
    for zero in (e for e in inside if e[0] == 'joint_states_zero'):
        before = [e for e in events if e[1] < zero[1] and e[0] in ('ee', 'height')]
        last = {e[0]: e for e in before}
        print(f'  zero command from joint_states at {zero[1]:.3f} (queued {zero[3]:.2f} ms): '
              + ', '.join(f'last {k} {(zero[1] - e[1]) * 1e3:.1f} ms before (queued '
                          f'{e[3]:.2f} ms, transport {e[4]:.2f} ms)' for k, e in last.items()))
    js = [e for e in inside if e[0].startswith('joint_states')]
    gaps = sorted(((b[1] - a[2], a, b) for a, b in zip(js, js[1:])
                   if any(w0 <= a[1] and b[1] <= w1 + 0.05 for w0, w1 in windows)),
                  reverse=True)[:count]
    print(f'\nlongest {len(gaps)} gaps between the end of a joint_states callback and the '
          'start of the next [ms], and what ran inside:')
    for gap, a, b in gaps:
        within = [e for e in events if a[2] <= e[1] < b[1]]
        busy = sum(e[2] - e[1] for e in within if not e[0].startswith('gc'))
        parts = ', '.join(f'{e[0]} {(e[2] - e[1]) * 1e3:.2f}' for e in within)
        print(f'  {gap * 1e3:7.2f}: {parts or "nothing"}; outside callbacks '
              f'{(gap - busy) * 1e3:.2f}; the next joint_states queued {b[3]:.2f} ms, '
              f'transport {b[4]:.2f} ms')


if __name__ == '__main__':
    sys.exit(main())
