"""Tests for the flight-path truth, the MARG simulation, the ahrs frame conversions and the Madgwick
attitude-error pipeline (estimation/flight.py, marg.py, frames.py, imu.py)."""

import datetime

import numpy as np
import pytest
from ahrs import Quaternion
from ahrs.common.orientation import ecompass

from estimation import flight, frames, imu, marg
from estimation.frames import rotation

RATE = 20.0
DT = 1.0 / RATE
T100 = np.arange(2001) * DT  # 100 s at 20 Hz, the paper's section 6.1(c) window
G0 = flight.STANDARD_GRAVITY
NO_WHITE_NOISE = dict(gyro_noise_density=0.0, accel_noise_density=0.0, mag_noise_std=0.0)


def _paper_61c_path(t=T100):
    """UAV (5, 10, 2) km -> (5, 15, 2) km in 1000 s: 5 m/s due north, level."""
    _, vel = flight.straight_line(t, [5e3, 10e3, 2e3], [5e3, 15e3, 2e3], 1000.0)
    return flight.flight_attitude(t, vel)


def _wobble(t):
    """Heading north with a few degrees of yaw/pitch/roll oscillation, on a constant-velocity line."""
    amp = np.deg2rad([3.0, 2.0, 4.0])
    freq = np.array([0.05, 0.07, 0.11])
    att = np.array([np.pi / 2, 0.0, 0.0]) + amp * np.sin(2 * np.pi * freq * t[:, None] + np.array([0, 1, 2]))
    return att, np.zeros((t.size, 3))


def _left_turn(t, speed=30.0, rate=0.03):
    psi = rate * t
    vel = np.column_stack([-speed * np.sin(psi), speed * np.cos(psi), np.zeros_like(t)])
    return flight.flight_attitude(t, vel)


def _random_attitudes(rng, n=200):
    return np.column_stack(
        [rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-np.pi, np.pi, n)]
    )


def _rodrigues(w):
    """exp([w]x) written out, independent of scipy."""
    a = np.linalg.norm(w)
    if a == 0.0:
        return np.eye(3)
    k = w / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


# --------------------------------------------------------------------------- conversions


