"""The numeric tables of docs/exam-notes.md, recomputed from the core and independently.

Each tagged table (``<!-- table: name -->``) is parsed; every number in it is recomputed twice,
once with ``robotics2_ros.core`` and once with a construction written here from the definitions
(numpy, complex-step and central differences, a direct KKT solve, ``numpy.linalg.pinv`` and
``numpy.linalg.lstsq``), and both must agree with the printed value to its printed precision
(half a unit of its last digit). A cell ``< x`` or ``> x`` is a bound on the absolute value.
Input tables (parameters, states, task velocities) are read from the page too, so a changed
digit in any table, or a changed result of the code, fails a test; ``test_a_changed_digit_
fails`` proves it for every digit-bearing cell. The remaining tests check the claims of the
prose in docs/: cited tests exist, paths stay inside the repository, no number outside a table.
"""

import ast
import math
from pathlib import Path
import re

import numpy as np
import pytest

from finite_differences import central_difference

from robotics2_ros.core import rp_dynamics
from robotics2_ros.core.solvers import velocity_ik
from robotics2_ros.core.arms.planar import PlanarArm
from robotics2_ros.core.rp_dynamics import RPArm, RPArmParams
from robotics2_ros.core.singularity import analyze, det_extended_jacobian_3r
from robotics2_ros.core.tasks.planar import ee_and_height_tasks, TaskStack
from robotics2_ros.core.solvers.velocity_ik import make_solver, robust_solver

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / 'docs'
NOTES = DOCS / 'exam-notes.md'
OWN_DOCS = (DOCS / 'exercises.md', NOTES)
EPS = np.finfo(float).eps
COMPLEX_STEP = 1e-30

TAG = re.compile(r'<!-- table: ([\w-]+) -->')
NUMBER = re.compile(r'[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?')


# ------------------------------------------------------------------------------ parsing
def split_row(line):
    """Return the cells of one markdown table row, stripped."""
    return [cell.strip() for cell in line.strip().strip('|').split('|')]


def parse_tables(text):
    """Return {tag: (header, rows)} for every tagged table of ``text`` (rows: lists of cells)."""
    lines = text.splitlines()
    tables = {}
    for i, line in enumerate(lines):
        match = TAG.search(line)
        if not match:
            continue
        block = []
        j = i + 1
        while j < len(lines) and lines[j].strip().startswith('|'):
            block.append(split_row(lines[j]))
            j += 1
        assert len(block) >= 3, f'table {match.group(1)} has no body'
        assert match.group(1) not in tables, f'table tag {match.group(1)} used twice'
        tables[match.group(1)] = (block[0], block[2:])
    return tables


def half_unit(token):
    """Half a unit of the last printed digit of a number token."""
    mantissa, _, exponent = token.lower().partition('e')
    decimals = len(mantissa.split('.')[1]) if '.' in mantissa else 0
    return 0.5 * 10.0 ** (int(exponent or 0) - decimals)


def assert_printed(cell, computed, what):
    """Assert that ``computed`` (scalar or sequence) is what ``cell`` prints."""
    values = np.atleast_1d(np.asarray(computed, dtype=float)).ravel()
    cell = cell.strip()
    if cell[:1] in '<>':
        tokens = NUMBER.findall(cell[1:])
        assert len(tokens) == 1, f'{what}: bound cell {cell!r}'
        bound = float(tokens[0])
        if cell[0] == '<':
            assert np.all(np.abs(values) < bound), f'{what}: printed {cell}, computed {values}'
        else:
            assert np.all(np.abs(values) > bound), f'{what}: printed {cell}, computed {values}'
        return
    tokens = NUMBER.findall(cell)
    assert len(tokens) == values.size, f'{what}: {cell!r} has {len(tokens)} numbers, ' \
                                       f'computed {values.size}'
    for token, value in zip(tokens, values):
        assert abs(value - float(token)) <= half_unit(token) * (1.0 + 1e-9), (
            f'{what}: printed {cell}, computed {value!r}')


def evaluate(cell):
    """Evaluate an input cell: numbers, tuples, ``pi`` and + - * / only."""
    def value(node):
        if isinstance(node, ast.Tuple):
            return tuple(value(e) for e in node.elts)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == 'pi':
            return math.pi
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -value(node.operand)
        if isinstance(node, ast.BinOp):
            ops = {ast.Add: float.__add__, ast.Sub: float.__sub__, ast.Mult: float.__mul__,
                   ast.Div: float.__truediv__}
            return ops[type(node.op)](value(node.left), value(node.right))
        raise ValueError(f'cannot evaluate {cell!r}')
    return value(ast.parse(cell.strip().strip('`'), mode='eval').body)


def table(tables, tag, header):
    """Return the rows of table ``tag`` after checking its header."""
    assert tag in tables, f'table {tag} is missing from {NOTES.name}'
    got_header, rows = tables[tag]
    assert tuple(got_header) == tuple(header), f'{tag}: header {got_header}'
    return rows


