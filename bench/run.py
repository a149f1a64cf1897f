#!/usr/bin/env python3
"""Run the whole benchmark suite and write bench/results.md.

    bash scripts/setup.sh && source scripts/env.sh
    pip install -r bench/requirements.txt     # once: mujoco, py-spy, pin-pink, QP solvers
    python bench/run.py                       # about 5 minutes on a 2-core machine

Options: ``--quick`` (about 2 minutes, shorter runs, for trying things out), ``--only 1,2``
(some figures), ``--output PATH`` (default bench/results.md), ``--no-what-if`` (skip the
controller with ``-p executor:=single_threaded`` in figures 3 and 4), ``--no-profile`` (skip the
py-spy profile).  Every
figure is a ratio against a baseline measured in the same run; nothing is asserted: a missed
target is a row that says so.  See bench/README.md for what each figure means.
"""

import argparse
import os
from pathlib import Path
import shutil
import sys
import tempfile
import time
import traceback

from common import Figure, guarded, isolate_dds, machine_info, render

BENCH = Path(__file__).resolve().parent
FIGURES = (1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12)


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='shorter runs (about 2 minutes)')
    parser.add_argument('--only', default=','.join(map(str, FIGURES)),
                        help='comma-separated figure numbers (default: all)')
    parser.add_argument('--output', default=str(BENCH / 'results.md'),
                        help='where to write the Markdown table (default bench/results.md)')
    parser.add_argument('--no-what-if', action='store_true',
                        help='do not run the controller with -p executor:=single_threaded')
    parser.add_argument('--no-profile', action='store_true',
                        help='do not profile the controller and the echo with py-spy')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID to use (default: random in 1..101)')
    options = parser.parse_args(argv)
    options.only = sorted({int(x) for x in options.only.split(',') if x.strip()})
    if not set(options.only) <= set(FIGURES):
        parser.error(f'--only takes figure numbers among {FIGURES}')
    return options


def ros_figures(options, log_dir, figures, profile_out):
    """Figures 3 to 7 (and the profile), between one rclpy init and shutdown."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    import fig_ros
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        wanted = set(options.only)
        if wanted & {3, 4}:
            targets = fig_ros.Targets(log_dir, what_if=not options.no_what_if)
            try:
                why = targets.start()
                if why:
                    raise RuntimeError(why)
                if 3 in wanted:
                    figures.append(guarded(3, 'Controller latency', fig_ros.latency, targets,
                                           quick=options.quick))
                if 4 in wanted:
                    figures.append(guarded(4, 'Sustained rate', fig_ros.sustained, targets,
                                           quick=options.quick))
                if not options.no_profile:
                    print('[bench] profiling the controller and the echo with py-spy ...',
                          flush=True)
                    profile_out.append((fig_ros.profile(targets, log_dir),
                                        fig_ros.callback_costs()))
            except Exception as err:
                traceback.print_exc()
                for number, title in ((3, 'Controller latency'), (4, 'Sustained rate')):
                    if number in wanted and not any(f.number == number for f in figures):
                        figures.append(Figure(number, title, '', error=str(err)))
            finally:
                codes = targets.close()
                print(f'[bench]   target exit codes: {codes}', flush=True)
        # Imported only where wanted: figure 5 needs mujoco (fig_rp), figures 3 and 4 do not.
        if 5 in wanted:
            import fig_sim
            figures.append(guarded(5, 'rp_simulator real time', fig_sim.run, log_dir,
                                   quick=options.quick))
        if 6 in wanted:
            import fig_footprint
            figures.append(guarded(6, 'Footprint', fig_footprint.run, log_dir,
                                   quick=options.quick))
        if 7 in wanted:
            import fig_hybrid
            figures.append(guarded(7, 'rp_hybrid_controller latency', fig_hybrid.run, log_dir,
                                   quick=options.quick))
    finally:
        rclpy.try_shutdown()


def render_profile(summary, costs):
    """Return the Markdown appendix: the callback's costs and the py-spy profile."""
    lines = ['', '## Profile: where the controller and the echo spend their CPU', '',
             "The controller's joint_states callback timed in the benchmark process (the "
             'installed node, not spun, its publishers without subscribers; best of 5 x 2000 '
             'calls):', '', '| part | us per call |', '|---|---|']
    lines += [f'| {label} | {us:.1f} |' for label, us in costs]
    lines.append('')
    if isinstance(summary, str):
        return '\n'.join(lines + [f'Not profiled with py-spy: {summary}', ''])
    lines += ['py-spy (`record --nonblocking --rate 250`, active samples only) while the '
              'driver streams joint_states at 500 Hz for about 6 s. Shares of the samples of '
              'each process; "inclusive" counts a function with everything it calls.', '']
    for label, (total, inclusive, own) in summary.items():
        lines += [f'### {label} ({total} samples)', '', '| inclusive | function |', '|---|---|']
        lines += [f'| {share:.1f} % | `{name}` |' for share, name in inclusive]
        lines += ['', '| self | function |', '|---|---|']
        lines += [f'| {share:.1f} % | `{name}` |' for share, name in own[:12]]
        lines.append('')
    return '\n'.join(lines)


