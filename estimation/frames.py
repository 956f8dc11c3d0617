"""Frames and rotations (the conventions of docs/estimation.md).

* Geographic frame *g*: local ENU (x east, y north, z up); the UAV *stable* frame is parallel to it.
* Body frame *u*: x forward, y left, z up.
* Attitude ``theta = (psi, theta, phi)`` = (yaw, pitch, roll); body -> stable rotation

      M(theta) = Rz(psi) @ Ry(-theta) @ Rx(phi)

  with right-handed elementary rotations, so pitch is positive nose-up and a level UAV flying with
  heading psi has attitude (psi, 0, 0) and its body x axis along its velocity.
* A spherical observation (r, beta, eps) = (range, azimuth, elevation) is the body vector
  ``r * [cos beta cos eps, sin beta cos eps, sin eps]``.

The geometric functions take numpy arrays (vectorised over leading axes: ``(..., 3)`` in,
``(..., 3, 3)`` out) or CasADi column vectors (3x1 in, 3x3 out) and use one definition for both.

**The ``ahrs`` frames.** ``ahrs`` (the Madgwick filter, :mod:`estimation.imu`) works with Hamilton
quaternions ``(w, x, y, z)`` of the rotation sensor -> Earth, with Earth = NED and the sensor frame
forward-right-down (FRD). Our body frame is forward-left-up (FLU) and our Earth frame ENU, so the
body FRD -> NED rotation of an attitude is ``T M(theta) B`` (:func:`ned_rotation`) with
``B = diag(1, -1, -1)`` (FLU <-> FRD, :data:`FLU_FRD`) and ``T`` the ENU <-> NED swap
(:data:`ENU_NED`); both are their own inverses. The numpy-only conversions below go between the two.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from estimation.backend import ops

FLU_FRD = np.diag([1.0, -1.0, -1.0])
"""Body forward-left-up <-> forward-right-down (its own inverse)."""
ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""East-north-up <-> north-east-down (its own inverse)."""


def _split3(v):
    if hasattr(v, "shape") and not isinstance(v, np.ndarray):  # CasADi column
        return v[0], v[1], v[2]
    v = np.asarray(v, dtype=float)
    if v.shape[-1] != 3:
        raise ValueError(f"expected a last axis of length 3, got shape {v.shape}")
    return v[..., 0], v[..., 1], v[..., 2]


def rotation(attitude):
    """Body -> stable rotation ``M(theta) = Rz(psi) Ry(-theta) Rx(phi)``.

    ``attitude`` = (yaw psi, pitch theta, roll phi) in rad, shape ``(..., 3)`` or CasADi 3x1.
    Returns ``(..., 3, 3)`` (numpy) or 3x3 (CasADi); ``M @ v_body = v_stable``.
    """
    psi, th, phi = _split3(attitude)
    o = ops(psi, th, phi)
    cy, sy = o.cos(psi), o.sin(psi)
    cp, sp = o.cos(th), o.sin(th)
    cr, sr = o.cos(phi), o.sin(phi)
    # Rz(psi) = [[cy,-sy,0],[sy,cy,0],[0,0,1]]; Ry(-th) = [[cp,0,-sp],[0,1,0],[sp,0,cp]];
    # Rx(phi) = [[1,0,0],[0,cr,-sr],[0,sr,cr]]. The product, written out:
    return o.matrix(
        [
            [cy * cp, -sy * cr - cy * sp * sr, sy * sr - cy * sp * cr],
            [sy * cp, cy * cr - sy * sp * sr, -cy * sr - sy * sp * cr],
            [sp, cp * sr, cp * cr],
        ]
    )


def spherical_to_cartesian(sph):
    """(r, azimuth, elevation) -> ``r [cos b cos e, sin b cos e, sin e]``; ``(..., 3)`` or 3x1."""
    r, b, e = _split3(sph)
    o = ops(r, b, e)
    return o.vector([r * o.cos(b) * o.cos(e), r * o.sin(b) * o.cos(e), r * o.sin(e)])


def cartesian_jacobian(sph):
    """Jacobian d(x, y, z)/d(r, azimuth, elevation) of :func:`spherical_to_cartesian` at ``sph``;
    ``(..., 3, 3)`` or 3x3."""
    r, b, e = _split3(sph)
    o = ops(r, b, e)
    cb, sb, ce, se = o.cos(b), o.sin(b), o.cos(e), o.sin(e)
    zero = 0.0 * r
    return o.matrix(
        [
            [cb * ce, -r * sb * ce, -r * cb * se],
            [sb * ce, r * cb * ce, -r * sb * se],
            [se, zero, r * ce],
        ]
    )


