import numpy as np
import pytest
from filterpy.kalman import JulierSigmaPoints, UnscentedKalmanFilter

from estimation import models
from estimation.checks import NonFiniteError, NotPositiveDefiniteError
from estimation.cubature import (
    cif_contribution,
    ckf_update,
    information_to_moments,
    measurement_moments,
    predict,
    predict_cubature,
)
from estimation.frames import wrap_angle
from estimation.measurement import LinearPosition, RangeBearing, range_bearing_noise

RB = RangeBearing()
R_RB = range_bearing_noise(5.0, np.deg2rad(0.2))


def _random_spd(rng, n, scale):
    A = rng.normal(size=(n, n))
    return A @ A.T * scale + np.eye(n) * scale


def _kf_update(x, P, z, H, R):
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    return x + K @ (z - H @ x), P - K @ S @ K.T


def _cif_step(x, P, z, R, model, sensor, noise="effective"):
    Y = np.linalg.inv(P)
    i, I, *_ = cif_contribution(x, P, Y, z, R, model, sensor, noise)
    return information_to_moments(Y + I, Y @ x + i)


def test_cubature_prediction_equals_linear_prediction():
    rng = np.random.default_rng(0)
    m = models.ca(0.5, 0.1)
    x = rng.normal(size=6) * 100
    P = _random_spd(rng, 6, 10.0)
    xa, Pa = predict(x, P, m.F, m.Q)
    xb, Pb = predict_cubature(x, P, lambda X: X @ m.F.T, m.Q)
    np.testing.assert_allclose(xa, xb, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(Pa, Pb, rtol=1e-10, atol=1e-9)


def test_ckf_equals_linear_kalman_filter_on_linear_model():
    rng = np.random.default_rng(1)
    m = models.cv(1.0, 0.5)
    H = LinearPosition().jacobian(np.zeros(6))
    R = np.diag([30.0, 12.0])
    x = np.array([1000.0, 5.0, 0.0, -300.0, 2.0, 0.0])
    P = np.diag([400.0, 25.0, 1e-2, 400.0, 25.0, 1e-2])
    xk, Pk = x.copy(), P.copy()
    for _ in range(30):
        x, P = predict(x, P, m.F, m.Q)
        xk, Pk = m.F @ xk, m.F @ Pk @ m.F.T + m.Q
        z = H @ xk + rng.normal(size=2) * 5
        x, P, *_ = ckf_update(x, P, z, R, LinearPosition())
        xk, Pk = _kf_update(xk, Pk, z, H, R)
        np.testing.assert_allclose(x, xk, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(P, Pk, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_cif_equals_ckf_on_nonlinear_range_bearing(seed):
    rng = np.random.default_rng(seed)
    sensor = rng.uniform(-2e4, 2e4, size=2)
    x = np.array([30e3, 8.0, 0.05, 25e3, -6.0, -0.02]) + rng.normal(size=6) * [
        500,
        2,
        0.01,
        500,
        2,
        0.01,
    ]
    # a wide prior makes the nonlinearity visible (cubature Pzz != H P H^T)
    P = np.diag([3e3, 30, 1e-2, 3e3, 30, 1e-2]) ** 2 * 0.1 + _random_spd(rng, 6, 1.0)
    z = RB.h(x, sensor) + rng.normal(size=2) * [5, np.deg2rad(0.2)]
    xc, Pc, *_ = ckf_update(x, P, z, R_RB, RB, sensor)
    xi, Pi = _cif_step(x, P, z, R_RB, RB, sensor)
    np.testing.assert_allclose(xi, xc, rtol=1e-9, atol=1e-9 * np.abs(xc).max())
    np.testing.assert_allclose(Pi, Pc, rtol=1e-9, atol=1e-9 * np.abs(Pc).max())


def test_nominal_cif_differs_from_ckf_only_through_the_nonlinearity():
    """The textbook CIF (R~ = R) equals the CKF on linear h and not on strongly nonlinear h."""
    rng = np.random.default_rng(3)
    x = np.array([3e3, 8.0, 0.0, 2e3, -6.0, 0.0])
    P = np.diag([1e3, 30, 1e-2, 1e3, 30, 1e-2]) ** 2
    z = np.array([3.1e3, 2.1e3])
    xl, Pl, *_ = ckf_update(x, P, z, np.eye(2) * 25, LinearPosition())
    xn, Pn = _cif_step(x, P, z, np.eye(2) * 25, LinearPosition(), None, noise="nominal")
    np.testing.assert_allclose(xn, xl, rtol=1e-9)
    np.testing.assert_allclose(Pn, Pl, rtol=1e-8, atol=1e-10)
    zr = RB.h(x, np.zeros(2)) + rng.normal(size=2) * [5, 0.003]
    xc, Pc, *_ = ckf_update(x, P, zr, R_RB, RB, np.zeros(2))
    xn, Pn = _cif_step(x, P, zr, R_RB, RB, np.zeros(2), noise="nominal")
    assert np.abs(Pn - Pc).max() > 1e-6 * np.abs(Pc).max()


def _ukf(model, sensor, x, P):
    pts = JulierSigmaPoints(6, kappa=0.0)

    def residual_z(a, b):
        d = np.subtract(a, b)
        d[1] = wrap_angle(d[1])
        return d

    ukf = UnscentedKalmanFilter(
        dim_x=6,
        dim_z=2,
        dt=model.T,
        hx=lambda s: RB.h(s, sensor),
        fx=lambda s, dt: model.F @ s,
        points=pts,
        residual_z=residual_z,
    )
    ukf.x, ukf.P, ukf.Q, ukf.R = x.copy(), P.copy(), model.Q.copy(), R_RB.copy()
    return ukf


@pytest.mark.parametrize("seed", range(3))
def test_ckf_and_cif_match_filterpy_ukf_with_julier_kappa_zero(seed):
    """filterpy's UKF with JulierSigmaPoints(n, kappa=0) is a third-degree cubature filter."""
    rng = np.random.default_rng(100 + seed)
    m = models.ca(0.5, 0.05)
    sensor = np.array([16200.0, 11700.0])
    x_true = np.array([25e3, 10.0, 0.02, 28e3, 10.0, -0.01])
    x = x_true + rng.normal(size=6) * [300, 3, 0.05, 300, 3, 0.05]
    P = np.diag([300.0, 3, 0.05, 300, 3, 0.05]) ** 2
    ukf = _ukf(m, sensor, x, P)
    xc, Pc = x.copy(), P.copy()
    xi, Pi = x.copy(), P.copy()
    for _ in range(50):
        x_true = m.F @ x_true + rng.multivariate_normal(np.zeros(6), m.Q)
        z = RB.h(x_true, sensor) + rng.normal(size=2) * [5.0, np.deg2rad(0.2)]
        ukf.predict()
        ukf.update(z)
        xc, Pc = predict_cubature(xc, Pc, lambda X: X @ m.F.T, m.Q)
        xc, Pc, *_ = ckf_update(xc, Pc, z, R_RB, RB, sensor)
        xi, Pi = predict(xi, Pi, m.F, m.Q)
        xi, Pi = _cif_step(xi, Pi, z, R_RB, RB, sensor)
        for xe, Pe in ((xc, Pc), (xi, Pi)):
            np.testing.assert_allclose(xe, ukf.x, rtol=1e-8, atol=1e-8 * np.abs(ukf.x).max())
            np.testing.assert_allclose(Pe, ukf.P, rtol=1e-8, atol=1e-8 * np.abs(ukf.P).max())


def test_bearing_mean_is_wrapped_across_pi():
    """A target straight west of the sensor: points straddle +-pi, the mean bearing is ~pi."""
    x = np.array([-1e4, 0, 0, 0.0, 0, 0])
    P = np.diag([100.0, 1, 1e-4, 1e4, 1, 1e-4])
    zbar, Pzz, _ = measurement_moments(x, P, RB, np.zeros(2))
    assert abs(wrap_angle(zbar[1] - np.pi)) < 1e-6
    assert np.sqrt(Pzz[1, 1]) == pytest.approx(1e-2, rel=1e-3)


def test_updates_keep_covariances_symmetric_positive_definite():
    rng = np.random.default_rng(7)
    x = np.array([5e4, 10, 0, 5e4, 10, 0.0])
    P = np.diag([1e3, 10, 1e-3, 1e3, 10, 1e-3]) ** 2
    for _ in range(20):
        z = RB.h(x, np.zeros(2)) + rng.normal(size=2) * [5, 0.0035]
        x, P = _cif_step(x, P, z, R_RB, RB, np.zeros(2))
        np.testing.assert_array_equal(P, P.T)
        assert np.linalg.eigvalsh(P).min() > 0


def test_non_positive_definite_covariance_gives_a_clear_error():
    P = np.diag([1.0, -1.0, 1, 1, 1, 1])
    with pytest.raises(NotPositiveDefiniteError, match="smallest eigenvalue"):
        ckf_update(np.zeros(6) + 100, P, np.zeros(2), R_RB, RB, np.zeros(2))
    with pytest.raises(NonFiniteError, match="ckf_update: P has non-finite"):
        ckf_update(np.zeros(6), np.full((6, 6), np.nan), np.zeros(2), R_RB, RB, np.zeros(2))
