"""Solver comparisons: the same seeded Monte Carlo under every solver, or the same recorded states
through every solver.

**Closed loop** (the default): run r of every solver uses the same seed, so that the solvers meet
the same noise; each solver steers its own loop (``OUT/solvers/SOLVER``, a whole run folder). The
table gives, per solver, the fused position and velocity RMSE (runs and steps after the transient,
with a 95 % interval over runs), the mean cost J of the applied plans, the solve time (median,
p95), the iterations, failures, fallbacks and the largest constraint violation of a solver's own
final iterate.

**Snapshots** (``snapshots=True``): the scenario's own planner flies each seeded run once and its
input at every step is recorded (``OUT/snapshots/recorded``); every solver then plans from the same
recorded states in order, warm-started from its own previous plan as in a loop
(``OUT/snapshots/SOLVER``). Costs are then comparable step by step: the table gives each solver's
cost above the best any solver reached at the same state, against the time it spent, without the
closed-loop effect of a solver steering the UAVs elsewhere.

A solver other than the file's starts from its own default options (the file's ``[planner.options]``
are its solver's); ``--set`` applies to every solver.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from nmpc import uav
from nmpc.problem import Snapshot, shift_plan
from nmpc.single_shooting import SingleShooting
from nmpc.solution import STATUSES
from nmpc.solvers import SOLVERS
from nmpc.solvers._common import iteration_budget
from scenarios import anytime, plots, provenance
from scenarios.config import ScenarioError
from scenarios.experiments.common import PLANNER_KEYS, make_controller, planner_records, planner_summary
from scenarios.metrics import rmse
from scenarios.output import atomic_write, make_folder, prepare_output
from scenarios.runner import Point, Task, compute, json_ready, provenance_record, run_points, run_seed
from scenarios.scenario import Scenario, load
from scenarios.sweep import csv_text, interval
from scenarios.tables import markdown_table

#: A cost within this of the best (log det units: the product of the horizon's covariance volumes
#: within a factor 1 + 1e-6) counts as the best.
AT_BEST = 1e-6


def parse_solvers(text: str) -> list[str]:
    """``"ipopt,sqp"`` -> ``["ipopt", "sqp"]``, or a ScenarioError naming the bad entry."""
    names = [s.strip() for s in text.split(",") if s.strip()]
    bad = [n for n in names if n not in SOLVERS]
    if bad:
        raise ScenarioError(f"--solvers {bad[0]}: not a solver (one of {', '.join(SOLVERS)})")
    if len(set(names)) != len(names):
        raise ScenarioError(f"--solvers {text}: a solver is listed twice")
    if not names:
        raise ScenarioError("--solvers: give at least one solver")
    return names


def parse_budget(texts) -> dict:
    """``["iterations=200", "time=10ms"]`` (or one comma-separated text) -> ``{"iterations": 200,
    "time": 0.01}``; ``iterations=unlimited`` runs every solver to its own stopping rule. A
    ScenarioError names a bad entry."""
    out = {}
    for text in [t for part in texts for t in part.split(",") if t.strip()]:
        key, _, value = text.strip().partition("=")
        key, value = key.strip(), value.strip().lower().replace(" ", "")
        if key not in ("iterations", "time"):
            raise ScenarioError(f"--budget {text.strip()}: not a budget (iterations=N or unlimited, time=T)")
        try:
            if key == "iterations":
                out[key] = "unlimited" if value == "unlimited" else int(value)
                if out[key] != "unlimited" and out[key] < 0:
                    raise ValueError
            else:
                out[key] = _seconds(value)
                if not (0.0 < out[key] < float("inf")):
                    raise ValueError
        except ValueError:
            allowed = (
                "an integer >= 0 or unlimited"
                if key == "iterations"
                else "a positive time, e.g. 10ms or 0.01 (s)"
            )
            raise ScenarioError(f"--budget {text.strip()}: {key} must be {allowed}") from None
    return out


def _seconds(value: str) -> float:
    """``"10ms"``, ``"500us"``, ``"0.5s"`` or ``"0.5"`` (s) in seconds (ValueError otherwise)."""
    for unit, factor in (("ms", 1e-3), ("us", 1e-6), ("s", 1.0)):
        if value.endswith(unit):
            return float(value[: -len(unit)]) * factor
    return float(value)


def budget_overrides(solver: str, budget: dict, n_uav: int, settings=None) -> list[str]:
    """The ``--set`` overrides that give ``solver`` the ``budget`` (:func:`parse_budget`): its
    ``max_iter``, as the solver class reads an iteration budget per solve (its
    ``iteration_budget``, else :func:`nmpc.solvers._common.iteration_budget`: the published
    gradient's per-UAV descents share it; ``unlimited``: every solver's own stopping rule), and
    its ``max_time``."""
    cls, options = SOLVERS[solver]
    out = []
    if "iterations" in budget:
        read = getattr(cls, "iteration_budget", iteration_budget)
        value = read(budget["iterations"], settings if settings is not None else options(), n_uav)
        out.append(f"planner.options.max_iter={json.dumps(value)}")
    if "time" in budget:
        if "max_time" not in options.model_fields:
            raise ScenarioError(
                f"--budget time: {solver} cannot be stopped by time (CasADi's interface to it calls no "
                "callback per iteration); compare it by iterations, or leave it out"
            )
        out.append(f"planner.options.max_time={budget['time']!r}")
    return out


def budget_text(budget: dict, n_uav: int) -> str:
    """The budget of every solver in one line, for the tables."""
    parts = []
    if "iterations" in budget:
        n = budget["iterations"]
        parts.append(
            "iterations: each solver to its own stopping rule (safety limit 10^6, ours)"
            if n == "unlimited"
            else f"iterations: {n} per solve (the published gradient's per-UAV descents {n // n_uav} each)"
        )
    if "time" in budget:
        parts.append(f"wall time: {budget['time'] * 1e3:g} ms per solve")
    return "; ".join(parts) or "each solver's own max_iter (no time budget)"


def parse_options(texts, solvers) -> dict[str, list[str]]:
    """``["ipopt:jit=true", "gradient:max_iter=500"]`` -> ``{"ipopt": ["planner.options.jit=true"], ...}``:
    options for one solver only (``--set`` applies to every solver). A ScenarioError names a bad entry."""
    out: dict[str, list[str]] = {}
    for text in texts:
        solver, sep, assignment = text.partition(":")
        if not sep or "=" not in assignment:
            raise ScenarioError(f"--options {text}: give SOLVER:KEY=VALUE, e.g. ipopt:jit=true")
        if solver not in solvers:
            raise ScenarioError(
                f"--options {text}: {solver!r} is not one of the compared solvers ({', '.join(solvers)})"
            )
        out.setdefault(solver, []).append(f"planner.options.{assignment.strip()}")
    return out


def solver_scenarios(
    name, solvers, overrides=(), labels=None, budget=None, trace=False, options=None
) -> list[Scenario]:
    """The scenario under each solver (the file's options belong to its own solver): with that
    solver's ``options`` (:func:`parse_options`), the ``budget``'s overrides and, with ``trace``,
    ``planner.options.trace = true`` where the solver records traces. A ScenarioError names a bad
    key, value or budget."""
    ref = load(name, overrides, labels)
    n_uav = len(ref.config.uavs)
    out = []
    for solver in solvers:
        base = [*overrides, f"planner.solver={json.dumps(solver)}", *(options or {}).get(solver, [])]
        marks = {
            **(labels or {}),
            **{
                o.split("=")[0]: f"--options {solver}:{o.removeprefix('planner.options.')}"
                for o in (options or {}).get(solver, [])
            },
        }
        settings = load(name, base, marks).config.planner.options
        extra = budget_overrides(solver, budget or {}, n_uav, settings)
        if trace and traced(solver):
            extra.append("planner.options.trace=true")
        out.append(load(name, [*base, *extra], marks))
    return out


def _planned(scenario: Scenario) -> None:
    exp = scenario.experiment
    if getattr(scenario.config, "planner", None) is None or not hasattr(exp, "planner_view"):
        raise ScenarioError(
            f"{scenario.name}: has no [planner] table to compare solvers on (experiment "
            f"{scenario.config.experiment!r})"
        )


# ---- statistics of a solver's runs ---------------------------------------------------------------
def _rmse(sq: np.ndarray, t, transient_s: float) -> tuple[float, float, float]:
    """Pooled RMSE of ``sq (runs, K)`` after the transient and its 95 % interval over runs."""
    _, value, _ = rmse(sq, t, transient_s)
    per_run = [rmse(run[None], t, transient_s)[1] for run in sq]
    return value, *interval(per_run, "rms")


def loop_row(solver: str, scenario: Scenario, views: list[dict], compute_s: float) -> dict:
    t, tr = scenario.config.time.times, scenario.config.metrics.transient_s
    row = {"solver": solver, "runs": len(views)}
    for name, key in (("pos_m", "pos2"), ("vel_mps", "vel2")):
        value, lo, hi = _rmse(np.stack([v[key] for v in views]), t, tr)
        row[f"fused_rmse_{name}"] = value
        row[f"fused_rmse_{name}_ci95_low"], row[f"fused_rmse_{name}_ci95_high"] = lo, hi
    row.update(planner_summary(views))
    row["compute_time_s"] = compute_s
    return row


# ---- closed loop ---------------------------------------------------------------------------------
def run_compare(
    name: str,
    solvers: list[str],
    out,
    executor=None,
    progress=True,
    overrides=(),
    labels=None,
    snapshots=False,
    budget=None,
    options=None,
) -> dict:
    """Run (or resume) the comparison into ``out``; returns ``{"rows", "figures", "table"}``.
    ``budget``: ``{"iterations": N | "unlimited", "time": seconds}`` for every solver
    (:func:`parse_budget`); ``options``: one solver's own options (:func:`parse_options`)."""
    budget = budget or {}
    if snapshots:
        return run_snapshots(name, solvers, out, executor, progress, overrides, labels, budget, options)
    t0 = time.perf_counter()
    _planned(load(name, overrides, labels))  # before the solver's override creates a [planner] table
    scenarios = solver_scenarios(name, solvers, overrides, labels, budget, options=options)
    out = prepare_output(out, runs=False)
    views: dict[str, list[dict]] = {}
    rows: dict[str, dict] = {}

    def done(j, summary, results):
        sc = scenarios[j]
        v = [sc.experiment.planner_view(sc.config, r) for r in results]
        views[solvers[j]] = v
        rows[solvers[j]] = loop_row(solvers[j], sc, v, summary["provenance"]["compute_time_s"])

    batch = [Point(sc, out / "solvers" / s) for sc, s in zip(scenarios, solvers, strict=True)]
    run_points(batch, executor, progress, on_point_done=done, figures=False, desc=f"{name}: compare")
    ordered = [rows[s] for s in solvers]
    sc = scenarios[0]
    table = _loop_table(ordered, sc)
    text = _report(sc, ordered, "closed loop", table, time.perf_counter() - t0, budget)
    folder = make_folder(out / "figures")
    cfg = sc.config
    figures = [
        plots.compare_rmse_figure(
            folder / "compare-rmse.png",
            cfg.time.times,
            {
                s: (np.stack([v["pos2"] for v in views[s]]), np.stack([v["vel2"] for v in views[s]]))
                for s in solvers
            },
            cfg.metrics.transient_s,
            f"{sc.name}: fused track under each solver",
        ),
        plots.solve_time_ecdf_figure(
            folder / "compare-solve-time.png",
            {s: np.concatenate([v["solve_ms"] for v in views[s]]) for s in solvers},
            f"{sc.name}: planner solve times in the closed loop",
        ),
        plots.compare_trajectories_figure(
            folder / "compare-trajectories.png",
            {s: views[s][0]["uav_xy"] for s in solvers},
            views[solvers[0]][0]["truth_xy"],
            [u.name for u in cfg.uavs],
            f"{sc.name}: run 0 under each solver",
        ),
    ]
    _write(out, sc, ordered, text, "closed loop", solvers, time.perf_counter() - t0, budget)
    return {"rows": ordered, "figures": figures, "table": text}


def loop_table(rows: list[dict], transient_s: float) -> str:
    """The closed-loop comparison's table (the rows of ``compare.json``)."""
    tr = transient_s
    head = (
        "solver",
        f"fused position RMSE, t >= {tr:g} s (m)",
        "fused velocity RMSE (m/s)",
        "mean cost J",
        "solve ms, median",
        "p95",
        "iterations, median",
        "failures",
        "fallbacks",
        "max violation",
    )
    body = [
        (
            r["solver"],
            _ci(r, "fused_rmse_pos_m", ".1f"),
            _ci(r, "fused_rmse_vel_mps", ".3f"),
            number(r["cost_mean"], ".2f"),
            number(r["solve_ms_median"], ".2f"),
            number(r["solve_ms_p95"], ".2f"),
            f"{r['iterations_median']:g}",
            str(r["failures"]),
            str(r["fallbacks"]),
            number(r["violation_max"], ".2g"),
        )
        for r in rows
    ]
    return markdown_table(head, body)


def _loop_table(rows: list[dict], sc: Scenario) -> str:
    return (
        loop_table(rows, sc.config.metrics.transient_s)
        + f"\n\nBrackets: 95 % interval over runs. {rows[0]['steps'] // max(rows[0]['runs'], 1)} "
        "planner steps per run; the cost J (log det of the predicted covariance summed over the "
        "horizon) is each loop's own, at the states that loop reached; the violation is that of a "
        "solver's final iterate before projection onto the input box (input bounds in half-widths)."
    )


def number(v, spec: str) -> str:
    """``v`` formatted, or "n/a" when there is none (a violation codegen does not report, a mean
    cost with no solved step; None where ``compare.json`` holds a NaN)."""
    return "n/a" if v is None or not math.isfinite(v) else f"{v:{spec}}"


def _ci(row, key, fmt) -> str:
    lo, hi = row[f"{key}_ci95_low"], row[f"{key}_ci95_high"]
    ci = f" [{lo:{fmt}}, {hi:{fmt}}]" if lo is not None and math.isfinite(lo) else ""
    return f"{number(row[key], fmt)}{ci}"


# ---- snapshots -----------------------------------------------------------------------------------
def record_shapes(scenario: Scenario) -> dict:
    cfg = scenario.config
    K, n = cfg.time.steps, len(cfg.uavs)
    return {
        "uav_states": (K, n, 5),
        "target_mean": (K, 6),
        "target_cov": (K, 6, 6),
        "measurement_cov": (K, n, 2, 2),
    }


def record(scenario: Scenario, seed: int) -> dict:
    """One seeded closed loop under the scenario's own planner; the planner's input at every step."""
    snaps: list = []

    def planner_input(step):
        if step.plan is not None:
            snaps.append(step.snapshot())

    scenario.experiment.run_once(scenario.config, seed, observer=planner_input)
    n = len(scenario.config.uavs)
    none = np.full((n, 2, 2), np.nan)
    return {
        "uav_states": np.stack([s.uav_states for s in snaps]),
        "target_mean": np.stack([s.target_mean for s in snaps]),
        "target_cov": np.stack([s.target_cov for s in snaps]),
        "measurement_cov": np.stack(
            [none if s.measurement_cov is None else s.measurement_cov for s in snaps]
        ),
    }


def traced(solver: str) -> bool:
    """Whether ``solver`` can record its iterates (``trace`` option); the others' anytime curves
    have two points, their start and their final plan."""
    return "trace" in SOLVERS[solver][1].model_fields


def replay_shapes(steps: int) -> dict:
    """The arrays of one replayed run: the planner's per-step records, each step's status (index in
    :data:`nmpc.solution.STATUSES`), the cost of straight flight, and the solve's trace (padded)."""
    P = anytime.TRACE_POINTS
    shapes = {k: (steps,) for k in PLANNER_KEYS}
    shapes.update(status=(steps,), cost_straight=(steps,))
    shapes.update({f"trace_{k}": (steps, P) for k in ("iterations", "seconds", "cost")})
    return shapes


def replay(settings, recorded: dict) -> dict:
    """Plan from every recorded state in order with a new controller of ``settings`` (warm-started
    from its own previous plan, as in a loop); its per-step records (:func:`replay_shapes`): each
    trace point's cost is the problem cost of its plan projected onto the box, as a solve stopped
    there would return it."""
    controller = make_controller(settings)
    problem = controller.problem
    single = SingleShooting(problem)
    localisation = settings.measurement_noise == "localisation"
    K, P = len(recorded["uav_states"]), anytime.TRACE_POINTS
    out = {k: np.full((K, P), np.nan) for k in ("trace_iterations", "trace_seconds", "trace_cost")}
    status, straight = np.zeros(K), np.zeros(K)
    for k in range(K):
        R = recorded["measurement_cov"][k] if localisation else None
        start = problem.straight_plan()
        if controller.plan is not None and controller.warm_start:
            start = uav.clip_controls(shift_plan(controller.plan), problem.uav)
        controller.step(
            recorded["uav_states"][k],
            recorded["target_mean"][k],
            recorded["target_cov"][k],
            measurement_cov=R,
        )
        p = problem.pack(
            Snapshot(
                recorded["uav_states"][k], recorded["target_mean"][k], recorded["target_cov"][k], None, R
            )
        )
        straight[k] = single.cost(problem.straight_plan(), p)
        sol = controller.last
        status[k] = STATUSES.index(sol.status) if sol is not None else STATUSES.index("failed")
        if sol is not None and sol.trace is not None:
            its, secs, plans = sol.trace.iterations, sol.trace.seconds, sol.trace.plans
        elif sol is not None:  # no trace: the start, and the plan returned when the solve ended
            its, secs, plans = (
                np.array([0, sol.iterations]),
                np.array([0.0, sol.wall_time]),
                [start, sol.plan],
            )
        else:
            its, secs, plans = np.array([0]), np.array([0.0]), [start]
        costs = [single.cost(uav.clip_controls(q, problem.uav), p) for q in plans]
        out["trace_iterations"][k] = anytime.padded(its)
        out["trace_seconds"][k] = anytime.padded(secs)
        out["trace_cost"][k] = anytime.padded(costs)
    return {**planner_records(controller.history), "status": status, "cost_straight": straight, **out}


def run_snapshots(
    name, solvers, out, executor=None, progress=True, overrides=(), labels=None, budget=None, options=None
) -> dict:
    """The snapshot comparison (see the module docstring), every solver traced where it can be
    (:mod:`scenarios.anytime`)."""
    t0 = time.perf_counter()
    budget = budget or {}
    ref = load(name, overrides, labels)
    _planned(ref)
    scenarios = solver_scenarios(name, solvers, overrides, labels, budget, trace=True, options=options)
    out = prepare_output(out, runs=False)
    runs, base = ref.config.monte_carlo.runs, ref.config.monte_carlo.seed
    shapes = record_shapes(ref)
    rec_dir = make_folder(out / "snapshots" / "recorded")
    record_tasks = []
    for r in range(runs):
        meta = {
            "fingerprint": ref.fingerprint(),
            "run": r,
            "seed": run_seed(base, r),
            "accepts": ref.fingerprints(),
        }
        label = f"recording run {r} (seed {meta['seed']}) of {ref.name} under {ref.config.planner.solver}"
        record_tasks.append(
            Task(rec_dir / f"run-{r:05d}.npz", meta, shapes, record, (ref, meta["seed"]), label)
        )
    recorded = compute(record_tasks, executor, progress, f"{name}: recording")
    K = ref.config.time.steps
    replay_tasks, owner = [], []
    for sc, s in zip(scenarios, solvers, strict=True):
        folder = make_folder(out / "snapshots" / s)
        pairs = tuple(f"{a}:{b}" for a in sc.fingerprints() for b in ref.fingerprints())
        for r in range(runs):
            meta = {"fingerprint": pairs[0], "run": r, "seed": run_seed(base, r), "accepts": pairs}
            task = Task(
                folder / f"run-{r:05d}.npz",
                meta,
                replay_shapes(K),
                replay,
                (sc.config.planner, recorded[r]),
                f"replay of run {r} through {s}",
            )
            replay_tasks.append(task)
            owner.append((s, r))
    done = compute(replay_tasks, executor, progress, f"{name}: replaying")
    views = {s: [done[i] for i, (s2, _) in enumerate(owner) if s2 == s] for s in solvers}
    cost = np.stack([np.concatenate([v["cost"] for v in views[s]]) for s in solvers])  # (solvers, steps)
    finite = np.where(np.isfinite(cost), cost, np.inf)
    best = finite.min(axis=0)
    above = cost - best  # NaN where a solver failed; inf-free where any solver succeeded
    common = np.all(np.isfinite(cost), axis=0)
    rows = []
    for i, s in enumerate(solvers):
        row = {"solver": s, "runs": runs, **planner_summary(views[s])}
        # the mean cost over the states every solver solved: means over different states differ
        row["cost_mean"] = float(cost[i][common].mean()) if common.any() else math.nan
        row["states_solved_by_all"] = int(common.sum())
        gap = above[i][np.isfinite(above[i])]
        row["cost_above_best_median"] = float(np.median(gap)) if gap.size else math.nan
        row["cost_above_best_p90"] = float(np.percentile(gap, 90)) if gap.size else math.nan
        row["share_at_best"] = float(np.mean(np.isfinite(above[i]) & (above[i] <= AT_BEST)))
        codes = np.concatenate([v["status"] for v in views[s]]).astype(int)
        for stop in ("max_iter", "max_time", "safety_limit"):
            row[f"stopped_{stop}"] = int(np.sum(codes == STATUSES.index(stop)))
        rows.append(row)
    times = ref.config.time.times[:K]
    labels_ = np.concatenate(
        [anytime.windows(times, ref.config.metrics.transient_s, ref.config.target.turns)] * runs
    )
    traces = {
        s: {
            "seconds": np.concatenate([v["trace_seconds"] for v in views[s]]),
            "iterations": np.concatenate([v["trace_iterations"] for v in views[s]]),
            "cost": np.concatenate([v["trace_cost"] for v in views[s]]),
            "straight": np.concatenate([v["cost_straight"] for v in views[s]]),
        }
        for s in solvers
    }
    reference = "ipopt" if "ipopt" in solvers else None
    any_ = anytime.summarise(traces, labels_, reference)
    table = _snapshot_table(rows, ref) + "\n\n" + _shares_table(any_, solvers)
    text = _report(ref, rows, "snapshots", table, time.perf_counter() - t0, budget)
    folder = make_folder(out / "figures")
    solve_ms = {s: np.concatenate([v["solve_ms"] for v in views[s]]) for s in solvers}
    title = f"{ref.name}: the same {above.shape[1]} recorded states through each solver"
    figures = [
        plots.snapshot_cost_figure(
            folder / "snapshots-cost-time.png", solve_ms, {s: above[i] for i, s in enumerate(solvers)}, title
        ),
        plots.solve_time_ecdf_figure(
            folder / "compare-solve-time.png", solve_ms, f"{ref.name}: solve times on the recorded states"
        ),
        plots.anytime_figure(folder / "anytime-time.png", any_["curves"], "time_s", title),
        plots.anytime_figure(folder / "anytime-iterations.png", any_["curves"], "iterations", title),
        plots.profile_figure(folder / "performance-profiles.png", any_["profiles"], title),
    ]
    for key in ("curves", "shares", "profiles"):
        text_ = csv_text(any_[key])
        atomic_write(out / f"anytime-{key}.csv", lambda f, t=text_: f.write(t.encode()))
    _write(out, ref, rows, text, "snapshots", solvers, time.perf_counter() - t0, budget, any_["shares"])
    return {"rows": rows, "figures": figures, "table": text, "anytime": any_}


def shares_table(shares: list[dict]) -> str:
    """The share of the reference's gain over straight flight at each budget, per window (the
    ``budget_shares`` of ``compare.json``)."""
    head = ("solver", "window", "states", *[f"at {b * 1e3:g} ms" for b in anytime.BUDGETS_S])
    body = [
        (
            r["solver"],
            r["window"],
            str(r["states"]),
            *[percent(r[f"share_at_{b:g}s"]) for b in anytime.BUDGETS_S],
        )
        for r in shares
    ]
    return markdown_table(head, body)


def _shares_table(any_: dict, solvers) -> str:
    return (
        shares_table(any_["shares"])
        + f"\n\nShare of {any_['reference']}'s gain over straight flight, (J_straight - J) / (J_straight - "
        "J_ref), reached within each wall-time budget (median over the window's states): a solve stopped "
        "at the budget returns its last iterate, or its start (its warm start) if it reached none. Windows: "
        "start (before the transient's end), spreading (before the first turn), turns, steady (after the "
        "first turn)."
    )


def percent(v, spec: str = ".1f") -> str:
    """A share ``v`` in per cent, or "n/a" (as :func:`number`)."""
    return "n/a" if v is None or not math.isfinite(v) else f"{100 * v:{spec}} %"


def _loops(n: int) -> str:
    return "1 closed loop" if n == 1 else f"{n} closed loops"


def snapshot_table(rows: list[dict]) -> str:
    """The snapshot comparison's table (the rows of ``compare.json``)."""
    head = (
        "solver",
        "solve ms, median",
        "p95",
        "iterations, median",
        "failures",
        "fallbacks",
        "cost above the best, median",
        "p90",
        "share at the best",
        "mean cost J",
        "max violation",
        "budget stops: iterations / time / safety",
    )
    body = [
        (
            r["solver"],
            number(r["solve_ms_median"], ".2f"),
            number(r["solve_ms_p95"], ".2f"),
            f"{r['iterations_median']:g}",
            str(r["failures"]),
            str(r["fallbacks"]),
            number(r["cost_above_best_median"], ".3g"),
            number(r["cost_above_best_p90"], ".3g"),
            percent(r["share_at_best"], ".0f"),
            number(r["cost_mean"], ".4f"),
            number(r["violation_max"], ".2g"),
            f"{r['stopped_max_iter']} / {r['stopped_max_time']} / {r['stopped_safety_limit']}",
        )
        for r in rows
    ]
    return markdown_table(head, body)


def _snapshot_table(rows: list[dict], ref: Scenario) -> str:
    return (
        snapshot_table(rows)
        + f"\n\nEvery solver planned from the same {rows[0]['steps']} states, recorded in "
        f"{_loops(rows[0]['runs'])} steered by {ref.config.planner.solver}, each warm-started from "
        "its own previous plan. Cost above the best: J minus the lowest J any solver reached at the same "
        f"state (log det units); at the best: within 1e-6 of it; mean cost: over the "
        f"{rows[0]['states_solved_by_all']} states every solver solved."
    )


# ---- outputs -------------------------------------------------------------------------------------
def _report(sc: Scenario, rows, mode: str, table: str, wall: float, budget: dict) -> str:
    cfg = sc.config
    others = ", ".join(f"`{o}`" for o in sc.overrides if not o.startswith("planner.solver=")) or "none"
    return "\n".join(
        [
            f"# {sc.name}: solver comparison ({mode}), {cfg.monte_carlo.runs} runs, "
            f"seed {cfg.monte_carlo.seed}",
            "",
            sc.description,
            "",
            f"- solvers: {', '.join(r['solver'] for r in rows)}; overrides: {others}",
            f"- {cfg.time.duration:g} s at dt = {cfg.time.dt:g} s per run; N_p = {cfg.planner.horizon}",
            f"- budget: {budget_text(budget, len(cfg.uavs))}",
            f"- {provenance.code_line()}; {provenance.now()}, wall time {wall:.1f} s",
            "",
            table,
            "",
        ]
    )


def _write(
    out: Path,
    sc: Scenario,
    rows: list[dict],
    text: str,
    mode: str,
    solvers,
    wall: float,
    budget: dict,
    shares=None,
) -> None:
    atomic_write(out / "compare.md", lambda f: f.write(text.encode()))
    table = csv_text(rows)
    atomic_write(out / "compare.csv", lambda f: f.write(table.encode()))
    record = provenance_record(sc, resumed=0, wall=wall)
    record.pop("runs_resumed")
    record.update({"mode": mode, "solvers": list(solvers), "budget": budget})
    body = {"compare": record, "rows": rows, **({"budget_shares": shares} if shares is not None else {})}
    doc = json.dumps(json_ready(body), indent=2, allow_nan=False) + "\n"
    atomic_write(out / "compare.json", lambda f: f.write(doc.encode()))
