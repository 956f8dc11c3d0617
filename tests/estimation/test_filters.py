"""The tracking-filter settings build the models and the Markov chain they say."""

import numpy as np
import pytest
from pydantic import ValidationError

from estimation import models
from estimation.filters import ImmFilter

T = 0.5


def test_one_stay_probability_gives_the_symmetric_chain():
    Pi = ImmFilter(p_stay=0.95).transition()
    np.testing.assert_allclose(Pi, np.full((3, 3), 0.025) + np.eye(3) * 0.925)


def test_per_mode_stay_probabilities_share_the_rest_equally_and_rows_sum_to_one():
    Pi = ImmFilter(p_stay=[0.998, 0.97, 0.9]).transition()
    np.testing.assert_allclose(np.diag(Pi), [0.998, 0.97, 0.9])
    np.testing.assert_allclose(Pi[0, 1:], [0.001, 0.001])
    np.testing.assert_allclose(Pi[2, :2], [0.05, 0.05])
    np.testing.assert_allclose(Pi.sum(axis=1), 1.0)


@pytest.mark.parametrize("bad", [[0.9, 0.8], [0.9, 0.9, 1.2], 0.0, "x"])
def test_bad_stay_probabilities_are_refused(bad):
    with pytest.raises(ValidationError, match="p_stay"):
        ImmFilter(p_stay=bad)


def test_acc_floor_sets_the_cv_acceleration_variance_and_nothing_else():
    a, b = ImmFilter(acc_floor=1e-6), ImmFilter(acc_floor=1e-3)
    (cv_a, ca_a, ct_a), (cv_b, ca_b, ct_b) = a.motion_models(T), b.motion_models(T)
    np.testing.assert_array_equal(cv_b.Q, models.cv(T, b.q, 1e-3).Q)
    dQ = cv_b.Q - cv_a.Q
    np.testing.assert_allclose(np.diag(dQ)[[2, 5]], 1e-3 - 1e-6)
    dQ[2, 2] = dQ[5, 5] = 0.0
    np.testing.assert_array_equal(dQ, 0.0)
    np.testing.assert_array_equal(cv_a.F, cv_b.F)
    for m, n in ((ca_a, ca_b), (ct_a, ct_b)):
        np.testing.assert_array_equal(m.F, n.F)
        np.testing.assert_array_equal(m.Q, n.Q)


def _turning_target(T):
    """(x, vx, y, vy) of a target at 100 km from two sensors 90 deg apart: 200 s straight, 300 s
    right turn at 0.2 deg/s, 100 s straight, 300 s left turn (the exact arcs); segment slices."""
    w = np.radians(0.2)
    rates = np.concatenate([np.zeros(400), np.full(600, -w), np.zeros(200), np.full(600, w)])
    X = np.zeros((len(rates) + 1, 4))
    X[0] = [95e3, 10.0, 95e3, 10.0]
    for k, r in enumerate(rates):
        c, s = np.cos(r * T), np.sin(r * T)
        v = X[k, [1, 3]]
        p = X[k, [0, 2]] + (v * T if r == 0 else np.array([[s, -(1 - c)], [1 - c, s]]) @ v / r)
        X[k + 1] = [p[0], c * v[0] - s * v[1], p[1], s * v[0] + c * v[1]]
    return X, {"right": slice(400, 1000), "left": slice(1200, 1800)}


def _track(cfg, X, runs=10, seed=1):
    """A batch of ``runs`` IMMs of ``cfg`` on range/bearing of X: per step NEES, mode probabilities,
    squared position errors."""
    from estimation.measurement import Observation, RangeBearing, range_bearing_noise

    rng, rb = np.random.default_rng(seed), RangeBearing()
    sigma = np.array([5.0, np.radians(0.2)])
    R = np.broadcast_to(range_bearing_noise(*sigma), (runs, 2, 2))
    sensors = [np.array([0.0, 95e3]), np.array([95e3, 0.0])]
    batch = [np.broadcast_to(s, (runs, 2)) for s in sensors]
    x6 = np.zeros((len(X), 6))
    x6[:, [0, 1, 3, 4]] = X
    z0 = rb.h(x6[0], sensors[0]) + rng.normal(size=(runs, 2)) * sigma
    imm = cfg.build(T, *cfg.initial(z0, batch[0], R))
    nees, mu, err2 = [], [], []
    for k in range(1, len(X)):
        obs = [
            Observation(rb.h(x6[k], s) + rng.normal(size=(runs, 2)) * sigma, R, b, rb)
            for s, b in zip(sensors, batch, strict=True)
        ]
        x, P = imm.step(obs)
        i = [0, 1, 3, 4]
        e = x[:, i] - X[k]
        nees.append(np.sum(e * np.linalg.solve(P[:, i][:, :, i], e[..., None])[..., 0], axis=-1))
        mu.append(imm.mu)
        err2.append(e[:, 0] ** 2 + e[:, 2] ** 2)
    return np.array(nees), np.array(mu), np.array(err2)