def labelled(tables, tag, header, labels):
    """Return {label: cells} of a table whose first column names the quantity."""
    rows = table(tables, tag, header)
    got = [row[0] for row in rows]
    assert got == list(labels), f'{tag}: rows {got} are not the checked ones {list(labels)}'
    return {row[0]: row[1:] for row in rows}


# ------------------------------------------------------- independent constructions, Ex. 2
def complex_step_jacobian(f, x):
    """Jacobian of a real-analytic f at x by complex step (exact to rounding)."""
    x = np.asarray(x, dtype=complex)
    columns = []
    for i in range(x.size):
        e = np.zeros(x.size, dtype=complex)
        e[i] = 1j * COMPLEX_STEP
        columns.append(np.imag(np.asarray(f(x + e))) / COMPLEX_STEP)
    return np.stack(columns, axis=-1)


class RPDefinitions:
    """The RP arm's model from its definitions: T from the centre of mass, h from p_ee."""

    def __init__(self, i1, i2, m2, d, k):
        self.i12, self.m2, self.d, self.k = i1 + i2, m2, d, k

    def p_c2(self, q):
        return (q[1] - self.d) * np.array([np.cos(q[0]), np.sin(q[0])])

    def h(self, q):
        return q[1] * np.cos(q[0]) - self.k

    def inertia(self, q):
        # T = 1/2 (I1 + I2) q1dot^2 + 1/2 m2 |J_c2 qdot|^2, so B = (I1 + I2) e1 e1^T + m2 J^T J.
        jac = complex_step_jacobian(self.p_c2, q)
        return np.diag([self.i12, 0.0]) + self.m2 * jac.T @ jac

    def coriolis(self, q, qdot):
        dB = central_difference(self.inertia, q, step=1e-5)  # dB[i, j, k] = dB_ij / dq_k
        gamma = 0.5 * (dB + dB.transpose(0, 2, 1) - dB.transpose(2, 1, 0))
        return np.einsum('ijk,j,k->i', gamma, qdot, qdot)

    def a(self, q):
        return complex_step_jacobian(lambda x: np.atleast_1d(self.h(x)), q)

    def a_dot(self, q, qdot):
        q, qdot = np.asarray(q, float), np.asarray(qdot, float)
        return central_difference(lambda s: self.a(q + s[0] * qdot), [0.0], step=1e-5)[..., 0]

    def printed_pinv(self, q1, q2):
        """Return the exam's last formula exactly as printed, and its denominator."""
        b11 = self.i12 + self.m2 * (q2 - self.d) ** 2
        den = (self.i12 + self.m2 * q2 ** 2
               + self.m2 * self.d * (self.d - 2 * q2) * math.cos(q1) ** 2)
        return self.m2 * b11 / den * np.array([[-q2 * math.sin(q1) / b11],
                                               [math.cos(q1) / self.m2]]), den

    def corrected_denominator(self, q1, q2):
        c2 = math.cos(q1) ** 2
        return self.m2 * q2 ** 2 + self.i12 * c2 + self.m2 * self.d * (self.d - 2 * q2) * c2


def pinv_by_definition(inertia, jac):
    """A_B^# = B^-1 A^T (A B^-1 A^T)^-1 with explicit inverses."""
    b_inv = np.linalg.inv(inertia)
    return b_inv @ jac.T @ np.linalg.inv(jac @ b_inv @ jac.T)


def projection_qddot(inertia, c, jac, jac_dot, qdot, u, pinv):
    """Solve the printed B qdd = (I - A^T (A_B^#)^T)(u - c) - B A_B^# Adot qdot for qdd."""
    rhs = (np.eye(2) - jac.T @ pinv.T) @ (u - c) - inertia @ pinv @ jac_dot @ qdot
    return np.linalg.solve(inertia, rhs)


def kkt(inertia, c, jac, jac_dot, qdot, u):
    """Solve [B A^T; A 0] (qdd, -lambda) = (u - c, -Adot qdot); return (qdd, lambda)."""
    mat = np.block([[inertia, jac.T], [jac, np.zeros((1, 1))]])
    sol = np.linalg.solve(mat, np.concatenate((u - c, -jac_dot @ qdot)))
    return sol[:2], -sol[2]


# ------------------------------------------------------- independent constructions, Ex. 1
def f1(q):
    return np.array([np.sum(np.cos(q)), np.sum(np.sin(q))])


def f2(q):
    return np.array([np.sin(q[0]) + np.sin(q[1])])


def jacobians_by_definition(q):
    """J1, J2 of the exam's tasks by complex step of f1, f2 (unit links, absolute angles)."""
    return complex_step_jacobian(f1, q), complex_step_jacobian(f2, q)


