"""Small, guarded linear algebra for covariance and information matrices.

Filters keep every covariance ``P`` and information matrix ``Y = P^-1`` symmetric positive
definite: results are symmetrised, and factorisations and inverses go through :func:`chol`, which
raises a :class:`~estimation.checks.NotPositiveDefiniteError` naming the matrix instead of numpy's
bare ``LinAlgError`` (or, for NaN, nothing at all).
All functions accept stacks ``(..., n, n)``.
"""

from __future__ import annotations

import numpy as np

from estimation.checks import NotPositiveDefiniteError, smallest_eigenvalue

__all__ = ["NotPositiveDefiniteError", "chol", "gaussian_loglik", "inv_small", "inv_spd", "sym"]


def sym(A):
    """``(A + A^T) / 2`` over the last two axes."""
    return 0.5 * (A + A.swapaxes(-1, -2))


def _describe(A, what):
    lam = smallest_eigenvalue(A)
    if np.isnan(lam):
        return f"{what} has non-finite entries"
    return f"{what} is not positive definite (smallest eigenvalue {lam:.3e})"


def chol(A, what="matrix"):
    """Lower Cholesky factor of a stack of SPD matrices, with a clear error when one is not SPD.

    ``what`` names the matrix in the error (e.g. ``"predicted covariance P of model CT"``).
    """
    try:
        L = np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        raise NotPositiveDefiniteError(_describe(A, what)) from None
    if not np.isfinite(L).all():  # numpy lets NaN through without raising
        raise NotPositiveDefiniteError(_describe(A, what))
    return L


def inv_spd(A, what="matrix"):
    """Inverse of a stack of SPD matrices, symmetrised; raises if one is not SPD (by its Cholesky
    factor: an indefinite matrix has an inverse, but not one that is a covariance)."""
    chol(A, what)
    return sym(np.linalg.inv(A))


_LOG_2PI = float(np.log(2.0 * np.pi))


def inv_small(A):
    """Inverse of a stack of small matrices; closed form for 2x2 (the range/bearing case)."""
    if A.shape[-2:] != (2, 2):
        return np.linalg.inv(A)
    a, b, c, d = A[..., 0, 0], A[..., 0, 1], A[..., 1, 0], A[..., 1, 1]
    det = a * d - b * c
    out = np.empty_like(A)
    out[..., 0, 0] = d / det
    out[..., 0, 1] = -b / det
    out[..., 1, 0] = -c / det
    out[..., 1, 1] = a / det
    return out


def gaussian_loglik(nu, S, what="innovation covariance S", check=True):
    """``log N(nu; 0, S)`` for stacks ``nu (..., m)``, ``S (..., m, m)``; raises
    :class:`NotPositiveDefiniteError` naming ``what`` if an ``S`` is not SPD (``check=False``: the
    caller knows it is, e.g. ``S = Pzz + R`` with ``R`` checked; then only the 2x2 case skips it)."""
    m = nu.shape[-1]
    if m == 2:  # closed form, the range/bearing case
        a, b, d = S[..., 0, 0], S[..., 0, 1], S[..., 1, 1]  # S symmetric
        det = a * d - b * b
        if check and not ((a > 0) & (det > 0)).all():
            raise NotPositiveDefiniteError(_describe(S, what))
        n0, n1 = nu[..., 0], nu[..., 1]
        quad = (d * n0 * n0 + n1 * (a * n1 - 2.0 * b * n0)) / det
        return -0.5 * (quad + np.log(det)) - _LOG_2PI
    L = chol(S, what)
    u = np.linalg.solve(L, nu[..., None])[..., 0]
    logdet = 2.0 * np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1)), axis=-1)
    return -0.5 * (np.sum(u * u, axis=-1) + logdet + m * np.log(2.0 * np.pi))
