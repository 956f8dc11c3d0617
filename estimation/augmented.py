"""Sensor biases estimated as states: the target state augmented with constant biases.

    x_a = [x; b],   F_a = blockdiag(F, I),   Q_a = blockdiag(Q, q_b I),   z_s = h_s(x) + G_s b + v_s,

with ``b`` the systematic errors of all sensors stacked, ``G_s`` sensor s's bias Jacobian and ``q_b``
a random walk on the biases (0: constant). The cubature filters and the IMM run unchanged on the
augmented state (:func:`augmented_models`, :class:`BiasedMeasurement`), started from
``[[P0, C0], [C0^T, B]]`` (:func:`augmented_prior`). Unlike the consider filter
(:mod:`estimation.consider`), the biases are estimated: where the geometry separates a bias from the
target's state (several sensors at different bearings, or one whose line of sight turns) its
variance falls below its prior, elsewhere it stays (:func:`bias_std_ratio` says which).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import block_diag

from estimation.checks import finite
from estimation.measurement import LinearPosition, RangeAzimuthElevation, RangeBearing
from estimation.models import MotionModel


def augmented_models(models, n_bias: int, q_bias: float = 0.0) -> list[MotionModel]:
    """Each motion model with ``n_bias`` constant (or, with ``q_bias > 0``, random-walk) biases appended."""
    if n_bias < 1:
        raise ValueError(f"n_bias must be >= 1, got {n_bias}")
    if not q_bias >= 0.0:
        raise ValueError(f"q_bias must be >= 0, got {q_bias!r}")
    return [
        replace(
            m,
            F=block_diag(m.F, np.eye(n_bias)),
            Q=block_diag(m.Q, q_bias * np.eye(n_bias)),
            noise=None if m.noise is None else _with_bias_noise(m.noise, m.n, q_bias),
        )
        for m in models
    ]


def _with_bias_noise(noise, n, q_bias):
    """A state-dependent noise of the target part (its transition passes the biases through) with the
    biases' random walk on the rest."""

    def augmented(x):
        out = noise(x)  # (..., n + n_b, n + n_b), zero outside the target block
        k = np.arange(n, x.shape[-1])
        out[..., k, k] += q_bias
        return out

    return augmented


def augmented_prior(x0, P0, C0, B):
    """``(x0_a, P0_a)``: the target prior with the biases' (zero mean, covariance ``B``, cross-covariance
    ``C0 = cov(x - x_hat, b)``) appended; each may carry the same batch axes in front."""
    x0, P0, C0, B = (np.asarray(a, dtype=float) for a in (x0, P0, C0, B))
    lead = x0.shape[:-1]
    n_b = B.shape[-1]
    B = np.broadcast_to(B, lead + (n_b, n_b))
    top = np.concatenate([P0, C0], axis=-1)
    bottom = np.concatenate([C0.swapaxes(-1, -2), B], axis=-1)
    return np.concatenate([x0, np.zeros(lead + (n_b,))], axis=-1), np.concatenate([top, bottom], axis=-2)


@dataclass(frozen=True, eq=False)
class BiasedMeasurement:
    """A measurement model of the target part of an augmented state plus the biases' effect ``G b``;
    ``G`` is (m, n_b), or one per filter of a batch ``(B..., m, n_b)``."""

    model: RangeBearing | RangeAzimuthElevation | LinearPosition
    G: np.ndarray
    n: int = 6

    @property
    def angle_mask(self):
        return self.model.angle_mask

    @property
    def dim(self) -> int:
        return self.model.dim

    def h(self, x, sensor=None, check=True):
        """``(..., n + n_b)`` augmented states -> ``(..., m)``."""
        if check:
            x = finite(x, "x", "BiasedMeasurement.h")
        # a batch's G (B..., m, n_b) meets cubature points (B..., 2n, n + n_b): the same product on a stack
        Gt = np.swapaxes(np.asarray(self.G), -1, -2)
        return self.model.h(x[..., : self.n], sensor, check) + x[..., self.n :] @ Gt


def bias_std_ratio(P_a, B, n: int = 6) -> np.ndarray:
    """Each bias's posterior std over its prior std (1: the data told nothing; NaN where the prior is 0)."""
    prior = np.sqrt(np.diagonal(np.asarray(B, dtype=float), axis1=-2, axis2=-1))
    post = np.sqrt(np.diagonal(np.asarray(P_a)[..., n:, n:], axis1=-2, axis2=-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(prior > 0, post / prior, np.nan)
