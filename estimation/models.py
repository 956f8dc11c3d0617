"""Target motion models CV, CA, CT(|W|) and the signed CT(+W), CT(-W) (paper eq. 5-8; docs/estimation.md).

State ``x_t = [x, vx, ax, y, vy, ay]`` (per-axis blocks, block-diagonal over the two axes). Each
model is the discrete pair ``x_{k+1} = F x_k + w_k``, ``w_k ~ N(0, Q)`` with ``Q = G diag(q_x, q_y) G^T``:

* CV: ``F1 = [[1, T, 0], [0, 1, 0], [0, 0, 0]]``,  ``G1 = [T^2/2, T, 0]^T``  (q: acceleration variance)
* CA: ``F1 = [[1, T, T^2/2], [0, 1, T], [0, 0, 1]]``,  ``G1 = [T^3/6, T^2/2, T]^T``  (q: jerk variance)
* CT: ``F1 = [[1, sin(WT)/W, (1-cos(WT))/W^2], [0, cos(WT), sin(WT)/W], [0, -W sin(WT), cos(WT)]]``,
  ``G1 = [T^3/6, T^2/2, T]^T``. Per axis it obeys ``x''' = -W^2 x'``, so one model of rate |W|
  serves left and right turns. As W -> 0 it tends to CA; the entries are evaluated through ``sinc``
  so W = 0 is exact and never divides by zero.

* CT(+W), CT(-W) (:func:`ct_signed`): the coordinated turn of known signed rate W (Bar-Shalom, Li &
  Kirubarajan 2001, section 11.7.1): the velocity turns by W T per step, ``v' = Rot(W T) v``, and the
  position follows the arc, ``p' = p + (sin(WT)/W I + (1-cos(WT))/W J) v`` (J the rotation by +90 deg);
  the acceleration is zeroed as in CV, and the noise is CV's white acceleration. At W = 0 it is CV.
  Unlike CT(|W|) it needs no acceleration state to follow a turn: one of its two models *is* the
  turn, so the turn's acceleration ``W x v`` is there from the mode switch on.
* CTR (:func:`ct_rate`): the coordinated turn whose rate is a state (Bar-Shalom, Li & Kirubarajan
  2001, section 11.7.2), carried in the state's own layout: the acceleration is the turn's, normal to
  the velocity, ``a = w J v``, so the rate is ``w = (vx ay - vy ax) / |v|^2``. One step turns the
  velocity by ``w T`` and moves the position along the arc, as CT(+W) does with its known rate, and
  sets ``a' = w J v'``. The rate is a random walk (``q_rate``, rad^2/s^3), which enters as
  acceleration noise ``q_rate T`` times ``(J v)(J v)^T`` normal to the velocity, beside a white
  acceleration ``q`` of its own and the floor, which lies along the velocity only. At ``w = 0``
  its mean is CV's: on a straight it *is* CV, in a turn it learns the rate. The transition is
  nonlinear; the IMM predicts it to first order at the estimate
  (:func:`estimation.cubature.predict_linearised`).

The CV block zeroes the acceleration, so its predicted covariance would be singular and its
information matrix would not exist; the CV model therefore carries a small acceleration variance
floor ``acc_floor`` (m^2/s^4) on the diagonal of Q (default 1e-6, i.e. 1 mm/s^2 standard deviation).

``cv4`` is the reduced 4-state ``[x, vx, y, vy]`` constant-velocity model with white-noise
acceleration, offered to the planner (same decisions, smaller problem).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

POS_INDEX_6 = (0, 3)
POS_INDEX_4 = (0, 2)
VEL_INDEX_6 = (1, 4)
VEL_INDEX_4 = (1, 3)
DEFAULT_ACC_FLOOR = 1e-6


@dataclass(frozen=True, eq=False)
class MotionModel:
    """A linear Gaussian motion model ``x' = F x + w``, ``w ~ N(0, Q)``.

    ``F``, ``Q``: (n, n) arrays. ``pos_index``/``vel_index``: where x, y and their rates sit.
    A nonlinear model also has ``transition``, ``f((..., n)) -> (..., n)`` on stacks of states, and
    ``noise``, ``Q((..., n)) -> (..., n, n)`` evaluated at the mean being predicted; ``F`` and ``Q``
    are then a linear stand-in (for CTR, CV's: its mean at a straight).
    """

    name: str
    F: np.ndarray
    Q: np.ndarray
    T: float
    pos_index: tuple[int, int] = POS_INDEX_6
    vel_index: tuple[int, int] = VEL_INDEX_6
    transition: Callable[[np.ndarray], np.ndarray] | None = None
    noise: Callable[[np.ndarray], np.ndarray] | None = None

    @property
    def linear(self) -> bool:
        return self.transition is None

    @property
    def n(self) -> int:
        return self.F.shape[0]


def _check(name, value, low=0.0, strict=False):
    v = float(value)
    if not np.isfinite(v) or v < low or (strict and v == low):
        rng = f"> {low}" if strict else f">= {low}"
        raise ValueError(f"{name} must be finite and {rng}, got {value!r}")
    return v


def _q_pair(q):
    q = np.broadcast_to(np.asarray(q, dtype=float), (2,))
    for name, v in zip(("q_x", "q_y"), q, strict=True):
        _check(name, v)
    return q


def _block(F1, G1, q):
    """Per-axis (F1, G1) and q = (q_x, q_y) -> 6x6 F, G (6x2) and Q = G diag(q) G^T."""
    F = np.zeros((6, 6))
    G = np.zeros((6, 2))
    F[:3, :3] = F[3:, 3:] = F1
    G[:3, 0] = G[3:, 1] = G1
    return F, G, G @ np.diag(q) @ G.T


def cv_matrices(T, q, acc_floor=DEFAULT_ACC_FLOOR):
    """Constant velocity: (F, G, Q) for sample time T, acceleration variances q, floor acc_floor."""
    T = _check("T", T, strict=True)
    acc_floor = _check("acc_floor", acc_floor)
    F1 = np.array([[1.0, T, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    G1 = np.array([T**2 / 2, T, 0.0])
    F, G, Q = _block(F1, G1, _q_pair(q))
    Q[2, 2] += acc_floor
    Q[5, 5] += acc_floor
    return F, G, Q


def ca_matrices(T, q):
    """Constant acceleration: (F, G, Q) for sample time T and jerk variances q."""
    T = _check("T", T, strict=True)
    F1 = np.array([[1.0, T, T**2 / 2], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    G1 = np.array([T**3 / 6, T**2 / 2, T])
    return _block(F1, G1, _q_pair(q))


def ct_matrices(T, omega, q):
    """Coordinated turn of rate omega (rad/s, either sign): (F, G, Q). Exact at omega = 0."""
    T = _check("T", T, strict=True)
    w = float(omega)
    if not np.isfinite(w):
        raise ValueError(f"omega must be finite, got {omega!r}")
    wt = w * T
    s_w = T * np.sinc(wt / np.pi)  # sin(wT)/w
    c_w2 = 0.5 * T**2 * np.sinc(wt / (2 * np.pi)) ** 2  # (1 - cos wT)/w^2 = 2 sin^2(wT/2)/w^2
    c, s = np.cos(wt), np.sin(wt)
    F1 = np.array([[1.0, s_w, c_w2], [0.0, c, s_w], [0.0, -w * s, c]])
    G1 = np.array([T**3 / 6, T**2 / 2, T])
    return _block(F1, G1, _q_pair(q))


def _arc(w, T):
    """``(sin(wT)/w, (1 - cos wT)/w, cos wT, sin wT)`` of a turn at rate ``w`` (a number or an array)
    over ``T``, exact at w = 0: the coefficients of the velocity and of J v in a coordinated turn's
    step."""
    wt = w * T
    s_w = T * np.sinc(wt / np.pi)
    c_w = w * 0.5 * T**2 * np.sinc(wt / (2 * np.pi)) ** 2  # 2 sin^2(wT/2)/w
    return s_w, c_w, np.cos(wt), np.sin(wt)


def ct_signed_matrices(T, omega, q, acc_floor=DEFAULT_ACC_FLOOR):
    """Coordinated turn of known signed rate omega (rad/s, + to the left) with CV's white acceleration
    noise q and acceleration floor: (F, G, Q). At omega = 0 it is :func:`cv_matrices` exactly."""
    F0, G, Q = cv_matrices(T, q, acc_floor)
    w = float(omega)
    if not np.isfinite(w):
        raise ValueError(f"omega must be finite, got {omega!r}")
    s_w, c_w, c, s = _arc(w, T)
    F = F0.copy()
    x, vx, y, vy = 0, 1, 3, 4
    F[x, [vx, vy]] = s_w, -c_w
    F[y, [vx, vy]] = c_w, s_w
    F[vx, [vx, vy]] = c, -s
    F[vy, [vx, vy]] = s, c
    return F, G, Q


def cv(T, q, acc_floor=DEFAULT_ACC_FLOOR) -> MotionModel:
    F, _, Q = cv_matrices(T, q, acc_floor)
    return MotionModel("CV", F, Q, float(T))


def ca(T, q) -> MotionModel:
    F, _, Q = ca_matrices(T, q)
    return MotionModel("CA", F, Q, float(T))


def ct(T, omega, q) -> MotionModel:
    F, _, Q = ct_matrices(T, omega, q)
    return MotionModel("CT", F, Q, float(T))


def ct_signed(T, omega, q, acc_floor=DEFAULT_ACC_FLOOR) -> MotionModel:
    F, _, Q = ct_signed_matrices(T, omega, q, acc_floor)
    return MotionModel("CT+" if omega > 0 else "CT-" if omega < 0 else "CT0", F, Q, float(T))


#: below this speed (m/s) the rate ``w = (v x a) / |v|^2`` is taken with ``|v|`` at least this, so an
#: estimate whose velocity is near zero (a filter's start: 0 +- init_vel_std) cannot give a huge rate
RATE_MIN_SPEED = 1.0


def turn_rate(x):
    """The turn rate ``w = (vx ay - vy ax) / max(|v|^2, RATE_MIN_SPEED^2)`` (rad/s, + to the left)
    carried by 6-state vectors ``x (..., n >= 6)`` whose acceleration is the turn's (:func:`ct_rate`)."""
    vx, ax, vy, ay = x[..., 1], x[..., 2], x[..., 4], x[..., 5]
    return (vx * ay - vy * ax) / np.maximum(vx * vx + vy * vy, RATE_MIN_SPEED**2)


def ct_rate_step(x, T):
    """One step of the coordinated turn at the rate the state carries: ``(..., n >= 6) -> (..., n)``;
    entries after the sixth (appended biases) are passed through."""
    w = turn_rate(x)
    s_w, c_w, c, s = _arc(w, T)
    px, vx, py, vy = x[..., 0], x[..., 1], x[..., 3], x[..., 4]
    out = x.copy()
    out[..., 0] = px + s_w * vx - c_w * vy
    out[..., 3] = py + c_w * vx + s_w * vy
    out[..., 1] = vx2 = c * vx - s * vy
    out[..., 4] = vy2 = s * vx + c * vy
    out[..., 2] = -w * vy2
    out[..., 5] = w * vx2
    return out


def ct_rate(T, q, q_rate, acc_floor=DEFAULT_ACC_FLOOR) -> MotionModel:
    """The coordinated turn with the rate as a state (module docstring): CV's white acceleration ``q``
    (m^2/s^4), the rate's random walk ``q_rate`` (rad^2/s^3) and the acceleration floor (m^2/s^4)."""
    T = _check("T", T, strict=True)
    q_rate = _check("q_rate", q_rate)
    F, _, Q = cv_matrices(T, q, acc_floor)  # the linear stand-in: its mean at a straight is CV's
    Q0 = Q.copy()
    Q0[[2, 5], [2, 5]] -= acc_floor  # the floor is added along the velocity only (noise below)

    def noise(x):
        jv = np.stack([-x[..., 4], x[..., 1]], axis=-1)  # J v, normal to the velocity
        s2 = np.sum(jv * jv, axis=-1)[..., None, None]
        normal = jv[..., :, None] * jv[..., None, :]  # (J v)(J v)^T = |v|^2 n n^T
        n = x.shape[-1]
        out = np.zeros(x.shape[:-1] + (n, n))  # an augmented state's biases get theirs elsewhere
        out[..., :6, :6] = Q0
        acc = np.ix_((2, 5), (2, 5))
        # the floor only along the velocity (isotropic near |v| = 0): the step sets a' = w J v', so
        # the tangential acceleration carries nothing forward, and a floor normal to v would be a
        # random walk of the rate
        tangential = np.eye(2) - normal / np.maximum(s2, RATE_MIN_SPEED**2)
        out[(..., *acc)] += acc_floor * tangential + q_rate * T * normal
        return out

    return MotionModel("CTR", F, Q, float(T), transition=lambda x: ct_rate_step(x, T), noise=noise)


def cv4(T, q) -> MotionModel:
    """Reduced ``[x, vx, y, vy]`` constant velocity with white-noise acceleration of variance q."""
    T = _check("T", T, strict=True)
    q = _q_pair(q)
    F1 = np.array([[1.0, T], [0.0, 1.0]])
    G1 = np.array([T**2 / 2, T])
    F = np.kron(np.eye(2), F1)
    G = np.zeros((4, 2))
    G[:2, 0] = G[2:, 1] = G1
    return MotionModel("CV4", F, G @ np.diag(q) @ G.T, T, POS_INDEX_4, VEL_INDEX_4)


def reduce_to_cv4(x6, P6):
    """Project a 6-state estimate ``[x, vx, ax, y, vy, ay]`` onto ``[x, vx, y, vy]`` (marginal)."""
    idx = [0, 1, 3, 4]
    x6 = np.asarray(x6, dtype=float)
    P6 = np.asarray(P6, dtype=float)
    return x6[..., idx], P6[..., idx, :][..., :, idx]


def initial_state(xy, Pxy, vel_std, acc_std=0.01):
    """A 6-state prior ``[x, vx, ax, y, vy, ay]`` from a position fix ``xy (2,)`` with covariance
    ``Pxy (2, 2)`` (or stacks ``(..., 2)``, ``(..., 2, 2)``): velocity 0 +- ``vel_std`` (m/s),
    acceleration 0 +- ``acc_std`` (m/s^2)."""
    for name, v in (("vel_std", vel_std), ("acc_std", acc_std)):
        _check(name, v, strict=True)
    xy, Pxy = np.asarray(xy, dtype=float), np.asarray(Pxy, dtype=float)
    lead = xy.shape[:-1]
    x0 = np.zeros(lead + (6,))
    x0[..., 0], x0[..., 3] = xy[..., 0], xy[..., 1]
    P0 = np.zeros(lead + (6, 6))
    P0[..., [1, 2, 4, 5], [1, 2, 4, 5]] = [vel_std**2, acc_std**2, vel_std**2, acc_std**2]
    for a, i in enumerate((0, 3)):
        for b, j in enumerate((0, 3)):
            P0[..., i, j] = Pxy[..., a, b]
    return x0, P0
