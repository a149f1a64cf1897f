"""Exercise 1 singularities: flags, margins and the seed's algorithmic cases."""

import math

from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
import numpy as np
import pytest

from scipy.linalg import null_space

from robotics2_ros.core.arms.planar import PlanarArm
from robotics2_ros.core.singularity import (
    algorithmic_case_3r, analyze, CASE_FIRST_TWO_ALIGNED, CASE_NONE, CASE_THIRD_LINK_VERTICAL,
    det_extended_jacobian_3r, exercise_case_applies, secondary_task_has_authority, Tolerances)
from robotics2_ros.core.tasks.planar import ee_and_height_tasks

ARM = PlanarArm()
EE_TASK, HEIGHT_TASK = ee_and_height_tasks(ARM)
PI = math.pi
angle = st.floats(-PI, PI)
angles = arrays(np.float64, 3, elements=angle)


def report(q, tol=1e-6):
    q = np.asarray(q, dtype=float)
    return analyze(EE_TASK.jacobian(q), HEIGHT_TASK.jacobian(q), q, tol)


@pytest.mark.parametrize('q', [
    (0.3, 0.3, 0.3),            # stretched along a radial line
    (0.3, 0.3 + PI, 0.3),       # second link folded back
    (1.0, 1.0 - PI, 1.0 - PI),  # folded, third along the second
])
def test_eq1_ee_task_singular_when_all_links_on_a_radial_line(q):
    r = report(q)
    assert r.ee_singular and r.sigma_min_j1 < 1e-12
    assert not r.algorithmic_singular


@pytest.mark.parametrize('q', [(PI / 2, PI / 2, 0.4), (PI / 2, -PI / 2, -1.0)])
def test_eq2_height_task_singular_when_first_two_links_vertical(q):
    r = report(q)
    assert r.height_singular and r.norm_j2 < 1e-12
    assert not r.ee_singular and not r.algorithmic_singular


@pytest.mark.parametrize('q, case', [
    ((0.3, 1.1, PI / 2), CASE_THIRD_LINK_VERTICAL),
    ((-2.0, 0.7, -PI / 2), CASE_THIRD_LINK_VERTICAL),
    ((0.4, 0.4, 1.2), CASE_FIRST_TWO_ALIGNED),
    ((0.4, 0.4 + PI, -2.5), CASE_FIRST_TWO_ALIGNED),
    ((0.0, 0.0, PI / 2), CASE_THIRD_LINK_VERTICAL | CASE_FIRST_TWO_ALIGNED),
])
def test_seed_algorithmic_singularities_and_their_case(q, case):
    r = report(q)
    assert r.algorithmic_singular and r.extended_singular
    assert not r.ee_singular and not r.height_singular
    assert abs(r.det_je) < 1e-12 and r.sigma_j2p1 < 1e-12
    assert r.algorithmic_case == case
    assert r.flags() == (0, 0, 1, 1, case)


def test_extended_singular_but_not_algorithmic_where_a_task_is_singular_alone():
    # All links vertical: det J_E = 0 but J1 and J2 are both rank-deficient.
    r = report((PI / 2, PI / 2, PI / 2))
    assert r.extended_singular and r.ee_singular and r.height_singular
    assert not r.algorithmic_singular and r.algorithmic_case == CASE_NONE


def test_regular_configuration_has_no_flag_and_positive_margins():
    r = report((0.2, 0.9, -0.6))
    assert r.flags() == (0, 0, 0, 0, 0)
    assert min(abs(m) for m in r.margins()) > 0.1


@given(angles)
def test_gram_identity_links_det_je_and_sigma_j2p1(q):
    r = report(q)
    assume(r.sigma_min_j1 > 1e-6)  # J1's pseudoinverse truncates below its rank tolerance
    j1 = EE_TASK.jacobian(q)
    # sqrt(det(J1 J1^T)) is the product of J1's singular values (no sqrt of a rounded 0).
    assert abs(r.det_je) == pytest.approx(
        np.prod(np.linalg.svd(j1, compute_uv=False)) * r.sigma_j2p1, abs=1e-12)


@given(angle, angle, st.sampled_from([PI / 2, -PI / 2]))
def test_every_config_with_vertical_third_link_is_algorithmic_unless_first_two_vertical(
        q1, q2, q3):
    assume(abs(math.cos(q1)) > 1e-3 or abs(math.cos(q2)) > 1e-3)
    r = report((q1, q2, q3))
    assert r.algorithmic_singular
    assert r.algorithmic_case & CASE_THIRD_LINK_VERTICAL


