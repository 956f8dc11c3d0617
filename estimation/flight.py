"""The true attitude, acceleration and body rates of a fixed-wing UAV along a flight path.

Coordinated flight (docs/attitude.md, "Truth along the path"): heading ``psi = atan2(v_n, v_e)``,
pitch the flight-path angle ``atan2(v_u, |v_h|)`` (angle of attack neglected) and the bank
``phi = atan2(-a_lat, g + a_u)`` with ``a_lat`` the horizontal acceleration to the left of the
heading, so that the specific force ``f = M^T (a - g)`` has no component along body y. The body
rate over the interval ending at sample k is ``omega_k = log(M_{k-1}^T M_k) / dt_k``.
Shapes: times ``(K,)`` s, vectors ``(K, 3)`` in ENU or the body frame (forward-left-up), SI units.
"""

from __future__ import annotations

import numpy as np

from estimation.frames import rotation, rotation_vector

STANDARD_GRAVITY = 9.80665  # m/s^2


def straight_line(t, start_enu, end_enu, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity path from ``start_enu`` (t = 0) to ``end_enu`` (t = duration), m.

    ``t`` (K,) s. Returns positions (K, 3) m and velocities (K, 3) m/s.
    """
    t = np.asarray(t, dtype=float)
    start, end = np.asarray(start_enu, dtype=float), np.asarray(end_enu, dtype=float)
    vel = (end - start) / duration
    return start + t[:, None] * vel, np.tile(vel, (t.size, 1))


def flight_attitude(t, vel_enu, gravity: float = STANDARD_GRAVITY) -> tuple[np.ndarray, np.ndarray]:
    """True attitude (K, 3) rad and ENU acceleration (K, 3) m/s^2 in coordinated flight along a path.

    ``t`` (K,) s, ``vel_enu`` (K, 3) m/s (horizontal speed > 0); the acceleration is
    ``np.gradient(vel, t)``. A left turn (``psi_dot > 0``) gives ``phi < 0``, left wing down.
    """
    t = np.asarray(t, dtype=float)
    vel = np.asarray(vel_enu, dtype=float)
    v_h = np.hypot(vel[:, 0], vel[:, 1])
    if np.any(v_h < 1e-6):
        raise ValueError("flight_attitude needs a nonzero horizontal speed (heading undefined)")
    acc = np.gradient(vel, t, axis=0) if t.size > 1 else np.zeros_like(vel)
    psi = np.arctan2(vel[:, 1], vel[:, 0])
    theta = np.arctan2(vel[:, 2], v_h)
    a_lat = -np.sin(psi) * acc[:, 0] + np.cos(psi) * acc[:, 1]
    phi = np.arctan2(-a_lat, gravity + acc[:, 2])
    return np.stack([psi, theta, phi], axis=1), acc


def specific_force_body(attitude, accel_enu, gravity: float = STANDARD_GRAVITY) -> np.ndarray:
    """Specific force ``M^T (a - g)`` in the body frame (forward-left-up), (K, 3) m/s^2."""
    M = rotation(np.asarray(attitude, dtype=float))
    f_enu = np.asarray(accel_enu, dtype=float) + np.array([0.0, 0.0, gravity])
    return np.einsum("kji,kj->ki", M, f_enu)


def body_rates(t, attitude) -> np.ndarray:
    """Body angular rate (forward-left-up), (K, 3) rad/s: ``omega_k = log(M_{k-1}^T M_k) / dt_k``.

    ``omega_0 = omega_1``. Integrating ``M_k = M_{k-1} exp([omega_k dt_k]x)`` reproduces the attitude
    samples exactly.
    """
    t = np.asarray(t, dtype=float)
    M = rotation(np.asarray(attitude, dtype=float))
    omega = np.zeros((t.size, 3))
    if t.size > 1:
        rel = np.einsum("kji,kjl->kil", M[:-1], M[1:])
        omega[1:] = rotation_vector(rel) / np.diff(t)[:, None]
        omega[0] = omega[1]
    return omega