def sigma_j2p1_by_null_vector(j1, j2):
    """|J2 P1| from the null vector n = r1 x r2 of J1: J2 P1 = (J2.n / |n|^2) n^T."""
    n = np.cross(j1[0], j1[1])
    return abs(float(j2[0] @ n)) / np.linalg.norm(n)


def eq4_by_null_vector(j1, j2, v, ydot, tol):
    """Eq. (4) as J1# v + n (ydot - J2 J1# v) / (J2.n), the secondary dropped where J2 P1 = 0."""
    primary = np.linalg.pinv(j1) @ v
    n = np.cross(j1[0], j1[1])
    if sigma_j2p1_by_null_vector(j1, j2) <= tol:
        return primary
    return primary + n * float(ydot[0] - j2[0] @ primary) / float(j2[0] @ n)


def eq4_literally(j1, j2, v, ydot):
    """Eq. (4) transcribed with numpy.linalg.pinv, nothing added."""
    j1p = np.linalg.pinv(j1)
    p1 = np.eye(3) - j1p @ j1
    return j1p @ v + np.linalg.pinv(j2 @ p1) @ (ydot - j2 @ j1p @ v)


def alpha_form_by_definition(j1, j2, v, ydot, tol):
    """Evaluate the printed alpha form; alpha = 0 where J2 P1 J2^T <= tol^2 (0/0 there)."""
    j1p = np.linalg.pinv(j1)
    p1 = np.eye(3) - j1p @ j1
    den = float(j2[0] @ p1 @ j2[0])
    alpha = float(ydot[0] - j2[0] @ j1p @ v) / den if den > tol * tol else 0.0
    return j1p @ v + alpha * p1 @ j2[0]


def robust_by_definition(j1, j2, v, ydot, consts):
    """Damped least squares on J2 P1 with lambda^2 = lmax^2 (1 - (sigma / sigma0)^2)."""
    s1 = np.linalg.svd(j1, compute_uv=False).min()
    assert s1 > consts['primary_threshold'], 'the primary level is undamped in these cases'
    j1p = np.linalg.pinv(j1)
    primary = j1p @ v
    m = j2 @ (np.eye(3) - j1p @ j1)
    sigma = float(np.linalg.norm(m))
    lam2 = 0.0
    if sigma < consts['threshold']:
        lam2 = consts['max_damping'] ** 2 * (1.0 - (sigma / consts['threshold']) ** 2)
    gain = m.T @ np.linalg.inv(m @ m.T + lam2 * np.eye(1))
    return primary + gain @ (ydot - j2 @ primary)


def speed(qdot):
    return float(np.max(np.abs(qdot)))


def primary_error(j1, qdot, v):
    return float(np.max(np.abs(j1 @ qdot - v)))


ARM = PlanarArm()
STACK = TaskStack(ARM, ee_and_height_tasks(ARM))


def core_jacobians(q):
    j1, j2 = STACK.jacobians(np.asarray(q, dtype=float))
    jd1, jd2 = jacobians_by_definition(q)
    np.testing.assert_allclose(j1, jd1, atol=1e-15)
    np.testing.assert_allclose(j2, jd2, atol=1e-15)
    return j1, j2


# ------------------------------------------------------------------------------ checkers
def check_constants(tables):
    rows = labelled(tables, 'constants', ('constant', 'value', 'meaning'), CONSTANT_LABELS)
    solver = robust_solver()
    actual = {
        '`rp_dynamics.Q1_DOMAIN_MARGIN`': rp_dynamics.Q1_DOMAIN_MARGIN,
        '`velocity_ik.DEFAULT_RANK_TOLERANCE`': velocity_ik.DEFAULT_RANK_TOLERANCE,
        '`robust_solver` `threshold`': solver.damping.threshold,
        '`robust_solver` `max_damping`': solver.damping.max_damping,
        '`robust_solver` `primary_threshold`': solver.primary_damping.threshold,
        '`robust_solver` `primary_max_damping`': solver.primary_damping.max_damping,
    }
    for label, (value, _) in rows.items():
        # A constant is quoted exactly, not rounded.
        assert evaluate(value) == actual[label], f'{label}: printed {value}, code {actual[label]}'
    # The domain margin is the one the model enforces, not only a named number.
    arm = RPArm(RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0))
    margin = float(evaluate(rows['`rp_dynamics.Q1_DOMAIN_MARGIN`'][0]))
    arm.check_domain((0.5 * math.pi - 1.01 * margin, 1.0))
    with pytest.raises(rp_dynamics.ConstraintDomainError):
        arm.check_domain((0.5 * math.pi - 0.99 * margin, 1.0))


CONSTANT_LABELS = ('`rp_dynamics.Q1_DOMAIN_MARGIN`', '`velocity_ik.DEFAULT_RANK_TOLERANCE`',
                   '`robust_solver` `threshold`', '`robust_solver` `max_damping`',
                   '`robust_solver` `primary_threshold`', '`robust_solver` `primary_max_damping`')


