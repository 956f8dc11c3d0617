"""Cubature Kalman filter (CKF) and cubature information filter (CIF) (paper section 3.3; docs/estimation.md).

Third-degree spherical-radial cubature rule (Arasaratnam & Haykin 2009): for ``x ~ N(x_hat, P)``
with ``P = S S^T`` (lower Cholesky), the 2n equally weighted points are

    X_i = x_hat + sqrt(n) S e_i,   X_{n+i} = x_hat - sqrt(n) S e_i,   w = 1/(2n).

*Measurement moments*: ``z_bar = sum w h(X_i)``, ``Pzz = sum w (h(X_i) - z_bar)(...)^T``,
``Pxz = sum w (X_i - x_hat)(h(X_i) - z_bar)^T``; angle components are averaged and differenced with
wrapping to (-pi, pi].

*CKF update*: ``S = Pzz + R``, ``K = Pxz S^-1``, ``x+ = x- + K nu``, ``P+ = P- - K S K^T``.

*CIF update* (Pakki et al. 2011; paper eq. 23-32): keep ``Y = P^-1``, ``y = Y x_hat``; the
statistical-linearisation matrix ``H = (Y- Pxz)^T`` gives the local information contribution

    I = H^T R~^-1 H,    i = H^T R~^-1 (nu + H x-),    Y+ = Y- + sum I,  y+ = y- + sum i.

With ``noise="effective"`` (default) ``R~ = R + Pzz - H P- H^T``: the part of the cubature
innovation covariance that the linearisation does not explain is added to the noise, and the CIF
then equals the CKF exactly (Woodbury) for one sensor, nonlinear ``h`` included. With
``noise="nominal"`` ``R~ = R``, the textbook CIF, which equals the CKF only for linear ``h``.

*Prediction*: for a linear target model the cubature rule is exact; ``predict`` therefore computes
``x- = F x``, ``P- = F P F^T + Q`` directly (``predict_cubature`` is the general rule, kept to test
that the two agree). The nonlinear coordinated turn whose rate is a state
(:func:`estimation.models.ct_rate`) is predicted to first order (:func:`predict_linearised`).

All functions work on stacks: ``x (..., n)``, ``P (..., n, n)`` (e.g. the models of an IMM at once).
They check their arguments (:mod:`estimation.checks`); ``check=False`` is for a caller that has
(the IMM checks its prior once and each observation when it is made).
"""

from __future__ import annotations

import numpy as np

from estimation.checks import InvalidInputError, covariance, finite
from estimation.frames import wrap_angle
from estimation.linalg import chol, gaussian_loglik, inv_small, inv_spd, sym

NOISE_FORMS = ("effective", "nominal")


def _mv(A, x):
    """Stacked matrix-vector product ``A (..., n, m) @ x (..., m)``."""
    return (A @ x[..., None])[..., 0]


def checked_estimate(x, P, step, x_name="x", P_name="P"):
    """``(x, P)`` as float arrays after checking ``x (..., n)`` is finite and ``P (..., n, n)`` a
    symmetric positive definite stack of the same leading shape (``step`` names the caller)."""
    x = finite(x, x_name, step)
    if x.ndim < 1:
        raise InvalidInputError(f"{step}: {x_name} must be a state vector (n,), got a scalar")
    P = covariance(P, P_name, step, x.shape[-1])
    if P.shape[:-2] != x.shape[:-1]:
        raise InvalidInputError(f"{step}: {x_name} {x.shape} and {P_name} {P.shape} stack differently")
    return x, P


def _checked_transition(F, Q, n, step):
    F = finite(F, "F", step)
    if F.shape[-2:] != (n, n):
        raise InvalidInputError(f"{step}: F must be ({n}, {n}), got {F.shape}")
    return F, covariance(Q, "Q", step, n, semidefinite=True)


