"""The ``gradient`` solver (SPEC section 4.1): pinned behaviour, its switches, its pieces."""

import numpy as np
import pytest

from nmpc.problem import PlannerConfig, Problem
from nmpc.solvers import GradientOptions, GradientSolver

# The monotone log-det method this solver was before the published defaults (same numbers after).
TODAY = {}


@pytest.mark.parametrize(
    "key, cost, iterations, status, u_omega_00, u_omega_13, u_v_02, plan_sum",
    [
        ("initial", -258.0821870955325, 403, "converged", -0.35, 0.08356293470262456,
         100.0002689317389, 1799.996748984111),
        ("turned", -259.3112409767546, 2000, "max_iter", 0.00207325544656441,
         -0.0005318686260521843, 100.0102247082708, 1800.1159484099328),
    ],
)  # fmt: skip
def test_the_monotone_log_det_setting_reproduces_the_pinned_solves(
    request, key, cost, iterations, status, u_omega_00, u_omega_13, u_v_02, plan_sum
):
    snap = request.getfixturevalue({"initial": "snapshot2", "turned": "turned_snapshot2"}[key])
    sol = GradientSolver(Problem(PlannerConfig()), GradientOptions(**TODAY)).solve(snap)
    assert (sol.iterations, sol.status) == (iterations, status)
    assert sol.cost == pytest.approx(cost, rel=1e-9)
    got = (sol.plan[0, 0, 1], sol.plan[1, 3, 1], sol.plan[0, 2, 0], sol.plan.sum())
    np.testing.assert_allclose(got, (u_omega_00, u_omega_13, u_v_02, plan_sum), rtol=1e-6, atol=1e-9)
