"""Time-varying attitude errors from a simulated MARG sensor and the Madgwick filter (SPEC section 2.4).

Pipeline: a UAV flight path gives the true attitude ``theta(t)`` (our convention, ``estimation.frames``)
and the ENU acceleration ``a(t)``; :func:`simulate_marg` turns them into 20 Hz gyroscope, accelerometer
and magnetometer samples with MPU-9250-like errors; :func:`madgwick_attitude` runs
``ahrs.filters.Madgwick`` (MARG update) on them; :func:`attitude_error_series` returns the error
``wrap(theta_est - theta_true)`` as (yaw, pitch, roll), which replaces the constant attitude offset of
the paper's section 6.1(c). :func:`error_at` samples it at the tracking times (zero-order hold).

Models (``M = rotation(theta)`` is body (forward-left-up) -> ENU, ``K`` samples, ``dt = 1 / rate_hz``):

* gyroscope: ``omega_k = log(M_{k-1}^T M_k) / dt`` (body rate over the interval ending at sample k, the
  rate Madgwick uses to propagate ``q_{k-1} -> q_k``; ``omega_0 = omega_1``) ``+ b_k + n_k`` with the bias
  ``b_k = b_0 + sum_{j<=k} w_j``, ``b_0 ~ N(0, sigma_b0^2)``, ``w_j ~ N(0, K_b^2 dt)`` (random walk);
* accelerometer: specific force ``f = M^T (a - g)``, ``g = (0, 0, -g0)`` ENU, plus white noise. At rest
  or in level unaccelerated flight ``f = (0, 0, +g0)`` along body up. Motion enters through ``a``: in a
  coordinated turn ``f`` stays along body up and the accelerometer no longer shows the true vertical;
* magnetometer: the Earth field ``m_body = M^T m_ENU`` plus white noise (no hard/soft iron).

Noise figures (InvenSense MPU-9250 Product Specification PS-MPU-9250A-01 rev. 1.0, Tables 1-3):

* gyro rate noise spectral density 0.01 deg/s/sqrt(Hz) (Table 1);
* accelerometer noise power spectral density 300 ug/sqrt(Hz) (Table 2), with g0 = 9.80665 m/s^2;
* per-sample standard deviation ``sigma = density * sqrt(rate_hz / 2)``: the densities are one-sided, and
  the sensor's digital low-pass filter is set to the Nyquist band ``rate_hz / 2`` (10 Hz at 20 Hz; the
  MPU-9250 offers DLPF bandwidths of 5-250 Hz). Check against Table 1: 0.01 * sqrt(92 Hz) = 0.096 deg/s,
  the "total RMS noise 0.1 deg/s-rms at DLPFCFG=2 (92 Hz)". At 20 Hz: gyro 0.0316 deg/s, accelerometer
  949 ug = 9.3e-3 m/s^2 (~0.054 deg of tilt). (Table 2's "8 mg-rms at 94 Hz" is not consistent with its
  own 300 ug/sqrt(Hz), which gives 2.9 mg; we use the density.)
* gyro bias: the datasheet's initial zero-rate-output tolerance (+-5 deg/s) and its variation over
  temperature (+-30 deg/s over -40..85 C, i.e. ~0.24 deg/s per C) are what an uncalibrated part shows; a
  navigation system removes the turn-on bias at start-up, leaving a residual set by temperature change
  since then. We draw a constant residual bias per axis with std 0.1 deg/s (the worst-case temperature
  coefficient times ~0.4 C) and add a slow random walk of 0.005 deg/s/sqrt(s) (0.05 deg/s after 100 s),
  both modelling choices, not datasheet values. ``ahrs``' Madgwick does not estimate gyro bias.
* magnetometer (AK8963 inside the MPU-9250): the datasheet gives the resolution, 0.15 uT/LSB (16-bit) or
  0.6 uT/LSB (14-bit), and no noise figure. Quantisation alone is 0.15 / sqrt(12) = 0.04 uT; Hall-effect
  compasses of this class show a few LSB of noise, so we use 0.6 uT per axis (4 LSB at 16 bit, 1 LSB at
  14 bit), a single-sample heading noise of 0.6 / 29.7 rad ~ 1.2 deg with the field below.
* Earth field: WMM2025 at 37.5 N 121.5 E (Yellow Sea), sea level, epoch 2025.0, computed with
  ``ahrs.utils.WMM``: north 29.424 uT, east -4.201 uT, down 43.458 uT (total 52.65 uT, inclination
  55.6 deg, declination -8.1 deg). The paper gives no location; any mid-latitude field behaves alike.

ahrs conventions (checked in ahrs 0.4.0's source): the Madgwick quaternion ``q = (w, x, y, z)`` is the
Hamilton rotation sensor -> Earth (``q (0, v) q*`` maps sensor to Earth coordinates; the filter
propagates ``q <- q + q (0, omega) dt / 2``) with Earth = NED. Its gravity reference is ``(0, 0, 1)`` in
NED, so its "accelerometer" vector points *down*: level, it reads ``(0, 0, +g)``. Its magnetic reference
is ``(b_x, 0, b_z)``: the filter's x axis is *magnetic* north. We therefore hand it data in the sensor
frame forward-right-down (FRD): ``gyro_frd = B omega``, ``accel = -B f`` (the sign flip makes the level
reading ``(0, 0, +g)`` as ahrs expects), ``mag_frd = B m_body`` in nT, with ``B = diag(1, -1, -1)``
(FLU <-> FRD). The body -> NED rotation is ``R = T M B`` with ``T`` swapping ENU <-> NED, and the filter
estimates ``Rz(-D) R`` (``D`` the declination). ``ahrs.Sensors`` is not used: it adds ``gyr_noise`` in
deg/s, replaces any ``mag_noise`` below the data's peak-to-peak range, has only a constant random bias
(applied in mixed deg/rad units) and no specific force from motion.

Madgwick gain: beta = 0.01, the minimum of the RMS error over a sweep (0.002-0.041) on the 6.1(c)
path; below ~0.005 the filter cannot hold the gyro bias, above ~0.02 noise passes through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field
from scipy.spatial.transform import Rotation

from estimation._config import ANGLE, Config, PositiveVec3
from estimation.frames import rotation, wrap_angle

STANDARD_GRAVITY = 9.80665  # m/s^2 (also the "g" of the accelerometer's ug/sqrt(Hz))
NT_PER_T = 1e9  # ahrs' magnetometer unit is nT

#: Madgwick gain beta (magnitude of the normalised quaternion-rate correction, 1/s); see module docstring.
DEFAULT_GAIN = 0.01

_B = np.diag([1.0, -1.0, -1.0])  # body FLU <-> FRD (its own inverse)
_T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # ENU <-> NED (its own inverse)


@dataclass(frozen=True)
class ImuSpec:
    """MARG error figures, SI units (defaults: MPU-9250-like, see the module docstring).

    ``gyro_noise_density`` rad/s/sqrt(Hz); ``accel_noise_density`` m/s^2/sqrt(Hz); ``mag_noise_std`` T
    per axis and sample; ``gyro_bias_std`` rad/s (constant bias per axis, drawn once per run);
    ``gyro_bias_rw_density`` rad/s/sqrt(s) (bias random walk, 0 switches the drift off); ``rate_hz``.
    """

    gyro_noise_density: float = float(np.deg2rad(0.01))
    accel_noise_density: float = 300e-6 * STANDARD_GRAVITY
    mag_noise_std: float = 0.6e-6
    gyro_bias_std: float = float(np.deg2rad(0.1))
    gyro_bias_rw_density: float = float(np.deg2rad(0.005))
    rate_hz: float = 20.0

    def __post_init__(self):
        for name in ("gyro_noise_density", "accel_noise_density", "mag_noise_std", "gyro_bias_std"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"ImuSpec.{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.gyro_bias_rw_density >= 0.0:
            raise ValueError(f"ImuSpec.gyro_bias_rw_density must be >= 0, got {self.gyro_bias_rw_density!r}")
        if not self.rate_hz > 0.0:
            raise ValueError(f"ImuSpec.rate_hz must be > 0, got {self.rate_hz!r}")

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
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, rate_hz)


class ImuAttitudeErrors(Config):
    """Navigation-attitude error of the ``"imu"`` model: the Madgwick filter's error on a simulated
    MARG sensor (:func:`attitude_error_series`, figures of :class:`ImuSpec` at ``imu_rate_hz``).

    The correction and the covariances assume a zero-mean error of std ``prior_std``
    (:attr:`systematic` is zero, :attr:`random_std` is ``prior_std``)."""

    model: Literal["imu"]
    """The time-varying model (the other is ``"constant"``, :class:`estimation.sensors.AttitudeErrors`)."""
    imu_rate_hz: Annotated[float, Field(ge=1.0, le=2000.0)] = 20.0
    """MARG sample rate (Hz)."""
    madgwick_gain: Annotated[float, Field(ge=0.0, le=1.0)] = DEFAULT_GAIN
    """Madgwick gain beta (1/s)."""
    prior_std: Annotated[PositiveVec3, ANGLE] = (math.radians(0.1),) * 3
    """Std of the attitude error (yaw, pitch, roll) assumed by the correction and covariances (rad)."""

    @property
    def systematic(self) -> np.ndarray:
        return np.zeros(3)

    @property
    def random_std(self) -> np.ndarray:
        return np.asarray(self.prior_std)


@dataclass(frozen=True)
class EarthField:
    """Local gravity (m/s^2) and geomagnetic field (T, NED components); default: see module docstring."""

    gravity: float = STANDARD_GRAVITY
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
        return _T @ self.ned

    @property
    def declination(self) -> float:
        """Angle from geographic to magnetic north, positive east, rad."""
        return float(np.arctan2(self.east, self.north))

    @property
    def inclination(self) -> float:
        """Dip angle below the horizontal, rad."""
        return float(np.arctan2(self.down, np.hypot(self.north, self.east)))


# --------------------------------------------------------------------------- rotations and quaternions


def attitude_from_rotation(M) -> np.ndarray:
    """Inverse of ``frames.rotation``: (..., 3, 3) -> (psi, theta, phi), theta in [-pi/2, pi/2]."""
    M = np.asarray(M, dtype=float)
    psi = np.arctan2(M[..., 1, 0], M[..., 0, 0])
    th = np.arctan2(M[..., 2, 0], np.hypot(M[..., 2, 1], M[..., 2, 2]))
    phi = np.arctan2(M[..., 2, 1], M[..., 2, 2])
    return np.stack([psi, th, phi], axis=-1)


def quaternion_to_rotation(q) -> np.ndarray:
    """Hamilton unit quaternion (w, x, y, z), shape (..., 4) -> active rotation matrix (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = (q[..., i] for i in range(4))
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def rotation_to_quaternion(R) -> np.ndarray:
    """Rotation matrix (..., 3, 3) -> Hamilton quaternion (w, x, y, z) with w >= 0, shape (..., 4)."""
    xyzw = Rotation.from_matrix(np.asarray(R, dtype=float).reshape(-1, 3, 3)).as_quat()
    q = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    q = np.where(q[:, :1] < 0.0, -q, q)
    return q.reshape(np.shape(R)[:-2] + (4,))


def ned_rotation(attitude) -> np.ndarray:
    """Body FRD -> NED rotation ``T M(theta) B`` for our attitude (..., 3); (..., 3, 3)."""
    return _T @ rotation(np.asarray(attitude, dtype=float)) @ _B


def attitude_to_quaternion(attitude) -> np.ndarray:
    """Our attitude (..., 3) -> ahrs quaternion (w, x, y, z) of body FRD -> geographic NED, (..., 4)."""
    return rotation_to_quaternion(ned_rotation(attitude))


def quaternion_to_attitude(q) -> np.ndarray:
    """ahrs quaternion (body FRD -> geographic NED), (..., 4) -> our attitude (psi, theta, phi), (..., 3)."""
    return attitude_from_rotation(_T @ quaternion_to_rotation(q) @ _B)


def _rz_ned(angle: float) -> np.ndarray:
    """Rotation about NED down by ``angle`` (north turns toward east); magnetic -> geographic for D."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# --------------------------------------------------------------------------- flight path -> truth


def straight_line(t, start_enu, end_enu, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity path from ``start_enu`` (t = 0) to ``end_enu`` (t = duration), m.

    ``t`` (K,) s. Returns positions (K, 3) m and velocities (K, 3) m/s.
    """
    t = np.asarray(t, dtype=float)
    start, end = np.asarray(start_enu, dtype=float), np.asarray(end_enu, dtype=float)
    vel = (end - start) / duration
    return start + t[:, None] * vel, np.tile(vel, (t.size, 1))


def flight_attitude(t, vel_enu, gravity: float = STANDARD_GRAVITY) -> tuple[np.ndarray, np.ndarray]:
    """True attitude and ENU acceleration of a fixed-wing UAV in coordinated flight along a path.

    ``t`` (K,) s, ``vel_enu`` (K, 3) m/s (horizontal speed > 0). The acceleration is
    ``np.gradient(vel, t)``. Heading ``psi = atan2(v_n, v_e)``, pitch = flight-path angle
    ``atan2(v_u, |v_h|)`` (0 in level flight, angle of attack neglected) and the coordinated-turn bank
    ``phi = atan2(-a_lat, g + a_u)`` with ``a_lat`` the horizontal acceleration to the left of the
    heading (``v psi_dot`` in a turn): a left turn (``psi_dot > 0``) gives ``phi < 0``, left wing down,
    and no side force along body y (exact for level flight). Returns attitude (K, 3) rad and
    acceleration (K, 3) m/s^2.
    """
    t = np.asarray(t, dtype=float)
    vel = np.asarray(vel_enu, dtype=float)
    v_h = np.hypot(vel[:, 0], vel[:, 1])
    if np.any(v_h < 1e-6):
        raise ValueError("flight_attitude needs a nonzero horizontal speed (heading undefined)")
    acc = np.gradient(vel, t, axis=0) if t.size > 1 else np.zeros_like(vel)
    psi = np.arctan2(vel[:, 1], vel[:, 0])
    theta = np.arctan2(vel[:, 2], v_h)
    a_lat = -np.sin(psi) * acc[:, 0] + np.cos(psi) * acc[:, 1]
    phi = np.arctan2(-a_lat, gravity + acc[:, 2])
    return np.stack([psi, theta, phi], axis=1), acc


def specific_force_body(attitude, accel_enu, gravity: float = STANDARD_GRAVITY) -> np.ndarray:
    """Specific force ``M^T (a - g)`` in our body frame (forward-left-up), (K, 3) m/s^2."""
    M = rotation(np.asarray(attitude, dtype=float))
    f_enu = np.asarray(accel_enu, dtype=float) + np.array([0.0, 0.0, gravity])
    return np.einsum("kji,kj->ki", M, f_enu)


def body_rates(t, attitude) -> np.ndarray:
    """Body angular rate (forward-left-up), (K, 3) rad/s: ``omega_k = log(M_{k-1}^T M_k) / dt_k``.

    ``omega_0 = omega_1``. Integrating ``M_k = M_{k-1} exp([omega_k dt_k]x)`` reproduces the attitude
    samples exactly.
    """
    t = np.asarray(t, dtype=float)
    M = rotation(np.asarray(attitude, dtype=float))
    omega = np.zeros((t.size, 3))
    if t.size > 1:
        rel = np.einsum("kji,kjl->kil", M[:-1], M[1:])
        omega[1:] = Rotation.from_matrix(rel).as_rotvec() / np.diff(t)[:, None]
        omega[0] = omega[1]
    return omega


# --------------------------------------------------------------------------- sensors and filter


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

    ``t`` (K,) s at ``spec.rate_hz``; ``attitude`` (K, 3) true (psi, theta, phi) in our convention;
    ``accel_enu`` (K, 3) m/s^2 the path's acceleration. Returns ``gyro`` (K, 3) rad/s, ``accel`` (K, 3)
    m/s^2 in ahrs' sign (``-f``: level it reads ``(0, 0, +g)``), ``mag`` (K, 3) nT. Draws from ``rng`` in
    this order: constant bias (3), bias random-walk steps (K, 3), gyro, accelerometer and magnetometer
    noise (K, 3) each; zero standard deviations still draw, so a seed gives the same stream for any spec.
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
    gyro = omega @ _B + bias + rng.standard_normal((k, 3)) * spec.gyro_noise_std
    accel = -(f @ _B) + rng.standard_normal((k, 3)) * spec.accel_noise_std
    mag = (m @ _B + rng.standard_normal((k, 3)) * spec.mag_noise_std) * NT_PER_T
    return gyro, accel, mag


def madgwick_attitude(
    gyro,
    accel,
    mag,
    rate_hz: float,
    initial_attitude=None,
    gain: float = DEFAULT_GAIN,
    declination: float | None = None,
) -> np.ndarray:
    """Attitude (K, 3) in our convention from ahrs' Madgwick MARG filter.

    ``gyro`` rad/s, ``accel`` (ahrs sign), ``mag`` (any unit, normalised by the filter), all (K, 3) FRD as
    from :func:`simulate_marg`. ``initial_attitude`` (3,) in our convention starts the filter there;
    ``None`` starts it from the first accelerometer/magnetometer sample (``ahrs.common.orientation.
    ecompass``, as ``Madgwick`` itself does: its batch mode ignores ``q0`` with a magnetometer, so we call
    ``updateMARG`` sample by sample). ``gain`` is beta. ``declination`` (rad, default: ``EarthField()``'s)
    turns the filter's magnetic-north frame into geographic NED.
    """
    from ahrs.common.orientation import ecompass
    from ahrs.filters import Madgwick

    gyro, accel, mag = (np.asarray(a, dtype=float) for a in (gyro, accel, mag))
    if not gyro.shape == accel.shape == mag.shape or gyro.ndim != 2 or gyro.shape[1] != 3:
        raise ValueError("gyro, accel and mag must all have shape (K, 3)")
    decl = EarthField().declination if declination is None else float(declination)
    to_geo = _rz_ned(decl)
    if initial_attitude is None:
        q = np.asarray(ecompass(accel[0], mag[0], frame="NED", representation="quaternion"), dtype=float)
    else:
        q = rotation_to_quaternion(to_geo.T @ ned_rotation(np.asarray(initial_attitude, dtype=float)))
    flt = Madgwick(frequency=rate_hz, gain=gain)
    dt = 1.0 / rate_hz
    Q = np.empty((gyro.shape[0], 4))
    Q[0] = q
    for i in range(1, gyro.shape[0]):
        Q[i] = flt.updateMARG(Q[i - 1], gyr=gyro[i], acc=accel[i], mag=mag[i], dt=dt)
    R_ned = to_geo @ quaternion_to_rotation(Q)
    return attitude_from_rotation(_T @ R_ned @ _B)


def attitude_error(estimate, truth) -> np.ndarray:
    """``wrap(estimate - truth)`` per angle (yaw, pitch, roll), rad, any shape (..., 3)."""
    return wrap_angle(np.asarray(estimate, dtype=float) - np.asarray(truth, dtype=float))


def attitude_error_series(
    t,
    attitude,
    accel_enu,
    spec: ImuSpec,
    rng: np.random.Generator,
    gain: float = DEFAULT_GAIN,
    field: EarthField | None = None,
    init: str = "truth",
) -> np.ndarray:
    """Madgwick attitude error (estimate - truth), (K, 3) rad (yaw, pitch, roll), along a path.

    ``init = "truth"`` starts the filter at the true initial attitude (a navigation system that has
    been running before the window), ``"ecompass"`` at the first accelerometer/magnetometer sample.
    """
    if init not in ("truth", "ecompass"):
        raise ValueError(f"init must be 'truth' or 'ecompass', got {init!r}")
    field = EarthField() if field is None else field
    attitude = np.asarray(attitude, dtype=float)
    gyro, accel, mag = simulate_marg(t, attitude, accel_enu, spec, rng, field)
    start = attitude[0] if init == "truth" else None
    est = madgwick_attitude(gyro, accel, mag, spec.rate_hz, start, gain, field.declination)
    return attitude_error(est, attitude)


def error_at(t, err, times) -> np.ndarray:
    """Zero-order hold: for each of ``times`` (N,) the latest sample of ``err`` (K, 3) at or before it.

    ``t`` (K,) increasing s. Times before ``t[0]`` are an error; times after ``t[-1]`` hold the last sample.
    """
    t = np.asarray(t, dtype=float)
    times = np.atleast_1d(np.asarray(times, dtype=float))
    tol = 1e-9 * max(1.0, float(np.max(np.abs(t))))
    if np.any(times < t[0] - tol):
        raise ValueError(f"sample times before the first IMU sample t[0] = {t[0]}")
    idx = np.searchsorted(t, times + tol, side="right") - 1
    return np.asarray(err, dtype=float)[np.clip(idx, 0, t.size - 1)]


def plot_attitude_error(path, t, err, title: str = "Madgwick attitude error (estimate - truth)") -> Path:
    """Save a PNG of the three error angles (deg) over time, one panel each; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(t, dtype=float)
    err_deg = np.rad2deg(np.asarray(err, dtype=float))
    names = ("yaw", "pitch", "roll")
    colors = ("tab:blue", "tab:orange", "tab:green")
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True, constrained_layout=True)
    for ax, name, color, e in zip(axes, names, colors, err_deg.T, strict=True):
        label = f"{name} error (mean {e.mean():+.3f}°, std {e.std():.3f}°)"
        ax.plot(t, e, color=color, lw=0.8, label=label)
        ax.axhline(0.0, color="0.5", lw=0.6, ls="--")
        ax.set_ylabel(f"{name} error [deg]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=9)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
