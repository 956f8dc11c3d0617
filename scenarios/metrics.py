"""Tracking metrics (docs/closed-loop.md): RMSE over Monte-Carlo runs and NEES.

RMSE over runs per time step (a curve) and over all runs and the steps after a start-up transient
(one number; the excluded span is reported alongside), the RMSE over the last part of the run
(:func:`rmse_end`) and the RMSE at the final time. The inputs
are per-run squared errors, so that one function serves any error (horizontal position, 3-D
position, velocity) of any experiment.
"""

from __future__ import annotations

import numpy as np


def rmse_curve(sq) -> np.ndarray:
    """RMSE over runs per time step, ``sqrt(mean_runs sq[:, k])``, from squared errors ``sq (runs, K)``."""
    return np.sqrt(np.mean(np.asarray(sq, dtype=float), axis=0))


def rmse(sq, t, transient_s: float):
    """``(curve (K,), after_transient, final)`` from squared errors ``sq (runs, K)`` at times ``t (K,)``.

    ``curve[k] = sqrt(mean_runs sq[:, k])``; ``after_transient = sqrt(mean sq[:, t >= transient_s])``;
    ``final = curve[-1]``.
    """
    sq = np.asarray(sq, dtype=float)
    keep = np.asarray(t) >= transient_s
    if not keep.any():
        raise ValueError(f"transient_s = {transient_s} leaves no step (last time {t[-1]})")
    curve = rmse_curve(sq)
    return curve, float(np.sqrt(np.mean(sq[:, keep]))), float(curve[-1])


#: the share of the run at its end over which :func:`rmse_end` averages
END_FRACTION = 0.1


def rmse_end(sq, t, fraction: float = END_FRACTION) -> float:
    """RMSE over all runs and the steps in the last ``fraction`` of the run,
    ``t >= t[-1] - fraction (t[-1] - t[0])``, from squared errors ``sq (runs, K)`` at times ``t (K,)``:
    the converged error, less noisy than the last step alone."""
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    t = np.asarray(t, dtype=float)
    keep = t >= t[-1] - fraction * (t[-1] - t[0])
    return float(np.sqrt(np.mean(np.asarray(sq, dtype=float)[:, keep])))


def nees(err, P):
    """Normalised estimation error squared ``e^T P^-1 e`` for ``err (..., n)`` and ``P (..., n, n)``."""
    err = np.asarray(err, dtype=float)
    # a product and a sum over the last axis: the same operations for one error as for a stack of them
    return np.sum(err * np.linalg.solve(P, err[..., None])[..., 0], axis=-1)
