"""Parameter sweeps: grids, validation before any work, identical rows on every executor, resume."""

import csv
import json
import math

import numpy as np
import pytest
from scipy import optimize, stats

from scenarios import cli
from scenarios.config import ScenarioError
from scenarios.executors import DaskExecutor, ExecutorError, ProcessExecutor, SerialExecutor, make_executor
from scenarios.sweep import combinations, flatten, interval, parse_grid, run_sweep, split_values, sweep_points

# one worker computes the module's fixtures, not each (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("sweep")

TINY = ["time.duration=10", "metrics.transient_s=2", "monte_carlo.runs=2"]
GRID = {"planner.horizon": ["5", "7"], "planner.uav.omega_max": ["0.2", "0.35"]}
#: Columns that measure time, which no two runs share.
TIMING = ("solve_ms", "compute_time_s")


def _numbers(rows):
    return [{k: v for k, v in r.items() if not any(t in k for t in TIMING)} for r in rows]


def test_values_split_at_top_level_commas_only():
    assert split_values("5,7, 9") == ["5", "7", "9"]
    assert split_values("[1, 2],[3, 4]") == ["[1, 2]", "[3, 4]"]
    assert split_values('"a,b",c') == ['"a,b"', "c"]


def test_a_grid_crosses_its_keys_or_zips_them():
    grid = parse_grid(["a=1,2", "b=x,y,z"])
    assert combinations(grid, False) == [{"a": a, "b": b} for a in "12" for b in "xyz"]
    with pytest.raises(ScenarioError, match="--zip: every --grid needs the same number of values"):
        combinations(grid, True)
    assert combinations(parse_grid(["a=1,2", "b=x,y"]), True) == [{"a": "1", "b": "x"}, {"a": "2", "b": "y"}]


@pytest.mark.parametrize(
    "items, message",
    [
        (["planner.horizon"], "expected key=value1,value2"),
        (["planner.horizon=5,,7"], "an empty value"),
        (["planner.horizon=5,5"], "a value is repeated"),
        (["planner.horizon=5", "planner.horizon=7"], "given twice"),
    ],
)
def test_a_malformed_grid_is_refused_naming_it(items, message):
    with pytest.raises(ScenarioError, match=message):
        parse_grid(items)


@pytest.mark.parametrize(
    "grid, message",
    [
        ({"planner.omega_max": ["0.2", "0.35"]}, "planner.omega_max"),
        ({"planner.horizon": ["5", "0"]}, r"planner.horizon = 0 \(from --grid planner.horizon=0\)"),
    ],
)
def test_a_bad_grid_key_or_value_fails_before_any_run(tmp_path, grid, message):
    with pytest.raises(ScenarioError, match=message):
        sweep_points("tracking-6.2a", grid, False, TINY)
    items = [f"{k}={','.join(v)}" for k, v in grid.items()]
    args = ["sweep", "tracking-6.2a", *sum((["--grid", i] for i in items), []), "--out", str(tmp_path / "o")]
    assert cli.main([*args, "--quiet"]) == 2
    assert not (tmp_path / "o").exists()  # refused before any folder or run


def test_a_summary_flattens_to_its_numbers_under_dotted_keys():
    summary = {
        "metrics": {"rmse": 2.0, "name": "x"},
        "pairs": [{"sep": 90.0}],
        "ok": True,
        "provenance": {"a": 1},
    }
    assert flatten(summary) == {"metrics.rmse": 2.0, "pairs.0.sep": 90.0, "ok": 1.0}


def _t(v):
    v = np.asarray(v, dtype=float)
    return stats.t.interval(0.95, v.size - 1, loc=v.mean(), scale=stats.sem(v))


def test_a_nees_interval_stays_positive_where_the_t_interval_goes_below_zero():
    v = np.array([2.0, 3.0, 2.5, 3.0, 200.0, 2.0])  # one diverged run among six
    assert _t(v)[0] < 0  # the Student-t interval of the mean would say the NEES may be negative
    lo, hi = interval(v, "mean")
    assert 0 < lo < v.mean() < hi
    assert hi > _t(v)[1]  # the one far run widens it upwards