def test_signed_turns_are_the_ct_pair_and_the_chain_keeps_three_modes():
    f = ImmFilter(turn="signed", ct_rate_deg=0.3, q_turn=2e-5, acc_floor=1e-3)
    cv, left, right = f.motion_models(T)
    assert f.names == ("CV", "CT+", "CT-") and ImmFilter().names == ("CV", "CA", "CT")
    np.testing.assert_array_equal(cv.Q, models.cv(T, f.q, 1e-3).Q)
    np.testing.assert_array_equal(left.F, models.ct_signed(T, np.radians(0.3), 2e-5, 1e-3).F)
    np.testing.assert_array_equal(right.Q, models.ct_signed(T, -np.radians(0.3), 2e-5, 1e-3).Q)
    assert f.transition().shape == (3, 3)
    with pytest.raises(ValidationError, match="turn"):
        ImmFilter(turn="left")


def test_the_signed_turns_follow_a_turn_at_100_km_that_the_axis_models_lag():
    """Ten seeded runs through a right and a left turn at 0.2 deg/s: the signed set gives the turn's
    own sense the weight, and its NEES in the turns is inside the 10-run band and well below
    CA/CT(|W|)'s, at a lower position error."""
    X, turns = _turning_target(T)
    axis = _track(ImmFilter(init_vel_std=20.0, acc_floor=1e-3, q_ca=1e-6, q_ct=1e-6), X)
    signed = _track(ImmFilter(init_vel_std=20.0, turn="signed"), X)
    lo, hi = 2.44, 5.86  # chi2.ppf([0.025, 0.975], 40) / 10
    for name, sel in turns.items():
        mu = signed[1][sel].mean(axis=(0, 1))  # (CV, CT+, CT-)
        own, other = (mu[2], mu[1]) if name == "right" else (mu[1], mu[2])
        assert own > 2 * other, (name, mu)
        assert lo < signed[0][sel].mean() < hi and axis[0][sel].mean() > 1.3 * signed[0][sel].mean(), name
        assert signed[2][sel].mean() < 0.8 * axis[2][sel].mean(), name


def test_the_rate_turn_is_cv_and_ctr_with_a_two_mode_chain():
    f = ImmFilter(turn="rate")
    assert f.names == ("CV", "CTR") and f.p_stay == (0.998, 0.97) and f.mu0 == (0.5, 0.5)
    np.testing.assert_allclose(f.transition(), [[0.998, 0.002], [0.03, 0.97]])
    cv, ctr = f.motion_models(T)
    np.testing.assert_array_equal(cv.Q, models.cv(T, f.q, f.acc_floor).Q)
    assert cv.linear and not ctr.linear and ctr.name == "CTR"
    pv = np.ix_([0, 1, 3, 4], [0, 1, 3, 4])
    np.testing.assert_array_equal(ctr.Q[pv], models.cv(T, f.q_ctr).Q[pv])  # CTR's own white acceleration
    x = np.array([0.0, 10.0, 0.0, 0.0, 10.0, 0.0])
    n = np.array([-1.0, 1.0]) / np.sqrt(2)  # normal to the velocity
    Qa = ctr.noise(x)[np.ix_([2, 5], [2, 5])]
    np.testing.assert_allclose(n @ Qa @ n, f.q_rate * T * 200.0)  # the rate's walk times |v|^2


def test_stay_probabilities_and_priors_follow_the_number_of_modes():
    # one value, or equal values of any length (a resolved file whose turn is changed), for every mode
    assert ImmFilter(turn="rate", p_stay=0.95).p_stay == (0.95, 0.95)
    assert ImmFilter(turn="rate", p_stay=[0.95, 0.95, 0.95]).p_stay == (0.95, 0.95)
    assert ImmFilter(turn="rate", mu0=[1 / 3, 1 / 3, 1 / 3]).mu0 == (0.5, 0.5)
    assert ImmFilter(turn="rate", p_stay=[0.998, 0.99]).transition()[1, 0] == pytest.approx(0.01)
    with pytest.raises(
        ValidationError, match=r"p_stay = \[0.998, 0.97, 0.97\]: needs one value per mode CV, CTR"
    ):
        ImmFilter(turn="rate", p_stay=[0.998, 0.97, 0.97])
    with pytest.raises(
        ValidationError, match=r"mu0 = \[0.3, 0.3, 0.4, 0.0\]: needs one value per mode CV, CA, CT"
    ):
        ImmFilter(turn="axis", mu0=[0.3, 0.3, 0.4, 0.0])
    for key in ("q_rate", "q_ctr"):
        with pytest.raises(ValidationError, match=key):
            ImmFilter(turn="rate", **{key: -1e-7})
