"""Constrained URDF arm: our step against Pinocchio's KKT and MuJoCo, real-time factor, drift.

    python bench/fig_constrained.py [--quick] [--output-dir DIR]

Everything runs in this process (no ROS), candidates interleaved repeat by repeat
(``common.interleaved_timings``); ratios are median / median with the range of the per-repeat
ratios.  Nothing is asserted: a missed target is a row that says **missed**.

* Figure 13, the Panda (example-robot-data's ``panda.urdf``, chain ``panda_link0`` to
  ``panda_hand_tcp``, 7 joints) with its hand held on the horizontal plane through it, at
  random states on the plane, zero effort, gravity.  Side by side:

  - ours: one step of ``ConstrainedIntegrator`` (RK4, 1 ms, and the B-weighted projection),
    what ``constrained_arm_simulator`` runs; and one constrained acceleration
    (``SerialArmModel.terms`` + ``constrained_acceleration``), a quarter of the step's stages;
  - Pinocchio's KKT: ``forwardDynamics(model, data, q, v, tau, J, gamma)`` with ``J`` and
    ``gamma`` from its frame functions, alone and as the four stages of the same RK4 step
    (without projection);
  - MuJoCo 4.0.1: ``mj_step`` of the same URDF loaded by MuJoCo (``fusestatic`` and
    ``balanceinertia`` off), unconstrained, its default Euler step at 1 ms.

  Target (issue 18): the headless real-time factor at 1 kHz (1 ms of simulated time over our
  step's median cost) at least 20.
* Figure 14, drift: 10 s of the same free motion (zero effort, gravity) from the same state:
  ours (``max |h|`` over every step) against MuJoCo holding the hand on the plane by a soft
  equality (a ``connect`` of the hand to a body sliding on the plane; MuJoCo's default solver
  parameters, 1 ms steps).

It prints the figures as Markdown (the format of ``results.md``) and writes the same text to
``DIR/fig_constrained.md`` (default DIR: ``output/bench`` in the checkout).  About 40 s in
full, 15 s with ``--quick``, on the 2-core machine.
"""

import argparse
import os
from pathlib import Path
import re
import sys
import time

import numpy as np

from common import (at_least, Figure, guarded, interleaved_timings, machine_info, Measure,
                    paired_spread, ratio_of_medians, Ratio, render, REPO)

ROBOTS = Path(np.__file__).parents[1] / 'cmeel.prefix/share/example-robot-data/robots'
PANDA = ROBOTS / 'panda_description/urdf/panda.urdf'
TCP = 'panda_hand_tcp'
Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
DT = 1e-3
RTF_TARGET = 20.0
DRIFT_SECONDS = 10.0


def panda():
    """Return (chain, our model, our integrator, the plane's height [m])."""
    sys.path.insert(0, str(REPO))
    from robotics2_ros.core.constrained.constraints import plane
    from robotics2_ros.core.constrained.integration import ConstrainedIntegrator
    from robotics2_ros.core.constrained.models import SerialArmModel
    from robotics2_ros.ros.urdf_model import load_chain
    chain = load_chain(PANDA.read_text(), 'panda_link0', TCP)
    height = float(chain.arm.kinematics(Q0, (TCP,)).positions[TCP][2])
    model = SerialArmModel(chain.arm, TCP, plane((0.0, 0.0, height), (0.0, 0.0, 1.0)))
    return chain, model, ConstrainedIntegrator(model, DT), height


#: MuJoCo's equality solver parameters: its defaults, and a stiff setting.
MUJOCO_EQUALITY = {'defaults (solref 0.02 s, solimp 0.9 .. 0.95)': None,
                   'stiff (solref 0.005 s, solimp 0.99 .. 0.999)':
                       ((0.005, 1.0), (0.99, 0.999, 0.001, 0.5, 2.0))}


