"""The URDF models, read by Pinocchio (an independent parser and rigid-body library).

The installed files and generated strings for other parameters are loaded with
``pinocchio.buildModelFromXML``: the 3R frames must sit where the core's forward kinematics
puts the link tips for the URDF's (relative) joint angles; the RP mass matrix from CRBA must
equal the core's B(q), and the generalized gravity and the inverse dynamics (RNEA) of the URDF
under a gravity (gx, gy) the core's closed-form g(q) and B qdd + c + g, at random states, to
1e-9 m and 1e-12 (relative).  CRBA sees the link-1 centre of mass only through m1 d_c1^2, so
a sign error in its position passes it; g1 = -(m1 d_c1 + m2 (q2 - d))(gy cos q1 - gx sin q1)
is linear in d_c1 and catches it.  The 3R URDF carries no inertias (the exercise is
kinematic), so it has no dynamics to compare.
"""

import subprocess
import sys

from hypothesis import example, given, settings
from hypothesis import strategies as st
import numpy as np
import pinocchio as pin
import pytest

from executables import executable_path, REPO
from robotics2_ros.core.arms.planar import PlanarArm, relative_to_absolute
from robotics2_ros.core.rp_dynamics import RPArm, RPArmParams
from robotics2_ros.ros.urdf_generator import planar_arm_urdf, rp_arm_urdf

finite = dict(allow_nan=False, allow_infinity=False)
SETTINGS = settings(max_examples=40, deadline=None)
POSITION_TOLERANCE = 1e-9   # m
INERTIA_TOLERANCE = 1e-12
DYNAMICS_TOLERANCE = 1e-12  # relative to the largest term
#: The nodes' default parameters (arm_simulator, rp_simulator), written out here.
DEFAULT_LINKS = (1.0, 1.0, 1.0)
DEFAULT_RP = RPArmParams(0.5, 0.2, 2.0, 0.3, 1.0)


def installed(name):
    share = executable_path('x').parents[2] / 'share' / 'robotics2_ros'
    return (share / 'urdf' / name).read_text()


def tip_frames(model, n):
    names = [f'link{i}_tip' for i in range(1, n)] + ['end_effector']
    return [model.getFrameId(name) for name in names]


def assert_3r_frames(urdf, lengths, theta):
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    theta = np.asarray(theta, dtype=float)
    pin.framesForwardKinematics(model, data, theta)
    frames = tip_frames(model, len(lengths))
    assert all(f < model.nframes for f in frames)
    urdf_tips = np.array([data.oMf[f].translation for f in frames])
    expected = PlanarArm(tuple(lengths)).link_tip_positions(relative_to_absolute(theta))
    np.testing.assert_allclose(urdf_tips[:, :2], expected, rtol=0, atol=POSITION_TOLERANCE)
    np.testing.assert_allclose(urdf_tips[:, 2], 0.0, rtol=0, atol=POSITION_TOLERANCE)


def symmetric_crba(model, q):
    mass = pin.crba(model, model.createData(), np.asarray(q, dtype=float))
    return np.triu(mass) + np.triu(mass, 1).T


def assert_rp_inertia(urdf, params, q):
    model = pin.buildModelFromXML(urdf)
    assert model.nq == 2
    mass = symmetric_crba(model, q)
    expected = RPArm(params).inertia_matrix(q)
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(mass, expected, rtol=INERTIA_TOLERANCE,
                               atol=INERTIA_TOLERANCE * scale)