def constants(tables):
    rows = {row[0]: row[1] for row in tables['constants'][1]}
    return {
        'rank_tolerance': evaluate(rows['`velocity_ik.DEFAULT_RANK_TOLERANCE`']),
        'threshold': evaluate(rows['`robust_solver` `threshold`']),
        'max_damping': evaluate(rows['`robust_solver` `max_damping`']),
        'primary_threshold': evaluate(rows['`robust_solver` `primary_threshold`']),
    }


RP_INPUT_UNITS = {'`I1`': 'kg m^2', '`I2`': 'kg m^2', '`m2`': 'kg', '`d`': 'm', '`k`': 'm',
                  '`q1`': 'rad', '`q1dot`': 'rad/s', '`u`': '(N m, N)'}


def rp_inputs(tables):
    rows = table(tables, 'rp-inputs', ('quantity', 'symbol', 'value', 'unit'))
    assert {row[1]: row[3] for row in rows} == RP_INPUT_UNITS
    values = {row[1].strip('`'): evaluate(row[2]) for row in rows}
    params = RPArmParams(link1_inertia=values['I1'], link2_inertia=values['I2'],
                         link2_mass=values['m2'], link2_com_offset=values['d'],
                         line_x=values['k'])
    model = RPDefinitions(values['I1'], values['I2'], values['m2'], values['d'], values['k'])
    return RPArm(params), model, values


def rp_state(tables):
    """Return the state on the constraint, from the core and from h = 0, A qdot = 0."""
    arm, model, values = rp_inputs(tables)
    q, qdot = arm.consistent_state(values['q1'], values['q1dot'])
    # h is affine in q2: one secant step solves h = 0 exactly.
    h0, h1 = model.h((values['q1'], 0.0)), model.h((values['q1'], 1.0))
    q2 = -h0 / (h1 - h0)
    a = model.a((values['q1'], q2))[0]
    independent_q = np.array([values['q1'], q2])
    independent_qdot = np.array([values['q1dot'], -a[0] * values['q1dot'] / a[1]])
    np.testing.assert_allclose(q, independent_q, rtol=1e-14)
    np.testing.assert_allclose(qdot, independent_qdot, rtol=1e-13)
    return arm, model, values, q, qdot


def check_rp_state(tables):
    _, _, _, q, qdot = rp_state(tables)
    rows = labelled(tables, 'rp-state', ('quantity', 'value'),
                    ('`q2 = k / cos q1` [m]', '`q2dot = q2 tan q1 q1dot` [m/s]'))
    assert_printed(rows['`q2 = k / cos q1` [m]'][0], q[1], 'q2')
    assert_printed(rows['`q2dot = q2 tan q1 q1dot` [m/s]'][0], qdot[1], 'q2dot')


RP_PINV_ROWS = ('denominator', '`A_B^#`', '`A A_B^#` (must be 1)',
                '`A qdd + Adot qdot` [m/s^2] with this `A_B^#` in the projection formula '
                '(must be 0)')


