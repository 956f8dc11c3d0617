"""Tests for the simulated MARG sensor (estimation/marg.py)."""

import datetime

import numpy as np
import pytest
from ahrs.common.orientation import ecompass

from estimation import frames, marg
from estimation.frames import rotation

from .paths import DT, G0, NO_WHITE_NOISE, RATE, T100, paper_61c_path, random_attitudes, rodrigues, wobble


def test_earth_field_matches_wmm2025_at_the_documented_site():
    from ahrs.utils import WMM

    w = WMM(date=datetime.date(2025, 1, 1), latitude=37.5, longitude=121.5, height=0.0)
    np.testing.assert_allclose(marg.EarthField().ned * marg.NT_PER_T, [w.X, w.Y, w.Z], atol=1.0)
    assert np.rad2deg(marg.EarthField().declination) == pytest.approx(w.D, abs=0.01)
    assert np.rad2deg(marg.EarthField().inclination) == pytest.approx(w.I, abs=0.01)


def test_noise_per_sample_std_is_density_times_sqrt_half_rate():
    spec = marg.ImuSpec()
    assert spec.gyro_noise_std == pytest.approx(np.deg2rad(0.01) * np.sqrt(10.0))
    assert spec.accel_noise_std == pytest.approx(300e-6 * G0 * np.sqrt(10.0))
    t = np.arange(20000) * DT
    att = np.tile([np.pi / 2, 0, 0], (t.size, 1))
    only_noise = marg.ImuSpec(gyro_bias_std=0.0, gyro_bias_rw_density=0.0)
    gyro, accel, mag = marg.simulate_marg(t, att, np.zeros_like(att), only_noise, np.random.default_rng(6))
    np.testing.assert_allclose(gyro.std(axis=0), spec.gyro_noise_std, rtol=0.03)
    np.testing.assert_allclose(accel.std(axis=0), spec.accel_noise_std, rtol=0.03)
    np.testing.assert_allclose(mag.std(axis=0), spec.mag_noise_std * marg.NT_PER_T, rtol=0.03)


def test_gyro_bias_is_constant_plus_random_walk_with_the_given_density():
    t = np.arange(20000) * DT
    att = np.tile([np.pi / 2, 0, 0], (t.size, 1))
    drift_only = marg.ImuSpec(**NO_WHITE_NOISE, gyro_bias_std=0.0, gyro_bias_rw_density=np.deg2rad(0.005))
    gyro, _, _ = marg.simulate_marg(t, att, np.zeros_like(att), drift_only, np.random.default_rng(7))
    np.testing.assert_allclose(np.diff(gyro, axis=0).std(axis=0), np.deg2rad(0.005) * np.sqrt(DT), rtol=0.03)
    constant_only = marg.ImuSpec(**NO_WHITE_NOISE, gyro_bias_std=np.deg2rad(0.1), gyro_bias_rw_density=0.0)
    gyro, _, _ = marg.simulate_marg(
        t[:50], att[:50], np.zeros((50, 3)), constant_only, np.random.default_rng(7)
    )
    assert np.all(gyro == gyro[0]) and np.all(gyro[0] != 0.0)


def test_imu_spec_rejects_negative_figures_and_nonuniform_times():
    with pytest.raises(ValueError, match="mag_noise_std"):
        marg.ImuSpec(mag_noise_std=-1.0)
    with pytest.raises(ValueError, match="rate_hz"):
        marg.ImuSpec(rate_hz=0.0)
    att, acc = paper_61c_path(T100[:10])
    with pytest.raises(ValueError, match="20.0 Hz"):
        marg.simulate_marg(T100[:10] * 2, att, acc, marg.ImuSpec(), np.random.default_rng(0))


def test_ahrs_sensors_shortcomings_that_made_us_write_our_own_generator():
    from ahrs.utils.sensors import REFERENCE_MAGNETIC_VECTOR, Sensors

    q = np.tile([1.0, 0, 0, 0], (2000, 1))
    s = Sensors(quaternions=q, freq=RATE, gyr_noise=0.01, mag_noise=300.0, rng=np.random.default_rng(8))
    # gyr_noise is a std in deg/s although the output is rad/s
    np.testing.assert_allclose(s.gyroscopes.std(axis=0), np.deg2rad(0.01), rtol=0.1)
    # the requested 300 nT magnetometer noise is replaced by 0.5 % of ahrs' default field
    assert s.mag_noise == pytest.approx(0.005 * np.linalg.norm(REFERENCE_MAGNETIC_VECTOR))


def test_simulated_gyro_integrates_back_to_the_true_attitude():
    att, acc = wobble(T100)
    gyro, _, _ = marg.simulate_marg(T100, att, acc, marg.ImuSpec.noise_free(), np.random.default_rng(0))
    omega_flu = gyro * np.array([1.0, -1.0, -1.0])  # FRD -> our body frame
    M = rotation(att)
    R = M[0].copy()
    worst = 0.0
    for k in range(1, T100.size):
        R = R @ rodrigues(omega_flu[k] * DT)
        worst = max(worst, np.abs(R - M[k]).max())
    assert worst < 1e-9


def test_noise_free_accel_and_mag_give_ahrs_ecompass_the_true_attitude():
    rng = np.random.default_rng(5)
    att = random_attitudes(rng, 20)
    att[:, 1] = np.clip(att[:, 1], -1.2, 1.2)
    t = np.arange(att.shape[0]) * DT
    _, accel, mag = marg.simulate_marg(t, att, np.zeros_like(att), marg.ImuSpec.noise_free(), rng)
    field = marg.EarthField()
    c, s = np.cos(field.declination), np.sin(field.declination)
    to_geo = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    for a, m, truth in zip(accel, mag, att, strict=True):
        q = ecompass(a, m, frame="NED", representation="quaternion")
        R = to_geo @ frames.quaternion_to_rotation(q)
        np.testing.assert_allclose(R, frames.ned_rotation(truth), atol=1e-9)
