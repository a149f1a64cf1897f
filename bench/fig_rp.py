"""Figure 2: one integration step of the RP arm on the line x = k, dt = 1 ms.

The project's RK4 step with projection drift control (``RPIntegrator``, scalar hot loop) against

* MuJoCo's ``mj_step`` with its RK4 integrator on the same robot and constraint (the MJCF is
  built below from the same parameters), and
* a numpy matrix transcription of the seed's projection formula, RK4, the same projection.

Then 600 s of simulated time under the soak scenario's RP effort, |h| checked at every step,
for the project and for MuJoCo.
"""

import math
import time

import mujoco
import numpy as np
import yaml

from common import (at_least, Figure, interleaved_timings, Measure, paired_spread,
                    Ratio, ratio_of_medians, REPO)
from robotics2_ros.core.rp_dynamics import RPArm, RPArmParams
from robotics2_ros.core.rp_integration import (
    consistent_initial_state, DEFAULT_BAUMGARTE_ALPHA, DEFAULT_BAUMGARTE_BETA, RPIntegrator,
    Stabilization)
from robotics2_ros.tools.scenario_format import load_scenario

#: Mass [kg] of the massless-in-principle carriage that carries the slot point along y.
CARRIAGE_MASS = 1e-6
#: MuJoCo constraint softness used for the comparison: the stiffest that is stable at dt
#: (time constant 2 dt, critically damped; impedance at its maximum 0.9999).
STIFF = {'solref': '{two_dt:.6g} 1', 'solimp': '0.9999 0.9999 0.001'}
#: MuJoCo's defaults for equality constraints, for the violation as shipped.
DEFAULTS = {'solref': '0.02 1', 'solimp': '0.9 0.95 0.001'}

H_TARGET = 1e-13
DEFAULT_PARAMS = {'link1_inertia': 0.5, 'link2_inertia': 0.2, 'link2_mass': 2.0,
                  'link2_com_offset': 0.3, 'line_x': 1.0, 'link1_mass': 0.0,
                  'link1_com_distance': 0.0, 'gravity': [0.0, 0.0], 'dt': 0.001,
                  'integrator': 'rk4', 'stabilization': 'projection',
                  'baumgarte_alpha': DEFAULT_BAUMGARTE_ALPHA,
                  'baumgarte_beta': DEFAULT_BAUMGARTE_BETA}


def suite_parameters():
    """Return the RP parameters of config/rp_simulator.yaml (the defaults where absent)."""
    values = dict(DEFAULT_PARAMS)
    path = REPO / 'config' / 'rp_simulator.yaml'
    if path.is_file():
        doc = yaml.safe_load(path.read_text()) or {}
        for node in doc.values():
            values.update({k: v for k, v in (node or {}).get('ros__parameters', {}).items()
                           if k in values})
    return values


def suite_integrator(p):
    """Return the core's ``(arm, integrator)`` for the parameters of ``suite_parameters``."""
    arm = RPArm(RPArmParams(p['link1_inertia'], p['link2_inertia'], p['link2_mass'],
                            p['link2_com_offset'], p['line_x'], p['link1_mass'],
                            p['link1_com_distance'], tuple(p['gravity'])))
    stabilization = Stabilization(p['stabilization'], p['baumgarte_alpha'], p['baumgarte_beta'])
    return arm, RPIntegrator(arm, p['dt'], p['integrator'], stabilization)


