import numpy as np
import pytest

from nmpc import uav
from nmpc.controller import BatchController, Controller
from nmpc.problem import PlannerConfig, Problem, shift_plan
from nmpc.solvers import IpoptOptions, IpoptSolver, ScaledGradientSolver, make_solver


def _predict(problem, x, P):
    F, Q = problem.model.F, problem.model.Q
    return F @ x, F @ P @ F.T + Q


def _run(controller, snap, steps):
    """Closed loop on a predicted target (no measurements): returns the applied controls."""
    pb = controller.problem
    X, x, P = snap.uav_states.copy(), snap.target_mean.copy(), snap.target_cov.copy()
    applied = []
    for _ in range(steps):
        u = controller.step(X, x, P)
        applied.append(u)
        X = uav.step(X, u, pb.uav)
        x, P = _predict(pb, x, P)
    return np.array(applied)


def _in_bounds(U, cfg):
    return np.all(U >= cfg.u_lower - 1e-9) and np.all(U <= cfg.u_upper + 1e-9)


def test_a_solve_stopped_by_its_budget_is_flown_not_replaced_by_the_fallback(snapshot2, problem2):
    # no iteration allowed: each solve returns its start (straight flight, then the shifted plan)
    ctl = Controller(IpoptSolver(problem2, IpoptOptions(max_iter=0)))
    U = _run(ctl, snapshot2, 4)
    assert _in_bounds(U, problem2.uav)
    assert ctl.failures == 0 and all(r.status == "max_iter" and not r.fallback for r in ctl.history)
    np.testing.assert_array_equal(U, np.tile(problem2.uav.u_nominal, (4, 2, 1)))  # straight flight


class _Flaky:
    """Wraps a solver; raises, returns NaN or succeeds on chosen steps."""

    def __init__(self, inner, modes):
        self.inner, self.modes, self.k = inner, modes, 0
        self.problem, self.name = inner.problem, "flaky"

    def solve(self, snapshot, warm_start=None):
        mode = self.modes[self.k] if self.k < len(self.modes) else "ok"
        self.k += 1
        if mode == "raise":
            raise RuntimeError("solver crashed")
        sol = self.inner.solve(snapshot, warm_start)
        if mode == "nan":
            plan = sol.plan.copy()
            plan[0, 0, 0] = np.nan
            from dataclasses import replace

            return replace(sol, plan=plan, u0=plan[:, 0])
        return sol


@pytest.mark.parametrize("mode", ["raise", "nan"])
def test_a_failed_step_applies_the_shifted_previous_plan_and_recovers(snapshot2, problem2, mode):
    ctl = Controller(_Flaky(ScaledGradientSolver(problem2), ["ok", mode, "ok"]))
    X, x, P = snapshot2.uav_states, snapshot2.target_mean, snapshot2.target_cov
    u0 = ctl.step(X, x, P)
    plan0 = ctl.plan.copy()
    X1 = uav.step(X, u0, problem2.uav)
    u1 = ctl.step(X1, *_predict(problem2, x, P))  # fails: falls back
    np.testing.assert_array_equal(u1, plan0[:, 1])
    np.testing.assert_array_equal(ctl.plan, shift_plan(plan0))
    u2 = ctl.step(uav.step(X1, u1, problem2.uav), *_predict(problem2, *_predict(problem2, x, P)))
    assert [r.fallback for r in ctl.history] == [False, True, False]
    assert ctl.history[1].status == "failed" if mode == "raise" else ctl.history[1].status == "converged"
    assert "solver crashed" in ctl.history[1].message or mode == "nan"
    assert _in_bounds(np.array([u0, u1, u2]), problem2.uav)


def test_a_non_finite_estimate_is_a_recorded_failure_not_an_exception(snapshot2, problem2):
    ctl = Controller(ScaledGradientSolver(problem2))
    x = snapshot2.target_mean.copy()
    x[0] = np.nan
    u = ctl.step(snapshot2.uav_states, x, snapshot2.target_cov)
    assert _in_bounds(u, problem2.uav) and ctl.history[0].fallback
    assert "target_mean and target_cov must be finite" in ctl.history[0].message