def test_the_nees_interval_is_the_gamma_profile_likelihood_one():
    """At either end the gamma log-likelihood maximised over the shape (scipy's own gamma density)
    lies below its maximum by the threshold n log(1 + t^2/(n - 1)) / 2."""
    v = np.array([27.1, 27.7, 27.1, 27.2, 26.9, 27.6, 31.0, 25.2])
    n = v.size
    a_hat, _, scale_hat = stats.gamma.fit(v, floc=0)
    top = stats.gamma.logpdf(v, a_hat, scale=scale_hat).sum()

    def profile(mu):
        res = optimize.minimize_scalar(
            lambda lk: -stats.gamma.logpdf(v, math.exp(lk), scale=mu / math.exp(lk)).sum(),
            bounds=(-5, 15),
            method="bounded",
            options={"xatol": 1e-10},
        )
        return -res.fun

    crit = n * math.log1p(stats.t.ppf(0.975, n - 1) ** 2 / (n - 1))
    lo, hi = interval(v, "mean")
    for end in (lo, hi):
        assert 2 * (top - profile(end)) == pytest.approx(crit, rel=1e-5)
    assert lo < v.mean() < hi


def test_with_many_runs_the_nees_interval_is_the_chi_square_one():
    """Runs whose NEES is the mean of K independent chi-square(4) steps: over n runs the sum is a
    chi-square of 4 K n degrees of freedom, whose interval of the mean is known in closed form."""
    rng = np.random.default_rng(7)
    n, k = 400, 50
    v = rng.chisquare(4 * k, n) / k
    dof = 4 * k * n
    exact = (dof * v.mean() / stats.chi2.ppf(0.975, dof), dof * v.mean() / stats.chi2.ppf(0.025, dof))
    lo, hi = interval(v, "mean")
    width = exact[1] - exact[0]
    assert lo == pytest.approx(exact[0], abs=0.1 * width)
    assert hi == pytest.approx(exact[1], abs=0.1 * width)


@pytest.mark.parametrize(
    "draw, mean, runs",
    [
        (lambda rng, n: rng.chisquare(4 * 50, n) / 50, 4.0, 8),  # consistent, 50 independent steps
        (lambda rng, n: 15 * rng.chisquare(4 * 20, n) / 20, 60.0, 4),  # inconsistent, correlated steps
        (lambda rng, n: 15 * rng.chisquare(4 * 20, n) / 20, 60.0, 2),
        (lambda rng, n: rng.gamma(0.5, 8.0, n), 4.0, 8),  # far apart runs
    ],
)
def test_the_nees_interval_covers_the_mean_95_times_in_100(draw, mean, runs):
    rng = np.random.default_rng(11)
    hits = [lo <= mean <= hi for lo, hi in (interval(draw(rng, runs), "mean") for _ in range(1500))]
    assert 0.93 <= np.mean(hits) <= 0.97


def test_an_rmse_interval_is_the_root_of_the_mean_square_one_and_stays_above_zero():
    r = np.array([10.0, 11.0, 9.0, 300.0])  # per-run RMSEs, one run far off
    assert _t(r**2)[0] < 0  # the t-interval of the mean square would reach zero RMSE
    lo, hi = interval(r, "rms")
    assert (lo, hi) == pytest.approx(tuple(math.sqrt(x) for x in interval(r**2, "mean")), rel=1e-12)
    assert 0 < lo < math.sqrt(np.mean(r**2)) < hi


def test_a_signed_mean_gets_the_students_t_interval_and_too_few_runs_none():
    v = np.array([-3.0, 4.0, 6.0, 7.0])
    assert interval(v, "mean") == pytest.approx(_t(v), rel=1e-12)
    assert all(math.isnan(x) for x in interval([1.0], "mean"))
    assert interval([3.0, 3.0, 3.0], "mean") == (3.0, 3.0)
    with pytest.raises(ValueError, match="kind"):
        interval(v, "median")


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    rows, figures = run_sweep("tracking-6.2a", GRID, out, SerialExecutor(), False, overrides=TINY)
    return out, rows, figures


