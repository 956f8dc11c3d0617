"""Sensor and error models of a UAV (paper section 3.1; docs/attitude.md).

* **Body-frame spherical observation** of a point P by a UAV at X with true attitude theta:
  the true body vector ``b = M(theta)^T (P - X)`` and its spherical coordinates ``(r, beta, eps)``
  (:mod:`estimation.frames`), plus a per-channel **systematic** offset (constant, added as
  configured, positive by default) and a **random** zero-mean Gaussian error:

      z = sph(M(theta)^T (P - X)) + s + diag(sigma) n,   n ~ N(0, I).

* **RTK position**: ``X* = X + diag(sigma_rtk) n``.
* **Navigation attitude**: ``theta* = theta + s_theta + diag(sigma_theta) n`` (constant offset plus
  a random error, white or held for the run: :attr:`AttitudeErrors.random_model`), or
  ``theta + e(t)`` with a time-varying error series ``e`` (e.g. from :mod:`estimation.imu`).

The systematic offsets are added with the sign they are given: a scenario file's ``systematic``
values are signed, and the shipped ones are all positive, as the paper lists them.

Every draw comes from the ``numpy.random.Generator`` passed in, or is given as the standard normal
numbers ``noise`` of the right shape (drawn ahead, e.g. one stream per Monte-Carlo run: the same
numbers give the same result). Functions are vectorised over leading axes (time steps, UAVs, runs):
points and positions ``(..., 3)``, attitudes ``(..., 3)``; the errors' ``systematic`` and
``random_std`` may be ``(3,)`` or rows that broadcast against them (a :class:`SensorErrors`, or
:class:`ErrorRows` for several sensors at once).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, NamedTuple

import numpy as np

from estimation.config import ANGLE, Config, NonNegativeVec3, PositiveFloat, PositiveVec2, Vec2, Vec3
from estimation.frames import cartesian_to_spherical, rotation


class SensorErrors(Config):
    """Systematic and random errors of a three-channel sensor: :attr:`systematic` (the constant
    offset) and :attr:`random_std` (the white error's standard deviation), each ``(3,)``, and
    :attr:`second_moment`, what the correction and the covariances assume of the total error.
    Subclasses give the first two as fields or properties."""

    @property
    def second_moment(self) -> np.ndarray:
        """(3,) ``random_std^2 + systematic^2`` per channel."""
        return np.asarray(self.random_std) ** 2 + np.asarray(self.systematic) ** 2


class SphericalErrors(SensorErrors):
    """Errors of a spherical (range, azimuth, elevation) sensor; :attr:`systematic` and
    :attr:`random_std` give them per channel ``(r, beta, eps)`` in m, rad, rad (defaults: the
    paper's section 6.1 target observation)."""

    range_systematic: float = 5.0
    """Constant offset added to the range (m)."""
    range_random_std: PositiveFloat = 5.0
    """Standard deviation of the white range error (m)."""
    angle_systematic: Annotated[Vec2, ANGLE] = (math.radians(0.02), math.radians(0.02))
    """Constant offsets added to (azimuth, elevation) (rad)."""
    angle_random_std: Annotated[PositiveVec2, ANGLE] = (math.radians(0.2), math.radians(0.2))
    """Standard deviations of the white (azimuth, elevation) errors (rad)."""

    @property
    def systematic(self) -> np.ndarray:
        """(3,) constant offset added to (r, beta, eps)."""
        return np.array([self.range_systematic, *self.angle_systematic])

    @property
    def random_std(self) -> np.ndarray:
        """(3,) standard deviation of the white error of (r, beta, eps)."""
        return np.array([self.range_random_std, *self.angle_random_std])


class AttitudeErrors(SensorErrors):
    """Navigation-attitude error of the constant-offset model: offset plus white error,
    (yaw, pitch, roll) in rad (defaults: the paper's section 6.1(a), 0.05 deg each)."""

    model: Literal["constant"] = "constant"
    """The constant-offset model (the other is ``"imu"``, :class:`estimation.imu.ImuAttitudeErrors`)."""
    systematic: Annotated[Vec3, ANGLE] = (math.radians(0.05),) * 3
    """Constant offset of (yaw, pitch, roll) (rad)."""
    random_std: Annotated[NonNegativeVec3, ANGLE] = (math.radians(0.05),) * 3
    """Standard deviation of the random error of (yaw, pitch, roll) (rad)."""
    random_model: Literal["white", "per-run"] = "white"
    """How the random error evolves: ``white``, drawn afresh at every step; ``per-run``, drawn once
    and held for the whole run (a second, unknown offset). The paper does not say which."""


def _std3(name, v):
    a = np.asarray(v, dtype=float)
    a = np.broadcast_to(a, (3,)) if a.ndim < 2 else a  # one (3,) for all, or one row per point
    if a.shape[-1] != 3 or not (np.all(np.isfinite(a)) and np.all(a >= 0)):
        raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
    return a


class ErrorRows(NamedTuple):
    """Errors of several sensors stacked, one row each: ``systematic (K, 3)``, ``random_std (K, 3)``."""

    systematic: np.ndarray
    random_std: np.ndarray

    @classmethod
    def of(cls, errors) -> ErrorRows:
        """Stack a sequence of error objects (:class:`SensorErrors`)."""
        return cls(
            np.stack([np.asarray(e.systematic, dtype=float) for e in errors]),
            np.stack([np.asarray(e.random_std, dtype=float) for e in errors]),
        )


def true_spherical(points, uav_pos, attitude):
    """Error-free ``sph(M(theta)^T (P - X))`` for ``(K, 3)`` points, positions and attitudes."""
    d = np.asarray(points, dtype=float) - np.asarray(uav_pos, dtype=float)
    M = rotation(np.asarray(attitude, dtype=float))
    body = np.einsum("...ji,...j->...i", M, d)  # M^T d
    return cartesian_to_spherical(body)


def _standard_normal(rng, noise, shape) -> np.ndarray:
    """``noise`` (checked against ``shape``) or ``shape`` standard normal draws from ``rng``."""
    if noise is None:
        return rng.standard_normal(shape)
    noise = np.asarray(noise, dtype=float)
    if noise.shape != tuple(shape):
        raise ValueError(f"noise must have shape {tuple(shape)}, got {noise.shape}")
    return noise


def observe(
    points, uav_pos, attitude, errors: SphericalErrors, rng: np.random.Generator | None = None, noise=None
):
    """Measured body-frame spherical observations ``(K, 3)``: truth + systematic + random (from ``rng``
    or the standard normal ``noise``)."""
    z = true_spherical(points, uav_pos, attitude)
    return z + errors.systematic + _standard_normal(rng, noise, z.shape) * errors.random_std


def hold_first_error(measured, truth):
    """``truth + (measured[0] - truth[0])``: the error of the first row held over all rows ``(K, 3)``
    (the ``per-run`` random model of :class:`AttitudeErrors`: the draws are made as for ``white``,
    so every other stream of the run stays the same)."""
    measured, truth = np.asarray(measured, dtype=float), np.asarray(truth, dtype=float)
    return truth + (measured[0] - truth[0])


def rtk_position(pos, std, rng: np.random.Generator | None = None, noise=None):
    """RTK-measured positions: truth ``(K, 3)`` plus white Gaussian noise of per-axis ``std`` (m),
    ``(3,)`` or one row per position ``(K, 3)`` (from ``rng`` or the standard normal ``noise``)."""
    pos = np.asarray(pos, dtype=float)
    return pos + _standard_normal(rng, noise, pos.shape) * _std3("rtk std", std)


def navigation_attitude(
    attitude, errors: AttitudeErrors, rng: np.random.Generator | None = None, series=None, noise=None
):
    """The navigation system's attitude ``(K, 3)``.

    Constant-offset model: ``theta + systematic + random`` (from ``rng`` or the standard normal
    ``noise``). If ``series`` ``(K, 3)`` is given it is the time-varying error (estimate - truth) and
    replaces the offset model.
    """
    attitude = np.asarray(attitude, dtype=float)
    if series is not None:
        series = np.asarray(series, dtype=float)
        if series.shape != attitude.shape:
            raise ValueError(f"attitude error series must have shape {attitude.shape}, got {series.shape}")
        return attitude + series
    return (
        attitude
        + np.asarray(errors.systematic)
        + _standard_normal(rng, noise, attitude.shape) * np.asarray(errors.random_std)
    )