def test_receding_horizon_with_ipopt_warm_starts_and_keeps_the_bounds(snapshot2):
    solver = make_solver(PlannerConfig(), "ipopt")
    ctl = Controller(solver)
    U = _run(ctl, snapshot2, 6)
    assert _in_bounds(U, solver.problem.uav) and ctl.failures == 0
    its = [r.iterations for r in ctl.history]
    assert max(its[1:]) < its[0]  # the warm start pays off after the first step


def test_distributed_controller_runs(snapshot2):
    ctl = Controller(make_solver(PlannerConfig(horizon=5, mode="distributed"), "gradient-scaled"))
    U = _run(ctl, snapshot2, 3)
    assert U.shape == (3, 2, 2) and ctl.failures == 0


def test_the_information_form_is_accepted(snapshot2, problem2):
    ctl = Controller(ScaledGradientSolver(problem2))
    u = ctl.step(
        snapshot2.uav_states, snapshot2.target_mean, target_information=np.linalg.inv(snapshot2.target_cov)
    )
    assert not ctl.history[0].fallback and u.shape == (2, 2)


def test_malformed_input_is_a_clear_value_error(snapshot2, problem2):
    ctl = Controller(ScaledGradientSolver(problem2))
    with pytest.raises(ValueError, match=r"uav_states must have shape \(2, 5\)"):
        ctl.step(snapshot2.uav_states[:, :4], snapshot2.target_mean, snapshot2.target_cov)
    with pytest.raises(ValueError, match="exactly one of target_cov and target_information"):
        ctl.step(snapshot2.uav_states, snapshot2.target_mean)
    with pytest.raises(ValueError, match="solver must be built for all UAVs"):
        Controller(ScaledGradientSolver(Problem(PlannerConfig(), free=(0,))))


def test_a_batch_controller_falls_back_for_the_failing_run_only(snapshot2, problem2):
    """Three runs stepped together; the solve of run 1 at step 1 crashes: only run 1 falls back, and
    every run gets the controls a controller of its own gives it."""
    runs = 3
    modes = ["ok"] * runs + ["ok", "raise", "ok"] + ["ok"] * runs  # call order: step by step, run by run
    batch = BatchController(_Flaky(ScaledGradientSolver(problem2), modes), runs)
    alone = [Controller(_Flaky(ScaledGradientSolver(problem2), modes[r::runs])) for r in range(runs)]
    X = np.stack([snapshot2.uav_states + [[10.0 * r, 0, 0, 0, 0]] * 2 for r in range(runs)])
    x, P = np.repeat(snapshot2.target_mean[None], runs, 0), np.repeat(snapshot2.target_cov[None], runs, 0)
    for _ in range(3):
        step = batch.step(X, x, P)
        U = np.stack([c.step(X[r], x[r], P[r]) for r, c in enumerate(alone)])
        np.testing.assert_array_equal(step.controls, U)
        X = uav.step(X, step.controls, problem2.uav)
        x, P = _predict(problem2, x[0], P[0])
        x, P = np.repeat(x[None], runs, 0), np.repeat(P[None], runs, 0)
    flags = np.array([[h.fallback for h in c.history] for c in batch.controllers])
    np.testing.assert_array_equal(flags, [[False, False, False], [False, True, False], [False, False, False]])
    assert step.failed.shape == (runs,) and np.all(np.isfinite(step.cost))


def test_a_batch_controller_refuses_arrays_of_another_batch(problem2, snapshot2):
    batch = BatchController(ScaledGradientSolver(problem2), 2)
    with pytest.raises(ValueError, match="one row per run"):
        batch.step(snapshot2.uav_states[None], snapshot2.target_mean[None], snapshot2.target_cov[None])