@given(angle, st.sampled_from([0.0, PI]), angle)
def test_aligned_first_two_links_not_vertical_third_not_aligned_is_algorithmic(q1, fold, q3):
    q2 = q1 + fold
    assume(abs(math.cos(q1)) > 1e-3 and abs(math.sin(q3 - q2)) > 1e-3)
    r = report((q1, q2, q3))
    assert r.algorithmic_singular
    assert r.algorithmic_case & CASE_FIRST_TWO_ALIGNED


def written_out_jacobians(q, lengths=(1.0, 1.0, 1.0), height_link=2):
    """J1 of the tip of link 3 and J2 of the height of the tip of ``height_link``, by hand."""
    l1, l2, l3 = lengths
    j1 = np.array([[-l1 * math.sin(q[0]), -l2 * math.sin(q[1]), -l3 * math.sin(q[2])],
                   [l1 * math.cos(q[0]), l2 * math.cos(q[1]), l3 * math.cos(q[2])]])
    j2 = np.zeros((1, 3))
    j2[0, :height_link] = j1[1, :height_link]
    return j1, j2


def authority_in_null_space(j1, j2):
    """|J2 N| with N an orthonormal basis of ker J1 (scipy), i.e. sigma(J2 P1), P1 = N N^T."""
    basis = null_space(j1)
    return float(np.linalg.norm(j2 @ basis)) if basis.size else 0.0


@given(angles)
def test_predicate_equals_its_definition_each_task_feasible_but_not_both(q):
    # Independent construction: ranks with an explicit tolerance, and the secondary task's
    # authority in an orthonormal basis of ker J1 from scipy (not the code's J1# projector).
    tol = 1e-3
    j1, j2 = written_out_jacobians(q)
    authority = authority_in_null_space(j1, j2)
    assume(abs(authority - tol) > 1e-6)  # away from the tolerance edge
    assume(abs(np.linalg.svd(j1, compute_uv=False).min() - tol) > 1e-6)
    each_alone = (np.linalg.matrix_rank(j1, tol=tol) == 2
                  and np.linalg.matrix_rank(j2, tol=tol) == 1)
    r = report(q, tol=tol)
    assert r.algorithmic_singular == (each_alone and authority < tol)
    if each_alone:  # ker J1 is a line: |J2 N| is then J2 P1's only singular value
        assert r.sigma_j2p1 == pytest.approx(authority, abs=1e-9)
    if r.algorithmic_singular:
        # J_E N = (0, J2 N): the stacked Jacobian has lost rank at the same tolerance.
        assert np.linalg.matrix_rank(np.vstack((j1, j2)), tol=tol) < 3
        assert r.algorithmic_case != CASE_NONE


@given(arrays(np.float64, 3, elements=st.floats(0.2, 3.0)), angles)
def test_extended_flag_compares_a_margin_in_m_per_rad_whatever_the_link_lengths(lengths, q):
    # det J_E scales with l^3 and sigma_min(J_E) with l: with short links a tolerance in m/rad
    # applied to det J_E flags regular configurations.
    arm = PlanarArm(tuple(lengths / 20.0))
    ee, height = ee_and_height_tasks(arm)
    j1, j2 = written_out_jacobians(q, lengths / 20.0)
    sigma_min_je = np.linalg.svd(np.vstack((j1, j2)), compute_uv=False).min()
    tol = 1e-3
    assume(abs(sigma_min_je - tol) > 1e-6)
    r = analyze(ee.jacobian(q), height.jacobian(q), q, tol)
    assert r.extended_singular == (sigma_min_je < tol)
    assert r.sigma_min_je == pytest.approx(sigma_min_je, abs=1e-12)


def test_regular_configuration_of_a_short_arm_is_not_extended_singular():
    lengths = (0.05, 0.05, 0.05)
    arm = PlanarArm(lengths)
    ee, height = ee_and_height_tasks(arm)
    q = np.array([0.2, 0.9, -0.6])
    j1, j2 = written_out_jacobians(q, lengths)
    r = analyze(ee.jacobian(q), height.jacobian(q), q, 1e-3)
    assert abs(np.linalg.det(np.vstack((j1, j2)))) < 1e-3  # the old, unit-blind test
    assert np.linalg.svd(np.vstack((j1, j2)), compute_uv=False).min() > 0.01
    assert r.flags() == (0, 0, 0, 0, 0)


def test_each_flag_uses_its_own_tolerance():
    q = np.array([0.2, 0.9, -0.6])
    j1, j2 = written_out_jacobians(q)
    s_j1 = np.linalg.svd(j1, compute_uv=False).min()
    s_je = np.linalg.svd(np.vstack((j1, j2)), compute_uv=False).min()
    n_j2 = np.linalg.norm(j2)
    just_above = {'sigma_min_j1': s_j1 * 1.01, 'norm_j2': n_j2 * 1.01,
                  'sigma_min_je': s_je * 1.01}
    expected = {'sigma_min_j1': (1, 0, 0, 0, 0), 'norm_j2': (0, 1, 0, 0, 0),
                'sigma_min_je': (0, 0, 1, 0, 0)}
    for name, value in just_above.items():
        tols = Tolerances(**{**Tolerances.uniform(1e-6).__dict__, name: value})
        assert report(q, tols).flags() == expected[name], name
    tols = Tolerances(sigma_j2p1=authority_in_null_space(j1, j2) * 1.01)
    assert report(q, tols).algorithmic_singular


