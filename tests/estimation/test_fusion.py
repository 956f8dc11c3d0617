import numpy as np
import pytest

from estimation import models
from estimation.cubature import ckf_update, information_to_moments, predict
from estimation.fusion import fuse, local_contributions
from estimation.imm import IMM
from estimation.linalg import inv_spd
from estimation.measurement import LinearPosition, Observation, RangeBearing, range_bearing_noise


def _kf_update(x, P, z, H, R):
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    return x + K @ (z - H @ x), P - K @ S @ K.T


def test_fusing_n_sensors_at_once_equals_n_sequential_updates_of_a_linear_filter():
    rng = np.random.default_rng(5)
    m = models.ca(0.5, 1e-3)
    lin = LinearPosition()
    H = lin.jacobian(np.zeros(6))
    x = np.array([100.0, 3.0, 0.1, -50.0, 2.0, 0.0])
    P = np.diag([50.0, 4.0, 0.5, 60.0, 3.0, 0.4])
    xs, Ps = x.copy(), P.copy()
    for _ in range(20):
        x, P = predict(x, P, m.F, m.Q)
        xs, Ps = predict(xs, Ps, m.F, m.Q)
        obs = []
        for _ in range(4):  # four sensors with different noise
            A = rng.normal(size=(2, 2))
            R = A @ A.T + np.eye(2)
            obs.append(Observation(H @ x + rng.normal(size=2), R, None, lin))
        Y = inv_spd(P)
        si, sI, _, _ = local_contributions(x, P, Y, obs)
        x, P = information_to_moments(*fuse(Y, Y @ x, sI, si))
        for o in obs:  # the independent truth: Kalman updates one after another
            xs, Ps = _kf_update(xs, Ps, o.z, H, o.R)
        np.testing.assert_allclose(x, xs, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(P, Ps, rtol=1e-9, atol=1e-10)


def test_fused_information_is_the_sum_of_local_contributions_and_likelihoods_multiply():
    rb = RangeBearing()
    R = range_bearing_noise(5.0, np.deg2rad(0.2))
    x = np.array([95e3, 10, 0, 95e3, 10, 0.0])
    P = np.diag([400.0, 25, 1e-2, 400, 25, 1e-2]) ** 1.5
    Y = inv_spd(P)
    sensors = [np.array([16200.0, 95e3]), np.array([95e3, 16200.0])]  # lines of sight 90 deg apart
    obs = [Observation(rb.h(x, s) + [3.0, 1e-3], R, s, rb) for s in sensors]
    si, sI, ll, _ = local_contributions(x, P, Y, obs)
    parts = [local_contributions(x, P, Y, [o]) for o in obs]
    np.testing.assert_allclose(sI, parts[0][1] + parts[1][1], rtol=1e-14)
    np.testing.assert_allclose(si, parts[0][0] + parts[1][0], rtol=1e-14)
    assert ll == parts[0][2] + parts[1][2]
    # two orthogonal-ish lines of sight: the fused position covariance is far smaller than either
    _, Pf = information_to_moments(Y + sI, Y @ x + si)
    for i_, I_, *_ in parts:
        _, Pl = information_to_moments(Y + I_, Y @ x + i_)
        assert np.linalg.det(Pf[np.ix_([0, 3], [0, 3])]) < 0.1 * np.linalg.det(Pl[np.ix_([0, 3], [0, 3])])


def test_single_sensor_fusion_equals_the_ckf():
    rb = RangeBearing()
    R = range_bearing_noise(5.0, np.deg2rad(0.2))
    x = np.array([30e3, 10, 0, 20e3, -4, 0.0])
    P = np.diag([900.0, 25, 1e-2, 900, 25, 1e-2])
    s = np.array([1000.0, -2000.0])
    z = rb.h(x, s) + [4.0, -2e-3]
    Y = inv_spd(P)
    si, sI, _, _ = local_contributions(x, P, Y, [Observation(z, R, s, rb)])
    xf, Pf = information_to_moments(*fuse(Y, Y @ x, sI, si))
    xc, Pc, *_ = ckf_update(x, P, z, R, rb, s)
    np.testing.assert_allclose(xf, xc, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(Pf, Pc, rtol=1e-8, atol=1e-12)


def test_imm_with_two_uavs_uses_both():
    rb = RangeBearing()
    R = range_bearing_noise(5.0, np.deg2rad(0.2))
    ms = [models.cv(0.5, 1e-6), models.ca(0.5, 1e-5)]
    x0 = np.array([95e3, 10, 0, 95e3, 10, 0.0])
    P0 = np.diag([1e4, 100, 1e-2, 1e4, 100, 1e-2])
    Pi = np.array([[0.95, 0.05], [0.05, 0.95]])
    one, two = IMM(ms, Pi, [0.5, 0.5], x0, P0), IMM(ms, Pi, [0.5, 0.5], x0, P0)
    s1, s2 = np.array([16200.0, 11700.0]), np.array([11700.0, 16200.0])
    for f, sensors in ((one, [s1]), (two, [s1, s2])):
        f.predict()
        f.update([Observation(rb.h(x0, s), R, s, rb) for s in sensors])
    assert np.trace(two.P[np.ix_([0, 3], [0, 3])]) < np.trace(one.P[np.ix_([0, 3], [0, 3])])


# ---- the paper's structure: local mode-weighted contributions (eq. 46), summed centrally (eq. 47) --
from estimation.fusion import information_update  # noqa: E402
from estimation.truth import TurnWindow, coordinated_turn_truth  # noqa: E402

SENSORS = [np.array([16200.0, 11700.0]), np.array([11700.0, 16200.0])]
R_RB = range_bearing_noise(5.0, np.deg2rad(0.2))
PI3 = np.full((3, 3), 0.025) + np.eye(3) * 0.925


def _three_models():
    return [models.cv(0.5, 1e-6), models.ca(0.5, 1e-5), models.ct(0.5, np.deg2rad(0.2), 1e-5)]


def _observed_truth(steps, seed=11):
    """Range/bearing of a turning target at ~100 km from the two sensors, with noise."""
    rng = np.random.default_rng(seed)
    _, X = coordinated_turn_truth(
        95e3, 95e3, 10, 10, 0.5, steps, [TurnWindow(start=10, end=30, rate=np.deg2rad(-0.2))]
    )
    rb = RangeBearing()
    zs = [
        [rb.h(X[k], s) + rng.normal(size=2) * np.sqrt(np.diag(R_RB)) for s in SENSORS]
        for k in range(steps + 1)
    ]
    return X, zs


def test_local_information_fusion_is_eqs_46_and_47_transcribed():
    K = 200
    X, zs = _observed_truth(K)
    rb = RangeBearing()
    x0 = X[0] + np.array([30.0, 1.0, 0.0, -20.0, -1.0, 0.0])
    P0 = np.diag([1e4, 100, 1e-2, 1e4, 100, 1e-2])
    local = [IMM(_three_models(), PI3, [0.3, 0.3, 0.4], x0, P0) for _ in SENSORS]
    central = IMM(_three_models(), PI3, [0.3, 0.3, 0.4], x0, P0)
    raw = IMM(_three_models(), PI3, [0.3, 0.3, 0.4], x0, P0)  # today's: model by model on the raw fixes
    sq = np.zeros((K + 1, 4))
    for k in range(1, K + 1):
        total_i, total_I = 0.0, 0.0
        for f, s, z in zip(local, SENSORS, zs[k], strict=True):
            f.predict()
            x_pred, P_pred = f.x_models.copy(), f.P_models.copy()
            f.update([Observation(z, R_RB, s, rb)])
            i_j, I_j = f.contributions
            # each model's contribution is what its own update added: Y+ - Y- = I_j, y+ - y- = i_j
            for j in range(3):
                Ym, Yp = np.linalg.inv(P_pred[j]), np.linalg.inv(f.P_models[j])
                np.testing.assert_allclose(Yp - Ym, I_j[j], rtol=1e-6, atol=1e-9 * np.abs(Yp).max())
                np.testing.assert_allclose(
                    Yp @ f.x_models[j] - Ym @ x_pred[j], i_j[j], atol=1e-8 * np.abs(i_j[j]).max()
                )
            # eq. 46: weighted by the local filter's updated mode probabilities
            i, I = f.mode_weighted_contributions()
            np.testing.assert_allclose(i, sum(f.mu[j] * i_j[j] for j in range(3)), rtol=1e-12)
            np.testing.assert_allclose(I, sum(f.mu[j] * I_j[j] for j in range(3)), rtol=1e-12)
            total_i, total_I = total_i + i, total_I + I
        central.predict()
        x_pred, P_pred = central.x_models.copy(), central.P_models.copy()
        central.update_information(total_i, total_I)
        for j in range(3):  # eq. 47, model by model: Y+ = Y- + sum I_i, y+ = y- + sum i_i
            Y = np.linalg.inv(P_pred[j]) + total_I
            x = np.linalg.solve(Y, np.linalg.inv(P_pred[j]) @ x_pred[j] + total_i)
            np.testing.assert_allclose(central.x_models[j], x, rtol=1e-9, atol=1e-6)
            np.testing.assert_allclose(central.P_models[j], np.linalg.inv(Y), rtol=1e-6, atol=1e-9)
        raw.predict()
        raw.update([Observation(z, R_RB, s, rb) for s, z in zip(SENSORS, zs[k], strict=True)])
        sq[k] = [np.sum((f.x - X[k])[[0, 3]] ** 2) for f in (*local, central, raw)]
    rmse = np.sqrt(sq[40:].mean(axis=0))  # after the start
    # fusing helps as much as fusing the raw fixes model by model does
    assert rmse[2] < 0.8 * rmse[:2].min() and rmse[2] == pytest.approx(rmse[3], rel=0.05)


def test_with_one_uav_and_one_model_the_central_filter_is_the_local_one():
    X, zs = _observed_truth(40)
    rb = RangeBearing()
    x0, P0 = X[0] + 10.0, np.diag([1e4, 100, 1e-2, 1e4, 100, 1e-2])
    local = IMM([models.cv(0.5, 1e-4)], [[1.0]], [1.0], x0, P0)
    central = IMM([models.cv(0.5, 1e-4)], [[1.0]], [1.0], x0, P0)
    for k in range(1, 41):
        local.predict()
        local.update([Observation(zs[k][0], R_RB, SENSORS[0], rb)])
        central.predict()
        central.update_information(*local.mode_weighted_contributions())
        # the same arithmetic; I is symmetrised when it is handed over, so the last bits may differ
        np.testing.assert_allclose(central.x, local.x, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(central.P, local.P, rtol=1e-8, atol=1e-10)


def test_the_likelihood_of_the_contributions_is_the_measurements_up_to_a_constant():
    # a linear position fix z = H x + v: i = H^T R^-1 z, I = H^T R^-1 H carry the same information, so
    # between two predictions the log-likelihoods differ as the measurement's N(z; H x, H P H^T + R) do
    H = LinearPosition().jacobian(np.zeros(6))
    R = np.array([[30.0, 4.0], [4.0, 20.0]])
    z = np.array([105.0, -48.0])
    i, I = H.T @ np.linalg.solve(R, z), H.T @ np.linalg.solve(R, H)
    xs = np.array([[100.0, 3.0, 0.1, -50.0, 2.0, 0.0], [90.0, 1.0, 0.0, -40.0, 2.5, 0.1]])
    Ps = np.stack([np.diag([50.0, 4.0, 0.5, 60.0, 3.0, 0.4]), np.diag([200.0, 9.0, 0.5, 80.0, 3.0, 0.2])])
    x_new, P_new, ll = information_update(xs, Ps, i, I)

    def direct(x, P):
        S = H @ P @ H.T + R
        r = z - H @ x
        return -0.5 * r @ np.linalg.solve(S, r) - 0.5 * np.log(np.linalg.det(2 * np.pi * S))

    assert ll[0] - ll[1] == pytest.approx(direct(xs[0], Ps[0]) - direct(xs[1], Ps[1]), rel=1e-9)
    for k in (0, 1):  # and the update is the Kalman filter's
        x, P = _kf_update(xs[k], Ps[k], z, H, R)
        np.testing.assert_allclose(x_new[k], x, rtol=1e-10)
        np.testing.assert_allclose(P_new[k], P, rtol=1e-9, atol=1e-12)