class _Stopped:
    """Wraps a solver: each solve is reported as a budget stop (``max_iter``) whose final violation is
    the next of ``violations``, or as converged where that is ``None``."""

    def __init__(self, inner, violations):
        self.inner, self.violations, self.k = inner, list(violations), 0
        self.problem, self.name = inner.problem, "stopped"

    def solve(self, snapshot, warm_start=None):
        from dataclasses import replace

        v = self.violations[self.k]
        self.k += 1
        sol = self.inner.solve(snapshot, warm_start)
        return (
            replace(sol, status="converged", violation=0.0)
            if v is None
            else replace(sol, status="max_iter", violation=v)
        )


def test_a_budget_stop_is_flown_within_max_violation_only_and_recorded(snapshot2, problem2):
    """Budget stops of violation 1e-4, 1e-2 and NaN, then a converged solve of violation 1: without
    a limit all four are flown; with max_violation = 1e-3 the second and third fly the shifted
    previous plan (a fallback, the status kept), the converged one is flown whatever its violation."""
    violations = [1e-4, 1e-2, float("nan"), None]
    free = Controller(_Stopped(ScaledGradientSolver(problem2), violations))
    capped = Controller(_Stopped(ScaledGradientSolver(problem2), violations), max_violation=1e-3)
    _run(free, snapshot2, 4)
    U = _run(capped, snapshot2, 4)
    assert [r.budget_stop for r in free.history] == [True, True, True, False]
    assert free.failures == 0 and free.budget_stops == 3
    assert [r.fallback for r in capped.history] == [False, True, True, False]
    assert [r.budget_stop for r in capped.history] == [True, False, False, False]
    assert [r.status for r in capped.history] == ["max_iter"] * 3 + ["converged"]
    assert "> max_violation 0.001" in capped.history[1].message
    assert _in_bounds(U, problem2.uav)


def test_a_budget_stop_beyond_max_violation_flies_the_previous_plan_shifted(snapshot2, problem2):
    ctl = Controller(_Stopped(ScaledGradientSolver(problem2), [1e-4, 1e-2]), max_violation=1e-3)
    X, x, P = snapshot2.uav_states, snapshot2.target_mean, snapshot2.target_cov
    u0 = ctl.step(X, x, P)
    plan0 = ctl.plan.copy()
    u1 = ctl.step(uav.step(X, u0, problem2.uav), *_predict(problem2, x, P))
    np.testing.assert_array_equal(u1, plan0[:, 1])
    np.testing.assert_array_equal(ctl.plan, shift_plan(plan0))


def test_a_batch_controller_records_budget_stops_per_run(snapshot2, problem2):
    runs = 2
    violations = [1e-4, 1e-2, None, 1e-2]  # call order: step by step, run by run
    batch = BatchController(_Stopped(ScaledGradientSolver(problem2), violations), runs, max_violation=1e-3)
    X = np.stack([snapshot2.uav_states + [[10.0 * r, 0, 0, 0, 0]] * 2 for r in range(runs)])
    x, P = np.repeat(snapshot2.target_mean[None], runs, 0), np.repeat(snapshot2.target_cov[None], runs, 0)
    first = batch.step(X, x, P)
    second = batch.step(uav.step(X, first.controls, problem2.uav), x, P)
    np.testing.assert_array_equal(first.budget_stop, [1.0, 0.0])
    np.testing.assert_array_equal(first.fallback, [0.0, 1.0])
    np.testing.assert_array_equal(second.budget_stop, [0.0, 0.0])
    np.testing.assert_array_equal(second.fallback, [0.0, 1.0])
    np.testing.assert_array_equal(first.violation, [1e-4, 1e-2])


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), "a lot"])
def test_max_violation_must_be_a_positive_number(problem2, bad):
    with pytest.raises(ValueError, match="max_violation must be None or a number > 0"):
        Controller(ScaledGradientSolver(problem2), max_violation=bad)
    with pytest.raises(ValueError, match="max_violation must be None or a number > 0"):
        BatchController(ScaledGradientSolver(problem2), 2, max_violation=bad)
