"""A simulated MARG sensor (gyroscope, accelerometer, magnetometer) along a flight path (paper 6.1(c)).

With ``M = rotation(theta)`` (body forward-left-up -> ENU), ``K`` samples, ``dt = 1 / rate_hz``:

* gyroscope: ``omega_k`` (:func:`estimation.flight.body_rates`) ``+ b_k + n_k`` with the bias
  ``b_k = b_0 + sum_{j<=k} w_j``, ``b_0 ~ N(0, sigma_b0^2)``, ``w_j ~ N(0, K_b^2 dt)``;
* accelerometer: the specific force ``f = M^T (a - g)``, ``g = (0, 0, -g0)`` ENU, plus white noise;
* magnetometer: the Earth field ``m_body = M^T m_ENU`` plus white noise (no hard or soft iron).

Per-sample white-noise std is ``density * sqrt(rate_hz / 2)``. Samples are returned in the frame
and signs ``ahrs`` expects (:mod:`estimation.frames`, "The ahrs frames"): forward-right-down, the
accelerometer as ``-f`` (level it reads ``(0, 0, +g)``), the magnetometer in nT. The default figures
(MPU-9250-like) and the Earth field (WMM2025, Yellow Sea) are derived in docs/attitude.md.
"""

from __future__ import annotations

import numpy as np

from estimation.config import Config, NonNegativeFloat, PositiveFloat
from estimation.flight import STANDARD_GRAVITY, body_rates, specific_force_body
from estimation.frames import ENU_NED, FLU_FRD, rotation

NT_PER_T = 1e9  # ahrs' magnetometer unit is nT


class ImuSpec(Config):
    """MARG error figures, SI units (defaults: MPU-9250-like, docs/attitude.md)."""

    gyro_noise_density: NonNegativeFloat = float(np.deg2rad(0.01))
    """Gyro rate noise density (rad/s/sqrt(Hz))."""
    accel_noise_density: NonNegativeFloat = 300e-6 * STANDARD_GRAVITY
    """Accelerometer noise density (m/s^2/sqrt(Hz))."""
    mag_noise_std: NonNegativeFloat = 0.6e-6
    """Magnetometer noise per axis and sample (T)."""
    gyro_bias_std: NonNegativeFloat = float(np.deg2rad(0.1))
    """Constant gyro bias per axis, drawn once per run (rad/s)."""
    gyro_bias_rw_density: NonNegativeFloat = float(np.deg2rad(0.005))
    """Gyro bias random walk (rad/s/sqrt(s)); 0 switches the drift off."""
    rate_hz: PositiveFloat = 20.0
    """Sample rate (Hz)."""

    @property
    def gyro_noise_std(self) -> float:
        """Per-sample gyro white-noise std, rad/s: density * sqrt(rate_hz / 2)."""
        return self.gyro_noise_density * np.sqrt(self.rate_hz / 2.0)

    @property
    def accel_noise_std(self) -> float:
        """Per-sample accelerometer white-noise std, m/s^2: density * sqrt(rate_hz / 2)."""
        return self.accel_noise_density * np.sqrt(self.rate_hz / 2.0)

    @classmethod
    def noise_free(cls, rate_hz: float = 20.0) -> ImuSpec:
        """A perfect sensor (no noise, no bias)."""
        zero = dict.fromkeys(("gyro_noise_density", "accel_noise_density", "mag_noise_std"), 0.0)
        return cls(**zero, gyro_bias_std=0.0, gyro_bias_rw_density=0.0, rate_hz=rate_hz)


class EarthField(Config):
    """Local gravity (m/s^2) and geomagnetic field (T, NED components); default: docs/attitude.md."""

    gravity: PositiveFloat = STANDARD_GRAVITY
    north: float = 29.424e-6
    east: float = -4.201e-6
    down: float = 43.458e-6

    @property
    def ned(self) -> np.ndarray:
        """Field vector in NED, T, shape (3,)."""
        return np.array([self.north, self.east, self.down])

    @property
    def enu(self) -> np.ndarray:
        """Field vector in ENU, T, shape (3,)."""
        return ENU_NED @ self.ned

    @property
    def declination(self) -> float:
        """Angle from geographic to magnetic north, positive east, rad."""
        return float(np.arctan2(self.east, self.north))

    @property
    def inclination(self) -> float:
        """Dip angle below the horizontal, rad."""
        return float(np.arctan2(self.down, np.hypot(self.north, self.east)))


def _check_rate(t: np.ndarray, rate_hz: float) -> None:
    if t.ndim != 1 or t.size < 2:
        raise ValueError("t must be a 1-D array of at least two sample times")
    dt = np.diff(t)
    if not np.allclose(dt, 1.0 / rate_hz, rtol=1e-6, atol=0.0):
        raise ValueError(f"t must be sampled uniformly at rate_hz = {rate_hz} Hz")


def simulate_marg(
    t, attitude, accel_enu, spec: ImuSpec, rng: np.random.Generator, field: EarthField | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MARG samples along a path, in ahrs' sensor frame forward-right-down (FRD).

    ``t`` (K,) s at ``spec.rate_hz``; ``attitude`` (K, 3) true (psi, theta, phi); ``accel_enu``
    (K, 3) m/s^2 the path's acceleration. Returns ``gyro`` (K, 3) rad/s, ``accel`` (K, 3) m/s^2 in
    ahrs' sign, ``mag`` (K, 3) nT. Draws from ``rng`` in this order: constant bias (3), bias
    random-walk steps (K, 3), gyro, accelerometer and magnetometer noise (K, 3) each; zero standard
    deviations still draw, so a seed gives the same stream for any spec.
    """
    field = EarthField() if field is None else field
    t = np.asarray(t, dtype=float)
    attitude = np.asarray(attitude, dtype=float)
    _check_rate(t, spec.rate_hz)
    k = t.size
    dt = 1.0 / spec.rate_hz
    M = rotation(attitude)
    omega = body_rates(t, attitude)
    f = specific_force_body(attitude, accel_enu, field.gravity)
    m = np.einsum("kji,j->ki", M, field.enu)

    b0 = rng.standard_normal(3) * spec.gyro_bias_std
    walk = rng.standard_normal((k, 3)) * (spec.gyro_bias_rw_density * np.sqrt(dt))
    walk[0] = 0.0
    bias = b0 + np.cumsum(walk, axis=0)
    gyro = omega @ FLU_FRD + bias + rng.standard_normal((k, 3)) * spec.gyro_noise_std
    accel = -(f @ FLU_FRD) + rng.standard_normal((k, 3)) * spec.accel_noise_std
    mag = (m @ FLU_FRD + rng.standard_normal((k, 3)) * spec.mag_noise_std) * NT_PER_T
    return gyro, accel, mag
