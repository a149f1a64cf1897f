"""Task stacks: the generic recursive solver on the exercise's stack, its cost growth, and SNS.

    python bench/fig_stack.py [--quick] [--output-dir DIR]

Everything runs in this process, candidates interleaved repeat by repeat (``common.
interleaved_timings``), so a change of machine load hits them alike; ratios are median /
median with the range of the per-repeat ratios.  Nothing is asserted: a missed target is a
row that says **missed**.

* Figure 8, the exercise's stack (3R arm, unit links, absolute angles; level 1: tip of link 3,
  2 rows; level 2: height of the tip of link 2, 1 row; Jacobians from
  ``PlanarArm.link_tip_jacobian``) at random non-singular configurations:
  ``RecursiveTaskPrioritySolver().solve`` and ``ClosedFormTaskPrioritySolver().solve`` against
  the baseline ``eq4_pinv``, eq. (4) transcribed with ``numpy.linalg.pinv``.  Target: the
  recursive solver at least 2x faster than the baseline (issue 13).
* Figure 9, cost growth: us per ``RecursiveTaskPrioritySolver().solve`` for n = 3..20 links
  and k = 1..5 levels of random tasks (tip position of a random link, 2 rows; one coordinate
  of a random tip, 1 row; the orientation of a random link, whose Jacobian with absolute
  angles is the unit row e_j), with a straight-line fit (us per added link) and a power-law
  fit (exponent) per k, in the figure's legend and the printed table.
* Figure 10, SNS: ``solver_factory('sns')`` against ``solver_factory('recursive')`` on the
  exercise's stack with the box |qdot_i| <= 0.5 rad/s, the task velocities scaled so that the
  plain solution needs more than the box in about half the problems.  Target: SNS within 3x of
  the plain solve (issue 13).  ``robotics2_ros.core.solvers.sns`` is imported only there; where
  it does not exist the figure says it was not measured.

It prints the figures as Markdown (the format of ``results.md``), writes the same text to
``DIR/fig_stack.md`` and the cost-growth plot to ``DIR/fig_stack.png`` (default DIR:
``output/bench`` in the checkout, which git ignores).  About 30 s in full, 10 s with
``--quick``, on the 2-core machine.
"""

import argparse
import math
import os
from pathlib import Path
import statistics
import sys
import time

import numpy as np

from common import (at_least, at_most, Figure, guarded, interleaved_timings, machine_info,
                    Measure, paired_spread, ratio_of_medians, Ratio, render, REPO)
from robotics2_ros.core.arms.planar import PlanarArm

RECURSIVE_TARGET = 2.0      # baseline / recursive, at least
SNS_TARGET = 3.0            # SNS / recursive, at most
SNS_BOX = 0.5               # |qdot_i| <= SNS_BOX [rad/s]
SIGMA_FLOOR = 0.05          # "non-singular": sigma_min(J1), sigma(J2 P1) above this [m/rad]
LINKS = tuple(range(3, 21))
LEVELS = tuple(range(1, 6))


# Solvers -------------------------------------------------------------------------------------

def eq4_pinv(j1, j2, v, ydot):
    """Return eq. (4): J1# v + (J2 P1)# (ydot - J2 J1# v), P1 = I - J1# J1, with numpy pinv."""
    j1_pinv = np.linalg.pinv(j1)
    p1 = np.eye(j1.shape[1]) - j1_pinv @ j1
    return j1_pinv @ v + np.linalg.pinv(j2 @ p1) @ (ydot - j2 @ j1_pinv @ v)


def _recursive():
    from robotics2_ros.core.solvers.velocity_ik import RecursiveTaskPrioritySolver
    return RecursiveTaskPrioritySolver()


def _closed_form():
    from robotics2_ros.core.solvers.closed_form_ik import ClosedFormTaskPrioritySolver
    return ClosedFormTaskPrioritySolver()


def _sns():
    # Imported here: the module may not exist yet in the tree being measured.
    from robotics2_ros.core.solvers.sns import SaturationInNullSpaceSolver
    return SaturationInNullSpaceSolver()


FACTORIES = {'recursive': _recursive, 'closed_form': _closed_form, 'sns': _sns}


def solver_factory(name):
    """Build the solver called ``name`` (a key of ``FACTORIES``) from the tree's public API.

    Raises ImportError when its module is not in this tree, ValueError for an unknown name.
    """
    if name not in FACTORIES:
        raise ValueError(f'solver {name!r} is not one of {", ".join(FACTORIES)}')
    return FACTORIES[name]()