def cubature_points(x, P, what="covariance P", check=True):
    """Points ``(..., 2n, n)`` and their offsets from the mean, for ``x (..., n)``, ``P (..., n, n)``."""
    if check:
        x, P = checked_estimate(x, P, "cubature_points", P_name=what)
    n = x.shape[-1]
    S = chol(P, what)
    off = np.sqrt(n) * S.swapaxes(-1, -2)  # row j = sqrt(n) * column j of S
    off = np.concatenate((off, -off), axis=-2)
    return x[..., None, :] + off, off


def predict(x, P, F, Q, check=True):
    """Linear prediction (exact cubature for linear f): ``F x``, ``sym(F P F^T + Q)``."""
    if check:
        x, P = checked_estimate(x, P, "predict")
        F, Q = _checked_transition(F, Q, x.shape[-1], "predict")
    x = _mv(F, x)
    P = sym(F @ P @ F.swapaxes(-1, -2) + Q)
    return x, P


def predict_cubature(x, P, f, Q, check=True):
    """General cubature prediction through a vectorised transition ``f((..., n)) -> (..., n)``."""
    if check:
        x, P = checked_estimate(x, P, "predict_cubature")
        Q = covariance(Q, "Q", "predict_cubature", x.shape[-1], semidefinite=True)
    pts, _ = cubature_points(x, P, check=False)
    fp = f(pts)
    if check:
        finite(fp, "f(points)", "predict_cubature")
    xm = fp.mean(axis=-2)
    d = fp - xm[..., None, :]
    P = sym(np.swapaxes(d, -1, -2) @ d / d.shape[-2] + Q)
    return xm, P


def jacobian(f, x, rel_step=1e-6):
    """Central-difference Jacobian ``(..., n, n)`` of a vectorised ``f((..., n)) -> (..., n)`` at
    ``x (..., n)``; the step of entry i is ``rel_step * max(1, |x_i|)``."""
    n = x.shape[-1]
    h = rel_step * np.maximum(1.0, np.abs(x))  # (..., n)
    E = np.eye(n) * h[..., None, :]  # (..., n, n): row i steps entry i
    pts = np.concatenate((x[..., None, :] + E, x[..., None, :] - E), axis=-2)
    fp = f(pts)
    return ((fp[..., :n, :] - fp[..., n:, :]) / (2 * h[..., :, None])).swapaxes(-1, -2)


def predict_linearised(x, P, f, Q):
    """First-order prediction through ``f``: ``x- = f(x)``, ``P- = F P F^T + Q`` with ``F`` the
    Jacobian at the estimate (``Q (n, n)`` or one per estimate); returns ``(x-, P-, F)``.

    The IMM predicts the coordinated turn whose rate is a state this way, not by the cubature
    rule: the cubature mean of a velocity turned by an uncertain angle is shorter than the
    velocity, so every step shortens the speed, and the speed's small noise lets the
    measurements repair it only slowly (docs/estimation.md measures both)."""
    F = jacobian(f, x)
    return f(x), sym(F @ P @ F.swapaxes(-1, -2) + Q), F


def measurement_moments(x, P, model, sensor, what="predicted covariance P", check=True):
    """Cubature ``(z_bar, Pzz, Pxz)`` of ``model.h(., sensor)`` under ``N(x, P)``; ``sensor`` is one
    position ``(d,)`` or one per filter of a batch, ``(B..., d)`` aligned with the trailing batch axes
    of ``x (..., B..., n)``."""
    if check:
        x, P = checked_estimate(x, P, "measurement_moments")
        if sensor is not None:
            sensor = finite(sensor, "sensor", "measurement_moments")
    pts, dX = cubature_points(x, P, what, check=False)
    if sensor is not None and sensor.ndim > 1:  # one sensor per filter of a batch (B..., d)
        sensor = sensor[..., None, :]  # over the points axis
    Z = model.h(pts, sensor, check=False)
    mask = model.angle_mask
    w = 1.0 / Z.shape[-2]
    if any(mask):  # average angles as offsets from the first point, so +-pi is no edge
        ref = Z[..., :1, :]
        dZ = wrap_angle(Z - ref, mask)
        mean = dZ.sum(axis=-2, keepdims=True) * w
        zbar = wrap_angle((ref + mean)[..., 0, :], mask)
        dZ -= mean
    else:
        zbar = Z.sum(axis=-2) * w
        dZ = Z - zbar[..., None, :]
    Pzz = sym(dZ.swapaxes(-1, -2) @ dZ) * w
    Pxz = dX.swapaxes(-1, -2) @ dZ * w
    return zbar, Pzz, Pxz


