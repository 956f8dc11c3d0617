import casadi as ca
import numpy as np
from ahrs import Quaternion
from hypothesis import given, settings
from hypothesis import strategies as st

from estimation import frames
from estimation.frames import (
    cartesian_jacobian,
    cartesian_to_spherical,
    rotation,
    spherical_jacobian,
    spherical_to_cartesian,
    wrap_angle,
)

from .paths import random_attitudes

angle = st.floats(-4 * np.pi, 4 * np.pi, allow_nan=False)


def _elementary(axis, a):
    c, s = np.cos(a), np.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@settings(max_examples=200, deadline=None)
@given(angle, angle, angle)
def test_rotation_is_orthonormal_with_det_plus_one(psi, th, phi):
    M = rotation(np.array([psi, th, phi]))
    np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(M) - 1.0) < 1e-12


@settings(max_examples=100, deadline=None)
@given(angle, angle, angle)
def test_rotation_equals_product_of_elementary_rotations(psi, th, phi):
    expected = _elementary("z", psi) @ _elementary("y", -th) @ _elementary("x", phi)
    np.testing.assert_allclose(rotation(np.array([psi, th, phi])), expected, atol=1e-12)


def test_rotation_conventions_level_heading_and_nose_up_pitch():
    psi = 0.7
    np.testing.assert_allclose(rotation(np.array([psi, 0, 0])) @ [1, 0, 0], [np.cos(psi), np.sin(psi), 0])
    assert (rotation(np.array([0, 0.1, 0])) @ [1, 0, 0])[2] > 0  # nose up
    # body y is left: for heading north (psi = pi/2) left is west (-x)
    np.testing.assert_allclose(rotation(np.array([np.pi / 2, 0, 0])) @ [0, 1, 0], [-1, 0, 0], atol=1e-15)


def test_rotation_is_vectorised_and_matches_casadi():
    rng = np.random.default_rng(1)
    att = rng.uniform(-3, 3, size=(4, 5, 3))
    M = rotation(att)
    assert M.shape == (4, 5, 3, 3)
    a = ca.SX.sym("a", 3)
    f = ca.Function("M", [a], [rotation(a)])
    for v in att.reshape(-1, 3):
        np.testing.assert_allclose(np.array(f(v)), rotation(v), atol=1e-14)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(1.0, 1e6),
    st.floats(-np.pi + 1e-9, np.pi),
    st.floats(-np.pi / 2 + 1e-6, np.pi / 2 - 1e-6),
)
def test_spherical_round_trip(r, b, e):
    sph = np.array([r, b, e])
    back = cartesian_to_spherical(spherical_to_cartesian(sph))
    np.testing.assert_allclose(back[0], r, rtol=1e-12)
    assert abs(wrap_angle(back[1] - b)) < 1e-9
    assert abs(back[2] - e) < 1e-9


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1e4, 1e4), min_size=3, max_size=3).filter(lambda v: np.hypot(v[0], v[1]) > 1))
def test_cartesian_round_trip(v):
    v = np.array(v)
    np.testing.assert_allclose(spherical_to_cartesian(cartesian_to_spherical(v)), v, atol=1e-8)


def test_spherical_jacobian_matches_central_differences():
    v = np.array([1200.0, -800.0, 300.0])
    h = 1e-3
    fd = np.column_stack(
        [(cartesian_to_spherical(v + h * e) - cartesian_to_spherical(v - h * e)) / (2 * h) for e in np.eye(3)]
    )
    np.testing.assert_allclose(spherical_jacobian(v), fd, rtol=1e-7, atol=1e-12)


def test_wrap_angle_range():
    a = np.array([-3 * np.pi, -np.pi, 0.0, np.pi, 3 * np.pi + 0.1])
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)


