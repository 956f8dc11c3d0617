"""The coordinated turn whose rate is a state (CTR) in the IMM: the nonlinear prediction's plumbing
against the linear path, and a CV + CTR filter's consistency on a turning target."""

from dataclasses import replace

import numpy as np
import pytest

from estimation import models
from estimation.augmented import augmented_models, augmented_prior
from estimation.cubature import jacobian, predict, predict_linearised
from estimation.filters import ImmFilter
from estimation.imm import IMM
from estimation.measurement import LinearPosition, Observation
from estimation.truth import TurnWindow, coordinated_turn_truth

T = 0.5


def _disguised(m):
    """A linear model as the IMM sees a nonlinear one: its step and noise as functions of the state
    (the first six entries; appended biases pass through, their noise left to the caller)."""

    def step(x):
        out = x.copy()
        out[..., :6] = x[..., :6] @ m.F.T
        return out

    def noise(x):
        out = np.zeros(x.shape[:-1] + (x.shape[-1],) * 2)
        out[..., :6, :6] = m.Q
        return out

    return replace(m, transition=step, noise=noise)


def test_the_first_order_step_of_a_linear_model_is_the_linear_prediction():
    m = models.ca(T, 1e-3)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, 6)) * 50
    A = rng.normal(size=(4, 6, 6))
    P = A @ A.swapaxes(-1, -2) + np.eye(6)
    np.testing.assert_allclose(jacobian(lambda s: s @ m.F.T, x), np.broadcast_to(m.F, (4, 6, 6)), atol=1e-8)
    xl, Pl, F = predict_linearised(x, P, lambda s: s @ m.F.T, m.Q)
    xr, Pr = predict(x, P, m.F, m.Q)
    np.testing.assert_allclose(xl, xr, rtol=1e-12)
    np.testing.assert_allclose(Pl, Pr, rtol=1e-7)


def test_the_ctr_jacobian_matches_finite_differences_of_its_step():
    m = models.ct_rate(T, 1e-5, 1e-7)
    x = np.array([100.0, 10.0, -0.02, -50.0, 7.0, 0.03])
    J = jacobian(m.transition, x)
    for i in range(6):
        h = 1e-4 * max(1.0, abs(x[i]))
        e = np.eye(6)[i] * h
        np.testing.assert_allclose(
            J[:, i], (m.transition(x + e) - m.transition(x - e)) / (2 * h), rtol=1e-5, atol=1e-9
        )