def test_quaternion_to_rotation_matches_ahrs_dcm_and_is_orthonormal():
    rng = np.random.default_rng(1)
    q = rng.standard_normal((100, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = frames.quaternion_to_rotation(q)
    for qi, Ri in zip(q, R, strict=True):
        np.testing.assert_allclose(Ri, Quaternion(qi).to_DCM(), atol=1e-12)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_rotation_to_quaternion_inverts_quaternion_to_rotation_up_to_sign():
    rng = np.random.default_rng(2)
    q = rng.standard_normal((100, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    back = frames.rotation_to_quaternion(frames.quaternion_to_rotation(q))
    np.testing.assert_allclose(back, q * np.sign(q[:, :1]), atol=1e-12)


def test_attitude_from_rotation_inverts_frames_rotation():
    att = _random_attitudes(np.random.default_rng(3))
    np.testing.assert_allclose(
        imu.attitude_error(frames.attitude_from_rotation(rotation(att)), att), 0, atol=1e-12
    )


def test_attitude_quaternion_round_trip_and_agrees_with_frames_rotation():
    att = _random_attitudes(np.random.default_rng(4))
    q = frames.attitude_to_quaternion(att)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(imu.attitude_error(frames.quaternion_to_attitude(q), att), 0, atol=1e-12)
    # the quaternion's rotation, taken back to ENU / forward-left-up, is frames.rotation itself
    T = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])
    B = np.diag([1.0, -1, -1])
    np.testing.assert_allclose(T @ frames.quaternion_to_rotation(q) @ B, rotation(att), atol=1e-12)


def test_ned_quaternion_has_the_physical_meaning_of_our_angles():
    deg = np.deg2rad
    # level, heading north (our yaw pi/2): FRD coincides with NED
    np.testing.assert_allclose(
        frames.attitude_to_quaternion(np.array([np.pi / 2, 0, 0])), [1, 0, 0, 0], atol=1e-12
    )
    # heading east (our yaw 0): body forward points east
    np.testing.assert_allclose(frames.ned_rotation(np.array([0.0, 0, 0]))[:, 0], [0, 1, 0], atol=1e-12)
    # nose up 10 deg: forward has an upward (negative down) component
    fwd = frames.ned_rotation(np.array([np.pi / 2, deg(10), 0]))[:, 0]
    np.testing.assert_allclose(fwd, [np.cos(deg(10)), 0, -np.sin(deg(10))], atol=1e-12)
    # positive roll: right wing (FRD +y) goes down
    right = frames.ned_rotation(np.array([np.pi / 2, 0, deg(10)]))[:, 1]
    np.testing.assert_allclose(right, [0, np.cos(deg(10)), np.sin(deg(10))], atol=1e-12)


def test_earth_field_matches_wmm2025_at_the_documented_site():
    from ahrs.utils import WMM

    w = WMM(date=datetime.date(2025, 1, 1), latitude=37.5, longitude=121.5, height=0.0)
    np.testing.assert_allclose(marg.EarthField().ned * marg.NT_PER_T, [w.X, w.Y, w.Z], atol=1.0)
    assert np.rad2deg(marg.EarthField().declination) == pytest.approx(w.D, abs=0.01)
    assert np.rad2deg(marg.EarthField().inclination) == pytest.approx(w.I, abs=0.01)


# --------------------------------------------------------------------------- truth along a path


def test_level_unaccelerated_flight_has_specific_force_plus_g_body_up():
    att, acc = _paper_61c_path(T100[:5])
    np.testing.assert_allclose(att, np.tile([np.pi / 2, 0, 0], (5, 1)), atol=1e-15)
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)
    np.testing.assert_allclose(flight.specific_force_body(att, acc), np.tile([0, 0, G0], (5, 1)), atol=1e-12)
    # ahrs' accelerometer sign, FRD: +g along body down (it points along gravity)
    _, accel, _ = marg.simulate_marg(T100[:5], att, acc, marg.ImuSpec.noise_free(), np.random.default_rng(0))
    np.testing.assert_allclose(accel, np.tile([0, 0, G0], (5, 1)), atol=1e-12)


def test_coordinated_left_turn_banks_left_wing_down_without_side_force():
    speed, rate = 30.0, 0.03
    att, acc = _left_turn(T100, speed, rate)
    inner = slice(1, -1)  # np.gradient is one-sided at the ends
    np.testing.assert_allclose(att[inner, 2], -np.arctan(speed * rate / G0), atol=1e-6)
    left_wing = rotation(att[inner])[:, :, 1]  # body +y in ENU
    assert np.all(left_wing[:, 2] < 0)  # the left wing points down
    f = flight.specific_force_body(att[inner], acc[inner])
    np.testing.assert_allclose(f[:, 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), np.hypot(G0, speed * rate), rtol=1e-6)


def test_simulated_gyro_integrates_back_to_the_true_attitude():
    att, acc = _wobble(T100)
    gyro, _, _ = marg.simulate_marg(T100, att, acc, marg.ImuSpec.noise_free(), np.random.default_rng(0))
    omega_flu = gyro * np.array([1.0, -1.0, -1.0])  # FRD -> our body frame
    M = rotation(att)
    R = M[0].copy()
    worst = 0.0
    for k in range(1, T100.size):
        R = R @ _rodrigues(omega_flu[k] * DT)
        worst = max(worst, np.abs(R - M[k]).max())
    assert worst < 1e-9


def test_noise_free_accel_and_mag_give_ahrs_ecompass_the_true_attitude():
    rng = np.random.default_rng(5)
    att = _random_attitudes(rng, 20)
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


# --------------------------------------------------------------------------- sensor error model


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
    att, acc = _paper_61c_path(T100[:10])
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


# --------------------------------------------------------------------------- Madgwick pipeline


def test_zero_noise_straight_flight_error_stays_within_one_normalised_gradient_step():
    # With zero error the normalised gradient step still moves q by beta*dt (quaternion norm), i.e.
    # at most 2*beta*dt rad in angle; the attitude is constant, so nothing else can add error.
    att, acc = _paper_61c_path()
    err = imu.attitude_error_series(T100, att, acc, marg.ImuSpec.noise_free(), np.random.default_rng(0))
    assert np.abs(err).max() <= 2 * imu.DEFAULT_GAIN * DT * (1 + 1e-6)


def test_zero_noise_rotating_attitude_error_stays_within_one_sample_of_rotation_plus_one_step():
    # ahrs evaluates the gradient at q_{k-1} against the samples at k, so the estimate can lead the truth
    # by one sample of rotation, |omega| dt, plus one normalised gradient step, 2*beta*dt.
    att, acc = _wobble(T100)
    err = imu.attitude_error_series(T100, att, acc, marg.ImuSpec.noise_free(), np.random.default_rng(0))
    omega_max = np.linalg.norm(flight.body_rates(T100, att), axis=1).max()
    bound = (omega_max + 2 * imu.DEFAULT_GAIN) * DT
    assert np.abs(err).max() <= bound
    assert bound < np.deg2rad(0.25)


def test_coordinated_turn_pulls_the_madgwick_tilt_to_the_apparent_vertical():
    # The accelerometer sees the specific force, along body up in a coordinated turn, so without noise the
    # roll estimate converges to 0: the error tends to minus the true bank angle (a real AHRS turn error).
    att, acc = _left_turn(T100)
    err = imu.attitude_error_series(T100, att, acc, marg.ImuSpec.noise_free(), np.random.default_rng(0))
    late = T100 > 50.0
    np.testing.assert_allclose(err[late, 2], -att[late, 2], atol=np.deg2rad(0.2))


def test_with_noise_the_error_is_bounded_and_time_varying():
    # Bounds: about 1.4x / 2x / 1.7x the largest |error| seen in 100 seeded 6.1(c) runs with the default
    # spec and gain (1.06 deg yaw, 0.25 deg pitch, 0.45 deg roll): a regression bound that a wrong frame
    # or sign (tens of degrees) or a gain too low to hold the gyro bias (> 10 deg) breaks.
    att, acc = _paper_61c_path()
    bounds = np.deg2rad([1.5, 0.5, 0.75])
    for seed in (11, 12):
        err = imu.attitude_error_series(T100, att, acc, marg.ImuSpec(), np.random.default_rng(seed))
        assert np.all(np.abs(err).max(axis=0) < bounds)
        assert np.all(err.std(axis=0) > np.deg2rad(0.01))
        per_second = imu.error_at(T100, err, np.arange(101.0))
        assert np.all(per_second[1:].std(axis=0) > np.deg2rad(0.005))
        assert np.all(np.ptp(per_second, axis=0) > np.deg2rad(0.05))


def test_runs_are_reproducible_from_the_seed():
    t = T100[:401]
    att, acc = _paper_61c_path(t)
    a = imu.attitude_error_series(t, att, acc, marg.ImuSpec(), np.random.default_rng(42))
    b = imu.attitude_error_series(t, att, acc, marg.ImuSpec(), np.random.default_rng(42))
    c = imu.attitude_error_series(t, att, acc, marg.ImuSpec(), np.random.default_rng(43))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-4


def test_ecompass_initialisation_starts_at_the_single_sample_solution():
    t = T100[:41]
    att, acc = _paper_61c_path(t)
    err = imu.attitude_error_series(
        t, att, acc, marg.ImuSpec.noise_free(), np.random.default_rng(0), init="ecompass"
    )
    np.testing.assert_allclose(err[0], 0.0, atol=1e-9)
    with pytest.raises(ValueError, match="init"):
        imu.attitude_error_series(t, att, acc, marg.ImuSpec(), np.random.default_rng(0), init="zero")


def test_error_at_holds_the_latest_sample_at_or_before_each_time():
    t = np.arange(41) * DT
    err = np.column_stack([t, 2 * t, 3 * t])
    got = imu.error_at(t, err, [0.0, 1.0, 1.0 - 1e-3, 5.0])
    np.testing.assert_allclose(got[:, 0], [0.0, 1.0, 0.95, 2.0])
    with pytest.raises(ValueError):
        imu.error_at(t, err, [-0.1])