def test_a_2x2_sweep_gives_one_row_per_point_with_its_summary(serial):
    out, rows, figures = serial
    assert [(r["planner.horizon"], r["planner.uav.omega_max"]) for r in rows] == [
        (5, 0.2),
        (5, 0.35),
        (7, 0.2),
        (7, 0.35),
    ]
    for r in rows:
        summary = json.loads((out / "points" / r["point"] / "summary.json").read_text())
        assert r["runs"] == 2
        assert r["metrics.rmse_pos_m"] == summary["metrics"]["rmse_pos_m"]
        assert r["planner.solve_ms_p95"] == summary["planner"]["solve_ms_p95"]
        assert summary["provenance"]["config"]["planner"]["horizon"] == r["planner.horizon"]
        lo, hi = r["metrics.rmse_pos_m ci95 low"], r["metrics.rmse_pos_m ci95 high"]
        assert lo <= r["metrics.rmse_pos_m"] <= hi  # the pooled RMSE is the root of the mean square
    with open(out / "sweep.csv") as f:
        table = list(csv.DictReader(f))
    assert [float(t["metrics.rmse_vel_mps"]) for t in table] == pytest.approx(
        [r["metrics.rmse_vel_mps"] for r in rows]
    )
    lines = (out / "sweep.jsonl").read_text().splitlines()
    assert [json.loads(line)["point"] for line in lines] == [r["point"] for r in rows]
    assert sorted(p.name for p in figures) == ["sweep-planner.horizon.png", "sweep-planner.uav.omega_max.png"]


@pytest.mark.slow  # 21 s (Dask's local cluster alone 9 s); the pool: test_runner.py, test_loop_batch.py
def test_the_rows_are_identical_on_every_executor(serial, tmp_path):
    _, ref, _ = serial
    pytest.importorskip("distributed")
    rows, _ = run_sweep("tracking-6.2a", GRID, tmp_path / "p", ProcessExecutor(2), False, overrides=TINY)
    assert _numbers(rows) == _numbers(ref)
    with DaskExecutor(2) as dask:  # a 2-worker LocalCluster, each point's 2 runs stepped together
        dask.batch = 2
        rows, _ = run_sweep("tracking-6.2a", GRID, tmp_path / "d", dask, False, overrides=TINY)
    assert _numbers(rows) == _numbers(ref)


def test_a_killed_sweep_reruns_only_the_missing_runs(serial, tmp_path):
    _, ref, _ = serial
    seen = []

    def kill_after_three(j, r):
        seen.append((j, r))
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(
            "tracking-6.2a",
            GRID,
            tmp_path,
            SerialExecutor(),
            False,
            overrides=TINY,
            on_run_done=kill_after_three,
        )
    computed = []
    rows, _ = run_sweep(
        "tracking-6.2a",
        GRID,
        tmp_path,
        SerialExecutor(),
        False,
        overrides=TINY,
        on_run_done=lambda j, r: computed.append((j, r)),
    )
    everything = [(j, r) for j in range(4) for r in range(2)]
    assert sorted(computed + seen) == everything and not set(computed) & set(seen)
    assert _numbers(rows) == _numbers(ref)


def test_executor_options_that_do_not_go_together_are_refused():
    with pytest.raises(ExecutorError, match="--scheduler .* use it with --executor dask"):
        make_executor(None, "process", "tcp://127.0.0.1:8786")
    with pytest.raises(ExecutorError, match="--workers 2 does not apply"):
        make_executor(2, "serial")
    assert isinstance(make_executor(None, None, None), SerialExecutor)
    assert isinstance(make_executor(2), ProcessExecutor)


def test_an_unreachable_scheduler_is_one_line_naming_it(tmp_path):
    pytest.importorskip("distributed")
    with (
        DaskExecutor(scheduler="tcp://127.0.0.1:9", timeout=1) as ex,
        pytest.raises(ExecutorError, match="--scheduler tcp://127.0.0.1:9: cannot connect"),
    ):
        list(ex.map(abs, [1]))
