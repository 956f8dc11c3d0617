"""The consider (Schmidt) update: the CIF when there is no bias, an augmented Kalman filter whose bias
block is reset in the linear case, and consistent where the white-noise filter is not."""

import numpy as np
import pytest
from scipy.linalg import block_diag
from scipy.stats import chi2

from estimation import models
from estimation.consider import consider_predict, consider_update
from estimation.cubature import predict
from estimation.fusion import cif_update
from estimation.imm import IMM
from estimation.measurement import LinearPosition, Observation, RangeBearing, range_bearing_noise


def _spd(rng, n, scale=1.0):
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T + n * np.eye(n))


def test_without_biases_the_consider_update_is_the_cif_fused_update_on_range_bearing():
    rng = np.random.default_rng(2)
    rb = RangeBearing()
    x = np.array([[20e3, 5.0, 0.0, 30e3, -3.0, 0.0], [20.1e3, 4.0, 0.01, 29.9e3, -2.0, 0.0]])
    diagonals = ([400.0, 4.0, 0.01, 300.0, 3.0, 0.01], [600.0, 9.0, 0.02, 500.0, 1.0, 0.02])
    P = np.stack([np.diag(d) for d in diagonals])
    sensors = [np.array([0.0, 0.0]), np.array([35e3, 5e3]), np.array([10e3, 50e3])]
    R = range_bearing_noise(10.0, np.deg2rad(0.3))
    truth = np.array([20.05e3, 30.02e3])
    n_b = 5
    obs = []
    for s in sensors:
        z = rb.h(np.array([truth[0], 0, 0, truth[1], 0, 0]), s) + rng.normal(size=2) * [10.0, 0.005]
        obs.append(Observation(z, R, s, rb, G=rng.normal(size=(2, n_b))))  # G is irrelevant when B = 0
    xc, Pc, C, ll, innov = consider_update(x, P, np.zeros((2, 6, n_b)), np.zeros((n_b, n_b)), obs)
    xw, Pw, llw, innov_w = cif_update(x, P, obs)
    np.testing.assert_allclose(xc, xw, rtol=0, atol=1e-8)
    np.testing.assert_allclose(Pc, Pw, rtol=1e-9, atol=1e-12)
    assert np.all(C == 0.0)
    for (nu, S), (nu_w, S_w) in zip(innov, innov_w, strict=True):
        np.testing.assert_allclose(nu, nu_w, atol=1e-15)
        np.testing.assert_allclose(S, S_w, rtol=1e-10)
    # one sensor: the joint likelihood is the marginal one the white filter uses
    _, _, _, ll1, _ = consider_update(x, P, np.zeros((2, 6, n_b)), np.zeros((n_b, n_b)), obs[:1])
    np.testing.assert_allclose(ll1, cif_update(x, P, obs[:1])[2], rtol=1e-12)


def _augmented_kf_step(xa, Pa, Fa, Qa, Ha, z, R, n, B):
    """The brute-force reference: the Kalman filter on [x; b], then the bias block reset to its prior."""
    xa, Pa = Fa @ xa, Fa @ Pa @ Fa.T + Qa
    S = Ha @ Pa @ Ha.T + R
    K = Pa @ Ha.T @ np.linalg.inv(S)
    xa = xa + K @ (z - Ha @ xa)
    Pa = Pa - K @ S @ K.T
    xa[n:] = 0.0
    Pa[n:, n:] = B
    return xa, Pa