def mjcf(p, softness):
    """MJCF of the RP arm with its end-effector held on x = k by a connect equality.

    Hinge about z at the base, slide along the rotated x; link 2's frame is the end-effector, its
    centre of mass ``d`` behind it.  MuJoCo has no point-on-line constraint, so a carriage slides
    along y on the world line x = k (a slide joint at x = k) and a site-to-site ``connect``
    pins the end-effector to it: the x row is h(q) = q2 cos q1 - k = 0, the y row makes the
    carriage follow, the z row holds trivially.  The carriage weighs ``CARRIAGE_MASS``
    (5e-7 of m2); ``diagexact`` makes MuJoCo's constraint impedance use the exact diagonal of
    J M^-1 J^T, without which the tiny carriage mass would make the whole constraint soft.
    """
    dt = p['dt']
    m1 = p['link1_mass']
    gx, gy = p['gravity']
    # A body with a joint needs a mass in MuJoCo: a placeholder on the joint axis adds nothing.
    link1_mass, link1_pos = (m1, p['link1_com_distance']) if m1 > 0.0 else (1.0, 0.0)
    i1, i2 = max(p['link1_inertia'], 1e-12), max(p['link2_inertia'], 1e-12)
    solref = softness['solref'].format(two_dt=2.0 * dt)
    return f"""
<mujoco model="rp_arm_on_line">
  <option timestep="{dt}" integrator="RK4" gravity="{gx} {gy} 0">
    <flag contact="disable" diagexact="enable"/>
  </option>
  <worldbody>
    <body name="link1">
      <joint name="q1" type="hinge" axis="0 0 1"/>
      <inertial pos="{link1_pos} 0 0" mass="{link1_mass}" diaginertia="{i1 / 2} {i1 / 2} {i1}"/>
      <body name="link2">
        <joint name="q2" type="slide" axis="1 0 0"/>
        <inertial pos="{-p['link2_com_offset']} 0 0" mass="{p['link2_mass']}"
                  diaginertia="{i2 / 2} {i2 / 2} {i2}"/>
        <site name="ee"/>
      </body>
    </body>
    <body name="carriage" pos="{p['line_x']} 0 0">
      <joint name="slot" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="{CARRIAGE_MASS}" diaginertia="1e-9 1e-9 1e-9"/>
      <site name="slot"/>
    </body>
  </worldbody>
  <equality>
    <connect site1="ee" site2="slot" solref="{solref}" solimp="{softness['solimp']}"/>
  </equality>
</mujoco>
"""


class MujocoArm:
    """A MuJoCo model and data of the arm, with a consistent start state."""

    def __init__(self, p, softness, state0):
        self.model = mujoco.MjModel.from_xml_string(mjcf(p, softness))
        self.data = mujoco.MjData(self.model)
        self.k = p['line_x']
        self.state0 = state0

    def reset(self, u):
        q1, q2, dq1, dq2 = self.state0
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = (q1, q2, q2 * math.sin(q1))
        self.data.qvel[:] = (dq1, dq2, dq2 * math.sin(q1) + q2 * math.cos(q1) * dq1)
        self.data.qfrc_applied[:2] = u
        mujoco.mj_forward(self.model, self.data)

    def violation(self):
        return abs(self.data.qpos[1] * math.cos(self.data.qpos[0]) - self.k)


