"""With ``noise_point = "prediction"`` the localisation's noise R and bias Jacobians G are evaluated
away from the step's own errors.

On a static geometry (paper-6.2a's start, 2000 seeded runs of one step), R and G evaluated at the
receiving filter's prediction hardly move with the step's range error, while evaluated at the
step's measurements they do: there a long measured range gives a large R, and
the filter weights the step by its own error."""

import numpy as np
import pytest

from estimation.measurement import RangeBearing
from scenarios.experiments import closed_loop as cl
from scenarios.experiments.common import correction_tools
from scenarios.experiments.loop import Estimate
from scenarios.scenario import load

N, K = 2000, 10  # runs, the step


def _effect(e, a, scale=None):
    """How much ``a`` moves per standard deviation of the error ``e``, relative to ``scale`` (its
    mean by default): the slope of ``a / scale`` on ``e / std(e)``."""
    return np.cov(e / e.std(), a / (np.abs(a.mean()) if scale is None else scale))[0, 1]


@pytest.fixture(scope="module")
def step():
    cfg = load("paper-6.2a", ['filter.bias="consider"', 'noise_point="prediction"']).config
    old = load("paper-6.2a", ['filter.bias="consider"', 'noise_point="measurements"']).config
    sensing = cl.Sensing(cfg, list(range(N)))
    corrector, localiser = correction_tools(cfg.correction, len(cfg.platforms))
    states = np.repeat(cl.initial_states(cfg.uavs, cfg.target)[None], N, axis=0)
    seen = sensing.step(K, states)
    attitude = cl.Correction(cfg, corrector).step(seen)
    localisation = cl.Localisation(cfg, localiser, corrector.problem)
    at_the_measurements = cl.Localisation(old, localiser, corrector.problem)
    X = cfg.target.truth(cfg.time)[K]
    n = len(cfg.uavs)
    # the filters' predictions: the truth with errors of their own (independent of the step's)
    rng = np.random.default_rng(7)
    local = Estimate(X + rng.normal(size=(N, 2, n, 6)) * [20, 1, 0, 20, 1, 0], None, None)
    fused = Estimate(X + rng.normal(size=(N, 6)) * [10, 0.5, 0, 10, 0.5, 0], None, None)
    rb = RangeBearing()
    truth = np.stack([rb.h(X, seen.rtk[:, i, :2], check=False) for i in range(n)], axis=1)  # (N, n, 2)
    at_prediction = localisation.step(seen, attitude, (local, fused))
    at_measurements = at_the_measurements.step(seen, attitude, (local, fused))  # priors unused
    return truth, at_prediction, at_measurements


def test_r_and_g_at_the_prediction_do_not_follow_the_steps_error_at_the_measurements_they_do(step):
    truth, new, old = step
    n = truth.shape[1]
    # the observations themselves are the same: only where their noise is evaluated differs
    np.testing.assert_allclose(new.z, old.z, rtol=1e-12)
    for method in (0, 1):  # navigation, corrected
        for i in range(n):
            e = new.z[:, method, i, 0] - truth[:, i, 0]  # the step's range error (m)
            assert abs(_effect(e, old.R[:, method, i, 0, 0])) > 0.2  # R_rr -25 % to -40 % per sigma
            assert abs(_effect(e, new.R[:, method, i, 0, 0])) < 1e-3
            # G's range row, in units of its largest entry (what G b is made of): the corrected
            # attitude's own error still moves the small columns (platform azimuth, yaw: 1-2 % of
            # the largest) by 2-3 % of themselves per sigma, which is below 1e-3 of the row
            scale = np.abs(new.G[:, method, i, 0]).mean(axis=0).max()
            for b in range(new.G.shape[-1]):
                assert abs(_effect(e, new.G[:, method, i, 0, b], scale)) < 1e-3, (method, i, b)
            assert max(abs(_effect(e, old.G[:, method, i, 0, b], scale)) for b in range(9)) > 0.15
        # navigation: nothing of the step's errors enters the point, the correlation is noise
        e = new.z[:, 0, :, 0] - truth[..., 0]
        for i in range(n):
            assert abs(np.corrcoef(e[:, i], new.R[:, 0, i, 0, 0])[0, 1]) < 3 / np.sqrt(N)
            assert abs(np.corrcoef(e[:, i], old.R[:, 0, i, 0, 0])[0, 1]) > 0.5


def test_the_fused_filter_takes_the_noise_at_its_own_prediction(step):
    truth, new, old = step
    assert new.R_fused.shape == new.R[:, 1].shape and new.G_fused.shape == new.G[:, 1].shape
    e = new.z[:, 1, :, 0] - truth[..., 0]
    for i in range(truth.shape[1]):
        assert abs(_effect(e[:, i], new.R_fused[:, i, 0, 0])) < 1e-3
    # a different point from the local corrected filter's; at the measurements the same one
    assert not np.array_equal(new.R_fused, new.R[:, 1])
    np.testing.assert_array_equal(old.R_fused, old.R[:, 1])
    np.testing.assert_array_equal(old.G_fused, old.G[:, 1])
