"""Measurement models (paper eq. 9).

* ``RangeBearing``: the 2-D range/bearing of the target from a sensor at (x_s, y_s),
  ``h = [sqrt(dx^2 + dy^2), atan2(dy, dx)]`` with ``d = target - sensor``, noise
  ``R = diag(sigma_r^2, sigma_theta^2)``; Jacobian w.r.t. the target state
  ``H = [[dx/r, 0, 0, dy/r, 0, 0], [-dy/r^2, 0, 0, dx/r^2, 0, 0]]`` (6-state layout).
* ``RangeAzimuthElevation``: the 3-D spherical observation ``(r, azimuth, elevation)`` of a point
  relative to the sensor, expressed in the stable frame (the body frame is handled by
  :mod:`estimation.frames`); Jacobian from :func:`estimation.frames.spherical_jacobian`.
* ``LinearPosition``: ``z = H x`` picking the position; the linear case the filters reduce to the
  Kalman filter on.

Each model evaluates ``h`` vectorised over the leading axes of the state (cubature points of several
models at once: ``(..., n) -> (..., m)``) and says which measurement components are angles, so that
residuals can be wrapped to (-pi, pi]. ``h``, ``jacobian`` and ``invert`` check their arguments
(:mod:`estimation.checks`; the filters evaluate ``h`` on their own cubature points with
``check=False``); the Jacobians refuse a target at the sensor position, where the bearing (or the
azimuth) is undefined. An :class:`Observation` checks its measurement, noise, sensor position and
bias Jacobian when it is made, so a bad number is refused at the step that receives it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np

from estimation.backend import ops
from estimation.checks import InvalidInputError, covariance, finite
from estimation.config import ANGLE, Config, PositiveFloat
from estimation.frames import (
    cartesian_jacobian,
    cartesian_to_spherical,
    spherical_jacobian,
    spherical_to_cartesian,
)
from estimation.models import POS_INDEX_6


def range_bearing_jacobian_xy(dx, dy):
    """d(range, bearing)/d(target x, y) at the offset (dx, dy): ``[[dx/r, dy/r], [-dy/r^2, dx/r^2]]``."""
    o = ops(dx, dy)
    r2 = dx * dx + dy * dy
    r = o.sqrt(r2)
    return o.matrix([[dx / r, dy / r], [-dy / r2, dx / r2]])


def _state_and_sensor(x, sensor, step, size=2):
    x = finite(x, "x", step)
    sensor = finite(sensor, "sensor", step)
    if sensor.ndim != 1 or sensor.shape[0] < size:
        raise InvalidInputError(
            f"{step}: sensor must be one position of >= {size} coordinates, got shape {sensor.shape}"
        )
    return x, sensor


def _nonzero_range(r2, step, what="range"):
    if np.any(r2 == 0.0):
        raise InvalidInputError(
            f"{step}: x puts the target at the sensor position (zero {what}), where the Jacobian is undefined"
        )


@dataclass(frozen=True)
class RangeBearing:
    """2-D range/bearing from a sensor; ``pos_index``: where x and y sit in the target state."""

    pos_index: tuple[int, int] = POS_INDEX_6
    angle_mask: tuple[bool, ...] = (False, True)
    dim: int = 2

    def h(self, x, sensor, check=True):
        """``x``: (..., n) states; ``sensor``: (>=2,) sensor position -> (..., 2) (unchecked, the sensor
        may also be a stack that broadcasts against ``x[..., 0]``: ``(..., >=2)``)."""
        if check:
            x, sensor = _state_and_sensor(x, sensor, "RangeBearing.h")
        i, j = self.pos_index
        dx = x[..., i] - sensor[..., 0]
        dy = x[..., j] - sensor[..., 1]
        return np.stack((np.hypot(dx, dy), np.arctan2(dy, dx)), axis=-1)

    def jacobian(self, x, sensor):
        """(..., 2, n) Jacobian of ``h`` w.r.t. the target state."""
        x, sensor = _state_and_sensor(x, sensor, "RangeBearing.jacobian")
        i, j = self.pos_index
        dx = x[..., i] - sensor[0]
        dy = x[..., j] - sensor[1]
        _nonzero_range(dx * dx + dy * dy, "RangeBearing.jacobian")
        H = np.zeros(x.shape[:-1] + (2, x.shape[-1]))
        H[..., :, [i, j]] = range_bearing_jacobian_xy(dx, dy)
        return H

    def invert(self, z, sensor, R):
        """Target position (x, y) and its first-order covariance from one measurement ``z (2,)`` taken
        at ``sensor (>=2,)`` with noise ``R (2, 2)``, or from a stack of them (``(..., 2)``, ``(...,
        >=2)``, ``(..., 2, 2)``)."""
        step = "RangeBearing.invert"
        z, sensor = finite(z, "z", step), finite(sensor, "sensor", step)
        if z.ndim < 1 or z.shape[-1] != 2 or sensor.shape[:-1] != z.shape[:-1] or sensor.shape[-1] < 2:
            raise InvalidInputError(
                f"{step}: z must be (..., 2) and sensor (..., >=2) with the same leading shape, "
                f"got {z.shape} and {sensor.shape}"
            )
        R = covariance(R, "R", step, 2)
        r, b = z[..., 0], z[..., 1]
        xy = sensor[..., :2] + np.stack([r * np.cos(b), r * np.sin(b)], axis=-1)
        Jinv = self.inverse_jacobian(z)
        return xy, Jinv @ R @ Jinv.swapaxes(-1, -2)

    @staticmethod
    def inverse_jacobian(z):
        """d(x, y)/d(range, bearing) of :meth:`invert` at ``z (..., 2)``: ``(..., 2, 2)``."""
        z = np.asarray(z, dtype=float)
        r, b = z[..., 0], z[..., 1]
        c, s = np.cos(b), np.sin(b)
        return np.stack([np.stack([c, -r * s], axis=-1), np.stack([s, r * c], axis=-1)], axis=-2)


@dataclass(frozen=True)
class RangeAzimuthElevation:
    """3-D (range, azimuth, elevation) of a point ``p`` relative to a sensor, stable-frame axes.

    ``pos_index``: where x, y, z sit in the observed state (default: a 3-vector position).
    """

    pos_index: tuple[int, int, int] = (0, 1, 2)
    angle_mask: tuple[bool, ...] = (False, True, True)
    dim: int = 3

    def h(self, x, sensor, check=True):
        if check:
            x, sensor = _state_and_sensor(x, sensor, "RangeAzimuthElevation.h", 3)
        d = x[..., list(self.pos_index)] - np.asarray(sensor, dtype=float)[:3]
        return cartesian_to_spherical(d)

    def jacobian(self, x, sensor):
        x, sensor = _state_and_sensor(x, sensor, "RangeAzimuthElevation.jacobian", 3)
        d = x[..., list(self.pos_index)] - sensor[:3]
        _nonzero_range(d[..., 0] ** 2 + d[..., 1] ** 2, "RangeAzimuthElevation.jacobian", "horizontal range")
        H = np.zeros(x.shape[:-1] + (3, x.shape[-1]))
        H[..., :, list(self.pos_index)] = spherical_jacobian(d)
        return H

    def invert(self, z, sensor, R):
        """Point and its first-order covariance from one spherical measurement ``z``."""
        step = "RangeAzimuthElevation.invert"
        z, sensor = finite(z, "z", step, (3,)), finite(sensor, "sensor", step)
        R = covariance(R, "R", step, 3)
        p = sensor[:3] + spherical_to_cartesian(z)
        J = cartesian_jacobian(z)
        return p, J @ R @ J.T


@dataclass(frozen=True)
class LinearPosition:
    """``z = [x, y]`` read off the state (the linear Kalman case)."""

    pos_index: tuple[int, int] = POS_INDEX_6
    angle_mask: tuple[bool, ...] = (False, False)
    dim: int = 2

    def h(self, x, sensor=None, check=True):
        if check:
            x = finite(x, "x", "LinearPosition.h")
        return x[..., list(self.pos_index)]

    def jacobian(self, x, sensor=None):
        x = finite(x, "x", "LinearPosition.jacobian")
        H = np.zeros(x.shape[:-1] + (2, x.shape[-1]))
        H[..., 0, self.pos_index[0]] = 1.0
        H[..., 1, self.pos_index[1]] = 1.0
        return H


def range_bearing_noise(sigma_r, sigma_theta):
    """``R = diag(sigma_r^2, sigma_theta^2)`` with checks (sigma in m and rad)."""
    for name, v in (("sigma_r", sigma_r), ("sigma_theta", sigma_theta)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    return np.diag([float(sigma_r) ** 2, float(sigma_theta) ** 2])


class RangeBearingNoise(Config):
    """White noise of a 2-D range/bearing measurement."""

    sigma_r: PositiveFloat = 5.0
    """Range noise std (m)."""
    sigma_theta: Annotated[PositiveFloat, ANGLE] = math.radians(0.2)
    """Bearing noise std (rad)."""

    @property
    def R(self) -> np.ndarray:
        """``diag(sigma_r^2, sigma_theta^2)`` (2, 2)."""
        return range_bearing_noise(self.sigma_r, self.sigma_theta)


@dataclass(frozen=True, eq=False)
class Observation:
    """One sensor's measurement ``z`` (m,), its noise ``R`` (m, m), the sensor position and model;
    for a consider update (:mod:`estimation.consider`) also its bias Jacobian ``G`` (m, n_b): ``R``
    is then the white noise alone and ``G b`` the systematic part. For a batch of filters (the batch
    axes ``B...`` of :class:`estimation.imm.IMM`) every array carries them in front: ``z (B..., m)``,
    ``R (B..., m, m)``, ``sensor (B..., d)``, ``G (B..., m, n_b)``."""

    z: np.ndarray
    R: np.ndarray
    sensor: np.ndarray | None
    model: RangeBearing | RangeAzimuthElevation | LinearPosition
    G: np.ndarray | None = None

    def __post_init__(self):
        z, R = np.asarray(self.z, dtype=float), np.asarray(self.R, dtype=float)
        sensor = None if self.sensor is None else np.asarray(self.sensor, dtype=float)
        if not (self.model.dim == 2 and _plain_2d(z, R, sensor)):  # the common case, in scalars
            step, m = "Observation", self.model.dim
            z = finite(z, "z", step)
            if z.ndim < 1 or z.shape[-1] != m:
                raise InvalidInputError(
                    f"{step}: z must have shape ({m},) (or a stack (..., {m})), got {z.shape}"
                )
            R = covariance(R, "R", step, m)
            if sensor is not None:
                sensor = finite(sensor, "sensor", step)
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "sensor", sensor)
        if self.G is not None:
            G = finite(self.G, "G", "Observation")
            if G.ndim < 2 or G.shape[-2] != self.model.dim:
                raise InvalidInputError(
                    f"Observation: G must have shape ({self.model.dim}, n_b) (or a stack), got {G.shape}"
                )
            object.__setattr__(self, "G", G)


def _plain_2d(z, R, sensor) -> bool:
    """True for one finite 2-D measurement with an exactly symmetric positive definite ``R`` and a
    finite sensor position (what :class:`Observation` then need not check further)."""
    if z.shape != (2,) or R.shape != (2, 2):
        return False
    a, b, c, d = R.ravel().tolist()
    total = sum(z.tolist()) + a + b + c + d + (0.0 if sensor is None else sum(sensor.tolist()))
    return math.isfinite(total) and b == c and a > 0 and a * d > b * b


def as_observations(observations, step: str) -> tuple[Observation, ...]:
    """One step's observations as a tuple (one :class:`Observation` or a sequence of them); ``step``
    names the caller in the error for anything else."""
    if isinstance(observations, Observation):
        return (observations,)
    observations = tuple(observations)
    for k, obs in enumerate(observations):
        if not isinstance(obs, Observation):
            raise InvalidInputError(
                f"{step}: observation {k} must be an Observation, got {type(obs).__name__}"
            )
    return observations