def numpy_step_factory(p):
    """Return step(x, u) of the seed's projection formula with numpy matrices, RK4, projection.

    Each evaluation builds B, c, g, A, Adot and A_B^# = B^-1 A^T (A B^-1 A^T)^-1 as arrays and
    solves B qdd = (I - A^T A_B^#T)(u - c - g) - B A_B^# Adot qdot; after the step
    q2 = k / cos q1 and qdot <- (I - A_B^# A) qdot, as the project's projection does.
    """
    inertia = p['link1_inertia'] + p['link1_mass'] * p['link1_com_distance'] ** 2
    inertia += p['link2_inertia']
    m2, d, k = p['link2_mass'], p['link2_com_offset'], p['line_x']
    moment1 = p['link1_mass'] * p['link1_com_distance']
    gx, gy = p['gravity']
    dt = p['dt']
    eye = np.eye(2)

    def matrices(q):
        q1, q2 = q
        c, s = math.cos(q1), math.sin(q1)
        b = np.array([[inertia + m2 * (q2 - d) ** 2, 0.0], [0.0, m2]])
        a = np.array([[-q2 * s, c]])
        b_inv = np.linalg.inv(b)
        a_b = b_inv @ a.T @ np.linalg.inv(a @ b_inv @ a.T)
        return b, a, a_b, c, s

    def accel(q, qd, u):
        b, a, a_b, c, s = matrices(q)
        q2 = q[1]
        m2r = m2 * (q2 - d)
        cc = np.array([2.0 * m2r * qd[0] * qd[1], -m2r * qd[0] ** 2])
        g = np.array([-(moment1 + m2r) * (gy * c - gx * s), -m2 * (gx * c + gy * s)])
        a_dot = np.array([[-qd[1] * s - q2 * c * qd[0], -s * qd[0]]])
        b_qdd = (eye - a.T @ a_b.T) @ (u - cc - g) - b @ a_b @ (a_dot @ qd)
        return np.linalg.solve(b, b_qdd)

    def step(q, qd, u):
        k1v, k1a = qd, accel(q, qd, u)
        k2v = qd + 0.5 * dt * k1a
        k2a = accel(q + 0.5 * dt * k1v, k2v, u)
        k3v = qd + 0.5 * dt * k2a
        k3a = accel(q + 0.5 * dt * k2v, k3v, u)
        k4v = qd + dt * k3a
        k4a = accel(q + dt * k3v, k4v, u)
        q = q + dt / 6.0 * (k1v + 2.0 * (k2v + k3v) + k4v)
        qd = qd + dt / 6.0 * (k1a + 2.0 * (k2a + k3a) + k4a)
        q = np.array([q[0], k / math.cos(q[0])])
        _, a, a_b, _, _ = matrices(q)
        return q, (eye - a_b @ a) @ qd

    return step


def soak_efforts(steps, dt):
    """Return the soak scenario's RP effort (tau1, f2) at the start of each step."""
    profile = load_scenario(REPO / 'config' / 'scenario_soak.yaml').parts['rp']
    return [tuple(profile.sample(i * dt)['effort']) for i in range(steps)]


