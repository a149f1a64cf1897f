"""Figure 1: one task-priority solve of the seed's 3R arm with its two tasks.

Baseline: a straightforward numpy transcription of eq. (4) with ``numpy.linalg.pinv``.
Candidates: the closed-form fast path (``closed_form_ik``) and the general solvers
``make_solver('task_priority')`` and ``make_solver('recursive')``, all called as the controller
calls them (``solve([J1, J2], [v, ydot])`` with numpy arrays).
"""

import time

import numpy as np

from common import (at_least, Figure, interleaved_timings, Measure, paired_spread, Ratio,
                    ratio_of_medians)
from robotics2_ros.core.solvers.closed_form_ik import ClosedFormTaskPrioritySolver
from robotics2_ros.core.arms.planar import PlanarArm
from robotics2_ros.core.tasks.planar import ee_and_height_tasks, TaskStack
from robotics2_ros.core.solvers.velocity_ik import make_solver

TARGET = 10.0


def eq4_numpy(j1, j2, v, ydot):
    """Return the seed's eq. (4): J1# v + (J2 P1)# (ydot - J2 J1# v), P1 = I - J1# J1."""
    j1_pinv = np.linalg.pinv(j1)
    p1 = np.eye(j1.shape[1]) - j1_pinv @ j1
    return j1_pinv @ v + np.linalg.pinv(j2 @ p1) @ (ydot - j2 @ j1_pinv @ v)


def problems(count, seed=6):
    """Return (problems the fast path answers, problems it hands to the SVD, share answered).

    Configurations are uniform in [-pi, pi]^3 (absolute angles, unit links), task velocities
    uniform in [-0.2, 0.2] m/s: the seed's arm anywhere in its workspace.
    """
    rng = np.random.default_rng(seed)
    arm = PlanarArm()
    stack = TaskStack(arm, ee_and_height_tasks(arm))
    probe = ClosedFormTaskPrioritySolver()
    fast, fallback = [], []
    drawn = 0
    while len(fast) < count or len(fallback) < count // 4:
        drawn += 1
        j1, j2 = stack.jacobians(rng.uniform(-np.pi, np.pi, 3))
        problem = ([j1, j2], [rng.uniform(-0.2, 0.2, 2), rng.uniform(-0.2, 0.2, 1)])
        before = probe.fast_solves
        probe.solve(*problem)
        (fast if probe.fast_solves > before else fallback).append(problem)
    share = len(fast) / (len(fast) + len(fallback))
    return fast[:count], fallback[:count // 4], share


def run(quick=False):
    """Measure figure 1 and return it."""
    start = time.monotonic()
    fig = Figure(1, 'Task-priority solve, seed 3R with two tasks',
                 'Time of one velocity-IK solve of eq. (4) (J1 2x3, J2 1x3), averaged over a '
                 'set of configurations drawn uniformly over the workspace; each repeat solves '
                 'the whole set several times. Baseline: numpy transcription of eq. (4) with '
                 '`numpy.linalg.pinv`.')
    fast_set, fallback_set, share = problems(128)
    closed = ClosedFormTaskPrioritySolver()
    solvers = {
        'closed form (closed_form_ik)': closed.solve,
        "make_solver('task_priority')": make_solver('task_priority').solve,
        "make_solver('recursive')": make_solver('recursive').solve,
    }
    passes = 4 if quick else 10

    def looper(fn, pset):
        def loop():
            for _ in range(passes):
                for jacobians, velocities in pset:
                    fn(jacobians, velocities)
            return passes * len(pset)
        return loop

    def baseline_loop():
        for _ in range(passes):
            for (j1, j2), (v, ydot) in fast_set:
                eq4_numpy(j1, j2, v, ydot)
        return passes * len(fast_set)

    candidates = {'baseline: numpy eq. (4) with pinv': baseline_loop}
    candidates.update({name: looper(fn, fast_set) for name, fn in solvers.items()})
    candidates['closed form on the fallback set'] = looper(closed.solve, fallback_set)
    samples = interleaved_timings(candidates, repeats=5 if quick else 9)
    measures = {name: Measure(name, 'us/solve', [s * 1e6 for s in values])
                for name, values in samples.items()}
    measures['closed form on the fallback set'].note = (
        'near-singular states, answered by TaskPrioritySolver after the closed-form attempt')
    fig.measures = list(measures.values())
    base = measures['baseline: numpy eq. (4) with pinv']
    for name in solvers:
        value = ratio_of_medians(base, measures[name])
        is_fast = name.startswith('closed form')
        fig.ratios.append(Ratio(
            f'baseline / {name}', value, f'>= {TARGET:g}' if is_fast else '',
            at_least(value, TARGET) if is_fast else None,
            paired_spread(base.samples, measures[name].samples)))
    # Every answer checked against the baseline once (the tests check far more).
    worst = 0.0
    for (j1, j2), (v, ydot) in fast_set:
        ref = eq4_numpy(j1, j2, v, ydot)
        worst = max(worst, float(np.linalg.norm(closed.solve([j1, j2], [v, ydot]).qdot - ref)
                                 / np.linalg.norm(ref)))
    fig.notes += [
        f'{len(fast_set)} configurations the fast path answers; the closed form answers '
        f'{100 * share:.1f} % of uniformly drawn configurations, the rest are within its '
        'fallback band next to a singularity (conditioning product > 1e3) and cost one '
        'TaskPrioritySolver solve plus the attempt ("fallback set" row).',
        f'Largest relative difference closed form vs baseline on the timed set: {worst:.1e}.',
        'Ratios are median / median; "paired repeats" are the ratios within each interleaved '
        'repeat.',
    ]
    fig.seconds = time.monotonic() - start
    return fig
