import numpy as np
import pytest
from filterpy.kalman import IMMEstimator, KalmanFilter

from estimation import models
from estimation.imm import IMM
from estimation.measurement import LinearPosition, Observation, RangeBearing, range_bearing_noise
from estimation.truth import TurnWindow, coordinated_turn_truth

T = 0.5
PI = np.full((3, 3), 0.025) + np.eye(3) * 0.925
MU0 = np.array([0.3, 0.3, 0.4])


def _models():
    return [models.cv(T, 1e-2), models.ca(T, 1e-3), models.ct(T, np.deg2rad(3.0), 1e-3)]


def test_imm_matches_filterpy_imm_estimator_on_linear_models():
    rng = np.random.default_rng(42)
    ms = _models()
    x0 = np.array([1000.0, 10.0, 0.0, 500.0, -5.0, 0.0])
    P0 = np.diag([100.0, 25.0, 1.0, 100.0, 25.0, 1.0])
    Rz = np.diag([20.0, 30.0])
    kfs = []
    for m in ms:
        kf = KalmanFilter(dim_x=6, dim_z=2)
        kf.F, kf.Q, kf.R = m.F.copy(), m.Q.copy(), Rz.copy()
        kf.H = LinearPosition().jacobian(np.zeros(6))
        kf.x, kf.P = x0.copy(), P0.copy()
        kfs.append(kf)
    ref = IMMEstimator(kfs, MU0.copy(), PI.copy())
    imm = IMM(ms, PI, MU0, x0, P0)
    _, X = coordinated_turn_truth(
        1000, 500, 10, -5, T, 100, [TurnWindow(start=20, end=40, rate=np.deg2rad(3.0))]
    )
    for k in range(1, 101):
        z = X[k, [0, 3]] + rng.normal(size=2) * np.sqrt(np.diag(Rz))
        ref.predict()
        imm.predict()
        # model-matched priors after mixing (filterpy's combined prior weights them with the
        # previous posterior mu rather than the predicted c_bar, so it is not compared)
        for j, kf in enumerate(kfs):
            np.testing.assert_allclose(imm.x_models[j], kf.x, rtol=1e-10, atol=1e-8)
            np.testing.assert_allclose(imm.P_models[j], kf.P, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(imm.c_bar, ref.cbar, rtol=1e-9)
        ref.update(z)
        imm.update(Observation(z, Rz, None, LinearPosition()))
        np.testing.assert_allclose(imm.mu, ref.mu, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(imm.x, ref.x, rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(imm.P, ref.P, rtol=1e-9, atol=1e-9)
        for j, kf in enumerate(kfs):
            np.testing.assert_allclose(imm.x_models[j], kf.x, rtol=1e-10, atol=1e-8)
            np.testing.assert_allclose(imm.P_models[j], kf.P, rtol=1e-9, atol=1e-9)
    # mixing probabilities: filterpy's omega[i, j] = mu_{i|j}
    c = imm.mu @ imm.transition
    np.testing.assert_allclose((imm.transition * imm.mu[:, None]) / c, ref.omega, rtol=1e-10)


def test_imm_keeps_probabilities_normalised_and_covariances_spd():
    rng = np.random.default_rng(0)
    ms = _models()
    rb = RangeBearing()
    R = range_bearing_noise(5.0, np.deg2rad(0.2))
    x0 = np.array([20e3, 10, 0, 20e3, 10, 0.0])
    imm = IMM(ms, PI, MU0, x0, np.diag([1e4, 100, 0.01, 1e4, 100, 0.01]))
    for _k in range(200):
        imm.predict()
        z = rb.h(x0, np.zeros(2)) + rng.normal(size=2) * [5, 0.0035]
        imm.update([Observation(z, R, np.zeros(2), rb)])
        assert imm.mu.sum() == pytest.approx(1.0, abs=1e-12) and np.all(imm.mu >= 0)
        for P in (imm.P, *imm.P_models):
            np.testing.assert_array_equal(P, P.T)
            assert np.linalg.eigvalsh(P).min() > 0


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(transition=np.eye(2)), "transition"),
        (dict(mu0=[0.5, 0.5, 0.5]), "mu0"),
        (dict(x0=np.zeros(4)), "x0"),
        (dict(P0=-np.eye(6)), "P0"),
        (dict(noise="exact"), "noise"),
    ],
)
def test_bad_imm_arguments_name_the_field(kwargs, field):
    args = dict(models=_models(), transition=PI, mu0=MU0, x0=np.zeros(6), P0=np.eye(6))
    args.update(kwargs)
    with pytest.raises(ValueError, match=field):
        IMM(**args)