def run(quick=False):
    """Measure figure 2 and return it."""
    start = time.monotonic()
    p = suite_parameters()
    dt = p['dt']
    fig = Figure(2, f'RP integration step at dt = {dt * 1e3:g} ms',
                 'Wall time per step of the constrained RP arm (I1, I2, m2, d, k of '
                 'config/rp_simulator.yaml), timed as the total over N steps / N. Project: '
                 f'`RPIntegrator(arm, dt, {p["integrator"]!r}, Stabilization('
                 f'{p["stabilization"]!r}))`, `.run(state, u, N)` (loop inside the module) and '
                 '`.step` called N times. MuJoCo: `mj_step(m, d, nstep=N)` and `mj_step` called N '
                 'times, RK4, the MJCF of `bench/fig_rp.py` (hinge + slide, the end-effector '
                 'pinned to a carriage that slides along y on x = k by a site `connect`). '
                 "Numpy: the seed's projection formula with numpy matrices, RK4, projection.")
    arm, integrator = suite_integrator(p)
    state0 = consistent_initial_state(arm, 0.3, 0.0)
    u0 = (0.5, -2.0)
    stiff = MujocoArm(p, STIFF, state0)
    n_steps = 5000 if quick else 20000
    n_numpy = max(200, n_steps // 20)
    numpy_step = numpy_step_factory(p)
    step = integrator.step
    mj_model, mj_data = stiff.model, stiff.data

    def project_run():
        integrator.run(state0, u0, n_steps)
        return n_steps

    def project_step():
        state = state0
        for _ in range(n_steps):
            state = step(state, u0)
        return n_steps

    def mujoco_nstep():
        stiff.reset(u0)
        mujoco.mj_step(mj_model, mj_data, nstep=n_steps)
        return n_steps

    def mujoco_loop():
        stiff.reset(u0)
        mj_step = mujoco.mj_step
        for _ in range(n_steps):
            mj_step(mj_model, mj_data)
        return n_steps

    def numpy_loop():
        q, qd = np.array(state0[:2]), np.array(state0[2:])
        u = np.array(u0)
        for _ in range(n_numpy):
            q, qd = numpy_step(q, qd, u)
        return n_numpy

    names = {
        'project: RPIntegrator.run': project_run,
        'project: RPIntegrator.step per step': project_step,
        'MuJoCo: mj_step(nstep=N)': mujoco_nstep,
        'MuJoCo: mj_step per step': mujoco_loop,
        'baseline: numpy transcription, RK4': numpy_loop,
    }
    samples = interleaved_timings(names, repeats=5 if quick else 9)
    measures = {name: Measure(name, 'us/step', [s * 1e6 for s in values])
                for name, values in samples.items()}
    fig.measures = list(measures.values())
    pairs = [('MuJoCo: mj_step(nstep=N)', 'project: RPIntegrator.run', '>= 1'),
             ('MuJoCo: mj_step per step', 'project: RPIntegrator.step per step', '>= 1'),
             ('baseline: numpy transcription, RK4', 'project: RPIntegrator.run', '')]
    for slower, faster, target in pairs:
        value = ratio_of_medians(measures[slower], measures[faster])
        fig.ratios.append(Ratio(f'{slower} / {faster}', value, target,
                                at_least(value, 1.0) if target else None,
                                paired_spread(measures[slower].samples,
                                              measures[faster].samples)))

    # Constraint violation over a long run under the soak scenario's effort.
    horizon = 60.0 if quick else 600.0
    steps = int(round(horizon / dt))
    efforts = soak_efforts(steps, dt)
    k = p['line_x']
    state = state0
    h_project = 0.0
    at_20s = {}
    for i, u in enumerate(efforts):
        state = step(state, u)
        h = abs(state[1] * math.cos(state[0]) - k)
        if h > h_project:
            h_project = h
        if i + 1 == int(round(20.0 / dt)):
            at_20s['project'] = state[0]
    violations = {}
    variants = {'MuJoCo (stiffest stable: solref 2 dt 1, solimp 0.9999)': STIFF}
    if not quick:
        variants['MuJoCo (default solref 0.02 1, solimp 0.9 0.95)'] = DEFAULTS
    for label, softness in variants.items():
        sim = MujocoArm(p, softness, state0)
        sim.reset(efforts[0])
        worst = 0.0
        applied, mj_step, data, model = sim.data.qfrc_applied, mujoco.mj_step, sim.data, sim.model
        for i, (tau1, f2) in enumerate(efforts):
            applied[0] = tau1
            applied[1] = f2
            mj_step(model, data)
            h = abs(data.qpos[1] * math.cos(data.qpos[0]) - k)
            if h > worst:
                worst = h
            if i + 1 == int(round(20.0 / dt)):
                at_20s.setdefault(label, data.qpos[0])
        violations[label] = worst
    fig.ratios.append(Ratio(f'project max |h| over {horizon:g} s simulated', h_project,
                            f'< {H_TARGET:g} m', h_project < H_TARGET, unit='m'))
    for label, worst in violations.items():
        fig.ratios.append(Ratio(f'{label} max |h| over {horizon:g} s simulated', worst,
                                unit='m'))
        fig.ratios.append(Ratio(f'{label} max |h| / project max |h|',
                                worst / h_project if h_project > 0 else math.inf))
    stiff_label = next(iter(variants))
    fig.notes += [
        f'Timing: N = {n_steps} steps per repeat ({n_numpy} for numpy) from q1 = 0.3 rad at '
        f'rest, u = {u0}; every repeat starts from the same state.',
        f"Violation: {horizon:g} s simulated under the soak scenario's RP effort "
        '(config/scenario_soak.yaml: tau1 = sin(2 pi 0.25 t) N m, f2 = -2 N), held over each '
        'step, |h| = |q2 cos q1 - k| after every step.',
        f'Same robot: q1 after 20 s, project {at_20s.get("project", math.nan):.6f} rad, MuJoCo '
        f'{at_20s.get(stiff_label, math.nan):.6f} rad (the MuJoCo constraint is soft and its '
        f'carriage weighs {CARRIAGE_MASS:g} kg).',
    ]
    fig.seconds = time.monotonic() - start
    return fig
