import numpy as np
import pytest

from nmpc.costate import costate_gradient_function
from nmpc.problem import Problem
from nmpc.single_shooting import SingleShooting

from .conftest import central_differences, small_config


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"criterion": "A-pos", "planning_model": "cv4"},
        {"effort_weight": 1e-3, "rate_weight": 2e-3, "standoff": 1.2e5, "separation": 5e3},
    ],
    ids=["D", "A-pos-cv4", "effort-rate-soft"],
)
def test_paper_costate_gradient_equals_casadi_ad_andcentral_differences(snapshot2, kw):
    pb = Problem(small_config(horizon=9, **kw))
    ss = SingleShooting(pb)
    p = pb.pack(snapshot2)
    rng = np.random.default_rng(7)
    U = rng.uniform(pb.uav.u_lower, pb.uav.u_upper, (pb.n_free, pb.N, 2)).ravel()
    J_co, g_co = (np.asarray(v).ravel() for v in costate_gradient_function(ss)(U, p))
    J_ad, g_ad = (np.asarray(v).ravel() for v in ss.cost_gradient(U, p))
    assert J_co[0] == pytest.approx(J_ad[0], rel=1e-14)
    np.testing.assert_allclose(g_co, g_ad, rtol=1e-9, atol=1e-12 * np.abs(g_ad).max())
    # central differences, step 3e-3 of each half-width (truncation ~h^2 and round-off ~eps |J| / h balance)
    h = np.broadcast_to(3e-3 * pb.uav.u_halfwidth, (pb.n_free, pb.N, 2)).ravel()
    g_fd = central_differences(lambda u: ss.cost(u.reshape(pb.n_free, pb.N, 2), p), U, h)
    # compare in units of the bounds, where all components live on one scale
    scale = np.broadcast_to(pb.uav.u_halfwidth, (pb.n_free, pb.N, 2)).ravel()
    err = np.linalg.norm((g_co - g_fd) * scale) / np.linalg.norm(g_fd * scale)
    assert err < 1e-6
    if not (kw.get("effort_weight") or kw.get("rate_weight")):
        # with Euler a control reaches the position two steps later: the last one cannot change J
        np.testing.assert_array_equal(g_co.reshape(pb.n_free, pb.N, 2)[:, -1], 0.0)
