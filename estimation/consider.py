"""The consider (Schmidt) update: sensor biases whose covariance the filter carries but never estimates.

Sensor s measures ``z_s = h_s(x) + G_s b + v_s`` with ``v_s ~ N(0, R_s)`` white and ``b ~ N(0, B)``
constant: the systematic errors of all sensors, stacked. ``G_s`` (m_s, n_b) is the sensor's bias
Jacobian (:attr:`estimation.measurement.Observation.G`). The filter never estimates ``b``; it keeps
the estimate ``x``, its error covariance ``P`` and the cross-covariance ``C = cov(x - x_hat, b)``
(n, n_b), so that ``P`` includes what the biases do to the estimate.

*Prediction* (linear, ``b`` constant): ``x- = F x``, ``P- = F P F^T + Q``, ``C- = F C``.

*Update*: all sensors of one step at once, statistically linearised at the prediction as in the
CIF (:mod:`estimation.cubature`):

    H_s = Pxz_s^T P^-1,    R~_s = R_s + Pzz_s - H_s P H_s^T             (the CIF's effective noise)
    S   = H P H^T + blockdiag(R~_s) + H C G^T + G C^T H^T + G B G^T     (H, G, nu stacked over s)
    K   = (P H^T + C G^T) S^-1
    x+  = x + K nu,    P+ = P - K S K^T,    C+ = C - K (H C + G B),      B unchanged,

and the step's log-likelihood is ``log N(nu; 0, S)`` with the joint ``S``. The diagonal blocks of
``H P H^T + blockdiag(R~_s)`` are ``Pzz_s + R_s``. With ``B = 0`` (so ``C = 0``) the update is the
CIF's fused update exactly (Woodbury): the same ``x+`` and ``P+``. Its likelihood is the joint one;
the white CIF multiplies the sensors' marginal likelihoods, which ignores their correlation through
the common prediction (they agree for one sensor).

All functions work on stacks over models: ``x (..., n)``, ``P (..., n, n)``, ``C (..., n, n_b)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from estimation.checks import InvalidInputError, covariance, finite
from estimation.cubature import checked_estimate, measurement_moments, predict
from estimation.frames import wrap_angle
from estimation.linalg import NotPositiveDefiniteError, gaussian_loglik, sym
from estimation.measurement import Observation, as_observations


def _checked_cross(x, C, step):
    C = finite(C, "C", step)
    if C.ndim < 2 or C.shape[:-1] != x.shape:
        raise InvalidInputError(f"{step}: C must have shape {x.shape} + (n_b,), got {C.shape}")
    return C


def consider_predict(x, P, C, F, Q, check=True):
    """Linear prediction with constant biases: :func:`estimation.cubature.predict` and ``F C``."""
    if check:
        x, P = checked_estimate(x, P, "consider_predict")
        C = _checked_cross(x, C, "consider_predict")
    return (*predict(x, P, F, Q, check=check), F @ C)


def _block_diagonal(blocks):
    """``(..., m, m)`` from blocks ``(..., m_s, m_s)`` sharing their leading axes."""
    lead = blocks[0].shape[:-2]
    m = sum(b.shape[-1] for b in blocks)
    out = np.zeros(lead + (m, m))
    k = 0
    for b in blocks:
        d = b.shape[-1]
        out[..., k : k + d, k : k + d] = b
        k += d
    return out


def consider_update(x, P, C, B, observations: Sequence[Observation], check=True):
    """One consider update of stacked predictions with every observation of a step.

    ``B`` (n_b, n_b) is the biases' covariance; every observation carries its bias Jacobian ``G``
    (m_s, n_b); for a batch of filters (:class:`estimation.imm.IMM`) both may carry batch axes that
    broadcast against those of ``x``. Returns ``(x+, P+, C+, loglik (...), innovations)`` with
    ``innovations`` the list of ``(nu_s, S_ss)`` per observation (``S_ss`` the diagonal block of the
    joint ``S``).
    """
    step = "consider_update"
    if check:
        x, P = checked_estimate(x, P, step)
        C = _checked_cross(x, C, step)
        B = covariance(B, "B", step, semidefinite=True)
        observations = as_observations(observations, step)
    B = np.asarray(B, dtype=float)
    n_b = B.shape[-1]
    if C.shape[-1] != n_b:
        raise InvalidInputError(f"{step}: C has {C.shape[-1]} bias columns for a B of size {n_b}")
    try:  # a P that is not SPD fails, named, in measurement_moments; a singular one here
        Y = sym(np.linalg.inv(P))
    except np.linalg.LinAlgError:
        raise NotPositiveDefiniteError("predicted covariance P is singular") from None
    H, PHt, nu, Rt, G = [], [], [], [], []
    for obs in observations:
        if obs.G is None:
            raise InvalidInputError(f"{step}: every observation needs its bias Jacobian G")
        Gs = obs.G
        if Gs.shape[-2:] != (obs.model.dim, n_b):
            raise InvalidInputError(
                f"{step}: observation G has shape {Gs.shape}, expected (..., {obs.model.dim}, {n_b})"
            )
        zbar, Pzz, Pxz = measurement_moments(x, P, obs.model, obs.sensor, check=False)
        Hs = (Y @ Pxz).swapaxes(-1, -2)
        H.append(Hs)
        PHt.append(Pxz)
        nu.append(wrap_angle(obs.z - zbar, obs.model.angle_mask))
        Rt.append(obs.R + Pzz - Hs @ Pxz)
        G.append(Gs)
    if not H:
        return x, P, C, np.zeros(x.shape[:-1]), []
    H, PHt = np.concatenate(H, axis=-2), np.concatenate(PHt, axis=-1)  # (..., m, n), (..., n, m)
    nu, G = np.concatenate(nu, axis=-1), np.concatenate(G, axis=-2)  # (..., m), (B..., m, n_b)
    Gt = G.swapaxes(-1, -2)
    HCGt = H @ C @ Gt
    S = sym(H @ PHt + _block_diagonal(Rt) + HCGt + HCGt.swapaxes(-1, -2) + G @ B @ Gt)
    L = PHt + C @ Gt  # cov(x - x_hat, nu)
    K = np.linalg.solve(S, L.swapaxes(-1, -2)).swapaxes(-1, -2)
    x = x + (K @ nu[..., None])[..., 0]
    P = sym(P - K @ S @ K.swapaxes(-1, -2))
    C = C - K @ (H @ C + G @ B)
    innovations, k = [], 0
    for obs in observations:
        d = obs.model.dim
        innovations.append((nu[..., k : k + d], S[..., k : k + d, k : k + d]))
        k += d
    return x, P, C, gaussian_loglik(nu, S), innovations