def _checked_measurement(x, P, z, R, model, sensor, step):
    x, P = checked_estimate(x, P, step)
    m = model.dim
    z = finite(z, "z", step, (m,))
    R = covariance(R, "R", step, m)
    if sensor is not None:
        sensor = finite(sensor, "sensor", step)
    return x, P, z, R, sensor


def ckf_update(x, P, z, R, model, sensor=None):
    """CKF update. Returns ``(x+, P+, nu, S, loglik)`` with ``nu`` the wrapped innovation."""
    x, P, z, R, sensor = _checked_measurement(x, P, z, R, model, sensor, "ckf_update")
    zbar, Pzz, Pxz = measurement_moments(x, P, model, sensor, check=False)
    S = Pzz + R
    nu = wrap_angle(z - zbar, model.angle_mask)
    K = np.swapaxes(np.linalg.solve(S, np.swapaxes(Pxz, -1, -2)), -1, -2)
    x = x + _mv(K, nu)
    P = sym(P - K @ S @ np.swapaxes(K, -1, -2))
    return x, P, nu, S, gaussian_loglik(nu, S)


def cif_contribution(x, P, Y, z, R, model, sensor=None, noise="effective", what="predicted P", check=True):
    """One sensor's information contribution ``(i, I)`` and its innovation ``(nu, S, loglik)``.

    ``x, P, Y`` are the predicted mean, covariance and information (``Y = P^-1``, passed in so that
    several sensors share one inversion).
    """
    if noise not in NOISE_FORMS:
        raise InvalidInputError(f"cif_contribution: noise must be one of {NOISE_FORMS}, got {noise!r}")
    if check:
        x, P, z, R, sensor = _checked_measurement(x, P, z, R, model, sensor, "cif_contribution")
        Y = covariance(Y, "Y", "cif_contribution", x.shape[-1])
    zbar, Pzz, Pxz = measurement_moments(x, P, model, sensor, what, check=False)
    S = Pzz + R
    nu = wrap_angle(z - zbar, model.angle_mask)
    Ht = Y @ Pxz  # H^T = Y Pxz, (..., n, m)
    H = Ht.swapaxes(-1, -2)
    Rt = S - H @ Pxz if noise == "effective" else R  # H P H^T = Pxz^T Y Pxz = H Pxz
    HtRi = Ht @ inv_small(sym(Rt))  # H^T R~^-1
    I = HtRi @ H  # symmetric up to rounding; the updated P is symmetrised
    i = _mv(HtRi, nu + _mv(H, x))
    # S = Pzz + R and R~ = R + (Pzz - H P H^T) (a Schur complement, PSD) are SPD because R is
    return i, I, nu, S, gaussian_loglik(nu, S, check=False)


def information_to_moments(Y, y, what="updated information Y", check=True):
    """``(x, P)`` from ``(Y, y)``: ``P = Y^-1`` (SPD-checked), ``x = P y``."""
    if check:
        y, Y = checked_estimate(y, Y, "information_to_moments", "y", "Y")
        P = inv_spd(Y, what)
    else:  # the CIF's Y+ = Y- + sum H^T R~^-1 H is SPD by construction (R~ SPD, see cif_contribution)
        P = sym(np.linalg.inv(Y))
    return _mv(P, y), P