# Problems ------------------------------------------------------------------------------------

def exercise_jacobians(arm, q):
    """Return [J1 (2, 3), J2 (1, 3)] of the exercise's stack at absolute angles q [rad]."""
    return [arm.link_tip_jacobian(q, 3), arm.link_tip_jacobian(q, 2)[1:]]


def exercise_problems(count, seed=13):
    """Return ``count`` (jacobians, velocities) of the exercise's stack away from singularities.

    q uniform in [-pi, pi]^3, kept where sigma_min(J1) and sigma(J2 P1) (numpy SVD) are both
    above SIGMA_FLOOR; v uniform in [-0.2, 0.2]^2 m/s, ydot in [-0.2, 0.2] m/s.
    """
    rng = np.random.default_rng(seed)
    arm = PlanarArm()
    out = []
    while len(out) < count:
        j1, j2 = exercise_jacobians(arm, rng.uniform(-np.pi, np.pi, 3))
        p1 = np.eye(3) - np.linalg.pinv(j1) @ j1
        if min(np.linalg.svd(j1, compute_uv=False).min(),
               np.linalg.svd(j2 @ p1, compute_uv=False).min()) <= SIGMA_FLOOR:
            continue
        out.append(([j1, j2], [rng.uniform(-0.2, 0.2, 2), rng.uniform(-0.2, 0.2, 1)]))
    return out


def random_task_jacobian(arm, q, kind, link, coordinate):
    """Jacobian of one random task (absolute angles) of ``kind`` on ``link`` (1-based)."""
    if kind == 'position':
        return arm.link_tip_jacobian(q, link)
    if kind == 'coordinate':
        return arm.link_tip_jacobian(q, link)[coordinate:coordinate + 1]
    row = np.zeros((1, arm.num_joints))  # orientation of link j is q_j: the unit row e_j
    row[0, link - 1] = 1.0
    return row


def growth_problems(n, k, count, seed=13):
    """Return ``count`` random k-level stacks on the n-link arm (unit links).

    Problem p has the same task kinds for every n (drawn from (seed, k, p)), so the curves over
    n show the cost of more links, not of other tasks; links, coordinates, q and task
    velocities are drawn per (n, k, p).
    """
    arm = PlanarArm((1.0,) * n)
    out = []
    for p in range(count):
        kinds = np.random.default_rng((seed, k, p)).choice(
            ('position', 'coordinate', 'orientation'), size=k)
        rng = np.random.default_rng((seed, n, k, p))
        q = rng.uniform(-np.pi, np.pi, n)
        jacs = [random_task_jacobian(arm, q, str(kind), int(rng.integers(1, n + 1)),
                                     int(rng.integers(0, 2))) for kind in kinds]
        out.append((jacs, [rng.uniform(-0.2, 0.2, j.shape[0]) for j in jacs]))
    return out


def looper(solve, problems, passes):
    """Return a candidate for ``interleaved_timings``: ``passes`` sweeps over ``problems``."""
    def loop():
        for _ in range(passes):
            for jacobians, velocities in problems:
                solve(jacobians, velocities)
        return passes * len(problems)
    return loop


def us_measures(samples):
    return {name: Measure(name, 'us/solve', [s * 1e6 for s in values])
            for name, values in samples.items()}


# Figure 8: the exercise's stack --------------------------------------------------------------