def cartesian_to_spherical(vec):
    """Vector -> (r, azimuth in (-pi, pi], elevation in [-pi/2, pi/2]); ``(..., 3)`` or 3x1."""
    x, y, z = _split3(vec)
    o = ops(x, y, z)
    rho = o.sqrt(x * x + y * y)
    return o.vector([o.sqrt(x * x + y * y + z * z), o.atan2(y, x), o.atan2(z, rho)])


def spherical_jacobian(vec):
    """Jacobian d(r, azimuth, elevation)/d(x, y, z) at the vector ``vec``; ``(..., 3, 3)``."""
    x, y, z = _split3(vec)
    o = ops(x, y, z)
    rho2 = x * x + y * y
    rho = o.sqrt(rho2)
    r2 = rho2 + z * z
    r = o.sqrt(r2)
    zero = 0.0 * x
    return o.matrix(
        [
            [x / r, y / r, z / r],
            [-y / rho2, x / rho2, zero],
            [-x * z / (r2 * rho), -y * z / (r2 * rho), rho / r2],
        ]
    )


def wrap_angle(a, mask=None):
    """Wrap angles to (-pi, pi] (numpy, any shape; to rounding) as ``pi - ((pi - a) mod 2 pi)``.

    With ``mask`` (one bool per entry of the last axis, e.g. a measurement's ``angle_mask``) only
    the entries it marks are wrapped; the others are returned unchanged.
    """
    a = np.asarray(a, dtype=float)
    if mask is None:
        return _wrapped(a)
    out = a.copy()
    for k, is_angle in enumerate(mask):
        if is_angle:
            out[..., k] = _wrapped(a[..., k])
    return out


def _wrapped(a):
    # (pi - a) mod 2 pi lies in [0, 2 pi); it rounds up to 2 pi only for an a within an ulp above
    # pi, whose wrap then comes back as -pi: correct to rounding
    return np.pi - np.remainder(np.pi - a, 2.0 * np.pi)


# ---- rotation matrices, Euler angles and ahrs quaternions (numpy) -----------------------------------
def attitude_from_rotation(M) -> np.ndarray:
    """Inverse of :func:`rotation`: ``(..., 3, 3)`` -> (psi, theta, phi), theta in [-pi/2, pi/2]."""
    M = np.asarray(M, dtype=float)
    psi = np.arctan2(M[..., 1, 0], M[..., 0, 0])
    th = np.arctan2(M[..., 2, 0], np.hypot(M[..., 2, 1], M[..., 2, 2]))
    phi = np.arctan2(M[..., 2, 1], M[..., 2, 2])
    return np.stack([psi, th, phi], axis=-1)


def quaternion_to_rotation(q) -> np.ndarray:
    """Hamilton quaternion (w, x, y, z), normalised here, ``(..., 4)`` -> active rotation ``(..., 3, 3)``.

    Written out rather than through ``scipy.spatial.transform.Rotation``, whose matrix differs in
    the last bits; the pinned section 6.1(c) numbers depend on these.
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = (q[..., i] for i in range(4))
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def rotation_to_quaternion(R) -> np.ndarray:
    """Rotation matrix ``(..., 3, 3)`` -> Hamilton quaternion (w, x, y, z) with w >= 0, ``(..., 4)``."""
    xyzw = Rotation.from_matrix(np.asarray(R, dtype=float).reshape(-1, 3, 3)).as_quat()
    q = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    q = np.where(q[:, :1] < 0.0, -q, q)
    return q.reshape(np.shape(R)[:-2] + (4,))


def rotation_vector(R) -> np.ndarray:
    """Rotation matrices ``(K, 3, 3)`` -> their rotation vectors (axis times angle, rad) ``(K, 3)``."""
    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()


def ned_rotation(attitude) -> np.ndarray:
    """Body FRD -> NED rotation ``T M(theta) B`` of our attitude ``(..., 3)``; ``(..., 3, 3)``."""
    return ENU_NED @ rotation(np.asarray(attitude, dtype=float)) @ FLU_FRD


def attitude_to_quaternion(attitude) -> np.ndarray:
    """Our attitude ``(..., 3)`` -> ahrs quaternion (w, x, y, z) of body FRD -> NED, ``(..., 4)``."""
    return rotation_to_quaternion(ned_rotation(attitude))


def quaternion_to_attitude(q) -> np.ndarray:
    """ahrs quaternion (body FRD -> NED) ``(..., 4)`` -> our attitude (psi, theta, phi) ``(..., 3)``."""
    return attitude_from_rotation(ENU_NED @ quaternion_to_rotation(q) @ FLU_FRD)


def rotation_about_down(angle: float) -> np.ndarray:
    """Rotation about NED down by ``angle`` (rad; north turns toward east), e.g. magnetic -> geographic
    north by the declination."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
