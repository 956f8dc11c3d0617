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


@pytest.mark.parametrize("bad", [[0.9, 0.9], [0.9, 0.9, 1.2], 0.0, "x"])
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