def exercise_figure(quick=False):
    """Measure the recursive solver and the closed form against eq. (4) with pinv."""
    start = time.monotonic()
    fig = Figure(8, "Recursive solver on the exercise's stack",
                 "Time of one solve of the exercise's stack (3R, unit links, absolute angles; "
                 'level 1 tip of link 3, 2 rows; level 2 height of the tip of link 2, 1 row) '
                 f'over 128 configurations with sigma_min(J1) and sigma(J2 P1) > {SIGMA_FLOOR} '
                 'm/rad; each repeat solves the set several times. Baseline: eq. (4) '
                 'transcribed with `numpy.linalg.pinv` (`fig_stack.eq4_pinv`).')
    problems = exercise_problems(128)
    recursive, closed = solver_factory('recursive'), solver_factory('closed_form')
    base_name = 'baseline: numpy eq. (4) with pinv'
    rec_name = 'RecursiveTaskPrioritySolver().solve'
    closed_name = 'ClosedFormTaskPrioritySolver().solve'
    passes = 4 if quick else 10

    def baseline():
        for _ in range(passes):
            for (j1, j2), (v, ydot) in problems:
                eq4_pinv(j1, j2, v, ydot)
        return passes * len(problems)

    samples = interleaved_timings({base_name: baseline,
                                   rec_name: looper(recursive.solve, problems, passes),
                                   closed_name: looper(closed.solve, problems, passes)},
                                  repeats=5 if quick else 15)
    measures = us_measures(samples)
    fig.measures = list(measures.values())
    base = measures[base_name]
    for name, target in ((rec_name, RECURSIVE_TARGET), (closed_name, None)):
        value = ratio_of_medians(base, measures[name])
        fig.ratios.append(Ratio(
            f'baseline / {name}', value, f'>= {target:g}' if target else '',
            at_least(value, target) if target else None,
            paired_spread(base.samples, measures[name].samples)))
    worst = {rec_name: 0.0, closed_name: 0.0}
    for jacobians, velocities in problems:
        ref = eq4_pinv(*jacobians, *velocities)
        for name, solver in ((rec_name, recursive), (closed_name, closed)):
            worst[name] = max(worst[name], float(
                np.linalg.norm(solver.solve(jacobians, velocities).qdot - ref)
                / np.linalg.norm(ref)))
    fig.notes += [
        'Largest relative difference from the baseline on the timed set: '
        + ', '.join(f'{name} {value:.1e}' for name, value in worst.items()) + '.',
        f'Closed form: {closed.fast_solves} of {closed.fast_solves + closed.fallback_solves} '
        'solves answered by the fast path (the rest by its SVD fallback).',
        'Ratios are median / median; "paired repeats" are the ratios within each interleaved '
        'repeat.',
    ]
    fig.seconds = time.monotonic() - start
    return fig


# Figure 9: cost growth -----------------------------------------------------------------------

def fit_growth(links, us):
    """Return (us per added link, intercept [us], power-law exponent, power-law factor [us]).

    Least squares: us = a + b n, and log us = log c + p log n.
    """
    n = np.asarray(links, dtype=float)
    t = np.asarray(us, dtype=float)
    slope, intercept = np.polyfit(n, t, 1)
    exponent, log_factor = np.polyfit(np.log(n), np.log(t), 1)
    return float(slope), float(intercept), float(exponent), float(math.exp(log_factor))


