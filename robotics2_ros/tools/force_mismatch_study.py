"""The model-mismatch study of the URDF arm's hybrid law (``docs/hybrid-control.md``).

``HybridForceLaw`` (``core/constrained/hybrid_control.py``) runs at 1 kHz against the exact
Panda (``SerialArmModel``, RK4 with projection at 1 ms, ``ConstrainedIntegrator``) whose hand is
held on a horizontal plane, while the law's model has every link's mass and inertia times
``1 + fraction``; with and without force feedback.  ``study_table`` writes the table the docs
show between ``<!-- force-mismatch-table -->`` markers (``test/test_hybrid_force_control.py``
recomputes it).  ``python -m robotics2_ros.tools.force_mismatch_study`` prints it.
"""

from dataclasses import dataclass
import math
from pathlib import Path

import numpy as np
import pinocchio as pin

from robotics2_ros.core.constrained.constraints import plane
from robotics2_ros.core.constrained.hybrid_control import (
    ForceControlSettings, HybridForceLaw, OK)
from robotics2_ros.core.constrained.integration import ConstrainedIntegrator
from robotics2_ros.core.constrained.models import SerialArmModel

#: The study's arm: example-robot-data's Panda, hand pointing down over the table.
PANDA_HOME = (0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785)
MISMATCH_FRACTIONS = (0.0, 0.1, 0.3)
STUDY_FORCE_GAINS = (0.0, ForceControlSettings().force_integral_gain)
#: Duration [s], the transients [s] left out (after the start and the force step), the step.
STUDY_DURATION = 1.6
STUDY_TRANSIENT = 0.3
STUDY_FORCE_STEP_TIME = 0.8
CONTROL_PERIOD = 0.001


def panda_chain():
    """Return the Panda chain (panda_link0 -> panda_hand) of example-robot-data."""
    from robotics2_ros.ros.urdf_model import load_chain
    robots = Path(np.__file__).parents[1] / 'cmeel.prefix/share/example-robot-data/robots'
    return load_chain((robots / 'panda_description/urdf/panda.urdf').read_text(), '',
                      'panda_hand')


def study_profile(t):
    """Return ``(v_d [m/s], a_d [m/s^2], lambda_d [N])``: along a circle of 5 cm, pressing.

    ``v_d`` and its derivative ``a_d`` (3,) trace a circle of radius 5 cm on the table at
    0.16 m/s (once round in 2 s); ``lambda_d`` (1,) is 10 N (pressing down on a table whose
    normal is ``+z``: the table pushes the hand up, along ``+normal``), then 15 N from
    ``STUDY_FORCE_STEP_TIME``.
    """
    w, radius = math.pi, 0.05
    speed = radius * w
    v_d = np.array([-speed * math.sin(w * t), speed * math.cos(w * t), 0.0])
    a_d = np.array([-speed * w * math.cos(w * t), -speed * w * math.sin(w * t), 0.0])
    return v_d, a_d, np.array([10.0 if t < STUDY_FORCE_STEP_TIME else 15.0])


@dataclass(frozen=True)
class StudyRow:
    """Errors of one run (transients left out)."""

    mismatch: float
    force_integral_gain: float
    max_force_error: float
    rms_force_error: float
    max_velocity_error: float
    saturated_periods: int


def scaled_model(model: SerialArmModel, scale: float) -> SerialArmModel:
    """Return a copy of ``model`` whose links' masses and inertias are times ``scale``."""
    copy = SerialArmModel(model.arm, model.link, model.constraint, model.gravity)
    for i in range(1, copy.model.njoints):
        inertia = copy.model.inertias[i]
        copy.model.inertias[i] = pin.Inertia(inertia.mass * scale, inertia.lever,
                                             inertia.inertia * scale)
    return copy


def mismatch_study(fractions=MISMATCH_FRACTIONS, gains=STUDY_FORCE_GAINS):
    """Return the ``StudyRow`` of every (fraction, force gain), in that order.

    Every control period the law reads the state and the multiplier the plant reports there
    (under the effort of the previous period, as ``constraint_state``); its effort is held over
    the next RK4 step.  Errors: that reported multiplier minus ``lambda_d``, and the hand's
    tangent velocity minus ``v_d``.
    """
    chain = panda_chain()
    q0 = np.array(PANDA_HOME)
    point = chain.arm.kinematics(q0, ('panda_hand',)).positions['panda_hand']
    plant = SerialArmModel(chain.arm, 'panda_hand', plane(point, (0.0, 0.0, 1.0)))
    integrator = ConstrainedIntegrator(plant, CONTROL_PERIOD)
    limits = tuple(float(v) for v in chain.arm.model.effortLimit)
    rows = []
    for fraction in fractions:
        model = scaled_model(plant, 1.0 + fraction)
        for gain in gains:
            law = HybridForceLaw(model, ForceControlSettings(force_integral_gain=gain,
                                                             effort_limits=limits), q0)
            rotation = law.link_rotation(q0)
            q, qdot = q0.copy(), np.zeros(7)
            applied, integral = plant.terms(q, qdot).bias, np.zeros(1)
            force, velocity, saturated = [], [], 0
            for k in range(int(round(STUDY_DURATION / CONTROL_PERIOD))):
                t = k * CONTROL_PERIOD
                reported = integrator.multiplier(q, qdot, applied)
                v_d, a_d, lambda_d = study_profile(t)
                cmd = law.compute(q, qdot, lambda_d, v_d, rotation, acceleration_desired=a_d,
                                  force_error=law.force_error(q, qdot, applied, reported),
                                  force_integral=integral, dt=CONTROL_PERIOD)
                integral = cmd.force_integral
                saturated += cmd.status != OK
                if t >= STUDY_TRANSIENT and not (
                        STUDY_FORCE_STEP_TIME <= t < STUDY_FORCE_STEP_TIME + STUDY_TRANSIENT):
                    force.append(float(reported[0] - lambda_d[0]))
                    velocity.append(float(np.linalg.norm(cmd.velocity - cmd.velocity_desired)))
                applied = np.array(cmd.effort)
                q, qdot = integrator.step(q, qdot, applied)
            force = np.array(force)
            rows.append(StudyRow(fraction, gain, float(np.max(np.abs(force))),
                                 float(np.sqrt(np.mean(force ** 2))), max(velocity),
                                 saturated))
    return rows


def study_table(rows) -> str:
    """Return the rows as the markdown table of ``docs/hybrid-control.md``."""
    lines = ['| mass and inertia mismatch | force feedback k_i [1/s] | '
             'max abs(lambda - lambda_d) [N] | rms [N] | max abs(v_t - v_d) [m/s] | '
             'saturated periods |',
             '|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f'| {r.mismatch:.0%} | {r.force_integral_gain:g} | '
                     f'{r.max_force_error:.1e} | {r.rms_force_error:.1e} | '
                     f'{r.max_velocity_error:.1e} | {r.saturated_periods} |')
    return '\n'.join(lines)


if __name__ == '__main__':
    print(study_table(mismatch_study()))
