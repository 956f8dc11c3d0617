"""Multi-sensor information fusion (SPEC section 3; the corrected form of paper eq. 47).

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


def cif_update(x, P, observations, noise="effective", check=True):
    """One fused cubature-information update of stacked predictions ``x (..., n)``, ``P (..., n, n)``.

    ``Y = P^-1``, every observation's contribution against it, ``Y+ = Y + sum I``,
    ``y+ = Y x + sum i``, back to moments. Returns ``(x+, P+, loglik (...), innovations)``.
    """
    if check:
        x, P = checked_estimate(x, P, "cif_update")
        observations = as_observations(observations, "cif_update")
    # P is SPD-checked by the Cholesky factor of the cubature points just after, so the inversion
    # here only needs to catch an exactly singular matrix
    try:
        Y = sym(np.linalg.inv(P))
    except np.linalg.LinAlgError:
        raise NotPositiveDefiniteError("predicted covariance P is singular") from None
    sum_i, sum_I, loglik, innovations = local_contributions(x, P, Y, observations, noise, check=False)
    Y, y = fuse(Y, (Y @ x[..., None])[..., 0], sum_I, sum_i)
    x, P = information_to_moments(Y, y, check=False)
    return x, P, loglik, innovations
