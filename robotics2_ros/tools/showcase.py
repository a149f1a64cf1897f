"""Print a short tour of the numerical core: seed configurations, flags and IK solutions."""

import argparse
import math
import sys

import numpy as np

from robotics2_ros.core.arms.planar import PlanarArm
from robotics2_ros.core.singularity import analyze
from robotics2_ros.core.tasks.planar import ee_and_height_tasks, TaskStack
from robotics2_ros.core.solvers.velocity_ik import make_solver

CONFIGURATIONS = (
    ('regular', (0.2, 0.9, -0.6)),
    ('third link vertical', (0.3, 1.1, math.pi / 2)),
    ('first two links aligned', (0.4, 0.4, 1.2)),
    ('near third link vertical', (0.3, 1.1, math.pi / 2 + 1e-6)),
    ('stretched (J1 singular)', (0.3, 0.3, 0.3)),
)
METHODS = ('extended', 'task_priority', 'task_priority_alpha', 'robust')


def main(argv=None):
    """Print flags and joint velocities for the seed's configurations (v = (0.3, -0.2))."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.parse_args(argv)
    arm = PlanarArm()
    stack = TaskStack(arm, ee_and_height_tasks(arm))
    v, ydot = np.array([0.3, -0.2]), np.array([0.5])
    print('Exercise 1: 3R planar arm, v_d = (0.3, -0.2) m/s, ydot_a,d = 0.5 m/s')
    for label, q in CONFIGURATIONS:
        j1, j2 = stack.jacobians(q)
        report = analyze(j1, j2, np.asarray(q))
        print(f'\nq = {np.round(q, 4).tolist()}  [{label}]')
        print('  flags  ' + ', '.join(f'{k}={int(getattr(report, k))}' for k in (
            'ee_singular', 'height_singular', 'extended_singular', 'algorithmic_singular',
            'algorithmic_case')))
        print(f'  margins sigma_min_j1={report.sigma_min_j1:.3g} det_je={report.det_je:.3g} '
              f'sigma_j2p1={report.sigma_j2p1:.3g}')
        for method in METHODS:
            try:
                qdot = make_solver(method).solve([j1, j2], [v, ydot]).qdot
            except ValueError as err:
                print(f'  {method:20s} not applicable: {err}')
                continue
            print(f'  {method:20s} max|qdot|={np.max(np.abs(qdot)):10.4g} rad/s  '
                  f'|J1 qdot - v|={np.linalg.norm(j1 @ qdot - v):.1e}  '
                  f'|J2 qdot - ydot|={abs(j2[0] @ qdot - ydot[0]):.1e}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
