"""Input checks of the estimation entry points: a bad number is refused at the step that receives it.

Every public entry point of :mod:`estimation` (filters, IMM, fusion, measurement models, attitude
correction, Fisher information) checks its numerical arguments before using them, so that a NaN
measurement or a negative variance is reported where it enters, naming the argument, instead of
turning the state into NaN and failing a step later. The errors are ``ValueError`` subclasses with
a one-line message ``"STEP: ARGUMENT ..."``:

* :class:`NonFiniteError`: NaN or infinite entries;
* :class:`NotSymmetricError`: a covariance whose asymmetry exceeds :data:`SYMMETRY_RTOL` times its
  largest entry (rounding-level asymmetry is accepted and symmetrised);
* :class:`NotPositiveDefiniteError`: a covariance (or a filter's own covariance after a diverged
  step) that is not positive definite; also a ``numpy.linalg.LinAlgError``;
* :class:`InvalidInputError`: the base, and the other preconditions (shapes, a target at the
  sensor position, a Markov chain that can give a mode zero probability).

The functions that run inside the filters' inner loop take ``check=False`` from a caller that has
checked its inputs once (the IMM checks its observations when they are made and its prior when it
is built), so the checks cost little per step.
"""

from __future__ import annotations

import math

import numpy as np

#: relative asymmetry ``max|P - P^T| / max|P|`` above which a covariance is refused
SYMMETRY_RTOL = 1e-8


class InvalidInputError(ValueError):
    """A number given to an estimation step cannot be used; the message names the step and argument."""


class NonFiniteError(InvalidInputError):
    """An argument has NaN or infinite entries."""


class NotSymmetricError(InvalidInputError):
    """A covariance argument is not symmetric."""


class NotPositiveDefiniteError(InvalidInputError, np.linalg.LinAlgError):
    """A matrix that must be symmetric positive definite is not (bad input, or a diverged filter)."""


def show(a) -> str:
    """A short one-line rendering of an array for a message."""
    s = np.array2string(np.asarray(a), threshold=12, edgeitems=3, precision=4, separator=", ")
    return " ".join(s.split())


def _all_finite(a: np.ndarray) -> bool:
    if a.size <= 16:  # tolist + math is several times cheaper than np.isfinite for tiny arrays
        return all(map(math.isfinite, a.ravel().tolist()))
    return bool(np.isfinite(a).all())


def finite(a, name: str, step: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``a`` as a float array after checking it is finite (and has ``shape``, if given)."""
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{step}: {name} must be numeric, got {a!r}") from None
    if shape is not None and a.shape != shape:
        raise InvalidInputError(f"{step}: {name} must have shape {shape}, got {a.shape}")
    if not _all_finite(a):
        raise NonFiniteError(f"{step}: {name} has non-finite entries: {show(a)}")
    return a


def smallest_eigenvalue(A) -> float:
    """Smallest eigenvalue over a stack of (symmetrised) matrices, NaN if any entry is not finite."""
    A = np.asarray(A, dtype=float)
    if not np.isfinite(A).all():
        return math.nan
    return float(np.linalg.eigvalsh(0.5 * (A + A.swapaxes(-1, -2))).min())


def covariance(P, name: str, step: str, n: int | None = None, semidefinite: bool = False) -> np.ndarray:
    """``P`` (``(..., n, n)``) symmetrised after checking it is a finite, symmetric, positive definite
    (or, with ``semidefinite``, positive semi-definite) stack of covariances."""
    P = finite(P, name, step)
    if P.ndim < 2 or P.shape[-1] != P.shape[-2] or (n is not None and P.shape[-1] != n):
        size = "(n, n)" if n is None else f"({n}, {n})"
        raise InvalidInputError(f"{step}: {name} must be a square {size} matrix, got shape {P.shape}")
    if P.shape[-2:] == (2, 2) and P.ndim == 2:  # the measurement-noise case, in scalars
        a, b, c, d = P.ravel().tolist()
        scale = max(abs(a), abs(b), abs(c), abs(d))
        if abs(b - c) <= SYMMETRY_RTOL * scale and a > 0 and a * d - b * c > 0:
            return P if b == c else 0.5 * (P + P.T)
    Pt = P.swapaxes(-1, -2)
    asym = float(np.abs(P - Pt).max()) if P.size else 0.0
    if asym > SYMMETRY_RTOL * float(np.abs(P).max()):
        raise NotSymmetricError(f"{step}: {name} is not symmetric (max |{name} - {name}^T| = {asym:.3e})")
    P = 0.5 * (P + Pt)
    if semidefinite:
        lam = smallest_eigenvalue(P) if P.size else 0.0
        if lam < -1e-12 * max(1.0, float(np.abs(P).max())):
            raise NotPositiveDefiniteError(
                f"{step}: {name} is not positive semi-definite (smallest eigenvalue {lam:.3e})"
            )
        return P
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        raise NotPositiveDefiniteError(
            f"{step}: {name} is not positive definite (smallest eigenvalue {smallest_eigenvalue(P):.3e})"
        ) from None
    return P