def preflight(options):
    """Return why the run cannot start (not built, not sourced, a missing package), or None."""
    try:
        from robotics2_ros.tools.processes import executable
        executable('task_priority_controller')
    except Exception as err:
        return (f'robotics2_ros is not installed or not sourced ({err}): run '
                '`bash scripts/setup.sh && source scripts/env.sh` first')
    if 2 in options.only:
        try:
            import mujoco  # noqa: F401
        except ImportError:
            return 'mujoco is missing: pip install -r bench/requirements.txt'
    return None


def main(argv=None):
    options = parse_args(sys.argv[1:] if argv is None else argv)
    why = preflight(options)
    if why:
        print(f'[bench] {why}', file=sys.stderr)
        return 2
    domain = isolate_dds(options.domain_id)
    start = time.monotonic()
    machine = machine_info()
    machine['ROS_DOMAIN_ID'] = f'{domain} (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)'
    log_dir = Path(tempfile.mkdtemp(prefix='robotics2_bench_'))
    print(f'[bench] logs in {log_dir}; ROS_DOMAIN_ID={domain}', flush=True)
    figures = []
    if 1 in options.only:
        import fig_ik
        figures.append(guarded(1, 'Task-priority solve', fig_ik.run, quick=options.quick))
    if 2 in options.only:
        import fig_rp
        figures.append(guarded(2, 'RP integration step', fig_rp.run, quick=options.quick))
    if set(options.only) & {8, 9, 10}:
        import fig_stack
        if 8 in options.only:
            figures.append(guarded(8, "Recursive solver on the exercise's stack",
                                   fig_stack.exercise_figure, options.quick))
        if 9 in options.only:
            caption = (f'median us per solve over interleaved repeats, dashed: the fits; git '
                       f'{machine["git"]}, {machine["date"]}')
            figures.append(guarded(9, 'Cost growth of the recursive solver',
                                   fig_stack.growth_figure, options.quick,
                                   BENCH / 'fig_stack.png', caption))
        if 10 in options.only:
            figures.append(guarded(10, 'SNS against the plain recursive solve',
                                   fig_stack.sns_figure, options.quick))
    if set(options.only) & {11, 12}:
        import fig_urdf
        if 11 in options.only:
            figures.append(guarded(11, 'URDF arm (Panda): pose + posture against pink and numpy',
                                   fig_urdf.panda_figure, options.quick))
        if 12 in options.only:
            caption = (f'median over interleaved repeats; git {machine["git"]}, '
                       f'{machine["date"]}')
            figures.append(guarded(12, 'URDF arms: cost against the joint count',
                                   fig_urdf.growth_figure, options.quick,
                                   BENCH / 'fig_urdf.png', caption))
    profile = []
    if set(options.only) & {3, 4, 5, 6, 7}:
        try:
            ros_figures(options, log_dir, figures, profile)
        except Exception as err:
            traceback.print_exc()
            print(f'[bench] the ROS figures failed: {err}', flush=True)
    figures.sort(key=lambda f: f.number)
    machine['load average (1, 5, 15 min) at the end'] = ', '.join(
        f'{x:.2f}' for x in os.getloadavg())
    seconds = time.monotonic() - start
    flags = ' '.join(f for f, on in (('--quick', options.quick),
                                     ('--no-what-if', options.no_what_if),
                                     ('--no-profile', options.no_profile)) if on)
    if options.only != list(FIGURES):
        flags += f' --only {",".join(map(str, options.only))}'
    text = render(figures, machine, f'python bench/run.py {flags}'.strip(), seconds,
                  'full run' if not options.quick else 'quick run')
    if profile:
        text += render_profile(*profile[0])
    Path(options.output).write_text(text)
    print(f'[bench] wrote {options.output} in {seconds:.0f} s', flush=True)
    missed = [f'{f.number}: {r.label}' for f in figures for r in f.ratios if r.met is False]
    missed += [f'{f.number}: not measured' for f in figures if f.error]
    if missed:
        print('[bench] targets missed: ' + '; '.join(missed), flush=True)
    if any(f.error for f in figures):
        print(f'[bench] process logs kept in {log_dir}', flush=True)
    else:
        shutil.rmtree(log_dir, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
