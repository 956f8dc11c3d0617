"""Anytime curves, budget shares and performance profiles (scenarios.anytime), and the budgets of
``cooptrack compare``: on hand-made traces with known answers, and on a tiny snapshot comparison."""

import csv
import math

import numpy as np
import pytest

from estimation.truth import TurnWindow
from scenarios import anytime, doctables
from scenarios.compare import budget_overrides, parse_budget, run_compare
from scenarios.config import ScenarioError
from scenarios.executors import SerialExecutor

NAN = np.nan
# two states, three points each: (seconds, iterations, cost); the second state's trace is shorter
SECONDS = np.array([[0.001, 0.01, 0.1], [0.002, 0.02, NAN]])
ITERATIONS = np.array([[0, 1, 5], [0, 3, NAN]])
COST = np.array([[10.0, 4.0, 1.0], [8.0, 2.0, NAN]])


def test_a_solve_is_credited_with_its_last_iterate_within_the_budget_or_its_start():
    np.testing.assert_array_equal(anytime.at_budget(SECONDS, COST, 0.0005), [10.0, 8.0])  # the start
    np.testing.assert_array_equal(anytime.at_budget(SECONDS, COST, 0.01), [4.0, 8.0])
    np.testing.assert_array_equal(anytime.at_budget(SECONDS, COST, np.inf), [1.0, 2.0])  # the final cost
    np.testing.assert_array_equal(anytime.at_budget(ITERATIONS, COST, 3), [4.0, 2.0])


def test_the_gap_curve_is_the_median_above_the_best_known_and_ends_at_the_final_gap():
    other = np.array([[5.0, 0.5, NAN], [9.0, 3.0, NAN]])
    best = anytime.best_known([COST, other])
    np.testing.assert_array_equal(best, [0.5, 2.0])
    c = anytime.gap_curve(SECONDS, COST, best, [0.0, 0.01, np.inf])
    np.testing.assert_allclose(
        c["median"], [np.median([9.5, 6.0]), np.median([3.5, 6.0]), np.median([0.5, 0.0])]
    )
    assert np.all(c["p10"] <= c["median"]) and np.all(c["median"] <= c["p90"])


def test_the_share_of_the_gain_is_one_at_the_reference_and_zero_at_straight_flight():
    straight, ref = np.array([10.0, 8.0, 5.0]), np.array([2.0, 4.0, 5.0])
    share = anytime.share_of_gain(np.array([2.0, 8.0, 5.0]), straight, ref)
    assert share[0] == 1.0 and share[1] == 0.0 and math.isnan(share[2])  # no gain to share


def test_the_profile_of_identical_solvers_is_a_step_at_one():
    t = np.array([[0.1, 0.2, 0.05], [0.1, 0.2, 0.05]])
    rho = anytime.performance_profile(t, [0.5, 0.999, 1.0, 10.0])
    np.testing.assert_array_equal(rho, [[0, 0, 1, 1], [0, 0, 1, 1]])


def test_a_profile_counts_the_ratio_to_the_fastest_and_never_a_solver_that_never_gets_there():
    t = np.array([[0.1, 0.4, np.inf], [0.2, 0.1, np.inf], [np.inf, 0.1, np.inf]])
    rho = anytime.performance_profile(t, [1.0, 2.0, 4.0])  # the third state nobody solves: left out
    np.testing.assert_array_equal(rho, [[0.5, 0.5, 1.0], [0.5, 1.0, 1.0], [0.5, 0.5, 0.5]])


def test_the_time_to_a_tolerance_is_the_first_trace_point_within_it():
    best = np.array([1.0, 2.0])
    np.testing.assert_array_equal(anytime.time_to_tolerance(SECONDS, COST, best, 3.5), [0.01, 0.02])
    np.testing.assert_array_equal(anytime.time_to_tolerance(SECONDS, COST, best, -1.0), [np.inf, np.inf])
    np.testing.assert_array_equal(
        anytime.time_to_tolerance(SECONDS, COST, best, 9.5), [0.0, 0.0]
    )  # the start
    t = np.array([[0.0, 0.3], [0.0, np.inf]])  # a start within the tolerance: ratio 1, the other never
    np.testing.assert_array_equal(anytime.performance_profile(t, [1.0, 100.0]), [[1.0, 1.0], [0.5, 0.5]])


def test_the_profiles_tolerance_is_a_fraction_of_each_states_gain_over_straight_flight():
    # state 0 gains 9 (straight 10 -> best 1), state 1 gains 1e-3: 10 % of the gain is 0.9 and 1e-4
    best, straight = np.array([1.0, 2.0]), np.array([10.0, 2.001])
    cost = np.array([[10.0, 1.5, 1.0], [2.001, 2.00005, 2.0]])
    np.testing.assert_array_equal(
        anytime.time_to_tolerance(SECONDS, cost, best, 0.1 * (straight - best)), [0.01, 0.02]
    )
    traces = {
        s: {"seconds": SECONDS, "iterations": ITERATIONS, "cost": cost, "straight": straight} for s in "ab"
    }
    traces["b"] = {**traces["b"], "cost": np.array([[10.0, 5.0, 1.0], [2.001, 2.0002, 2.0]])}
    out = anytime.summarise(traces, np.array(["turns", "turns"]), "a")
    at_1 = {(r["solver"], r["tolerance"]): r["share"] for r in out["profiles"] if r["alpha"] == 1.0}
    assert at_1[("a", 0.1)] == 1.0 and at_1[("b", 0.1)] == 0.0  # b needs 0.1 s on state 0, 0.02 on 1
    states = {r["tolerance"]: r["states"] for r in out["profiles"]}
    assert states == {0.1: 2, 0.001: 1}  # 0.1 % of state 1's gain: no trace point gets there in time