def check_rp_pinv(tables):
    arm, model, values, q, qdot = rp_state(tables)
    rows = labelled(tables, 'rp-pinv',
                    ('quantity', 'printed formula', 'definition (and corrected form)'),
                    RP_PINV_ROWS)
    q1, q2 = q
    u = np.asarray(values['u'])
    # Independent matrices (definitions) and the core's, which must agree with them.
    inertia, jac = model.inertia(q), model.a(q)
    c, jac_dot = model.coriolis(q, qdot), model.a_dot(q, qdot)
    core = (arm.inertia_matrix(q), arm.coriolis_centrifugal(q, qdot),
            arm.constraint_jacobian(q), arm.constraint_jacobian_dot(q, qdot))
    np.testing.assert_allclose(core[0], inertia, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(core[1], c, rtol=1e-8)
    np.testing.assert_allclose(core[2], jac, rtol=1e-14)
    np.testing.assert_allclose(core[3], jac_dot, rtol=1e-8)

    printed, den_printed = model.printed_pinv(q1, q2)
    definition = pinv_by_definition(inertia, jac)
    core_pinv = arm.weighted_pseudoinverse(q)
    b11 = inertia[0, 0]
    # A_B^#[1] = m2 b11 / den * cos q1 / m2, so den = b11 cos q1 / A_B^#[1].
    den_definition = model.m2 * b11 * (jac @ np.linalg.inv(inertia) @ jac.T)[0, 0]
    den_core = core[0][0, 0] * math.cos(q1) / core_pinv[1, 0]

    printed_cell, definition_cell = rows['denominator']
    assert_printed(printed_cell, den_printed, 'printed denominator')
    for value in (den_definition, model.corrected_denominator(q1, q2), den_core):
        assert_printed(definition_cell, value, 'denominator of the definition')

    printed_cell, definition_cell = rows['`A_B^#`']
    assert_printed(printed_cell, printed, 'printed A_B^#')
    for value in (definition, core_pinv):
        assert_printed(definition_cell, value, 'A_B^# by definition')

    printed_cell, definition_cell = rows['`A A_B^#` (must be 1)']
    for a in (jac, core[2]):
        assert_printed(printed_cell, a @ printed, 'A times the printed A_B^#')
    assert_printed(definition_cell, jac @ definition, 'A A_B^# by definition')
    assert_printed(definition_cell, core[2] @ core_pinv, 'A A_B^# of the core')

    printed_cell, definition_cell = rows[RP_PINV_ROWS[3]]
    for b, cc, a, ad in ((inertia, c, jac, jac_dot), core):
        qdd = projection_qddot(b, cc, a, ad, qdot, u, printed)
        assert_printed(printed_cell, a @ qdd + ad @ qdot, 'residual with the printed A_B^#')
    qdd_kkt, _ = kkt(inertia, c, jac, jac_dot, qdot, u)
    assert_printed(definition_cell, jac @ qdd_kkt + jac_dot @ qdot, 'KKT residual')
    qdd_core = arm.constrained_dynamics(q, qdot, u).qddot
    assert_printed(definition_cell, core[2] @ qdd_core + core[3] @ qdot, 'core residual')


def check_rp_gap(tables):
    arm, model, values, q, _ = rp_state(tables)
    rows = labelled(tables, 'rp-gap', ('quantity', 'value'),
                    ('`den_printed - den_definition`', '`(I1 + I2) sin^2 q1`'))
    _, den_printed = model.printed_pinv(*q)
    inertia, jac = model.inertia(q), model.a(q)
    den_definition = model.m2 * inertia[0, 0] * (jac @ np.linalg.inv(inertia) @ jac.T)[0, 0]
    den_core = (arm.inertia_matrix(q)[0, 0] * math.cos(q[0])
                / arm.weighted_pseudoinverse(q)[1, 0])
    for den in (den_definition, den_core):
        assert_printed(rows['`den_printed - den_definition`'][0], den_printed - den,
                       'gap of the denominators')
    assert_printed(rows['`(I1 + I2) sin^2 q1`'][0],
                   (values['I1'] + values['I2']) * math.sin(q[0]) ** 2, '(I1 + I2) sin^2 q1')


def check_rp_dynamics(tables):
    arm, model, values, q, qdot = rp_state(tables)
    rows = labelled(tables, 'rp-dynamics', ('quantity', 'value'),
                    ('`qdd = (q1dd [rad/s^2], q2dd [m/s^2])`',
                     '`lambda` [N], the force of the line on the end-effector along `x0`'))
    u = np.asarray(values['u'])
    qdd_kkt, lam_kkt = kkt(model.inertia(q), model.coriolis(q, qdot), model.a(q),
                           model.a_dot(q, qdot), qdot, u)
    result = arm.constrained_dynamics(q, qdot, u)
    scalar = arm.acceleration(*q, *qdot, *u)
    qdd_cell, lam_cell = (cells[0] for cells in rows.values())
    for qdd, what in ((qdd_kkt, 'KKT'), (result.qddot, 'projection'), (scalar[:2], 'scalar')):
        assert_printed(qdd_cell, qdd, f'qdd ({what})')
    for lam, what in ((lam_kkt, 'KKT'), (result.multiplier, 'projection'),
                      (scalar[2], 'scalar')):
        assert_printed(lam_cell, lam, f'lambda ({what})')
    assert_printed(lam_cell, result.cartesian_force[0], 'Cartesian force of the line')


def task_velocities(tables):
    rows = labelled(tables, '3r-inputs', ('quantity', 'value'),
                    ('`v` [m/s], desired end-effector velocity',
                     '`ydot` [m/s], desired rate of `y_a`'))
    v, ydot = (evaluate(cells[0]) for cells in rows.values())
    return np.asarray(v), np.atleast_1d(ydot)


def independent_flags(j1, j2, q, tol):
    """Return the flags from the definitions: ranks of J1, J2, J_E, the exam's two cases."""
    ee = np.linalg.matrix_rank(j1, tol=tol) < 2
    height = np.linalg.norm(j2) <= tol
    extended = np.linalg.matrix_rank(np.vstack((j1, j2)), tol=tol) < 3
    algorithmic = extended and not ee and not height
    case = 0
    if algorithmic:
        case = (abs(math.cos(q[2])) < math.sqrt(tol)) + 2 * (abs(math.sin(q[1] - q[0]))
                                                              < math.sqrt(tol))
    return (int(ee), int(height), int(extended), int(algorithmic), case)


def check_case1_example(tables):
    rows = table(tables, '3r-case1-example',
                 ('q [rad]', 'J2 [m/rad]', 'sigma_min(J1) [m/rad]', 'abs(det J_E)', 'flags'))
    tol = constants(tables)['rank_tolerance']
    for q_cell, j2_cell, sigma_cell, det_cell, flags_cell in rows:
        q = np.asarray(evaluate(q_cell))
        j1, j2 = core_jacobians(q)
        jd1, jd2 = jacobians_by_definition(q)
        report = analyze(j1, j2, q)
        for jac in (j2, jd2):
            assert_printed(j2_cell, jac, 'J2')
        assert_printed(sigma_cell, report.sigma_min_j1, 'sigma_min(J1), core')
        assert_printed(sigma_cell, np.linalg.svd(jd1, compute_uv=False).min(), 'sigma_min(J1)')
        for det in (report.det_je, det_extended_jacobian_3r(q),
                    np.linalg.det(np.vstack((jd1, jd2)))):
            assert_printed(det_cell, det, 'det J_E')
        assert_printed(flags_cell, report.flags(), 'flags, core')
        assert_printed(flags_cell, independent_flags(jd1, jd2, q, tol), 'flags, definitions')


NEAR_SINGULAR_HEADER = (
    'delta [rad]', 'sigma(J2 P1) [m/rad]', 'extended', 'primary error, extended', 'eq. (4)',
    'alpha form', 'robust', 'primary error / max(1, speed), eq. (4), alpha, robust',
    'eq. (4) with `numpy.linalg.pinv`')


def check_near_singular(tables):
    rows = table(tables, '3r-near-singular', NEAR_SINGULAR_HEADER)
    v, ydot = task_velocities(tables)
    consts = constants(tables)
    tol = consts['rank_tolerance']
    for cells in rows:
        delta = evaluate(cells[0])
        q = np.array([0.3, 1.1, 0.5 * math.pi + delta])
        j1, j2 = core_jacobians(q)
        jd1, jd2 = jacobians_by_definition(q)
        x = np.concatenate((v, ydot))
        core = {name: make_solver(name).solve([j1, j2], [v, ydot]).qdot
                for name in ('extended', 'task_priority', 'task_priority_alpha', 'robust')}
        extended = np.linalg.lstsq(np.vstack((jd1, jd2)), x, rcond=1e-12)[0]
        eq4 = eq4_by_null_vector(jd1, jd2, v, ydot, tol)
        alpha = alpha_form_by_definition(jd1, jd2, v, ydot, tol)
        robust = robust_by_definition(jd1, jd2, v, ydot, consts)
        where = f'delta = {cells[0]}'

        assert_printed(cells[1], analyze(j1, j2, q).sigma_j2p1, f'sigma(J2 P1), core, {where}')
        assert_printed(cells[1], sigma_j2p1_by_null_vector(jd1, jd2), f'sigma(J2 P1), {where}')
        for qdot in (core['extended'], extended):
            assert_printed(cells[2], speed(qdot), f'extended speed, {where}')
        assert_printed(cells[3], primary_error(j1, core['extended'], v), f'extended, {where}')
        assert_printed(cells[3], primary_error(jd1, extended, v), f'lstsq, {where}')
        for qdot in (core['task_priority'], eq4):
            assert_printed(cells[4], speed(qdot), f'eq. (4) speed, {where}')
        for qdot in (core['task_priority_alpha'], alpha):
            assert_printed(cells[5], speed(qdot), f'alpha form speed, {where}')
        for qdot in (core['robust'], robust):
            assert_printed(cells[6], speed(qdot), f'robust speed, {where}')
        for name in ('task_priority', 'task_priority_alpha', 'robust'):
            qdot = core[name]
            assert_printed(cells[7], primary_error(j1, qdot, v) / max(1.0, speed(qdot)),
                           f'{name} primary error, {where}')
        assert_printed(cells[7], primary_error(jd1, eq4, v) / max(1.0, speed(eq4)),
                       f'eq. (4) by the null vector, primary error, {where}')
        assert_printed(cells[8], speed(eq4_literally(jd1, jd2, v, ydot)),
                       f'literal eq. (4) speed, {where}')


ROUNDING_HEADER = (
    'q [rad]', 'sigma(J2 P1) [m/rad]', 'eps abs(e) / sigma^2 [m/s]',
    'primary error, eq. (4) with `numpy.linalg.pinv` [m/s]', 'primary error / speed, solvers')


def check_rounding(tables):
    rows = table(tables, '3r-rounding', ROUNDING_HEADER)
    v, ydot = task_velocities(tables)
    for cells in rows:
        q = np.asarray(evaluate(cells[0]))
        where = f'q = {cells[0]}'
        j1, j2 = core_jacobians(q)
        jd1, jd2 = jacobians_by_definition(q)
        sol = make_solver('task_priority').solve([j1, j2], [v, ydot])
        sigma_core = analyze(j1, j2, q).sigma_j2p1
        sigma = sigma_j2p1_by_null_vector(jd1, jd2)
        assert_printed(cells[1], sigma_core, f'sigma, core, {where}')
        assert_printed(cells[1], sigma, f'sigma, {where}')
        e_core = float(ydot[0] - j2[0] @ sol.contributions[0])
        e = float(ydot[0] - jd2[0] @ np.linalg.pinv(jd1) @ v)
        predicted = EPS * abs(e) / sigma ** 2
        assert_printed(cells[2], EPS * abs(e_core) / sigma_core ** 2, f'predicted leak, core, '
                                                                     f'{where}')
        assert_printed(cells[2], predicted, f'predicted leak, {where}')
        leak = primary_error(jd1, eq4_literally(jd1, jd2, v, ydot), v)
        assert_printed(cells[3], leak, f'literal leak, {where}')
        assert 1e-2 < leak / predicted < 1e2, f'{where}: leak {leak} vs predicted {predicted}'
        for name in ('task_priority', 'task_priority_alpha'):
            qdot = make_solver(name).solve([j1, j2], [v, ydot]).qdot
            assert_printed(cells[4], primary_error(j1, qdot, v) / speed(qdot),
                           f'{name}, {where}')


CHECKERS = {
    'constants': check_constants,
    'rp-inputs': rp_inputs,
    'rp-state': check_rp_state,
    'rp-pinv': check_rp_pinv,
    'rp-gap': check_rp_gap,
    'rp-dynamics': check_rp_dynamics,
    '3r-inputs': task_velocities,
    '3r-case1-example': check_case1_example,
    '3r-near-singular': check_near_singular,
    '3r-rounding': check_rounding,
}

#: Columns whose cells are numbers (or numeric inputs); the others are labels checked verbatim.
NUMERIC_COLUMNS = {
    'constants': (1,), 'rp-inputs': (2,), 'rp-state': (1,), 'rp-pinv': (1, 2), 'rp-gap': (1,),
    'rp-dynamics': (1,), '3r-inputs': (1,), '3r-case1-example': (0, 1, 2, 3, 4),
    '3r-near-singular': tuple(range(9)), '3r-rounding': tuple(range(5)),
}


def run_all(tables):
    for checker in CHECKERS.values():
        checker(tables)


# --------------------------------------------------------------------------------- tests
@pytest.fixture(scope='module')
def tables():
    return parse_tables(NOTES.read_text())


def test_every_tagged_table_has_a_checker_and_every_checker_a_table(tables):
    assert set(tables) == set(CHECKERS) == set(NUMERIC_COLUMNS)


@pytest.mark.parametrize('tag', sorted(CHECKERS))
def test_table_is_what_the_core_and_the_definitions_compute(tables, tag):
    CHECKERS[tag](tables)


def mutations(tables):
    """Yield (description, tables) with one digit of one numeric cell changed (+1 mod 10)."""
    for tag, (header, rows) in tables.items():
        for r, row in enumerate(rows):
            for col in NUMERIC_COLUMNS[tag]:
                cell = row[col]
                if cell[:1] in '<>':
                    continue  # a bound that is loosened still holds; bounds are checked above
                for match in NUMBER.finditer(cell):
                    mantissa = match.group().lower().split('e')[0]
                    pos = match.start() + len(mantissa.rstrip('.')) - 1
                    digit = str((int(cell[pos]) + 1) % 10)
                    changed = cell[:pos] + digit + cell[pos + 1:]
                    new_rows = [list(x) for x in rows]
                    new_rows[r][col] = changed
                    mutated = dict(tables)
                    mutated[tag] = (header, new_rows)
                    yield f'{tag} row {r} column {col}: {cell!r} -> {changed!r}', mutated


def test_a_changed_digit_fails(tables):
    run_all(tables)  # the page as written passes, so each failure below is the mutation's
    count = 0
    for description, mutated in mutations(tables):
        count += 1
        try:
            run_all(mutated)
        except AssertionError:
            continue
        pytest.fail(f'the tables still pass with {description}')
    assert count > 80  # every numeric cell of the page was mutated at least once


# ------------------------------------------------------ claims of exercises.md, with tests
def jacobians_for_lengths(lengths, q):
    """Return J1, J2 for any link lengths by complex step of the tip position and height."""
    def tip(x):
        return np.array([lengths @ np.cos(x), lengths @ np.sin(x)])

    def height(x):
        return np.array([lengths[:2] @ np.sin(x[:2])])
    return complex_step_jacobian(tip, q), complex_step_jacobian(height, q)


def test_det_extended_jacobian_for_any_link_lengths():
    rng = np.random.default_rng(1)
    for _ in range(200):
        lengths = rng.uniform(0.1, 3.0, 3)
        q = rng.uniform(-math.pi, math.pi, 3)
        arm = PlanarArm(tuple(lengths))
        j1, j2 = TaskStack(arm, ee_and_height_tasks(arm)).jacobians(q)
        tip, height = jacobians_for_lengths(lengths, q)
        formula = -np.prod(lengths) * math.cos(q[2]) * math.sin(q[1] - q[0])
        assert np.linalg.det(np.vstack((tip, height))) == pytest.approx(formula, abs=1e-12)
        assert np.linalg.det(np.vstack((j1, j2))) == pytest.approx(formula, abs=1e-12)
        if np.allclose(lengths, 1.0):
            assert det_extended_jacobian_3r(q) == pytest.approx(formula, abs=1e-12)


def test_gram_identity_links_det_je_and_j2_p1():
    rng = np.random.default_rng(2)
    for _ in range(200):
        lengths = rng.uniform(0.1, 3.0, 3)
        q = rng.uniform(-math.pi, math.pi, 3)
        tip, height = jacobians_for_lengths(lengths, q)
        p1 = np.eye(3) - np.linalg.pinv(tip) @ tip
        lhs = abs(np.linalg.det(np.vstack((tip, height))))
        rhs = math.sqrt(np.linalg.det(tip @ tip.T)) * np.linalg.norm(height @ p1)
        assert lhs == pytest.approx(rhs, rel=1e-9, abs=1e-12)
        arm = PlanarArm(tuple(lengths))
        report = analyze(*TaskStack(arm, ee_and_height_tasks(arm)).jacobians(q), q)
        assert abs(report.det_je) == pytest.approx(rhs, rel=1e-9, abs=1e-12)
        assert report.sigma_j2p1 == pytest.approx(np.linalg.norm(height @ p1), abs=1e-12)


def test_alpha_form_is_eq4_because_j2_p1_is_a_row():
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = rng.uniform(-math.pi, math.pi, 3)
        jd1, jd2 = jacobians_by_definition(q)
        if np.linalg.svd(jd1, compute_uv=False).min() < 1e-2 or \
                sigma_j2p1_by_null_vector(jd1, jd2) < 1e-2:
            continue
        v, ydot = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 1)
        literal = eq4_literally(jd1, jd2, v, ydot)
        np.testing.assert_allclose(alpha_form_by_definition(jd1, jd2, v, ydot, 1e-9), literal,
                                   atol=1e-10)
        # Where J_E is invertible eq. (4) is J_E^-1 (v, ydot).
        np.testing.assert_allclose(np.linalg.solve(np.vstack((jd1, jd2)),
                                                   np.concatenate((v, ydot))), literal,
                                   atol=1e-10)


