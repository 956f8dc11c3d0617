"""Tests for the Madgwick attitude-error pipeline (estimation/imu.py)."""

import numpy as np
import pytest

from estimation import flight, imu, marg

from .paths import DT, T100, left_turn, paper_61c_path, wobble


def test_zero_noise_straight_flight_error_stays_within_one_normalised_gradient_step():
    # With zero error the normalised gradient step still moves q by beta*dt (quaternion norm), i.e.
    # at most 2*beta*dt rad in angle; the attitude is constant, so nothing else can add error.
    att, acc = paper_61c_path()
    err = imu.attitude_error_series(T100, att, acc, marg.ImuSpec.noise_free(), np.random.default_rng(0))
    assert np.abs(err).max() <= 2 * imu.DEFAULT_GAIN * DT * (1 + 1e-6)


def test_zero_noise_rotating_attitude_error_stays_within_one_sample_of_rotation_plus_one_step():
    # ahrs evaluates the gradient at q_{k-1} against the samples at k, so the estimate can lead the truth
    # by one sample of rotation, |omega| dt, plus one normalised gradient step, 2*beta*dt.
    att, acc = wobble(T100)
    err = imu.attitude_error_series(T100, att, acc, marg.ImuSpec.noise_free(), np.random.default_rng(0))
    omega_max = np.linalg.norm(flight.body_rates(T100, att), axis=1).max()
    bound = (omega_max + 2 * imu.DEFAULT_GAIN) * DT
    assert np.abs(err).max() <= bound
    assert bound < np.deg2rad(0.25)


def test_coordinated_turn_pulls_the_madgwick_tilt_to_the_apparent_vertical():
    # The accelerometer sees the specific force, along body up in a coordinated turn, so without noise the
    # roll estimate converges to 0: the error tends to minus the true bank angle (a real AHRS turn error).
    att, acc = left_turn(T100)
    err = imu.attitude_error_series(T100, att, acc, marg.ImuSpec.noise_free(), np.random.default_rng(0))
    late = T100 > 50.0
    np.testing.assert_allclose(err[late, 2], -att[late, 2], atol=np.deg2rad(0.2))


def test_with_noise_the_error_is_bounded_and_time_varying():
    # Bounds: about 1.4x / 2x / 1.7x the largest |error| seen in 100 seeded 6.1(c) runs with the default
    # spec and gain (1.06 deg yaw, 0.25 deg pitch, 0.45 deg roll): a regression bound that a wrong frame
    # or sign (tens of degrees) or a gain too low to hold the gyro bias (> 10 deg) breaks.
    att, acc = paper_61c_path()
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
    att, acc = paper_61c_path(t)
    a = imu.attitude_error_series(t, att, acc, marg.ImuSpec(), np.random.default_rng(42))
    b = imu.attitude_error_series(t, att, acc, marg.ImuSpec(), np.random.default_rng(42))
    c = imu.attitude_error_series(t, att, acc, marg.ImuSpec(), np.random.default_rng(43))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-4


def test_ecompass_initialisation_starts_at_the_single_sample_solution():
    t = T100[:41]
    att, acc = paper_61c_path(t)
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
