"""The model-mismatch study of ``docs/hybrid-control.md``: its runs and its markdown table.

The hybrid force/motion law (``core/rp_hybrid_control.py``) runs, by the core's ``simulate``,
against a plant whose inertias differ from the law's model, with and without force feedback;
``study_table`` writes the table the docs show between ``<!-- mismatch-table -->`` markers
(``test/test_rp_hybrid_control.py`` recomputes it).  A study for a document, not part of the
law, hence here and not in the core.  ``python -m robotics2_ros.tools.hybrid_mismatch_study``
prints the table for the docs' default plant.
"""

from dataclasses import dataclass, replace
import math

import numpy as np

from robotics2_ros.core.rp_dynamics import RPArm, RPArmParams
from robotics2_ros.core.rp_hybrid_control import (
    HybridForceMotionLaw, HybridSettings, OK, simulate)

#: The plant of the docs' table: rp_simulator's defaults (I1, I2, m2, d, k).
DOCS_PLANT = RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0)

#: Inertia mismatch fractions of the study: the law's I1, I2 and m2 are the plant's times 1 + p.
MISMATCH_FRACTIONS = (0.0, 0.1, 0.2, 0.5)
#: The study's force-feedback settings: off, and the default integral gain [1/s].
STUDY_FORCE_GAINS = (0.0, HybridSettings().force_integral_gain)
#: Duration [s] of the study's run and of the transients left out of its error figures.
STUDY_DURATION = 4.0
STUDY_TRANSIENT = 0.5
#: Time [s] at which the study's lambda_d steps from -5 N to -10 N.
STUDY_FORCE_STEP_TIME = 2.0


def study_profile(t):
    """Return the study's ``(y_r [m], v_d [m/s], a_d [m/s^2], lambda_d [N])`` at ``t`` [s].

    ``v_d = 0.4 sin(pi t / 2)`` (the end-effector slides from ``y = 0`` up to 0.51 m and back in
    4 s) with its integral and derivative; ``lambda_d`` is -5 N, then -10 N (pressing harder).
    """
    w = 0.5 * math.pi
    return (0.4 / w * (1.0 - math.cos(w * t)), 0.4 * math.sin(w * t),
            0.4 * w * math.cos(w * t), -5.0 if t < STUDY_FORCE_STEP_TIME else -10.0)


@dataclass(frozen=True)
class StudyRow:
    """Errors of one run of the study, transients left out (see ``mismatch_study``)."""

    mismatch: float
    force_integral_gain: float
    max_force_error: float
    rms_force_error: float
    max_velocity_error: float
    max_position_error: float
    saturated_periods: int


def mismatch_study(plant_params, fractions=MISMATCH_FRACTIONS, gains=STUDY_FORCE_GAINS):
    """Return the ``StudyRow`` of every (fraction, force gain) pair, in that order.

    The plant is ``RPArm(plant_params)``; the law's model has ``link1_inertia``,
    ``link2_inertia`` and ``link2_mass`` times ``1 + fraction`` (the other parameters exact)
    and the default ``HybridSettings`` with the force gain of the pair. ``simulate`` runs
    ``study_profile`` for ``STUDY_DURATION`` from ``q1 = 0`` at rest; the errors are those of
    the reported multiplier (``lam_reported``, what ``constraint_state`` shows), of ``ydot`` and
    of ``y``, over the samples outside the first ``STUDY_TRANSIENT`` seconds and outside as
    long after the force step.
    """
    plant = RPArm(plant_params)
    rows = []
    for fraction in fractions:
        scale = 1.0 + fraction
        model = RPArm(replace(plant_params,
                              link1_inertia=plant_params.link1_inertia * scale,
                              link2_inertia=plant_params.link2_inertia * scale,
                              link2_mass=plant_params.link2_mass * scale))
        for gain in gains:
            law = HybridForceMotionLaw(model, HybridSettings(force_integral_gain=gain))
            samples = simulate(plant, law, study_profile, STUDY_DURATION)
            kept = [s for s in samples if s.t >= STUDY_TRANSIENT
                    and not STUDY_FORCE_STEP_TIME <= s.t < STUDY_FORCE_STEP_TIME
                    + STUDY_TRANSIENT]
            force = np.array([s.lam_reported - s.lambda_desired for s in kept])
            velocity = [abs(s.command.ydot - s.velocity_desired) for s in kept]
            position = [abs(s.command.y - s.position_reference) for s in kept]
            rows.append(StudyRow(fraction, gain, float(np.max(np.abs(force))),
                                 float(np.sqrt(np.mean(force ** 2))), max(velocity),
                                 max(position),
                                 sum(s.command.status != OK for s in samples)))
    return rows


def study_table(rows) -> str:
    """Return the study's rows as the markdown table of ``docs/hybrid-control.md``."""
    lines = ['| inertia mismatch | force feedback k_i [1/s] | max abs(lambda - lambda_d) [N] | '
             'rms [N] | max abs(ydot - v_d) [m/s] | max abs(y - y_r) [m] | '
             'saturated periods |',
             '|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f'| {r.mismatch:.0%} | {r.force_integral_gain:g} | '
                     f'{r.max_force_error:.1e} | {r.rms_force_error:.1e} | '
                     f'{r.max_velocity_error:.1e} | {r.max_position_error:.1e} | '
                     f'{r.saturated_periods} |')
    return '\n'.join(lines)


if __name__ == '__main__':
    print(study_table(mismatch_study(DOCS_PLANT)))