def test_linear_consider_filter_equals_the_augmented_kalman_filter_with_its_bias_block_reset():
    rng = np.random.default_rng(7)
    m, lin, n = models.ca(0.5, 1e-3), LinearPosition(), 6
    H = lin.jacobian(np.zeros(n))
    # two sensors: a position offset each (2 + 2 biases) and one shared bias mapped through a random G
    G = [
        np.hstack([np.eye(2), np.zeros((2, 2)), rng.normal(size=(2, 1))]),
        np.hstack([np.zeros((2, 2)), np.eye(2), rng.normal(size=(2, 1))]),
    ]
    B = _spd(rng, 5, 4.0)
    Rs = [_spd(rng, 2), _spd(rng, 2, 2.0)]
    x = np.array([100.0, 3.0, 0.1, -50.0, 2.0, 0.0])
    P = np.diag([50.0, 4.0, 0.5, 60.0, 3.0, 0.4])
    C = rng.normal(size=(n, 5)) * 0.1
    xa = np.concatenate([x, np.zeros(5)])
    Pa = np.block([[P, C], [C.T, B]])
    Fa, Qa = block_diag(m.F, np.eye(5)), block_diag(m.Q, np.zeros((5, 5)))
    Ha, Ra = np.vstack([np.hstack([H, g]) for g in G]), block_diag(*Rs)
    for _ in range(30):
        z = [rng.normal(size=2) * 30 for _ in G]
        x, P, C = consider_predict(x, P, C, m.F, m.Q)
        obs = [Observation(zs, R, None, lin, G=g) for zs, R, g in zip(z, Rs, G, strict=True)]
        x, P, C, _, _ = consider_update(x, P, C, B, obs)
        xa, Pa = _augmented_kf_step(xa, Pa, Fa, Qa, Ha, np.concatenate(z), Ra, n, B)
        np.testing.assert_allclose(x, xa[:n], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(P, Pa[:n, :n], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(C, Pa[:n, n:], rtol=1e-9, atol=1e-9)


RUNS, STEPS = 60, 120


def _biased_linear_runs(consider: bool):
    """Run-averaged NEES per step of a CV filter on two biased position sensors, the biases drawn
    once per run from N(0, B); ``consider=False`` treats them as white noise of variance B."""
    m, lin = models.cv(1.0, 0.01), LinearPosition()
    H = lin.jacobian(np.zeros(6))
    B = np.diag([25.0, 25.0, 16.0, 16.0])  # (5 m, 5 m) and (4 m, 4 m) offsets
    G = [np.hstack([np.eye(2), np.zeros((2, 2))]), np.hstack([np.zeros((2, 2)), np.eye(2)])]
    R = np.eye(2) * 4.0
    lam, V = np.linalg.eigh(m.Q)
    Qh = V * np.sqrt(np.clip(lam, 0, None))
    P0 = np.diag([30.0, 2.0, 1e-3, 30.0, 2.0, 1e-3]) ** 2
    nees = np.zeros((RUNS, STEPS))
    for r in range(RUNS):
        rng = np.random.default_rng(1000 + r)
        b = np.linalg.cholesky(B) @ rng.normal(size=4)
        truth = np.array([1e3, 8.0, 0.0, 2e3, -6.0, 0.0])
        x, P, C = truth + np.linalg.cholesky(P0) @ rng.normal(size=6), P0.copy(), np.zeros((6, 4))
        for k in range(STEPS):
            truth = m.F @ truth + Qh @ rng.normal(size=6)
            zs = [H @ truth + g @ b + rng.normal(size=2) * 2.0 for g in G]
            if consider:
                x, P, C = consider_predict(x, P, C, m.F, m.Q)
                obs = [Observation(z, R, None, lin, G=g) for z, g in zip(zs, G, strict=True)]
                x, P, C, _, _ = consider_update(x, P, C, B, obs)
            else:
                x, P = predict(x, P, m.F, m.Q)
                obs = [Observation(z, R + g @ B @ g.T, None, lin) for z, g in zip(zs, G, strict=True)]
                x, P, _, _ = cif_update(x, P, obs)
            e = x - truth
            nees[r, k] = e @ np.linalg.solve(P, e)
    per_step = nees.mean(axis=0)
    lo, hi = chi2.ppf(0.025, 6 * RUNS) / RUNS, chi2.ppf(0.975, 6 * RUNS) / RUNS
    return per_step, np.mean((per_step >= lo) & (per_step <= hi)), (lo, hi)


def test_the_consider_filter_is_consistent_with_constant_biases_and_the_white_filter_is_not():
    per_step, inside, (lo, hi) = _biased_linear_runs(consider=True)
    assert inside >= 0.85 and lo <= per_step.mean() <= hi, (inside, per_step.mean())
    # negative control: the biases as white noise of the same variance shrink P below the error
    per_step_w, inside_w, _ = _biased_linear_runs(consider=False)
    assert inside_w < 0.3 and per_step_w[-20:].mean() > 2 * hi, (inside_w, per_step_w[-20:].mean())


def test_consider_update_rejects_an_observation_without_its_bias_jacobian():
    lin = LinearPosition()
    x, P = np.zeros(6), np.eye(6)
    C, B = np.zeros((6, 2)), np.eye(2)
    with pytest.raises(ValueError, match="bias Jacobian G"):
        consider_update(x, P, C, B, [Observation(np.zeros(2), np.eye(2), None, lin)])
    with pytest.raises(ValueError, match="expected"):  # 3 bias columns for 2 biases
        consider_update(x, P, C, B, [Observation(np.zeros(2), np.eye(2), None, lin, G=np.ones((2, 3)))])


def _augmented_imm(models_, Pi, mu, xa, Pa, n, B, steps, Ha, Ra):
    """The brute-force reference: an IMM of Kalman filters on [x; b] whose bias block is reset after
    every update; returns per step the model-wise (x, P, C) and the mode probabilities."""
    M = len(models_)
    Fa = [block_diag(m.F, np.eye(B.shape[0])) for m in models_]
    Qa = [block_diag(m.Q, np.zeros_like(B)) for m in models_]
    xs, Ps = [xa.copy() for _ in range(M)], [Pa.copy() for _ in range(M)]
    out = []
    for z in steps:
        c = mu @ Pi
        w = (Pi * mu[:, None]).T / c[:, None]
        x0 = [sum(w[j, i] * xs[i] for i in range(M)) for j in range(M)]
        spread = [[np.outer(xs[i] - x0[j], xs[i] - x0[j]) for i in range(M)] for j in range(M)]
        P0 = [sum(w[j, i] * (Ps[i] + spread[j][i]) for i in range(M)) for j in range(M)]
        ll = np.empty(M)
        for j in range(M):
            x, P = Fa[j] @ x0[j], Fa[j] @ P0[j] @ Fa[j].T + Qa[j]
            S = Ha @ P @ Ha.T + Ra
            nu = z - Ha @ x
            K = P @ Ha.T @ np.linalg.inv(S)
            x, P = x + K @ nu, P - K @ S @ K.T
            x[n:], P[n:, n:] = 0.0, B
            xs[j], Ps[j] = x, P
            ll[j] = -0.5 * (nu @ np.linalg.solve(S, nu) + np.linalg.slogdet(2 * np.pi * S)[1])
        a = np.log(c) + ll
        mu = np.exp(a - a.max())
        mu /= mu.sum()
        out.append(([x[:n] for x in xs], [P[:n, :n] for P in Ps], [P[:n, n:] for P in Ps], mu.copy()))
    return out


def test_consider_imm_equals_an_imm_of_augmented_kalman_filters_with_the_bias_block_reset():
    rng = np.random.default_rng(11)
    lin, n = LinearPosition(), 6
    H = lin.jacobian(np.zeros(n))
    mods = [models.cv(0.5, 1e-3), models.ca(0.5, 1e-2), models.ct(0.5, np.deg2rad(2.0), 1e-2)]
    Pi = np.full((3, 3), 0.05) + np.eye(3) * 0.85
    mu0 = np.array([0.5, 0.3, 0.2])
    G = [np.hstack([np.eye(2), np.zeros((2, 1))]), np.hstack([np.zeros((2, 2)), rng.normal(size=(2, 1))])]
    B = np.diag([9.0, 4.0, 2.0])
    Rs = [_spd(rng, 2), _spd(rng, 2, 3.0)]
    x0 = np.array([100.0, 3.0, 0.1, -50.0, 2.0, 0.0])
    P0 = np.diag([50.0, 4.0, 0.5, 60.0, 3.0, 0.4])
    C0 = rng.normal(size=(n, 3)) * 0.2
    steps = [rng.normal(size=4) * 20 for _ in range(25)]
    imm = IMM(mods, Pi, mu0, x0, P0, bias_cov=B, C0=C0)
    xa, Pa = np.concatenate([x0, np.zeros(3)]), np.block([[P0, C0], [C0.T, B]])
    Ha = np.vstack([np.hstack([H, g]) for g in G])
    ref = _augmented_imm(mods, Pi, mu0, xa, Pa, n, B, steps, Ha, block_diag(*Rs))
    for z, (xr, Pr, Cr, mur) in zip(steps, ref, strict=True):
        imm.predict()
        imm.update([Observation(z[2 * s : 2 * s + 2], Rs[s], None, lin, G=G[s]) for s in range(2)])
        np.testing.assert_allclose(imm.x_models, np.stack(xr), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(imm.P_models, np.stack(Pr), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(imm.C_models, np.stack(Cr), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(imm.mu, mur, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(imm.C, np.tensordot(imm.mu, imm.C_models, axes=1))


def test_estimate_recovers_constant_range_biases_where_three_sensors_make_them_observable():
    from estimation.augmented import BiasedMeasurement, augmented_models, augmented_prior, bias_std_ratio

    rng = np.random.default_rng(5)
    rb, n, T = RangeBearing(), 6, 1.0
    sensors = [np.array([0.0, 0.0]), np.array([20e3, 0.0]), np.array([10e3, 18e3])]
    R = range_bearing_noise(5.0, 1e-4)
    B = np.diag([20.0, 20.0, 20.0]) ** 2  # a range offset per sensor, 20 m prior std
    b = np.array([25.0, -15.0, 10.0])
    G = [np.eye(3)[[s]] * np.array([[1.0], [0.0]]) for s in range(3)]  # range row only
    cv = models.cv(T, 1e-4)
    truth = np.array([9e3, 3.0, 0.0, 7e3, 2.0, 0.0])
    x0 = truth + np.array([100.0, 1.0, 0.0, -80.0, -1.0, 0.0])
    P0 = np.diag([150.0, 3.0, 0.01, 150.0, 3.0, 0.01]) ** 2
    one = (np.ones((1, 1)), [1.0])  # a single-model IMM: the plain CIF
    imm = IMM(augmented_models([cv], 3), *one, *augmented_prior(x0, P0, np.zeros((n, 3)), B))
    for _ in range(300):
        truth = cv.F @ truth
        obs = []
        for s, g in zip(sensors, G, strict=True):
            z = rb.h(truth, s) + g @ b + rng.normal(size=2) * np.sqrt(np.diag(R))
            obs.append(Observation(z, R, s, BiasedMeasurement(rb, g)))
        imm.predict()
        imm.update(obs)
    est, std = imm.x[n:], np.sqrt(np.diag(imm.P)[n:])
    assert np.all(np.abs(est - b) < 3 * std), (est, std)
    assert np.all(bias_std_ratio(imm.P, B) < 0.3), bias_std_ratio(imm.P, B)
    # one sensor alone cannot tell its range offset from the target's position
    solo = IMM(augmented_models([cv], 1), *one, *augmented_prior(x0, P0, np.zeros((n, 1)), B[:1, :1]))
    truth = np.array([9e3, 3.0, 0.0, 7e3, 2.0, 0.0])
    for _ in range(300):
        truth = cv.F @ truth
        z = rb.h(truth, sensors[0]) + np.array([b[0], 0.0]) + rng.normal(size=2) * np.sqrt(np.diag(R))
        solo.predict()
        solo.update([Observation(z, R, sensors[0], BiasedMeasurement(rb, np.array([[1.0], [0.0]])))])
    assert bias_std_ratio(solo.P, B[:1, :1])[0] > 0.9