def test_the_windows_of_the_loop_follow_the_transient_and_the_turns():
    turns = [TurnWindow(start=350.0, end=650.0, rate=-0.003), TurnWindow(start=850.0, end=1150.0, rate=0.003)]
    labels = anytime.windows([0.0, 99.5, 100.0, 349.5, 350.0, 700.0, 900.0, 1200.0], 100.0, turns)
    assert list(labels) == ["start", "start", "spreading", "spreading", "turns", "steady", "turns", "steady"]


def test_a_long_trace_is_padded_and_cut_keeping_its_start_and_its_end():
    assert np.isnan(anytime.padded([1, 2], 4)[2:]).all()
    cut = anytime.padded(np.arange(200.0), 20)
    assert list(cut[:10]) == list(range(10)) and cut[-1] == 199 and len(cut) == 20


@pytest.mark.parametrize(
    "text, message",
    [
        ("iterations=-1", "iterations must be an integer >= 0 or unlimited"),
        ("time=0", "time must be a positive time"),
        ("time=fast", "time must be a positive time"),
        ("memory=1", "not a budget"),
    ],
)
def test_a_bad_budget_is_named(text, message):
    with pytest.raises(ScenarioError, match=f"--budget {text}: {message}"):
        parse_budget([text])


def test_a_budget_reaches_every_solver_as_its_own_options():
    b = parse_budget(["iterations=200,time=10ms"])
    assert b == {"iterations": 200, "time": pytest.approx(0.01)}
    assert budget_overrides("ipopt", b, 2) == [
        "planner.options.max_iter=200",
        "planner.options.max_time=0.01",
    ]
    assert budget_overrides("gradient", b, 2)[0] == "planner.options.max_iter=100"  # 2 per-UAV descents
    assert budget_overrides("gradient", {"iterations": "unlimited"}, 2) == [
        'planner.options.max_iter="unlimited"'
    ]
    assert budget_overrides("sqp", {"iterations": "unlimited"}, 2) == ["planner.options.max_iter=1000000"]
    with pytest.raises(ScenarioError, match="fatrop cannot be stopped by time"):
        budget_overrides("fatrop", b, 2)


def test_a_budgeted_snapshot_comparison_stops_solvers_and_writes_curves_shares_and_profiles(tmp_path):
    tiny = ["time.duration=10", "metrics.transient_s=2", "monte_carlo.runs=1"]
    result = run_compare(
        "tracking-6.2a", ["ipopt", "gradient"], tmp_path, SerialExecutor(), False, tiny, snapshots=True,
        budget={"iterations": 2},
    )  # fmt: skip
    rows = {r["solver"]: r for r in result["rows"]}
    assert rows["gradient"]["stopped_max_iter"] == 20  # 1 iteration per descent: never its own rule
    assert rows["ipopt"]["stopped_max_iter"] + rows["ipopt"]["stopped_max_time"] <= 20
    assert (
        "budget: iterations: 2 per solve (the published gradient's per-UAV descents 1 each)"
        in result["table"]
    )
    for name in ("anytime-curves.csv", "anytime-shares.csv", "anytime-profiles.csv"):
        assert (tmp_path / name).is_file()
    with open(tmp_path / "anytime-shares.csv") as f:
        shares = list(csv.DictReader(f))
    ipopt = [r for r in shares if r["solver"] == "ipopt"]
    assert ipopt and all(float(r["share_at_1s"]) == pytest.approx(1.0) for r in ipopt)  # its own final cost
    # each solver's curve at the largest budget is its final gap, at or above zero
    curves = result["anytime"]["curves"]
    last = [r for r in curves if r["axis"] == "iterations" and r["x"] == anytime.ITERATION_GRID[-1]]
    assert last and all(r["gap_median"] >= 0 for r in last)
    report = (tmp_path / "compare.md").read_text()  # the docs' tables rendered from compare.json
    for kind in ("compare-snapshots", "compare-shares"):
        assert doctables.render(kind, tmp_path / "compare.json") in report
    names = sorted(p.name for p in result["figures"])
    assert names == sorted(
        ["snapshots-cost-time.png", "compare-solve-time.png", "anytime-time.png", "anytime-iterations.png",
         "performance-profiles.png"]
    )  # fmt: skip


def test_options_of_one_solver_reach_that_solver_only():
    from scenarios.compare import parse_options, solver_scenarios

    opts = parse_options(["ipopt:jit=true", "ipopt:tol=1e-4"], ["ipopt", "gradient"])
    ipopt, grad = solver_scenarios("paper-6.2a", ["ipopt", "gradient"], options=opts, budget={"time": 0.01})
    assert ipopt.config.planner.options.jit and ipopt.config.planner.options.tol == 1e-4
    assert not grad.config.planner.options.jit and grad.config.planner.options.max_time == 0.01
    with pytest.raises(ScenarioError, match="--options sqp:jit=true: 'sqp' is not one of the compared"):
        parse_options(["sqp:jit=true"], ["ipopt"])
    with pytest.raises(ScenarioError, match="give SOLVER:KEY=VALUE"):
        parse_options(["jit=true"], ["ipopt"])
    with pytest.raises(ScenarioError, match=r"tol = -1 \(from --options ipopt:tol=-1\): must be > 0"):
        solver_scenarios("paper-6.2a", ["ipopt"], options=parse_options(["ipopt:tol=-1"], ["ipopt"]))