def test_committed_files_are_the_generators_output_for_the_node_defaults():
    result = subprocess.run([sys.executable, str(REPO / 'scripts/generate_urdf.py'), '--check'],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert (REPO / 'urdf/planar_3r.urdf').read_text() == planar_arm_urdf(DEFAULT_LINKS)
    assert (REPO / 'urdf/rp_arm.urdf').read_text() == rp_arm_urdf(DEFAULT_RP)


def test_installed_files_are_the_committed_ones():
    for name in ('planar_3r.urdf', 'rp_arm.urdf'):
        assert installed(name) == (REPO / 'urdf' / name).read_text(), name


def test_3r_joints_are_revolute_about_z_named_after_joint_names():
    model = pin.buildModelFromXML(installed('planar_3r.urdf'))
    assert list(model.names)[1:] == ['joint1', 'joint2', 'joint3']
    assert {j.shortname() for j in model.joints[1:]} == {'JointModelRZ'}
    named = pin.buildModelFromXML(planar_arm_urdf((0.5, 0.5), ['shoulder', 'elbow']))
    assert list(named.names)[1:] == ['shoulder', 'elbow']
    with pytest.raises(ValueError, match='joint_names'):
        planar_arm_urdf((1.0, 1.0), ['a', 'a'])


@given(st.lists(st.floats(-np.pi, np.pi, **finite), min_size=3, max_size=3))
@SETTINGS
def test_installed_3r_frames_are_the_forward_kinematics_of_relative_angles(theta):
    assert_3r_frames(installed('planar_3r.urdf'), DEFAULT_LINKS, theta)


@given(st.lists(st.floats(0.1, 2.5, **finite), min_size=1, max_size=5), st.data())
@SETTINGS
def test_3r_frames_for_other_link_lengths(lengths, data):
    theta = data.draw(st.lists(st.floats(-np.pi, np.pi, **finite), min_size=len(lengths),
                               max_size=len(lengths)))
    assert_3r_frames(planar_arm_urdf(lengths), lengths, theta)


def test_rp_joints_end_effector_and_line():
    model = pin.buildModelFromXML(installed('rp_arm.urdf'))
    assert list(model.names)[1:] == ['rp_joint1', 'rp_joint2']
    assert [j.shortname() for j in model.joints[1:]] == ['JointModelRZ', 'JointModelPX']
    data = model.createData()
    q = np.array([0.4, 1.3])
    pin.framesForwardKinematics(model, data, q)
    ee = data.oMf[model.getFrameId('rp_end_effector')].translation
    np.testing.assert_allclose(ee, [1.3 * np.cos(0.4), 1.3 * np.sin(0.4), 0.0], atol=1e-15)
    line = data.oMf[model.getFrameId('rp_line')].translation
    np.testing.assert_allclose(line, [DEFAULT_RP.line_x, 0.0, 0.0], atol=0.0)


@given(st.floats(-1.3, 1.3, **finite), st.floats(0.05, 3.0, **finite))
@SETTINGS
def test_installed_rp_mass_matrix_is_the_cores_b(q1, q2):
    assert_rp_inertia(installed('rp_arm.urdf'), DEFAULT_RP, [q1, q2])


@st.composite
def rp_params(draw):
    return RPArmParams(
        link1_inertia=draw(st.floats(0.01, 2.0, **finite)),
        link2_inertia=draw(st.floats(0.0, 1.0, **finite)),
        link2_mass=draw(st.floats(0.2, 5.0, **finite)),
        link2_com_offset=draw(st.floats(-0.5, 1.0, **finite)),
        line_x=draw(st.floats(0.2, 2.0, **finite)),
        link1_mass=draw(st.floats(0.0, 5.0, **finite)),
        link1_com_distance=draw(st.floats(-0.5, 0.5, **finite)),
        gravity=(draw(st.floats(-10.0, 10.0, **finite)), draw(st.floats(-10.0, 10.0, **finite))))


@given(rp_params(), st.floats(-1.3, 1.3, **finite), st.floats(0.05, 3.0, **finite))
@SETTINGS
def test_rp_mass_matrix_for_other_parameters(params, q1, q2):
    assert_rp_inertia(rp_arm_urdf(params), params, [q1, q2])


def urdf_model_under_gravity(urdf, gravity):
    """Pinocchio model of ``urdf`` with gravity ``(gx, gy)`` [m/s^2] in the base plane.

    A URDF has no gravity: whoever simulates it sets one, as Pinocchio does here.
    """
    model = pin.buildModelFromXML(urdf)
    model.gravity = pin.Motion(np.array([gravity[0], gravity[1], 0.0]), np.zeros(3))
    return model


def assert_close_to_scale(actual, expected):
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(actual, expected, rtol=DYNAMICS_TOLERANCE,
                               atol=DYNAMICS_TOLERANCE * scale)


def assert_rp_gravity_and_inverse_dynamics(urdf, params, q, qdot, qdd):
    model = urdf_model_under_gravity(urdf, params.gravity)
    data = model.createData()
    arm = RPArm(params)
    q, qdot, qdd = (np.asarray(v, dtype=float) for v in (q, qdot, qdd))
    gravity = pin.computeGeneralizedGravity(model, data, q)
    assert_close_to_scale(gravity, arm.gravity_vector(q))
    # The same at rest through RNEA, then with motion: B qdd + c + g of the core.
    assert_close_to_scale(pin.rnea(model, data, q, np.zeros(2), np.zeros(2)),
                          arm.gravity_vector(q))
    assert_close_to_scale(pin.rnea(model, data, q, qdot, qdd),
                          arm.inertia_matrix(q) @ qdd + arm.coriolis_centrifugal(q, qdot)
                          + arm.gravity_vector(q))


states = dict(q1=st.floats(-1.3, 1.3, **finite), q2=st.floats(0.05, 3.0, **finite),
              rates=st.lists(st.floats(-3.0, 3.0, **finite), min_size=4, max_size=4))


@given(gravity=st.tuples(st.floats(-10.0, 10.0, **finite), st.floats(-10.0, 10.0, **finite)),
       **states)
@SETTINGS
def test_installed_rp_gravity_and_inverse_dynamics_are_the_cores(gravity, q1, q2, rates):
    params = RPArmParams(DEFAULT_RP.link1_inertia, DEFAULT_RP.link2_inertia,
                         DEFAULT_RP.link2_mass, DEFAULT_RP.link2_com_offset,
                         DEFAULT_RP.line_x, gravity=gravity)
    assert_rp_gravity_and_inverse_dynamics(installed('rp_arm.urdf'), params, [q1, q2],
                                           rates[:2], rates[2:])


@given(params=rp_params(), **states)
# Link 1 off its axis, under a gravity with both components: the case CRBA cannot tell.
@example(params=RPArmParams(0.3, 0.05, 3.5, -0.2, 0.8, link1_mass=1.2, link1_com_distance=0.1,
                            gravity=(-3.0, -9.81)), q1=0.4, q2=1.1, rates=[0.5, -0.3, 1.0, 2.0])
@SETTINGS
def test_rp_gravity_and_inverse_dynamics_for_other_parameters(params, q1, q2, rates):
    assert_rp_gravity_and_inverse_dynamics(rp_arm_urdf(params), params, [q1, q2], rates[:2],
                                           rates[2:])
