"""Tests of robotics2_ros.core.codegen: generated code is the source's arithmetic, bit for bit.

The oracle is the source itself: the formula functions of ``rp_dynamics`` and the schemes of
``rp_integration`` are plain Python, so calling them directly (no generator involved) gives the
numbers the generated kernels and the generated integrator loop must reproduce exactly, signed
zeros included (compared through ``repr``). The generator's own rules (printing with Python's
precedence, the IEEE-exact simplifications, common subexpressions, dead code, constant
conditions, refused sources) are checked on small functions written here.
"""

from collections import namedtuple
import functools
import math
import random

import pytest

from robotics2_ros.core import codegen, rp_integration
from robotics2_ros.core.rp_dynamics import (
    ConstraintDomainError, Q1_LIMIT, RPArm, RPArmParams, Stabilization)
from robotics2_ros.core.rp_integration import INTEGRATORS, RPIntegrator, STABILIZATION_MODES

PARAMS = [
    RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0),                                  # the seed's
    RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0, 1.5, 0.2, (0.0, -9.81)),          # vertical plane
    RPArmParams(0.0, 0.3, 1.0, -0.4, 0.7, 0.0, 0.0, (3.0, 0.0)),
    RPArmParams(1.3, 0.0, 4.5, 0.0, 2.5, 2.0, -0.3, (-4.0, 6.0)),
]


def same(a, b):
    """Bit for bit: repr tells -0.0 from 0.0 (and every float round-trips through it)."""
    return repr(a) == repr(b)


def random_states(rng, n):
    for _ in range(n):
        yield (rng.uniform(-1.4, 1.4), rng.uniform(0.05, 4.0), rng.uniform(-5.0, 5.0),
               rng.uniform(-5.0, 5.0), rng.uniform(-50.0, 50.0), rng.uniform(-50.0, 50.0))


# ------------------------------------------------- the RP model, against its own source
@pytest.mark.parametrize('params', PARAMS)
def test_generated_kernels_return_what_the_source_functions_return(params):
    arm = RPArm(params)
    rng = random.Random(1)
    baumgarte = Stabilization('baumgarte', 7.0, 3.0)
    kernels = [(arm.acceleration_kernel(), arm.acceleration_source()),
               (arm.acceleration_kernel(baumgarte), arm.acceleration_source(baumgarte))]
    project, project_source = arm.projection_kernel(), arm.projection_source()
    for q1, q2, dq1, dq2, tau1, f2 in random_states(rng, 300):
        for kernel, source in kernels:
            assert same(kernel(q1, q2, dq1, dq2, tau1, f2), source(q1, q2, dq1, dq2, tau1, f2))
        assert same(project(q1, dq1, dq2), project_source(q1, dq1, dq2))
        assert same(tuple(arm.terms(q1, q2, dq1, dq2)),
                    tuple(arm._terms_at((q1, q2), (dq1, dq2))))


def reference_run(arm, dt, integrator, stabilization, state, u, n_steps):
    """Run the integrator loop written out in plain Python over the source functions."""
    scheme = rp_integration._SCHEMES[integrator]
    acceleration = arm.acceleration_source(stabilization)
    project = arm.projection_source()
    q1, q2, dq1, dq2 = state
    for _ in range(n_steps):
        n1, n2, n3, n4 = scheme(q1, q2, dq1, dq2, *u, acceleration, dt)
        if not (abs(n1) <= Q1_LIMIT and 0.0 < n2 < math.inf and abs(n3) < math.inf
                and abs(n4) < math.inf):
            raise ConstraintDomainError('left the domain')
        if stabilization.mode == 'projection':
            n1, n2, n3, n4 = project(n1, n3, n4)
        q1, q2, dq1, dq2 = n1, n2, n3, n4
    return q1, q2, dq1, dq2


@pytest.mark.parametrize('integrator', INTEGRATORS)
@pytest.mark.parametrize('mode', STABILIZATION_MODES)
@pytest.mark.parametrize('params', PARAMS[:2])
def test_the_generated_loop_is_the_plain_python_loop_over_the_sources(params, mode, integrator):
    arm = RPArm(params)
    stabilization = Stabilization(mode)
    sim = RPIntegrator(arm, 1e-3, integrator, stabilization)
    state = arm.consistent_state(0.3, 0.5)
    state = tuple(float(v) for v in (*state[0], *state[1]))
    for u in [(0.0, 0.0), (0.7, -1.3), (-2.0, 0.4)]:
        expected = reference_run(arm, 1e-3, integrator, stabilization, state, u, 300)
        assert same(sim.run(state, u, 300), expected)
        state = expected


def test_a_domain_error_comes_from_the_same_step_as_in_the_plain_loop():
    arm = RPArm(PARAMS[0])
    sim = RPIntegrator(arm, 1e-3)
    q, qdot = arm.consistent_state(0.3, 0.5)
    start = (*q.tolist(), *qdot.tolist())
    u = (7e6, 0.0)  # a torque that throws the arm past the singular line in a few steps
    state, steps = start, 0
    with pytest.raises(ConstraintDomainError):
        while steps < 100:
            state = reference_run(arm, 1e-3, 'rk4', Stabilization(), state, u, 1)
            steps += 1
    assert 0 < steps < 100
    assert same(sim.run(start, u, steps), state)
    with pytest.raises(ConstraintDomainError, match='outside the domain'):
        sim.run(start, u, steps + 1)