def growth_figure(quick=False, plot_path=None, caption='', links=LINKS, levels=LEVELS):
    """Measure us per recursive solve over (n, k); plot it to ``plot_path`` if given."""
    start = time.monotonic()
    count, passes, repeats = (8, 1, 5) if quick else (24, 2, 15)
    fig = Figure(9, 'Cost growth of the recursive solver',
                 f'Time of one `RecursiveTaskPrioritySolver().solve` for n = {links[0]}..'
                 f'{links[-1]} links (unit links) and k = {levels[0]}..{levels[-1]} levels, '
                 f'averaged over {count} random stacks per (n, k): each level is the tip '
                 'position of a random link (2 rows), one coordinate of a random tip (1 row) '
                 'or the orientation of a random link (the unit row e_j with absolute angles), '
                 'the same kinds for every n. All (n, k) cells interleaved repeat by repeat. '
                 'Fits per k over the medians: us = a + b n (b: us per added link) and '
                 'us = c n^p.')
    solve = solver_factory('recursive').solve
    cells = {(n, k): growth_problems(n, k, count) for k in levels for n in links}
    samples = interleaved_timings(
        {cell: looper(solve, problems, passes) for cell, problems in cells.items()},
        repeats=repeats)
    medians = {k: [statistics.median(samples[(n, k)]) * 1e6 for n in links] for k in levels}
    shown = sorted({links[0], links[len(links) // 2], links[-1]})
    for k in levels:
        for n in shown:
            fig.measures.append(Measure(f'k = {k}, n = {n}', 'us/solve',
                                        [s * 1e6 for s in samples[(n, k)]]))
    fits = {k: fit_growth(links, medians[k]) for k in levels}
    for k, (slope, intercept, exponent, _) in fits.items():
        fig.ratios += [Ratio(f'k = {k}: us per added link (linear fit, intercept '
                             f'{intercept:.1f} us)', slope, unit='us/link'),
                       Ratio(f'k = {k}: power-law exponent p (us ~ n^p)', exponent, unit='')]
    per_level = {n: float(np.polyfit(levels, [medians[k][i] for k in levels], 1)[0])
                 for i, n in enumerate(links) if n in shown}
    fig.notes += [
        'Per added level (linear fit over k of the medians): '
        + ', '.join(f'{value:.1f} us at n = {n}' for n, value in per_level.items()) + '.',
        f'{count} stacks per cell, {passes} sweep(s) per repeat, {repeats} repeats. A stack '
        'may have more rows than joints at small n (the lower levels then have no freedom '
        'left, and the solver still does their work).',
    ]
    if plot_path is not None:
        written = Path(plot_growth(medians, fits, links, plot_path, caption)).resolve()
        # Named from the checkout, never by this machine's absolute path.
        shown = written.relative_to(REPO) if written.is_relative_to(REPO) else written.name
        fig.notes.append(f'Plot: `{shown}`.')
    fig.notes.append(grid_markdown(medians, links))
    fig.seconds = time.monotonic() - start
    return fig


def grid_markdown(medians, links):
    """Return the medians of every (n, k) cell as a note: a Markdown table after its title.

    ``render`` writes a note as one list item; the table after a blank line ends the list, and
    the blank line at the end keeps the next item out of the table.
    """
    levels = list(medians)
    lines = ['Median us per solve of every cell:', '',
             '| n | ' + ' | '.join(f'k = {k}' for k in levels) + ' |',
             '|---|' + '---|' * len(levels)]
    lines += [f'| {n} | ' + ' | '.join(f'{medians[k][i]:.1f}' for k in levels) + ' |'
              for i, n in enumerate(links)]
    return '\n'.join(lines + [''])


def plot_growth(medians, fits, links, path, title=''):
    """Write the cost-growth figure (linear and log-log panels) to ``path``; return it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure as MplFigure
    fig = MplFigure(figsize=(11, 4.5), dpi=110, layout='constrained')
    FigureCanvasAgg(fig)
    linear, loglog = fig.subplots(1, 2)
    n = np.asarray(links, dtype=float)
    for k, us in medians.items():
        slope, intercept, exponent, factor = fits[k]
        line, = linear.plot(n, us, 'o', ms=4,
                            label=f'k = {k}: {slope:.2f} us/link (a = {intercept:.0f} us)')
        linear.plot(n, intercept + slope * n, '--', lw=1, color=line.get_color())
        loglog.loglog(n, us, 'o', ms=4, color=line.get_color(),
                      label=f'k = {k}: us ~ {factor:.1f} n^{exponent:.2f}')
        loglog.loglog(n, factor * n ** exponent, '--', lw=1, color=line.get_color())
    linear.set(xlabel='links n', ylabel='us per solve (median)',
               title='RecursiveTaskPrioritySolver: linear fit per k')
    loglog.set(xlabel='links n', ylabel='us per solve (median)',
               title='log-log: power-law fit per k')
    from matplotlib.ticker import NullFormatter, ScalarFormatter
    loglog.set_xticks([3, 5, 10, 20])
    loglog.xaxis.set_major_formatter(ScalarFormatter())
    loglog.xaxis.set_minor_formatter(NullFormatter())
    low, high = min(min(us) for us in medians.values()), max(max(us) for us in medians.values())
    loglog.set_yticks([v * 10 ** e for e in range(-1, 6) for v in (1, 2, 3, 5)
                       if low / 1.2 <= v * 10 ** e <= high * 1.2])
    loglog.yaxis.set_major_formatter(ScalarFormatter())
    loglog.yaxis.set_minor_formatter(NullFormatter())
    for ax in (linear, loglog):
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=8, loc='best', framealpha=0.8)
    fig.suptitle(title, fontsize=9)
    fig.savefig(path)
    return path


# Figure 10: SNS --------------------------------------------------------------------------------

def sns_problems(count, seed=14):
    """Return (problems, plain solutions): the exercise's stack, about half beyond the box.

    Each problem of ``exercise_problems`` is scaled (eq. 4 is linear in the task velocities)
    so that the plain solution (``eq4_pinv``, not the tree's solvers) has max |qdot_i| uniform
    in [0.4, 1.6] x SNS_BOX: the box binds in about half of them.
    """
    rng = np.random.default_rng(seed)
    out, solutions = [], []
    for jacobians, velocities in exercise_problems(count, seed):
        peak = float(np.max(np.abs(eq4_pinv(*jacobians, *velocities))))
        scaled = [v * (rng.uniform(0.4, 1.6) * SNS_BOX / peak) for v in velocities]
        out.append((jacobians, scaled))
        solutions.append(eq4_pinv(*jacobians, *scaled))
    return out, solutions


def sns_figure(quick=False, candidate='sns'):
    """Measure ``solver_factory(candidate)`` with the box against the plain recursive solve."""
    start = time.monotonic()
    fig = Figure(10, 'SNS against the plain recursive solve',
                 f"Time of one solve of the exercise's stack (as figure 8) with the box "
                 f'|qdot_i| <= {SNS_BOX} rad/s: `solver_factory({candidate!r})`.solve(jacobians, '
                 'velocities, lower, upper) against `RecursiveTaskPrioritySolver().solve'
                 '(jacobians, velocities)` (no box), task velocities scaled so that the plain '
                 'solution leaves the box in about half of the 128 problems (count in the notes).')
    try:
        sns = solver_factory(candidate)
    except ImportError as err:
        fig.error = (f'{candidate!r} not measured: {err} (the SNS row needs '
                     'robotics2_ros.core.solvers.sns.SaturationInNullSpaceSolver in this tree)')
        fig.seconds = time.monotonic() - start
        return fig
    problems, plain_solutions = sns_problems(128)
    lower, upper = np.full(3, -SNS_BOX), np.full(3, SNS_BOX)
    plain = solver_factory('recursive')
    passes = 4 if quick else 10
    plain_name = 'RecursiveTaskPrioritySolver().solve, no box'
    sns_name = f'{type(sns).__name__}().solve, box +-{SNS_BOX} rad/s'

    def sns_loop():
        for _ in range(passes):
            for jacobians, velocities in problems:
                sns.solve(jacobians, velocities, lower, upper)
        return passes * len(problems)

    samples = interleaved_timings({plain_name: looper(plain.solve, problems, passes),
                                   sns_name: sns_loop}, repeats=5 if quick else 15)
    measures = us_measures(samples)
    fig.measures = list(measures.values())
    value = ratio_of_medians(measures[sns_name], measures[plain_name])
    fig.ratios.append(Ratio(f'{sns_name} / {plain_name}', value, f'<= {SNS_TARGET:g}',
                            at_most(value, SNS_TARGET),
                            paired_spread(measures[sns_name].samples,
                                          measures[plain_name].samples)))
    binding = sum(float(np.max(np.abs(q))) > SNS_BOX for q in plain_solutions)
    outside = sum(float(np.max(np.abs(sns.solve(j, v, lower, upper).qdot))) > SNS_BOX + 1e-9
                  for j, v in problems)
    fig.notes += [f'The plain solution leaves the box in {binding} of {len(problems)} problems; '
                  f'the SNS command leaves it (by more than 1e-9 rad/s) in {outside}.']
    fig.seconds = time.monotonic() - start
    return fig


# Main ------------------------------------------------------------------------------------------

def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='fewer repeats (about 10 s)')
    parser.add_argument('--output-dir', default=str(REPO / 'output' / 'bench'),
                        help='folder for fig_stack.png and fig_stack.md (default: %(default)s)')
    return parser.parse_args(argv)


def main(argv):
    """Run figures 8 to 10, print them, write the plot and the Markdown."""
    options = parse_args(argv)
    start = time.monotonic()
    machine = machine_info()
    out = Path(options.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    png = out / 'fig_stack.png'
    caption = ('median us per solve over interleaved repeats, dashed: the fits; '
               f'{"quick" if options.quick else "full"} run {machine["date"]}, git '
               f'{machine["git"]}, load average at start '
               f'{machine["load average (1, 5, 15 min) at start"]}')
    figures = [guarded(8, "Recursive solver on the exercise's stack", exercise_figure,
                       options.quick),
               guarded(9, 'Cost growth of the recursive solver', growth_figure, options.quick,
                       png, caption),
               guarded(10, 'SNS against the plain recursive solve', sns_figure, options.quick)]
    machine['load average (1, 5, 15 min) at the end'] = ', '.join(
        f'{x:.2f}' for x in os.getloadavg())
    command = 'python bench/fig_stack.py' + (' --quick' if options.quick else '')
    text = render(figures, machine, command, time.monotonic() - start,
                  'quick run' if options.quick else 'full run')
    (out / 'fig_stack.md').write_text(text)
    print(text)
    print(f'[bench] wrote {png} and {out / "fig_stack.md"}', flush=True)
    missed = [f'{f.number}: {r.label}' for f in figures for r in f.ratios if r.met is False]
    missed += [f'{f.number}: not measured' for f in figures if f.error]
    if missed:
        print('[bench] targets missed: ' + '; '.join(missed), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
