"""A batch of IMM filters (``x0 (B..., n)``) computes, filter by filter, exactly what each computes
alone: white, consider and estimated biases, several sensors per step, a batch of two axes."""

import numpy as np
import pytest

from estimation import models
from estimation.augmented import BiasedMeasurement, augmented_models, augmented_prior
from estimation.imm import IMM
from estimation.measurement import Observation, RangeBearing, range_bearing_noise

T = 0.5
PI = np.full((3, 3), 0.025) + np.eye(3) * 0.925
MU0 = np.array([0.3, 0.3, 0.4])
BATCH = (2, 3)
N_B = 2
rb = RangeBearing()


def _models():
    return [models.cv(T, 1e-4, 1e-3), models.ca(T, 1e-5), models.ct(T, np.deg2rad(0.2), 1e-5)]


def _setup(rng):
    """Per filter of the batch: a prior, two sensors' positions and noises, bias Jacobians and priors."""
    x0 = np.array([20e3, 10.0, 0.0, 15e3, -5.0, 0.0]) + rng.normal(size=BATCH + (6,)) * [50, 1, 0, 50, 1, 0]
    P0 = np.diag([2500.0, 4.0, 0.01, 2500.0, 4.0, 0.01]) * rng.uniform(0.5, 2.0, size=BATCH + (1, 1))
    sensors = rng.uniform(0, 5e3, size=(2,) + BATCH + (2,))
    R = range_bearing_noise(5.0, 1e-3) * rng.uniform(0.5, 2.0, size=(2,) + BATCH + (1, 1))
    G = rng.normal(size=(2,) + BATCH + (2, N_B)) * [[1.0], [1e-3]]
    B = np.diag([25.0, 1e-6]) * rng.uniform(0.5, 2.0, size=BATCH + (1, 1))
    return x0, P0, sensors, R, G, B


def _observations(noise, truth, sensors, R, G, mode, index=None):
    """One step's two observations, for the whole batch (``index`` None) or for one filter."""
    sel = (lambda a: a) if index is None else (lambda a: a[index])
    out = []
    for s in range(2):
        z = rb.h(truth, sensors[s], check=False) + noise[s]  # the same noise for a batch and its filter
        o = dict(z=sel(z), R=sel(R[s]), sensor=sel(sensors[s]))
        if mode == "consider":
            out.append(Observation(**o, model=rb, G=sel(G[s])))
        elif mode == "estimate":
            out.append(Observation(**o, model=BiasedMeasurement(rb, sel(G[s]))))
        else:
            out.append(Observation(**o, model=rb))
    return out


def _build(mode, x0, P0, B, C0):
    if mode == "estimate":
        return IMM(augmented_models(_models(), N_B), PI, MU0, *augmented_prior(x0, P0, C0, B))
    if mode == "consider":
        return IMM(_models(), PI, MU0, x0, P0, bias_cov=B, C0=C0)
    return IMM(_models(), PI, MU0, x0, P0)


@pytest.mark.parametrize("mode", ["white", "consider", "estimate"])
def test_each_filter_of_a_batch_computes_exactly_what_it_computes_alone(mode):
    rng = np.random.default_rng(3)
    x0, P0, sensors, R, G, B = _setup(rng)
    A = rng.normal(size=BATCH + (6, N_B)) * [[0.3], [0], [0], [0.3], [0], [0]]
    C0 = A @ B  # on the position: a joint prior [[P0, C0], [C0^T, B]] that is SPD
    batch = _build(mode, x0, P0, B, C0)
    alone = {i: _build(mode, x0[i], P0[i], B[i], C0[i]) for i in np.ndindex(BATCH)}
    truth = np.array([20e3, 10.0, 0.0, 15e3, -5.0, 0.0])
    F = models.cv(T, 1e-4).F
    for _ in range(30):
        truth = F @ truth
        noise = [rng.normal(size=BATCH + (2,)) * [5.0, 1e-3] for _ in range(2)]
        batch.predict()
        batch.update(_observations(noise, truth, sensors, R, G, mode))
        for i, f in alone.items():
            f.predict()
            f.update(_observations(noise, truth, sensors, R, G, mode, i))
    for i, f in alone.items():
        np.testing.assert_array_equal(batch.x[i], f.x)
        np.testing.assert_array_equal(batch.P[i], f.P)
        np.testing.assert_array_equal(batch.mu[i], f.mu)
        if mode == "consider":
            np.testing.assert_array_equal(batch.C_models[i], f.C_models)
    assert batch.x.shape == BATCH + (f.x.shape[-1],) and batch.mu.shape == BATCH + (3,)


def test_a_batch_prior_must_match_its_states():
    with pytest.raises(ValueError, match="P0 of shape"):
        IMM(_models(), PI, MU0, np.zeros((4, 6)), np.eye(6))


def test_a_stack_of_first_measurements_starts_filters_as_each_alone():
    from estimation.filters import ImmFilter

    rng = np.random.default_rng(8)
    z = np.column_stack([rng.uniform(1e4, 2e4, 5), rng.uniform(-3, 3, 5)])
    s = rng.normal(size=(5, 2)) * 1e3
    R = range_bearing_noise(5.0, 1e-3) * rng.uniform(0.5, 2, size=(5, 1, 1))
    G = rng.normal(size=(5, 2, N_B))
    B = np.diag([4.0, 1e-6])
    f = ImmFilter()
    x0, P0, C0 = f.initial_consider(z, s, R, G, B)
    for i in range(5):
        alone = f.initial_consider(z[i], s[i], R[i], G[i], B)
        for got, want in zip((x0[i], P0[i], C0[i]), alone, strict=True):
            np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("runs", [2, 3, 8])
def test_the_predicted_mode_probabilities_do_not_depend_on_the_batch_size(runs):
    """A Monte Carlo steps its runs in batches of any size and promises each run, bit for bit, what
    it gives alone (tests/scenarios/test_loop_batch.py): so no operation of a cycle may round one
    filter's numbers differently by how many filters are stacked with it. ``c = mu @ transition`` of
    a one-axis batch ``mu (runs, M)`` as one 2-D product is a BLAS gemm over the batch's rows, a
    single filter's ``(M,)`` or ``(1, M)`` a gemv; OpenBLAS (Haswell kernels, as on an AMD EPYC)
    rounds the two differently in the last bit, which the mixing then carries into every estimate.
    Prediction only, over steps whose mode probabilities ``mu0 transition^k`` keep changing."""
    rng = np.random.default_rng(11)
    x0 = np.array([20e3, 10.0, 0.0, 15e3, -5.0, 0.0]) + rng.normal(size=(runs, 6)) * [50, 1, 0, 50, 1, 0]
    P0 = np.diag([2500.0, 4.0, 0.01, 2500.0, 4.0, 0.01]) * rng.uniform(0.5, 2.0, size=(runs, 1, 1))
    mu0 = np.array([0.6, 0.3, 0.1])
    batch = IMM(_models(), PI, mu0, x0, P0)
    alone = [IMM(_models(), PI, mu0, x0[r], P0[r]) for r in range(runs)]
    one = [IMM(_models(), PI, mu0, x0[r : r + 1], P0[r : r + 1]) for r in range(runs)]  # a batch of 1
    for _ in range(20):
        batch.predict()
        for r in range(runs):
            alone[r].predict()
            one[r].predict()
            for f, i in ((alone[r], ...), (one[r], 0)):
                np.testing.assert_array_equal(batch.mu[r], f.mu[i])
                np.testing.assert_array_equal(batch.x_models[r], f.x_models[i])
                np.testing.assert_array_equal(batch.P_models[r], f.P_models[i])
