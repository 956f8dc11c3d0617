"""Budgets and traces of a solve: an iteration budget is never exceeded, a time budget stops a solve
and says so, the published gradient method runs to its own rule with a reported safety limit, and a
trace starts at the start and ends at the returned plan."""

import numpy as np
import pytest
from pydantic import ValidationError

from nmpc import uav
from nmpc.problem import PlannerConfig, Problem
from nmpc.single_shooting import SingleShooting
from nmpc.solvers import GradientOptions, _common, gradient, make_solver

TIMED = ("ipopt", "sqp", "gradient", "gradient-scaled")  # fatrop: CasADi never calls its callback


@pytest.fixture(scope="module")
def cfg():
    return PlannerConfig()


@pytest.mark.parametrize("name", TIMED)
@pytest.mark.parametrize("budget", [0, 1, 2])
def test_an_iteration_budget_is_never_exceeded(cfg, snapshot2, name, budget):
    sol = make_solver(cfg, name, {"max_iter": budget}).solve(snapshot2)
    descents = 2 if name == "gradient" else 1  # the paper's per-UAV descents: the budget is per descent
    assert sol.iterations <= budget * descents
    assert sol.status in ("max_iter", "converged") and np.all(np.isfinite(sol.plan))


@pytest.mark.parametrize("name", TIMED)
def test_a_spent_time_budget_stops_the_solve_and_says_when(cfg, snapshot2, name):
    full = make_solver(cfg, name).solve(snapshot2)
    opts = {"max_time": 1e-6, "jit": True} if name == "gradient" else {"max_time": 1e-6}
    sol = make_solver(cfg, name, opts).solve(snapshot2)
    assert full.iterations > 1 and full.status == "converged"
    assert sol.status == "max_time" and sol.iterations < full.iterations
    assert "time budget of 0.001 ms spent after" in sol.message
    np.testing.assert_array_equal(uav.clip_controls(sol.plan, cfg.uav), sol.plan)
    assert np.isfinite(sol.cost)


@pytest.mark.parametrize("name", TIMED)
def test_a_trace_starts_at_the_start_and_ends_at_the_returned_plan(cfg, snapshot2, name):
    sol = make_solver(cfg, name, {"trace": True}).solve(snapshot2)
    tr = sol.trace
    assert tr.iterations[0] == 0 and tr.iterations[-1] == sol.iterations
    assert np.all(np.diff(tr.iterations) > 0) and np.all(np.diff(tr.seconds) >= 0)
    assert 0 <= tr.seconds[-1] <= sol.wall_time
    problem = Problem(cfg)
    start = problem.free_plan(problem.check_snapshot(snapshot2))  # no warm start: straight flight
    np.testing.assert_allclose(uav.clip_controls(tr.plans[0], cfg.uav), start, atol=1e-9)
    np.testing.assert_allclose(uav.clip_controls(tr.plans[-1], cfg.uav), sol.plan, atol=1e-9)
    single = SingleShooting(problem)
    p = problem.pack(snapshot2)
    assert single.cost(uav.clip_controls(tr.plans[-1], cfg.uav), p) == pytest.approx(sol.cost, abs=1e-9)
    untraced = make_solver(cfg, name).solve(snapshot2)
    assert untraced.trace is None
    np.testing.assert_array_equal(untraced.plan, sol.plan)  # recording does not change the solve


def test_a_long_trace_keeps_every_early_iterate_and_a_geometric_subset_of_the_rest(cfg, snapshot2):
    sol = make_solver(cfg, "gradient", {"trace": True, "jit": True}).solve(snapshot2)
    it = sol.trace.iterations
    assert sol.iterations > 200 and it[-1] == sol.iterations
    assert list(it[:11]) == list(range(11))
    ratios = it[11:-1] / it[10:-2]
    assert np.all(ratios <= 1.13) and len(it) < 25 * np.log10(sol.iterations)


def test_the_published_rule_alone_runs_to_convergence_or_reports_the_safety_limit(
    cfg, snapshot2, monkeypatch
):
    capped = make_solver(cfg, "gradient", {"max_iter": 100, "jit": True}).solve(snapshot2)
    free = make_solver(cfg, "gradient", {"max_iter": "unlimited", "jit": True}).solve(snapshot2)
    assert capped.status == "max_iter" and capped.iterations == 200
    assert free.status == "converged" and free.iterations > 200  # Delta <= eps fired
    monkeypatch.setattr(gradient, "SAFETY_ITER", 50)
    hit = make_solver(cfg, "gradient", {"max_iter": "unlimited", "jit": True}).solve(snapshot2)
    assert hit.status == "safety_limit" and hit.success and hit.iterations == 100
    assert "safety limit of 50 iterations per descent hit (ours, not the paper's)" in hit.message


def test_the_per_uav_descents_share_the_time_budget():
    rec = _common.Recorder(max_time=0.4)
    rec.share(0, 2)
    assert rec.deadline == pytest.approx(rec.t0 + 0.2)
    rec.share(1, 2)
    assert rec.deadline == pytest.approx(rec.t0 + 0.4)


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_a_time_budget_must_be_positive(bad):
    with pytest.raises(ValidationError, match="max_time"):
        GradientOptions(max_time=bad)
