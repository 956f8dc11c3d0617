"""Multi-sensor information fusion (the corrected form of paper eq. 47; docs/estimation.md).

In information form the fused update is additive: with every sensor's contribution ``(i_s, I_s)``
computed against the same prediction,

    Y+ = Y- + sum_s I_s,        y+ = y- + sum_s i_s,

done model by model inside the IMM. (The paper's eq. 47 swaps ``i`` and ``I``.) For linear sensors
this equals updating with the sensors one after another in any order; the fused innovation
likelihood of a model is the product of the sensors' likelihoods. The observations are checked
when they are made (:class:`~estimation.measurement.Observation`); :func:`cif_update` and
:func:`local_contributions` check the prediction (``check=False`` for a caller that has).
"""

from __future__ import annotations

import numpy as np

from estimation.checks import covariance
from estimation.cubature import checked_estimate, cif_contribution, information_to_moments
from estimation.linalg import NotPositiveDefiniteError, sym
from estimation.measurement import as_observations


def local_contributions(x, P, Y, observations, noise="effective", check=True):
    """Contributions of each observation against one prediction (stacks over models allowed).

    Returns ``(sum_i, sum_I, loglik, innovations)``: summed ``i (..., n)``, ``I (..., n, n)``, the
    summed log-likelihood ``(...)`` and a list of ``(nu, S)`` per observation.
    """
    if check:
        x, P = checked_estimate(x, P, "local_contributions")
        Y = covariance(Y, "Y", "local_contributions", x.shape[-1])
        observations = as_observations(observations, "local_contributions")
    sum_i = sum_I = loglik = 0.0
    innovations = []
    for obs in observations:
        i, I, nu, S, ll = cif_contribution(x, P, Y, obs.z, obs.R, obs.model, obs.sensor, noise, check=False)
        sum_i, sum_I, loglik = sum_i + i, sum_I + I, loglik + ll
        innovations.append((nu, S))
    if not innovations:
        return np.zeros_like(x), np.zeros_like(P), np.zeros(x.shape[:-1]), innovations
    return sum_i, sum_I, loglik, innovations


def fuse(Y, y, sum_I, sum_i):
    """Global information = predicted + sum of local contributions: ``(Y + sum I, y + sum i)``."""
    return Y + sum_I, y + sum_i


def _information(P):
    """``Y = P^-1`` of a prediction; an exactly singular ``P`` is a one-line error."""
    try:
        return sym(np.linalg.inv(P))
    except np.linalg.LinAlgError:
        raise NotPositiveDefiniteError("predicted covariance P is singular") from None


def cif_update(x, P, observations, noise="effective", check=True, contributions=False):
    """One fused cubature-information update of stacked predictions ``x (..., n)``, ``P (..., n, n)``.

    ``Y = P^-1``, every observation's contribution against it, ``Y+ = Y + sum I``,
    ``y+ = Y x + sum i``, back to moments. Returns ``(x+, P+, loglik (...), innovations)``, and with
    ``contributions`` also the summed ``(i (..., n), I (..., n, n))``.
    """
    if check:
        x, P = checked_estimate(x, P, "cif_update")
        observations = as_observations(observations, "cif_update")
    # P is SPD-checked by the Cholesky factor of the cubature points just after, so the inversion
    # here only needs to catch an exactly singular matrix
    Y = _information(P)
    sum_i, sum_I, loglik, innovations = local_contributions(x, P, Y, observations, noise, check=False)
    Y, y = fuse(Y, (Y @ x[..., None])[..., 0], sum_I, sum_i)
    x, P = information_to_moments(Y, y, check=False)
    return (x, P, loglik, innovations, (sum_i, sum_I)) if contributions else (x, P, loglik, innovations)


#: eigenvalues of a summed information matrix below this share of its largest are taken as zero
#: (the directions the contributions carry no information about, e.g. the velocity of position fixes)
RANK_TOL = 1e-6


def information_update(x, P, i, I):
    """Update stacked predictions ``x (..., n)``, ``P (..., n, n)`` with information contributions
    ``i (..., n)``, ``I (..., n, n)`` formed elsewhere (e.g. the mode-weighted contributions of local
    filters, paper eq. 46-47): ``Y+ = Y- + I``, ``y+ = Y- x + i``.

    Returns ``(x+, P+, loglik (...))``. The log-likelihood is that of the contributions as a
    pseudo-measurement: ``i = I x + w`` with ``w ~ N(0, I)``, so ``i ~ N(I x-, I P- I + I)`` given
    the prediction, evaluated on the range of ``I`` (eigenvalues above :data:`RANK_TOL` of the
    largest; the constant of the projection is the same for every prediction of a stack that shares
    ``I``, so mode probabilities do not depend on it).
    """
    Y = _information(P)
    x_new, P_new = information_to_moments(*fuse(Y, (Y @ x[..., None])[..., 0], I, i), check=False)
    lam, V = np.linalg.eigh(sym(I))
    keep = lam > RANK_TOL * lam[..., -1:]
    # u = V^T i on the kept directions: N(Lam V^T x, Lam V^T P V Lam + Lam); the others get mean 0,
    # unit variance and u = 0, a constant of every prediction
    lam_k = np.where(keep, lam, 0.0)
    Vt = V.swapaxes(-1, -2)
    u = np.where(keep, (Vt @ i[..., None])[..., 0], 0.0)
    mean = lam_k * (Vt @ x[..., None])[..., 0]
    D = (
        lam_k[..., :, None] * (Vt @ P @ V) * lam_k[..., None, :]
        + np.eye(lam.shape[-1]) * np.where(keep, lam, 1.0)[..., None, :]
    )
    S = sym(D)
    r = u - mean
    L = np.linalg.cholesky(S)
    w = np.linalg.solve(L, r[..., None])[..., 0]
    loglik = -0.5 * np.sum(w * w, axis=-1) - np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1)), axis=-1)
    loglik -= 0.5 * keep.sum(axis=-1) * np.log(2 * np.pi)
    return x_new, P_new, loglik
