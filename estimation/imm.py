"""Interacting multiple model estimator over cubature information filters (SPEC section 3).

Models (e.g. CV, CA, CT(|W|)) share one state; ``transition[i, j]`` is the probability of switching
from model i to model j in one step (rows sum to 1). One cycle (Bar-Shalom, Li & Kirubarajan 2001,
section 11.6.6; paper eq. 18-22):

1. mixing (eq. 18-19): ``c_j = sum_i pi_ij mu_i``, ``mu_{i|j} = pi_ij mu_i / c_j``,
   ``x0_j = sum_i mu_{i|j} x_i``, ``P0_j = sum_i mu_{i|j} (P_i + (x_i - x0_j)(x_i - x0_j)^T)``;
2. model-matched prediction ``x_j = F_j x0_j``, ``P_j = F_j P0_j F_j^T + Q_j``;
3. model-matched CIF update with the fused contributions of all sensors (``estimation.fusion``);
4. likelihood of model j from its innovations and their covariances, ``L_j = prod_s N(nu_s; 0, S_s)``
   (eq. 20: from the innovation, not from the information matrix), and mode probabilities
   ``mu_j = c_j L_j / sum_l c_l L_l`` (eq. 21, evaluated in log space);
5. combined output ``x = sum mu_j x_j``, ``P = sum mu_j (P_j + (x_j - x)(x_j - x)^T)`` (eq. 22).

All models are processed together as numpy stacks ``(M, n)`` and ``(M, n, n)``.

**Consider mode** (``bias_cov`` given): the observations carry bias Jacobians and step 3 is the
consider update of :mod:`estimation.consider`; every model also keeps the cross-covariance ``C_j``
of its error with the biases, mixed as ``C0_j = sum_i mu_{i|j} C_i`` (the biases' mean is zero in
every model, so there is no spread term) and predicted as ``F_j C0_j``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from estimation.consider import consider_predict, consider_update
from estimation.cubature import NOISE_FORMS, predict
from estimation.fusion import cif_update
from estimation.linalg import check_spd, inv_spd, sym
from estimation.measurement import Observation
from estimation.models import MotionModel


def _mix(x, P, weights):
    """Weighted Gaussian mixture moments; ``weights (M_out, M_in)`` rows sum to 1."""
    M, n = x.shape
    xm = weights @ x
    d = x[None, :, :] - xm[:, None, :]  # (M_out, M_in, n)
    spread = (weights[:, :, None] * d).swapaxes(-1, -2) @ d
    within = (weights @ P.reshape(M, n * n)).reshape(-1, n, n)
    return xm, sym(within + spread)


class IMM:
    """IMM-CIF over a list of linear motion models sharing one state layout.

    Parameters: ``models`` (MotionModel list), ``transition`` (M, M) Markov matrix, ``mu0`` (M,)
    initial mode probabilities, ``x0`` (n,) and ``P0`` (n, n) the initial estimate given to every
    model, ``noise``: the CIF noise form (see :mod:`estimation.cubature`). ``bias_cov`` (n_b, n_b)
    switches on consider mode, with ``C0`` (n, n_b) the initial error's cross-covariance with the
    biases (default zero).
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
        M = len(models)
        if M < 1:
            raise ValueError("models must contain at least one MotionModel")
        n = models[0].n
        if any(m.n != n for m in models):
            raise ValueError(f"all models must share the state size; got {[m.n for m in models]}")
        Pi = np.asarray(transition, dtype=float)
        if Pi.shape != (M, M) or np.any(Pi < 0) or not np.allclose(Pi.sum(axis=1), 1.0):
            raise ValueError(f"transition must be ({M}, {M}), non-negative, rows summing to 1")
        mu0 = np.asarray(mu0, dtype=float)
        if mu0.shape != (M,) or np.any(mu0 < 0) or not np.isclose(mu0.sum(), 1.0):
            raise ValueError(f"mu0 must be ({M},), non-negative and sum to 1, got {mu0}")
        if noise not in NOISE_FORMS:
            raise ValueError(f"noise must be one of {NOISE_FORMS}, got {noise!r}")
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (n,):
            raise ValueError(f"x0 must have shape ({n},), got {x0.shape}")
        P0 = check_spd(np.asarray(P0, dtype=float), "initial covariance P0")
        self.models = tuple(models)
        self.names = tuple(m.name for m in models)
        self.transition = Pi
        self.noise = noise
        self._F = np.stack([m.F for m in models])
        self._Q = np.stack([m.Q for m in models])
        self.mu = mu0.copy()
        self.x_models = np.repeat(x0[None], M, axis=0)
        self.P_models = np.repeat(P0[None], M, axis=0)
        self.c_bar = mu0.copy()
        self.loglik = np.zeros(M)
        self.innovations: list = []
        self._combined = (x0.copy(), P0.copy())
        self.bias_cov = self.C_models = None
        if bias_cov is not None:
            if noise != "effective":
                raise ValueError(f"consider mode (bias_cov) needs noise = 'effective', got {noise!r}")
            B = np.asarray(bias_cov, dtype=float)
            if B.ndim != 2 or B.shape[0] != B.shape[1] or not np.allclose(B, B.T):
                raise ValueError(f"bias_cov must be a symmetric (n_b, n_b) matrix, got shape {B.shape}")
            if np.linalg.eigvalsh(B).min() < -1e-12 * max(1.0, np.abs(B).max()):
                raise ValueError("bias_cov must be positive semi-definite")
            C0 = np.zeros((n, B.shape[0])) if C0 is None else np.asarray(C0, dtype=float)
            if C0.shape != (n, B.shape[0]):
                raise ValueError(f"C0 must have shape {(n, B.shape[0])}, got {C0.shape}")
            self.bias_cov = B
            self.C_models = np.repeat(C0[None], M, axis=0)

    # -- one cycle ----------------------------------------------------------------------------
    def predict(self):
        """Mixing and model-matched prediction; combined output is the predicted mixture."""
        c_bar = self.mu @ self.transition
        weights = (self.transition * self.mu[:, None]).T / c_bar[:, None]  # [j, i] = mu_{i|j}
        x0, P0 = _mix(self.x_models, self.P_models, weights)
        if self.bias_cov is None:
            self.x_models, self.P_models = predict(x0, P0, self._F, self._Q)
        else:
            M, n, n_b = self.C_models.shape
            C0 = (weights @ self.C_models.reshape(M, n * n_b)).reshape(-1, n, n_b)
            self.x_models, self.P_models, self.C_models = consider_predict(x0, P0, C0, self._F, self._Q)
        self.c_bar = c_bar
        self.mu = c_bar
        self._combine()

    def update(self, observations: Observation | Sequence[Observation]):
        """Fuse all observations (one list per time step) model by model; update mode probabilities."""
        if isinstance(observations, Observation):
            observations = (observations,)
        if len(observations) == 0:
            self.innovations = []
            return
        if self.bias_cov is None:
            self.x_models, self.P_models, loglik, self.innovations = cif_update(
                self.x_models, self.P_models, observations, self.noise
            )
        else:
            self.x_models, self.P_models, self.C_models, loglik, self.innovations = consider_update(
                self.x_models, self.P_models, self.C_models, self.bias_cov, observations
            )
        self.loglik = loglik
        a = np.log(self.c_bar) + loglik
        a -= a.max()
        mu = np.exp(a)
        self.mu = mu / mu.sum()
        self._combine()

    def step(self, observations):
        self.predict()
        self.update(observations)
        return self.x, self.P

    def _combine(self):
        self._combined = None  # computed when first read

    def _output(self):
        if self._combined is None:
            x, P = _mix(self.x_models, self.P_models, self.mu[None, :])
            self._combined = (x[0], P[0])
        return self._combined

    @property
    def x(self):
        """Combined estimate ``sum_j mu_j x_j`` (n,)."""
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
        return np.tensordot(self.mu, self.C_models, axes=1)

    @property
    def information(self):
        """Combined information matrix ``Y = P^-1`` (what the planner takes)."""
        return inv_spd(self.P, "combined covariance P")