@given(angle, angle, st.sampled_from([0.0, PI]), angle)
def test_det_je_closed_form_holds_for_any_link_lengths(q1, q2, fold, q3):
    rng = np.random.default_rng(int(abs(q1) * 1e6))
    lengths = tuple(rng.uniform(0.1, 3.0, 3))
    q = (q1, q2, q3)
    j1, j2 = written_out_jacobians(q, lengths)
    assert det_extended_jacobian_3r(q, lengths) == pytest.approx(
        np.linalg.det(np.vstack((j1, j2))), abs=1e-12)


@given(arrays(np.float64, 3, elements=st.floats(0.01, 3.0)), angle, angle,
       st.floats(-0.2, 0.2), st.sampled_from([PI / 2, -PI / 2]))
def test_flagged_algorithmic_singularity_names_its_case_for_any_link_lengths(
        lengths, q1, q2, offset, vertical):
    # Near a vertical third link on an arm with a short third link: sigma(J2 P1) is small
    # long before cos q3 is, so a case tolerance made for unit links misses the case.
    q = np.array([q1, q2, vertical + offset])
    arm = PlanarArm(tuple(lengths))
    ee, height = ee_and_height_tasks(arm)
    r = analyze(ee.jacobian(q), height.jacobian(q), q, 1e-3)
    if r.algorithmic_singular:
        assert r.algorithmic_case != CASE_NONE
        factors = (abs(math.cos(q[2])), abs(math.sin(q[1] - q[0])))
        smallest = CASE_THIRD_LINK_VERTICAL if factors[0] <= factors[1] else (
            CASE_FIRST_TWO_ALIGNED)
        assert r.algorithmic_case & smallest


def test_exercise_case_applies_only_to_its_own_arm_and_task_pair():
    assert exercise_case_applies(3, 3, 2)
    for n, ee_link, height_link in ((3, 3, 3), (3, 3, 1), (4, 4, 2), (2, 2, 2), (3, 2, 2)):
        assert not exercise_case_applies(n, ee_link, height_link)


@pytest.mark.parametrize('lengths, height_link', [
    ((1.0, 1.0, 1.0), 1), ((1.0, 1.0, 1.0), 2), ((1.0, 1.0, 1.0), 3),
    ((0.3, 2.0, 0.7), 2), ((0.3, 2.0, 0.7), 3), ((1.0, 1.0), 1), ((1.0, 1.0), 2),
    ((1.0, 1.0, 1.0, 1.0), 4), ((1.0, 1.0, 1.0, 1.0), 2)])
def test_secondary_task_authority_is_the_generic_rank_of_the_stacked_jacobian(lengths,
                                                                               height_link):
    arm = PlanarArm(lengths)
    ee, height = ee_and_height_tasks(arm, height_link)
    # Oracle: at random configurations the stacked Jacobian has more rank than J1 alone.
    rng = np.random.default_rng(3)
    gains = []
    for _ in range(5):
        q = rng.uniform(-PI, PI, arm.num_joints)
        j1, j2 = ee.jacobian(q), height.jacobian(q)
        gains.append(np.linalg.matrix_rank(np.vstack((j1, j2)), tol=1e-9)
                     - np.linalg.matrix_rank(j1, tol=1e-9))
    assert len(set(gains)) == 1
    has = secondary_task_has_authority(lambda q: (ee.jacobian(q), height.jacobian(q)),
                                       arm.num_joints)
    assert has == (gains[0] == 1)


@given(angles)
def test_no_algorithmic_flag_for_a_pair_degenerate_everywhere(q):
    arm = PlanarArm()
    ee, height = ee_and_height_tasks(arm, 3)  # y_a is the end effector's own y
    j1, j2 = written_out_jacobians(q, height_link=3)
    assert authority_in_null_space(j1, j2) < 1e-12  # J2 P1 = 0 at every configuration
    r = analyze(ee.jacobian(q), height.jacobian(q), None, 1e-3,
                secondary_has_authority=False)
    assert not r.algorithmic_singular and r.algorithmic_case == CASE_NONE


def test_seed_case_ignores_third_link_when_not_vertical():
    assert algorithmic_case_3r((0.1, 0.5, 0.3), 1e-6) == CASE_NONE