@pytest.mark.parametrize("mode", ["white", "consider", "estimate"])
def test_an_imm_with_a_nonlinear_model_matches_the_linear_path_when_the_model_is_linear(mode):
    """The IMM steps a model with a transition function through the first-order prediction; given a
    linear model disguised as one, every mode's estimate, covariance, bias cross-covariance and mode
    probability equal those of the linear path."""
    lin = [models.cv(T, 1e-3, 1e-3), models.ct_signed(T, 0.01, 1e-4, 1e-3)]
    dis = [lin[0], _disguised(lin[1])]
    Pi, mu0 = np.array([[0.98, 0.02], [0.05, 0.95]]), [0.6, 0.4]
    x0 = np.array([[1000.0, 10.0, 0.0, 500.0, -5.0, 0.0], [-300.0, 3.0, 0.0, 200.0, 8.0, 0.0]])
    P0 = np.broadcast_to(np.diag([400.0, 4.0, 1e-3, 400.0, 4.0, 1e-3]), (2, 6, 6)).copy()
    B = np.diag([4.0, 9.0])
    G = np.array([[1.0, 0.0], [0.0, 1.0]])
    if mode == "estimate":
        prior = augmented_prior(x0, P0, np.zeros((2, 6, 2)), B)
        a, b = (IMM(augmented_models(ms, 2, 1e-6), Pi, mu0, *prior) for ms in (lin, dis))
    else:
        kw = {"bias_cov": B} if mode == "consider" else {}
        a, b = (IMM(ms, Pi, mu0, x0, P0, **kw) for ms in (lin, dis))
    rng = np.random.default_rng(3)
    for _ in range(30):
        z = x0[:, [0, 3]] + rng.normal(size=(2, 2)) * 20
        if mode == "estimate":
            from estimation.augmented import BiasedMeasurement

            obs = Observation(
                z, np.broadcast_to(np.eye(2) * 400, (2, 2, 2)), None, BiasedMeasurement(LinearPosition(), G)
            )
        else:
            obs = Observation(
                z,
                np.broadcast_to(np.eye(2) * 400, (2, 2, 2)),
                None,
                LinearPosition(),
                G if mode == "consider" else None,
            )
        for f in (a, b):
            f.predict()
            f.update([obs])
    np.testing.assert_allclose(b.x_models, a.x_models, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(b.P_models, a.P_models, rtol=1e-6, atol=1e-6)  # central differences
    np.testing.assert_allclose(b.mu, a.mu, rtol=1e-6, atol=1e-12)
    if mode == "consider":
        np.testing.assert_allclose(b.C_models, a.C_models, rtol=1e-6, atol=1e-9)


def _turning_target(f, X, runs, sig, rng):
    """Step filter ``f`` (a batch of ``runs``) on position fixes of ``X``; NEES of (x, vx, y, vy) and
    the last mode's turn rate per step."""
    steps = X.shape[0] - 1
    R = np.broadcast_to(np.eye(2) * sig**2, (runs, 2, 2))
    nees, rate = np.empty((steps, runs)), np.empty((steps, runs))
    idx = [0, 1, 3, 4]
    for k in range(1, steps + 1):
        f.predict()
        f.update([Observation(X[k, [0, 3]] + rng.normal(size=(runs, 2)) * sig, R, None, LinearPosition())])
        e = (f.x - X[k])[:, idx]
        nees[k - 1] = np.einsum("ri,ri->r", e, np.linalg.solve(f.P[:, idx][:, :, idx], e[..., None])[..., 0])
        rate[k - 1] = models.turn_rate(f.x_models[:, -1])
    return nees, rate


@pytest.mark.slow
def test_cv_and_ctr_learn_an_unknown_turn_rate_and_are_less_conservative_on_the_straights():
    """60 seeded runs of a target that turns at 0.2 deg/s for 300 s between straights, position fixes
    of 30 m, the same draws through the IMM over CV and CTR (``turn = "rate"``, no rate given) and
    through the default CV, CA, CT(|0.2 deg/s|): CTR learns the rate, and CV + CTR is nearer the
    nominal NEES (4) on both straights and about as far from it in the turn (the lag at its start;
    7.5 against 7.3 when written)."""
    runs, steps, sig = 60, 1800, 30.0
    rate = np.radians(0.2)
    _, X = coordinated_turn_truth(
        0.0, 0.0, 10.0, 10.0, T, steps, [TurnWindow(start=300.0, end=600.0, rate=rate)]
    )
    x0 = np.repeat(X[0][None], runs, 0)
    P0 = np.broadcast_to(np.diag([sig**2, 1.0, 1e-3, sig**2, 1.0, 1e-3]), (runs, 6, 6)).copy()
    out = {}
    for turn, p_stay in (("rate", [0.998, 0.97]), ("axis", [0.998, 0.97, 0.97])):
        f = ImmFilter(turn=turn, p_stay=p_stay).build(T, x0, P0)
        out[turn] = _turning_target(f, X, runs, sig, np.random.default_rng(7))
    t = np.arange(1, steps + 1) * T
    straights, turn = [(t >= 100) & (t < 300), (t >= 700)], (t >= 300) & (t < 600)
    nees = {k: [v[0][s].mean() for s in (*straights, turn)] for k, v in out.items()}
    for i in range(2):
        assert abs(nees["rate"][i] - 4) < abs(nees["axis"][i] - 4)
    assert nees["rate"][2] < min(8.0, 1.1 * nees["axis"][2])  # the turn's lag, about as CA/CT's
    assert np.median(out["rate"][1][(t >= 450) & (t < 600)]) == pytest.approx(rate, rel=0.2)
    assert abs(np.median(out["rate"][1][t >= 800])) < 0.1 * rate  # back to a straight