# ------------------------------------------------------------------- the prose of docs/
TEST_NAME = re.compile(r'`(test_\w+)`')
ALLOWED_PROSE_NUMBERS = {'1', '2', '3', '4', '9', '2013'}  # exercise and eq. numbers, the date


def test_every_cited_test_exists():
    defined = set()
    for path in (REPO / 'test').glob('test_*.py'):
        defined |= set(re.findall(r'^def (test_\w+)\(', path.read_text(), re.M))
    for doc in OWN_DOCS:
        cited = set(TEST_NAME.findall(doc.read_text()))
        assert cited <= defined, f'{doc.name} cites missing tests {sorted(cited - defined)}'


def prose_numbers(text):
    """Numbers of the prose: outside tables, code blocks, code spans and table tags."""
    prose = []
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith('|') or stripped.startswith('<!--'):
            continue
        if len(line) - len(line.lstrip(' ')) >= 4:
            continue  # indented code block
        prose.append(line)
    # Code spans may wrap across lines.
    found = NUMBER.findall(re.sub(r'`[^`]*`', '', '\n'.join(prose)))
    return [token.lstrip('+-').rstrip('.') for token in found]


@pytest.mark.parametrize('doc', OWN_DOCS, ids=lambda p: p.name)
def test_prose_holds_no_number_outside_a_checked_table(doc):
    numbers = set(prose_numbers(doc.read_text()))
    assert numbers <= ALLOWED_PROSE_NUMBERS, (
        f'{doc.name}: numbers {sorted(numbers - ALLOWED_PROSE_NUMBERS)} belong in a checked '
        'table (or a formula)')


@pytest.mark.parametrize('doc', sorted(DOCS.glob('*.md')), ids=lambda p: p.name)
def test_docs_point_only_inside_the_repository(doc):
    text = doc.read_text()
    assert 'shared/' not in text and '../' not in text, f'{doc.name} points outside the repo'
    for target in re.findall(r'\]\(([^)#]+)', text):
        if not re.match(r'[a-z]+://', target):
            assert (doc.parent / target).exists(), f'{doc.name}: broken link {target}'
    for path in re.findall(r'`((?:docs|test|robotics2_ros|scripts|config|launch)/[\w./-]+)`',
                           text):
        assert (REPO / path).exists(), f'{doc.name}: {path} does not exist'


@pytest.mark.parametrize('doc', OWN_DOCS, ids=lambda p: p.name)
def test_the_document_is_called_the_exam_not_the_seed(doc):
    text = TEST_NAME.sub('', doc.read_text())  # test names are the tests' business
    assert 'seed' not in text.lower()