def mujoco_model(chain, plane_height=None, equality=None):
    """Return MuJoCo's model of the URDF; with ``plane_height``, the hand held on the plane."""
    import mujoco
    xml = PANDA.read_text()
    xml = re.sub(r'<visual>.*?</visual>', '', xml, flags=re.S)
    xml = re.sub(r'<collision>.*?</collision>', '', xml, flags=re.S)
    xml = re.sub(r'(<robot[^>]*>)', r'\1<mujoco><compiler fusestatic="false" '
                 r'balanceinertia="false" discardvisual="true"/></mujoco>', xml, count=1)
    spec = mujoco.MjSpec.from_string(xml)
    if plane_height is not None:
        slider = spec.worldbody.add_body(name='slider', pos=[0.0, 0.0, plane_height])
        slider.add_joint(name='slider_x', type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
        slider.add_joint(name='slider_y', type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 1, 0])
        slider.mass, slider.inertia, slider.explicitinertial = 1e-3, [1e-6] * 3, True
        spec.add_equality(type=mujoco.mjtEq.mjEQ_CONNECT, name1=TCP, name2='slider',
                          objtype=mujoco.mjtObj.mjOBJ_BODY)
    model = spec.compile()
    model.opt.timestep = DT
    model.jnt_limited[:] = False  # ours has no joint limits: the same free motion
    if plane_height is not None:
        # MuJoCo places body2's anchor where body1's is at qpos0; held at the slider's origin
        # instead, the hand's origin is the slider's: on the plane.
        eq = [i for i in range(model.neq) if model.eq_type[i] == mujoco.mjtEq.mjEQ_CONNECT][0]
        model.eq_data[eq, 0:6] = 0.0  # both anchors at the bodies' origins
        if equality is not None:
            model.eq_solref[eq], model.eq_solimp[eq] = equality
    return model


def random_states(integrator, count, rng):
    states = []
    while len(states) < count:
        q = Q0 + 0.3 * rng.standard_normal(7)
        try:
            states.append(integrator.project(q, rng.standard_normal(7)))
        except ValueError:
            continue
    return states


def step_figure(quick):
    import mujoco
    import pinocchio as pin
    from robotics2_ros.core.constrained.dynamics import constrained_acceleration
    start = time.monotonic()
    chain, model, integrator, _ = panda()
    rng = np.random.default_rng(1)
    states = random_states(integrator, 20 if quick else 50, rng)
    zero = np.zeros(7)
    oracle = chain.arm.model.copy()
    oracle.gravity.linear = np.array([0.0, 0.0, -9.81])
    data = oracle.createData()
    frame = oracle.getFrameId(TCP, pin.BODY)
    rows = model.constraint.rows

    def kkt_acceleration(q, v):
        jac = pin.computeFrameJacobian(oracle, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        pin.forwardKinematics(oracle, data, q, v, zero)
        gamma = rows @ pin.getFrameClassicalAcceleration(oracle, data, frame,
                                                         pin.LOCAL_WORLD_ALIGNED).linear
        return pin.forwardDynamics(oracle, data, q, v, zero, rows @ jac, gamma, 0.0)

    def kkt_step(q, v):
        k1 = kkt_acceleration(q, v)
        v2 = v + 0.5 * DT * k1
        k2 = kkt_acceleration(q + 0.5 * DT * v, v2)
        v3 = v + 0.5 * DT * k2
        k3 = kkt_acceleration(q + 0.5 * DT * v2, v3)
        v4 = v + DT * k3
        k4 = kkt_acceleration(q + DT * v3, v4)
        return (q + DT / 6 * (v + 2 * v2 + 2 * v3 + v4),
                v + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4))

    mj = mujoco_model(chain)
    mj_data = mujoco.MjData(mj)
    dofs = [mj.joint(name).dofadr[0] for name in chain.joint_names]

    def mujoco_steps():
        for q, v in states:
            mj_data.qpos[:] = 0.0
            mj_data.qvel[:] = 0.0
            mj_data.qpos[dofs], mj_data.qvel[dofs] = q, v
            mujoco.mj_step(mj, mj_data)
        return len(states)

    candidates = {
        'ours: RK4 step + projection': lambda: sum(
            1 for q, v in states if integrator.step(q, v, zero)),
        'ours: one acceleration': lambda: sum(
            1 for q, v in states if constrained_acceleration(model.terms(q, v), zero)),
        'Pinocchio KKT: RK4 step': lambda: sum(1 for q, v in states if kkt_step(q, v)),
        'Pinocchio KKT: one forwardDynamics': lambda: sum(
            1 for q, v in states if kkt_acceleration(q, v) is not None),
        'MuJoCo mj_step (unconstrained, Euler)': mujoco_steps,
    }
    repeats = 15 if quick else 40
    samples = interleaved_timings(candidates, repeats)
    fig = Figure(13, 'Constrained Panda step: ours, Pinocchio KKT, MuJoCo',
                 f'{len(states)} random states on the plane, zero effort, gravity; '
                 f'{repeats} interleaved repeats')
    for name, values in samples.items():
        fig.measures.append(Measure(name, 'us', [s * 1e6 for s in values]))
    ours = Measure('ours', 's', samples['ours: RK4 step + projection'])
    for other in ('Pinocchio KKT: RK4 step', 'MuJoCo mj_step (unconstrained, Euler)'):
        theirs = Measure(other, 's', samples[other])
        fig.ratios.append(Ratio(f'ours: RK4 step + projection / {other}',
                                ratio_of_medians(ours, theirs),
                                spread=paired_spread(ours.samples, theirs.samples)))
    fig.ratios.append(Ratio('ours: one acceleration / Pinocchio KKT: one forwardDynamics',
                            ratio_of_medians(Measure('a', 's', samples['ours: one acceleration']),
                                             Measure('b', 's', samples[
                                                 'Pinocchio KKT: one forwardDynamics']))))
    rtf = DT / ours.median
    fig.ratios.append(Ratio('headless real-time factor at 1 kHz (1 ms / our step)', rtf,
                            target=f'>= {RTF_TARGET:g}', met=at_least(rtf, RTF_TARGET)))
    fig.seconds = time.monotonic() - start
    return fig