def test_cartesian_jacobian_matches_central_differences_and_inverts_the_spherical_one():
    z = np.array([1500.0, 0.7, -0.2])
    h = np.array([1e-3, 1e-7, 1e-7])
    fd = np.column_stack(
        [(spherical_to_cartesian(z + d) - spherical_to_cartesian(z - d)) / (2 * d.sum()) for d in np.diag(h)]
    )
    np.testing.assert_allclose(cartesian_jacobian(z), fd, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(
        cartesian_jacobian(z) @ spherical_jacobian(spherical_to_cartesian(z)), np.eye(3), atol=1e-12
    )
    # one definition for CasADi too
    s = ca.SX.sym("z", 3)
    J = ca.Function("J", [s], [cartesian_jacobian(s)])
    np.testing.assert_allclose(np.array(J(z)), cartesian_jacobian(z), rtol=1e-15)


def test_wrap_angle_with_a_mask_wraps_only_the_angles():
    v = np.array([[7.0, 3 * np.pi / 2, -7.0]])
    w = wrap_angle(v, (False, True, False))
    np.testing.assert_array_equal(w[:, [0, 2]], v[:, [0, 2]])
    assert w[0, 1] == wrap_angle(3 * np.pi / 2) and -np.pi < w[0, 1] <= np.pi
    assert wrap_angle(-np.pi) == np.pi and wrap_angle(np.pi) == np.pi


# ---- rotation matrices, Euler angles and ahrs quaternions -------------------------------------------
def test_quaternion_to_rotation_matches_ahrs_dcm_and_is_orthonormal():
    rng = np.random.default_rng(1)
    q = rng.standard_normal((100, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = frames.quaternion_to_rotation(q)
    for qi, Ri in zip(q, R, strict=True):
        np.testing.assert_allclose(Ri, Quaternion(qi).to_DCM(), atol=1e-12)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_rotation_to_quaternion_inverts_quaternion_to_rotation_up_to_sign():
    rng = np.random.default_rng(2)
    q = rng.standard_normal((100, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    back = frames.rotation_to_quaternion(frames.quaternion_to_rotation(q))
    np.testing.assert_allclose(back, q * np.sign(q[:, :1]), atol=1e-12)


def test_attitude_from_rotation_inverts_frames_rotation():
    att = random_attitudes(np.random.default_rng(3))
    np.testing.assert_allclose(wrap_angle(frames.attitude_from_rotation(rotation(att)) - att), 0, atol=1e-12)


def test_attitude_quaternion_round_trip_and_agrees_with_frames_rotation():
    att = random_attitudes(np.random.default_rng(4))
    q = frames.attitude_to_quaternion(att)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(wrap_angle(frames.quaternion_to_attitude(q) - att), 0, atol=1e-12)
    # the quaternion's rotation, taken back to ENU / forward-left-up, is frames.rotation itself
    T = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])
    B = np.diag([1.0, -1, -1])
    np.testing.assert_allclose(T @ frames.quaternion_to_rotation(q) @ B, rotation(att), atol=1e-12)


def test_ned_quaternion_has_the_physical_meaning_of_our_angles():
    deg = np.deg2rad
    # level, heading north (our yaw pi/2): FRD coincides with NED
    np.testing.assert_allclose(
        frames.attitude_to_quaternion(np.array([np.pi / 2, 0, 0])), [1, 0, 0, 0], atol=1e-12
    )
    # heading east (our yaw 0): body forward points east
    np.testing.assert_allclose(frames.ned_rotation(np.array([0.0, 0, 0]))[:, 0], [0, 1, 0], atol=1e-12)
    # nose up 10 deg: forward has an upward (negative down) component
    fwd = frames.ned_rotation(np.array([np.pi / 2, deg(10), 0]))[:, 0]
    np.testing.assert_allclose(fwd, [np.cos(deg(10)), 0, -np.sin(deg(10))], atol=1e-12)
    # positive roll: right wing (FRD +y) goes down
    right = frames.ned_rotation(np.array([np.pi / 2, 0, deg(10)]))[:, 1]
    np.testing.assert_allclose(right, [0, np.cos(deg(10)), np.sin(deg(10))], atol=1e-12)
