"""The navigation attitude error of an IMU: the Madgwick filter on simulated MARG samples (paper 6.1(c)).

    e(t) = wrap(theta_est(t) - theta_true(t))      (yaw, pitch, roll; rad)

with ``theta_true`` the attitude along the flight path (:mod:`estimation.flight`), the MARG samples
of :func:`estimation.marg.simulate_marg`, and ``theta_est`` from ``ahrs.filters.Madgwick`` (MARG
update, gain beta) started at the true initial attitude or at the first accelerometer/magnetometer
sample. This error replaces the constant attitude offset of the paper's section 6.1(c);
:func:`error_at` samples it at the tracking times (zero-order hold). The ahrs frames are those of
:mod:`estimation.frames`; the filter's x axis is magnetic north, turned to geographic north by the
declination. The gain and the initialisation are discussed in docs/attitude.md.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from estimation.config import ANGLE, NonNegativeFloat, PositiveVec3
from estimation.frames import (
    ENU_NED,
    FLU_FRD,
    attitude_from_rotation,
    ned_rotation,
    quaternion_to_rotation,
    rotation_about_down,
    rotation_to_quaternion,
    wrap_angle,
)
from estimation.marg import EarthField, ImuSpec, simulate_marg
from estimation.sensors import SensorErrors

#: Madgwick gain beta (magnitude of the normalised quaternion-rate correction, 1/s): the minimum
#: of the RMS error over a sweep on the section 6.1(c) path (docs/attitude.md).
DEFAULT_GAIN = 0.01


class ImuAttitudeErrors(SensorErrors):
    """Navigation-attitude error of the ``"imu"`` model: the Madgwick filter's error on a simulated
    MARG sensor (:func:`attitude_error_series`, figures of :class:`estimation.marg.ImuSpec` at
    ``imu_rate_hz``).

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
    init: Literal["truth", "ecompass"] = "truth"
    """Where the Madgwick filter starts: at the true attitude (a navigation system running before
    the window) or at the first accelerometer/magnetometer sample."""
    gyro_bias_std: Annotated[NonNegativeFloat, ANGLE] = ImuSpec().gyro_bias_std
    """Constant gyro bias per axis, drawn once per run (rad/s)."""
    gyro_bias_rw_density: Annotated[NonNegativeFloat, ANGLE] = ImuSpec().gyro_bias_rw_density
    """Gyro bias random walk (rad/s/sqrt(s)); 0 switches the drift off."""
    mag_noise_std: NonNegativeFloat = ImuSpec().mag_noise_std
    """Magnetometer noise per axis and sample (T)."""

    @property
    def spec(self) -> ImuSpec:
        """The MARG sensor these settings describe (the other figures: :class:`ImuSpec`'s defaults)."""
        return ImuSpec(
            rate_hz=self.imu_rate_hz,
            gyro_bias_std=self.gyro_bias_std,
            gyro_bias_rw_density=self.gyro_bias_rw_density,
            mag_noise_std=self.mag_noise_std,
        )

    @property
    def systematic(self) -> np.ndarray:
        return np.zeros(3)

    @property
    def random_std(self) -> np.ndarray:
        return np.asarray(self.prior_std)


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
    from :func:`~estimation.marg.simulate_marg`. ``initial_attitude`` (3,) in our convention starts the
    filter there; ``None`` starts it from the first accelerometer/magnetometer sample
    (``ahrs.common.orientation.ecompass``, as ``Madgwick`` itself does: its batch mode ignores ``q0``
    with a magnetometer, so we call ``updateMARG`` sample by sample). ``gain`` is beta.
    ``declination`` (rad, default: ``EarthField()``'s) turns the filter's magnetic-north frame into
    geographic NED.
    """
    from ahrs.common.orientation import ecompass
    from ahrs.filters import Madgwick

    gyro, accel, mag = (np.asarray(a, dtype=float) for a in (gyro, accel, mag))
    if not gyro.shape == accel.shape == mag.shape or gyro.ndim != 2 or gyro.shape[1] != 3:
        raise ValueError("gyro, accel and mag must all have shape (K, 3)")
    decl = EarthField().declination if declination is None else float(declination)
    to_geo = rotation_about_down(decl)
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
    return attitude_from_rotation(ENU_NED @ R_ned @ FLU_FRD)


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