def test_the_zero_gravity_terms_are_not_computed_and_are_exactly_zero():
    arm = RPArm(PARAMS[0])
    source = arm.acceleration_kernel().__doc__
    assert '0.0 *' not in source and '* 0.0' not in source
    assert same(arm.gravity_vector((0.3, 1.2)).tolist(), [0.0, 0.0])
    # With gravity (0, -9.81) the terms are there, with their sign moved into the sums.
    with_gravity = RPArm(PARAMS[1]).acceleration_kernel().__doc__
    assert '9.81' in with_gravity
    assert with_gravity.count('\n') > source.count('\n') or len(with_gravity) > len(source)


def test_one_cos_and_one_sin_per_rk4_stage_the_projection_sharing_the_first_stages():
    source = RPIntegrator(RPArm(PARAMS[0]), 1e-3)._run.__doc__
    loop = source[source.index('for _ in range'):source.index('    except ')]
    body = loop[:loop.index('\n        if not')]  # the steps after the first one
    # 4 stages; the projection's cos(q1) and sin(q1) (it needs them for q2 = k / cos q1 and A)
    # are those of the next step's first stage.
    assert body.count('cos(') == 4
    assert body.count('sin(') == 4


# ---------------------------------------------------------------- the generator itself
Bundle = namedtuple('Bundle', ('a', 'b', 'flag'))


def _precedence(a, b, c, d, e, f, g, h, i, j, k, l, m, n, o, r, s, t, u, v, w):  # noqa: E741
    # Each expression has variables of its own: a shared subexpression would be computed once
    # into a name, and a name needs no parentheses.
    return ((-a) ** b, -c ** d, e - (f - g), h - i - j, k / (l * m), n ** o ** r,
            (s ** t) ** u, v * -w)


def _grouping(x, y):
    return -(x + y), x ** -y, 2.0 ** -x


def test_printing_keeps_pythons_precedence_and_grouping():
    generated = codegen.compile_function(_precedence)
    rng = random.Random(2)
    for _ in range(20):
        values = [rng.uniform(0.5, 2.0) for _ in range(21)]
        assert same(generated(*values), _precedence(*values))
    generated = codegen.compile_function(_grouping)
    for x, y in [(2.0, 3.0), (1.5, -2.0), (0.7, 0.3)]:
        assert same(generated(x, y), _grouping(x, y))


def _negative_constants(x, p):
    return p.a ** x, x ** p.a, x - p.a, -p.a * x


def test_negative_constants_keep_their_grouping():
    source = functools.partial(_negative_constants, p=Bundle(-0.3, 2.0, True))
    generated = codegen.compile_function(source)
    assert '(-0.3) ** x' in generated.__doc__
    for x in (2.0, 0.5, 3.0):
        assert same(generated(x), source(x))


def _zeros(x, p):
    return x - p.b * 0.0, x + 0.0, x * 0.0, x * 1.0, x / 1.0, -0.0 + x, x + -0.0, x - 0.0


def test_only_ieee_exact_identities_are_simplified():
    source = functools.partial(_zeros, p=Bundle(1.0, 0.0, True))
    generated = codegen.compile_function(source)
    for x in (-0.0, 0.0, 2.5, -3.0, math.inf, -math.inf):
        assert same(generated(x), source(x)), x
    assert same(generated(-0.0)[1], 0.0)  # -0.0 + 0.0 is 0.0: ``x + 0.0`` must stay
    assert same(generated(-2.0)[2], -0.0)  # and so must ``x * 0.0``
    text = generated.__doc__
    assert 'x + 0.0' in text and 'x * 0.0' in text
    assert 'x * 1.0' not in text and 'x / 1.0' not in text and 'x - 0.0' not in text


def _inner(u, v):
    w = u * v
    return w + math.sin(u), w - math.sin(u), u / v


def _outer(x, y, p):
    s, d, _ = _inner(x + y, p.a)
    unused = math.cos(x) / y
    alpha = s * 2.0 if p.flag else unused
    return alpha, d, math.sin(x + y)


def test_calls_inlined_dead_code_dropped_repeats_computed_once_constant_conditions():
    for flag in (True, False):
        source = functools.partial(_outer, p=Bundle(2.0, 0.0, flag))
        generated = codegen.compile_function(source)
        text = generated.__doc__
        assert text.count('sin(') == 1  # three sin(x + y), one evaluation
        assert ('cos(' in text) is (not flag)  # read only in the branch not generated
        assert ' / ' in text if not flag else ' / ' not in text  # u / v is never read
        for x, y in [(0.3, 1.2), (-1.0, 4.0)]:
            assert same(generated(x, y), source(x, y))


def _loop(x):
    for _ in range(2):
        x = x + 1.0
    return x


def _runtime_condition(x):
    return x if x else -x


def _unknown(x):
    return x * undefined_name  # noqa: F821 - the point of the test


def _keyword(x, *, y):
    return x * y


def _list(x):
    return [x, x]


@pytest.mark.parametrize(('function', 'fragment'), [
    (_loop, 'only assignments'),
    (_runtime_condition, 'constant of the generation'),
    (_unknown, 'unknown name'),
    (_keyword, 'positional'),
    (_list, 'List is not accepted'),
    (print, 'not a Python function'),
])
def test_sources_outside_the_accepted_subset_are_refused(function, fragment):
    with pytest.raises(codegen.SourceError, match=fragment):
        codegen.compile_function(function)


def test_a_bundle_attribute_must_be_a_finite_number():
    with pytest.raises(codegen.SourceError, match='finite number'):
        codegen.compile_function(functools.partial(_negative_constants,
                                                   p=Bundle(math.inf, 0.0, True)))