def drift_figure(quick):
    import mujoco
    start = time.monotonic()
    chain, model, integrator, height = panda()
    seconds = 2.0 if quick else DRIFT_SECONDS
    steps = int(round(seconds / DT))
    q0, _ = integrator.project(Q0, np.zeros(7))
    q, v = q0, np.zeros(7)
    zero = np.zeros(7)
    ours_h = 0.0
    wall = time.perf_counter()
    for _ in range(steps):
        q, v = integrator.step(q, v, zero)
        ours_h = max(ours_h, abs(float(model.position_terms(q).residual[0])))
    ours_wall = time.perf_counter() - wall
    results = {}
    for label, equality in MUJOCO_EQUALITY.items():
        mj = mujoco_model(chain, plane_height=height, equality=equality)
        data = mujoco.MjData(mj)
        dofs = [mj.joint(name).qposadr[0] for name in chain.joint_names]
        data.qpos[dofs] = q0
        mujoco.mj_forward(mj, data)
        tcp = mj.body(TCP).id
        data.qpos[mj.joint('slider_x').qposadr[0]] = data.xpos[tcp][0]
        data.qpos[mj.joint('slider_y').qposadr[0]] = data.xpos[tcp][1]
        mujoco.mj_forward(mj, data)
        worst, wall = 0.0, time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(mj, data)
            worst = max(worst, abs(float(data.xpos[tcp][2] - height)))
        results[label] = (worst, time.perf_counter() - wall)
    fig = Figure(14, 'Constraint drift: ours against MuJoCo soft equality',
                 f'{seconds:g} s of free motion under gravity from the same state, 1 ms steps')
    fig.measures.append(Measure('ours: max |h| over the run', 'm', [ours_h]))
    fig.measures.append(Measure('ours: wall time of the run', 's', [ours_wall]))
    for label, (worst, wall) in results.items():
        fig.measures.append(Measure(f'MuJoCo connect equality, {label}: max |h|', 'm',
                                    [worst]))
        fig.measures.append(Measure(f'MuJoCo, {label}: wall time of the run', 's', [wall]))
        fig.ratios.append(Ratio(f'MuJoCo ({label}) max |h| / ours',
                                worst / max(ours_h, 1e-300)))
    fig.notes.append('MuJoCo integrates the fingers too (free, with their mimic equality); '
                     'ours locks them, as load_chain does. Joint limits are off in both.')
    fig.seconds = time.monotonic() - start
    return fig


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='fewer repeats (about 15 s)')
    parser.add_argument('--output-dir', default=str(REPO / 'output' / 'bench'),
                        help='folder for fig_constrained.md (default: %(default)s)')
    return parser.parse_args(argv)


def main(argv):
    """Run figures 13 and 14, print them and write the Markdown."""
    options = parse_args(argv)
    start = time.monotonic()
    machine = machine_info()
    out = Path(options.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = [guarded(13, 'Constrained Panda step', step_figure, options.quick),
               guarded(14, 'Constraint drift', drift_figure, options.quick)]
    machine['load average (1, 5, 15 min) at the end'] = ', '.join(
        f'{x:.2f}' for x in os.getloadavg())
    command = 'python bench/fig_constrained.py' + (' --quick' if options.quick else '')
    text = render(figures, machine, command, time.monotonic() - start,
                  'quick run' if options.quick else 'full run')
    (out / 'fig_constrained.md').write_text(text)
    print(text)
    missed = [f'{f.number}: {r.label}' for f in figures for r in f.ratios if r.met is False]
    missed += [f'{f.number}: not measured' for f in figures if f.error]
    if missed:
        print('[bench] targets missed: ' + '; '.join(missed), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
