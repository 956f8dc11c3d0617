"""Solver comparisons: the closed-loop table, and snapshot replays on identical recorded states."""

import csv
import math

import numpy as np
import pytest

from nmpc.controller import Controller
from nmpc.solvers import GradientOptions
from scenarios import doctables
from scenarios.compare import parse_solvers, record, replay, run_compare
from scenarios.config import ScenarioError
from scenarios.executors import SerialExecutor
from scenarios.runner import run_seed
from scenarios.scenario import load

TINY = ["time.duration=10", "metrics.transient_s=2", "monte_carlo.runs=2"]
COLUMNS = [
    "solver",
    "runs",
    "fused_rmse_pos_m",
    "fused_rmse_pos_m_ci95_low",
    "fused_rmse_pos_m_ci95_high",
    "fused_rmse_vel_mps",
    "fused_rmse_vel_mps_ci95_low",
    "fused_rmse_vel_mps_ci95_high",
    "steps",
    "solve_ms_median",
    "solve_ms_p95",
    "iterations_median",
    "failures",
    "fallbacks",
    "budget_stops",
    "cost_mean",
    "violation_max",
    "compute_time_s",
]


def test_a_tiny_comparison_of_two_solvers_gives_every_column_finite(tmp_path):
    result = run_compare("tracking-6.2a", ["ipopt", "sqp"], tmp_path, SerialExecutor(), False, TINY)
    with open(tmp_path / "compare.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["solver"] for r in rows] == ["ipopt", "sqp"]
    assert list(rows[0]) == COLUMNS
    for r in rows:
        assert all(math.isfinite(float(r[c])) for c in COLUMNS[1:]), r
        assert int(r["runs"]) == 2 and int(r["steps"]) == 2 * 20
        assert float(r["fused_rmse_pos_m_ci95_low"]) <= float(r["fused_rmse_pos_m"])
    # the same seeds under both solvers: the first steps see the same noise and the RMSEs are close
    a, b = (float(r["fused_rmse_pos_m"]) for r in rows)
    assert a == pytest.approx(b, rel=0.05)
    assert "| ipopt " in result["table"] and (tmp_path / "compare.md").read_text().startswith(
        "# tracking-6.2a"
    )
    assert sorted(p.name for p in result["figures"]) == [
        "compare-rmse.png",
        "compare-solve-time.png",
        "compare-trajectories.png",
    ]
    for solver in ("ipopt", "sqp"):
        assert (tmp_path / "solvers" / solver / "summary.json").is_file()
    # a docs table rendered from compare.json is the table of compare.md
    assert (
        doctables.render("compare-loop", tmp_path / "compare.json") in (tmp_path / "compare.md").read_text()
    )


def test_snapshot_mode_feeds_every_solver_identical_states(tmp_path, monkeypatch):
    seen: dict[str, list] = {}
    step = Controller.step

    def spy(self, uav_states, target_mean, target_cov=None, **kw):
        seen.setdefault(self.solver.name, []).append(
            (np.array(uav_states), np.array(target_mean), np.array(target_cov))
        )
        return step(self, uav_states, target_mean, target_cov, **kw)

    monkeypatch.setattr(Controller, "step", spy)
    result = run_compare(
        "tracking-6.2a", ["sqp", "gradient-scaled"], tmp_path, SerialExecutor(), False, TINY, snapshots=True
    )
    # the recording (ipopt, the file's solver) and the replays of every solver saw the same states
    assert set(seen) == {"ipopt", "sqp", "gradient-scaled"}
    ref = seen["ipopt"]
    assert len(ref) == 2 * 20
    for name in ("sqp", "gradient-scaled"):
        assert len(seen[name]) == len(ref)
        for (x, m, P), (x2, m2, P2) in zip(seen[name], ref, strict=True):
            assert np.array_equal(x, x2) and np.array_equal(m, m2) and np.array_equal(P, P2)
    rows = {r["solver"]: r for r in result["rows"]}
    best = min(rows.values(), key=lambda r: r["cost_above_best_median"])
    assert best["cost_above_best_median"] == 0.0 and best["share_at_best"] > 0.5
    assert all(r["cost_above_best_median"] >= 0 for r in rows.values())


def test_replaying_a_loop_through_its_own_solver_gives_its_own_plans():
    sc = load("tracking-6.2a", TINY)
    seed = run_seed(sc.config.monte_carlo.seed, 0)
    recorded = record(sc, seed)
    loop = sc.experiment.run_once(sc.config, seed)
    again = replay(sc.config.planner, recorded)
    np.testing.assert_allclose(again["cost"], loop["cost"], rtol=1e-12)
    np.testing.assert_array_equal(again["iterations"], loop["iterations"])


def test_a_scenario_without_a_planner_or_a_bad_solver_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match="tracking-1uav: has no \\[planner\\] table"):
        run_compare("tracking-1uav", ["ipopt"], tmp_path, SerialExecutor(), False, ["monte_carlo.runs=1"])
    with pytest.raises(ScenarioError, match="--solvers newton: not a solver"):
        parse_solvers("ipopt,newton")
    with pytest.raises(ScenarioError, match="listed twice"):
        parse_solvers("ipopt,ipopt")


def test_another_solver_starts_from_its_own_options_not_the_files():
    # paper-6.2a's [planner.options] are IPOPT's (max_iter = 100)
    assert load("paper-6.2a").config.planner.options.max_iter == 100
    gradient = load("paper-6.2a", ['planner.solver="gradient"']).config.planner
    assert gradient.options == GradientOptions()
    capped = load("paper-6.2a", ['planner.solver="gradient"', "planner.options.max_iter=7"]).config.planner
    assert capped.options.max_iter == 7
    jit = load("paper-6.2a", ['planner.solver="gradient"', "planner.options.jit=true"]).config.planner.options
    assert jit.jit and jit.max_iter == GradientOptions().max_iter  # the file's IPOPT max_iter is not carried
    assert load("paper-6.2a", ['planner.solver="ipopt"']).config.planner.options.max_iter == 100


def test_a_worker_builds_each_planner_once_per_thread():
    import threading

    from scenarios.experiments.common import planner_solver

    settings = load("tracking-6.2a", TINY).config.planner
    first = planner_solver(settings)
    assert planner_solver(settings.replace()) is first  # equal settings: the same solver
    assert planner_solver(settings.replace(horizon=5)) is not first
    other = []
    t = threading.Thread(target=lambda: other.append(planner_solver(settings)))
    t.start()
    t.join()
    assert other[0] is not first  # CasADi objects are not shared between threads
