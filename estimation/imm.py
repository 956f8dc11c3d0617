"""Interacting multiple model estimator over cubature information filters (paper eq. 18-22).

Models (e.g. CV, CA, CT(|W|)) share one state; ``transition[i, j]`` is the probability of switching
from model i to model j in one step (rows sum to 1). One cycle (Bar-Shalom, Li & Kirubarajan 2001,
section 11.6.6; paper eq. 18-22):

1. mixing (eq. 18-19): ``c_j = sum_i pi_ij mu_i``, ``mu_{i|j} = pi_ij mu_i / c_j``,
   ``x0_j = sum_i mu_{i|j} x_i``, ``P0_j = sum_i mu_{i|j} (P_i + (x_i - x0_j)(x_i - x0_j)^T)``;
2. model-matched prediction ``x_j = F_j x0_j``, ``P_j = F_j P0_j F_j^T + Q_j``; a nonlinear model
   (:func:`estimation.models.ct_rate`) to first order, ``x_j = f_j(x0_j)`` with ``F_j`` its
   Jacobian at ``x0_j`` (:func:`estimation.cubature.predict_linearised`, which says why not the
   cubature rule), also for the cross-covariance with the biases in consider mode;
3. model-matched CIF update with the fused contributions of all sensors (``estimation.fusion``);
4. likelihood of model j from its innovations and their covariances, ``L_j = prod_s N(nu_s; 0, S_s)``
   (eq. 20: from the innovation, not from the information matrix), and mode probabilities
   ``mu_j = c_j L_j / sum_l c_l L_l`` (eq. 21, evaluated in log space);
5. combined output ``x = sum mu_j x_j``, ``P = sum mu_j (P_j + (x_j - x)(x_j - x)^T)`` (eq. 22).

All models are processed together as numpy stacks ``(M, n)`` and ``(M, n, n)``.

**A batch of filters.** An IMM started from ``x0 (B..., n)``, ``P0 (B..., n, n)`` is a stack of
independent filters of the same models and Markov chain (the runs of a Monte Carlo, the UAVs of a
run), stepped by the same calls: every array gains the batch axes in front (``x_models (B..., M,
n)``, ``mu (B..., M)``, ``x (B..., n)``), and so do the arrays of a step's observations (``z (B...,
m)``, ``R (B..., m, m)``, the sensor ``(B..., d)``, the bias Jacobian ``G (B..., m, n_b)``). Every
operation is the single filter's on a stack, so each filter of a batch computes exactly what it
computes alone (a product is a stack of the single filter's products, never one BLAS call over the
rows of the batch: its kernel, and so its rounding, would change with the batch size). ``B = ()``
is one filter.

**Checks.** The prior, the Markov chain and the models are checked when the IMM is built, and each
observation when it is made (:mod:`estimation.checks`), so a cycle does no further input checks. A
``transition``/``mu0`` pair under which a mode can get zero predicted probability ``c_j`` is refused
(``c_j > 0`` after the first step for every mode is the same as: every mode can be reached in one
step from a mode with ``mu0 > 0``; then ``c_j > 0`` at every later step); a mode whose probability
underflows to 0 later (an extreme likelihood ratio) is mixed with the weights ``mu`` instead of
``0/0``.

**Consider mode** (``bias_cov`` given): the observations carry bias Jacobians and step 3 is the
consider update of :mod:`estimation.consider`; every model also keeps the cross-covariance ``C_j``
of its error with the biases, mixed as ``C0_j = sum_i mu_{i|j} C_i`` (the biases' mean is zero in
every model, so there is no spread term) and predicted as ``F_j C0_j``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from estimation.augmented import BiasedMeasurement
from estimation.checks import InvalidInputError, covariance, finite, show
from estimation.consider import consider_predict, consider_update
from estimation.cubature import NOISE_FORMS, predict, predict_linearised
from estimation.fusion import cif_update, information_update
from estimation.linalg import inv_spd, sym
from estimation.measurement import Observation, as_observations
from estimation.models import MotionModel


def _mix(x, P, weights):
    """Weighted Gaussian mixture moments of ``x (..., M_in, n)``, ``P (..., M_in, n, n)``;
    ``weights (..., M_out, M_in)`` rows sum to 1."""
    *lead, M, n = x.shape
    xm = weights @ x
    d = x[..., None, :, :] - xm[..., :, None, :]  # (..., M_out, M_in, n)
    spread = (weights[..., :, :, None] * d).swapaxes(-1, -2) @ d
    within = (weights @ P.reshape(*lead, M, n * n)).reshape(*lead, -1, n, n)
    return xm, sym(within + spread)


def _with_model_axis(obs: Observation) -> Observation:
    """A batch's observation ``z (B..., m)``, ... as one that broadcasts over the models of each filter
    (``z (B..., 1, m)``, ...); it was checked when it was made."""
    out = object.__new__(Observation)
    model = obs.model
    if isinstance(model, BiasedMeasurement) and np.ndim(model.G) > 2:
        model = BiasedMeasurement(model.model, model.G[..., None, :, :], model.n)
    fields = {
        "z": obs.z[..., None, :],
        "R": obs.R[..., None, :, :] if obs.R.ndim > 2 else obs.R,
        "sensor": obs.sensor if obs.sensor is None or obs.sensor.ndim == 1 else obs.sensor[..., None, :],
        "model": model,
        "G": obs.G if obs.G is None or obs.G.ndim == 2 else obs.G[..., None, :, :],
    }
    for k, v in fields.items():
        object.__setattr__(out, k, v)
    return out


class IMM:
    """IMM-CIF over a list of linear motion models sharing one state layout.

    Parameters: ``models`` (MotionModel list), ``transition`` (M, M) Markov matrix, ``mu0`` (M,)
    initial mode probabilities, ``x0`` (n,) and ``P0`` (n, n) the initial estimate given to every
    model (``(B..., n)`` and ``(B..., n, n)``: a batch of filters), ``noise``: the CIF noise form (see
    :mod:`estimation.cubature`). ``bias_cov`` (n_b, n_b), or one per filter ``(B..., n_b, n_b)``,
    switches on consider mode, with ``C0`` (n, n_b) (``(B..., n, n_b)``) the initial error's
    cross-covariance with the biases (default zero).
    """

    def __init__(
        self,
        models: Sequence[MotionModel],
        transition,
        mu0,
        x0,
        P0,
        noise: str = "effective",
        bias_cov=None,
        C0=None,
    ):
        step = "IMM"
        M = len(models)
        if M < 1:
            raise InvalidInputError(f"{step}: models must contain at least one MotionModel")
        n = models[0].n
        if any(m.n != n for m in models):
            raise InvalidInputError(
                f"{step}: all models must share the state size; got {[m.n for m in models]}"
            )
        Pi = finite(transition, "transition", step, (M, M))
        if np.any(Pi < 0) or not np.allclose(Pi.sum(axis=1), 1.0):
            raise InvalidInputError(
                f"{step}: transition must be non-negative with rows summing to 1, got {show(Pi)}"
            )
        mu0 = finite(mu0, "mu0", step, (M,))
        if np.any(mu0 < 0) or not np.isclose(mu0.sum(), 1.0):
            raise InvalidInputError(f"{step}: mu0 must be non-negative and sum to 1, got {show(mu0)}")
        names = [m.name for m in models]
        unreachable = [names[j] for j in np.flatnonzero(((mu0 > 0) @ (Pi > 0)) == 0)]
        if unreachable:
            raise InvalidInputError(
                f"{step}: transition and mu0 give mode {', '.join(unreachable)} zero predicted probability "
                "(no mode with mu0 > 0 can switch to it), and a mode of zero probability has no mixed "
                "estimate; give it mu0 > 0 or a transition into it"
            )
        if noise not in NOISE_FORMS:
            raise InvalidInputError(f"{step}: noise must be one of {NOISE_FORMS}, got {noise!r}")
        x0 = finite(x0, "x0", step)
        if x0.ndim < 1 or x0.shape[-1] != n:
            raise InvalidInputError(f"{step}: x0 must have shape ({n},) or (..., {n}), got {x0.shape}")
        batch = x0.shape[:-1]
        P0 = covariance(P0, "P0", step, n)
        if P0.shape[:-2] != batch:
            raise InvalidInputError(f"{step}: P0 of shape {P0.shape} does not match x0 {x0.shape}")
        self.models = tuple(models)
        self.names = tuple(m.name for m in models)
        self.transition = Pi
        self.noise = noise
        self.batch_shape = batch
        self._F = np.stack([m.F for m in models])
        self._Q = np.stack([m.Q for m in models])
        self._nonlinear = tuple(j for j, m in enumerate(models) if not m.linear)
        self.mu = np.broadcast_to(mu0, batch + (M,)).copy()
        self.x_models = np.repeat(x0[..., None, :], M, axis=-2)
        self.P_models = np.repeat(P0[..., None, :, :], M, axis=-3)
        self.c_bar = self.mu.copy()
        self.loglik = np.zeros(batch + (M,))
        self.innovations: list = []
        self.contributions = None  # the last update's per-model (i, I), white mode
        self._combined = (x0.copy(), P0.copy())
        self.bias_cov = self.C_models = None
        if bias_cov is not None:
            if noise != "effective":
                raise InvalidInputError(
                    f"{step}: consider mode (bias_cov) needs noise = 'effective', got {noise!r}"
                )
            B = covariance(bias_cov, "bias_cov", step, semidefinite=True)
            n_b = B.shape[-1]
            if B.ndim > 2 and B.shape[:-2] != batch:
                raise InvalidInputError(f"{step}: bias_cov of shape {B.shape} does not match x0 {x0.shape}")
            C0 = np.zeros(batch + (n, n_b)) if C0 is None else finite(C0, "C0", step, batch + (n, n_b))
            self.bias_cov = B
            self._B = B[..., None, :, :] if B.ndim > 2 else B  # over the models of each filter
            self.C_models = np.repeat(C0[..., None, :, :], M, axis=-3)

    # -- one cycle ----------------------------------------------------------------------------
    def predict(self):
        """Mixing and model-matched prediction; combined output is the predicted mixture."""
        # filter by filter, (B..., 1, M) @ (M, M): mu (B, M) @ transition would be one gemm over the
        # batch's rows (a gemv for B = 1), rounded differently for different B
        c_bar = (self.mu[..., None, :] @ self.transition)[..., 0, :]
        weights = (self.transition * self.mu[..., :, None]).swapaxes(-1, -2)  # [j, i] = pi_ij mu_i
        if np.all(c_bar > 0.0):
            weights /= c_bar[..., :, None]  # mu_{i|j}
        else:  # a mode whose probability underflowed to 0: mix it like the combined estimate
            alive = c_bar > 0
            mixed = weights / np.where(alive, c_bar, 1.0)[..., :, None]
            weights = np.where(alive[..., :, None], mixed, self.mu[..., None, :])
        x0, P0 = _mix(self.x_models, self.P_models, weights)
        if self.bias_cov is None:
            x, P = predict(x0, P0, self._F, self._Q, check=False)
        else:
            *lead, M, n, n_b = self.C_models.shape
            C0 = (weights @ self.C_models.reshape(*lead, M, n * n_b)).reshape(*lead, -1, n, n_b)
            x, P, C = consider_predict(x0, P0, C0, self._F, self._Q, check=False)
        for j in self._nonlinear:  # their linear stand-in above is replaced by the first-order step
            m, xj, Pj = self.models[j], x0[..., j, :], P0[..., j, :, :]
            x[..., j, :], P[..., j, :, :], Fj = predict_linearised(xj, Pj, m.transition, m.noise(xj))
            if self.bias_cov is not None:
                C[..., j, :, :] = Fj @ C0[..., j, :, :]
        self.x_models, self.P_models = x, P
        if self.bias_cov is not None:
            self.C_models = C
        self.c_bar = c_bar
        self.mu = c_bar
        self._combine()

    def update(self, observations: Observation | Sequence[Observation]):
        """Fuse all observations (one list per time step) model by model; update mode probabilities."""
        observations = as_observations(observations, "IMM.update")
        if len(observations) == 0:
            self.innovations, self.contributions = [], None
            return
        if self.batch_shape:
            observations = tuple(_with_model_axis(o) for o in observations)
        if self.bias_cov is None:
            self.x_models, self.P_models, loglik, self.innovations, self.contributions = cif_update(
                self.x_models, self.P_models, observations, self.noise, check=False, contributions=True
            )
        else:
            self.x_models, self.P_models, self.C_models, loglik, self.innovations = consider_update(
                self.x_models, self.P_models, self.C_models, self._B, observations, check=False
            )
        self._modes(loglik)

    def update_information(self, i, I):
        """Update every model with information contributions formed elsewhere, ``i (B..., n)`` and
        ``I (B..., n, n)`` (the same for every model; e.g. the sum over UAVs of their local filters'
        :meth:`mode_weighted_contributions`, paper eq. 47), and the mode probabilities with each
        model's likelihood of them (:func:`estimation.fusion.information_update`). White mode only."""
        if self.bias_cov is not None:
            raise InvalidInputError("IMM.update_information: not in consider mode (bias_cov given)")
        i = finite(i, "i", "IMM.update_information", self.batch_shape + (self.x_models.shape[-1],))
        I = covariance(I, "I", "IMM.update_information", self.x_models.shape[-1], semidefinite=True)
        self.x_models, self.P_models, loglik = information_update(
            self.x_models, self.P_models, i[..., None, :], I[..., None, :, :]
        )
        self.innovations, self.contributions = [], None
        self._modes(loglik)

    def mode_weighted_contributions(self):
        """The last update's information contributions weighted by the updated mode probabilities,
        ``(sum_j mu_j i_j (B..., n), sum_j mu_j I_j (B..., n, n))`` (paper eq. 46): what this filter
        hands a central filter. White mode, after :meth:`update` with observations."""
        if self.contributions is None:
            raise InvalidInputError(
                "IMM.mode_weighted_contributions: no contributions (call update with observations first)"
            )
        i, I = self.contributions
        return np.einsum("...m,...ma->...a", self.mu, i), np.einsum("...m,...mab->...ab", self.mu, I)

    def _modes(self, loglik):
        """Mode probabilities from the models' log-likelihoods of this step (eq. 21)."""
        self.loglik = loglik
        if np.all(self.c_bar > 0.0):
            a = np.log(self.c_bar) + loglik
        else:  # log 0 = -inf: a mode of zero probability stays there
            with np.errstate(divide="ignore"):
                a = np.log(self.c_bar) + loglik
        a -= a.max(axis=-1, keepdims=True)
        mu = np.exp(a)
        self.mu = mu / mu.sum(axis=-1, keepdims=True)
        self._combine()

    def step(self, observations):
        self.predict()
        self.update(observations)
        return self.x, self.P

    def _combine(self):
        self._combined = None  # computed when first read

    def _output(self):
        if self._combined is None:
            x, P = _mix(self.x_models, self.P_models, self.mu[..., None, :])
            self._combined = (x[..., 0, :], P[..., 0, :, :])
        return self._combined

    @property
    def x(self):
        """Combined estimate ``sum_j mu_j x_j`` (n,) (``(B..., n)`` for a batch)."""
        return self._output()[0]

    @property
    def P(self):
        """Combined covariance (n, n), spread of the means included."""
        return self._output()[1]

    @property
    def C(self):
        """Combined cross-covariance with the biases ``sum_j mu_j C_j`` (n, n_b); consider mode only."""
        if self.C_models is None:
            raise AttributeError("C exists in consider mode only (IMM(..., bias_cov=B))")
        return np.einsum("...m,...mab->...ab", self.mu, self.C_models)

    @property
    def information(self):
        """Combined information matrix ``Y = P^-1`` (what the planner takes)."""
        return inv_spd(self.P, "combined covariance P")
