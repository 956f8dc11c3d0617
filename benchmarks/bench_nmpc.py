"""The planner's solvers and the switches of the paper's gradient method, on states that represent planning.

1. **Record** closed loops of the scenario file ``tracking-6.2a`` (the section 6.2(a) geometry, two
   UAVs, N_p = 9, range/bearing fused in the IMM-CIF, ideal localisation), one per *driving* solver:
   IPOPT, SQP, gradient-scaled and the paper's gradient as published, each steering the UAVs itself.
   Kept: the planner's inputs (UAV states, fused estimate and covariance) and the loop's own warm
   start (its previous plan, shifted) in four windows: the start (t = 0, the UAVs turn apart), the
   line-of-sight spreading phase (t = 200 s), the target's first turn (t = 400 s, from 350 s) and
   its second turn with the lines of sight at 90 deg (t = 900 s, from 850 s).
2. **Replay** every window of every loop through every solver row on one core, in the same run. A
   row starts each state from its own usual start: the paper's method from U0 = [v0, 0] x N_p (its
   per-UAV descents see the others' plans as last computed, i.e. its own previous solution), the
   others from their own previous solution shifted (five unrecorded warm-up states precede each
   window that does not begin at t = 0).
3. **Report** per row the median/p95 wall time of the whole ``solve`` call, the median iterations,
   the failures (``success`` false) and the share of IPOPT's cost improvement it reaches, median
   and 10th percentile over the states, both over U0, ``(J_U0 - J) / (J_U0 - J_ipopt)``, and over
   the loop's shifted plan, ``(J_shift - J) / (J_shift - J_ipopt)``, every cost the problem's
   (``SingleShooting.cost_function``), IPOPT's from its own replay of the same states.

Rows: ipopt (and ipopt with JIT), sqp, gradient-scaled, distributed ipopt, and the ``gradient``
solver in its published setting, with each switch of docs/solvers.md flipped alone, and as the
monotone log-det method (``MONOTONE_LOGDET``). The gradient rows use the compiled cost-and-gradient
function when a C compiler is present (``--no-jit`` to switch off). Timings are printed, never
asserted. ``python benchmarks/bench_nmpc.py [--window 20] [--json FILE]``; the horizon-scaling
benchmark, on the same windows, is :mod:`bench_horizon`.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from contextlib import contextmanager

import numpy as np

from nmpc.problem import PlannerConfig, Problem, Snapshot, shift_plan
from nmpc.single_shooting import SingleShooting
from nmpc.solution import WarmStart
from nmpc.solvers import GradientOptions, IpoptOptions, make_solver
from nmpc.solvers.gradient import MONOTONE_LOGDET, SWITCHES
from scenarios import provenance
from scenarios.experiments import tracking
from scenarios.scenario import load

SCENARIO = "tracking-6.2a"
WINDOWS = {"start": 0.0, "spreading": 200.0, "turn 1": 400.0, "turn 2 (90 deg)": 900.0}  # s
DRIVERS = ("ipopt", "sqp", "gradient-scaled", "gradient")
WARMUP = 5
SHARES = ("share_median", "share_p10", "share_shift_median", "share_shift_p10")


@contextmanager
def one_core():
    """Run the block on a single core where the OS allows it, then restore the previous affinity."""
    try:
        before = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {min(before)})
    except (AttributeError, OSError):
        before = None
    try:
        yield
    finally:
        if before is not None:
            os.sched_setaffinity(0, before)


def have_compiler() -> bool:
    return shutil.which(os.environ.get("CC", "gcc")) is not None or shutil.which("cc") is not None


def record(driver: str, window: int, seed: int = 0, jit: bool = False, third_uav: bool = False):
    """The scenario's closed loop steered by ``driver``; returns the planner settings and per window
    ``[(Snapshot, shifted loop plan)]`` of ``WARMUP + window`` consecutive steps (``window`` at t = 0),
    and the run's fallback count and wall time. ``third_uav``: a third UAV starts between the two."""
    overrides = [f'planner.solver="{driver}"']
    if jit and driver in ("ipopt", "gradient"):
        overrides.append("planner.options.jit=true")
    cfg = load(SCENARIO, overrides).config
    if third_uav:
        a, b = cfg.uavs[0], cfg.uavs[1]
        mid = [(x + y) / 2 for x, y in zip(a.start, b.start, strict=True)]
        uavs = [*cfg.uavs, a.replace(name="UAV3", start=mid)]
        cfg = cfg.replace(uavs=uavs, planner=cfg.planner.replace(n_uav=len(uavs)))
    T = cfg.time.dt
    starts = {name: int(round(t / T)) for name, t in WINDOWS.items()}
    last = max(starts.values()) + window
    cfg = cfg.replace(time=cfg.time.replace(duration=last * T), metrics=cfg.metrics.replace(transient_s=0))
    keep = {k for s in starts.values() for k in range(max(0, s - WARMUP), s + window)}
    kept = {}

    previous = [None]  # the plan the loop applied at the step before

    def on_step(step):
        if step.k in keep:
            shifted = None if previous[0] is None else shift_plan(previous[0])
            kept[step.k] = (step.snapshot(), shifted)
        previous[0] = None if step.plan is None else step.plan.plans[0]

    t0 = time.perf_counter()
    out = tracking.run_once(cfg, seed, observer=on_step)
    wall = time.perf_counter() - t0
    windows = {name: [kept[k] for k in range(max(0, s - WARMUP), s + window)] for name, s in starts.items()}
    return cfg.planner, windows, int(out["fallback"].sum()), wall


def replay(solver, states):
    """Solve the states in order, each from the solver's own previous solution (shifted)."""
    out, prev = [], None
    for snap, _ in states:
        warm = WarmStart.from_solution(prev) if (prev is not None and prev.success) else None
        t0 = time.perf_counter()
        sol = solver.solve(snap, warm)
        out.append((time.perf_counter() - t0, sol))
        prev = sol
    return out


def rows_for(cfg: PlannerConfig, jit: bool, max_iter=2000, settings=None, max_time=None):
    """``[(solver, setting, planner config, solver name, options)]`` in table order, IPOPT first;
    ``max_iter``: the gradient rows' budget per descent (``"unlimited"``: the paper's rule alone);
    ``settings``: the gradient rows to keep, by setting (``"published"``, ``"costate=exact"``, ...;
    None: all)."""
    gjit = {"max_iter": max_iter, "max_time": max_time} | ({"jit": True} if jit else {})
    rows = [("ipopt", "default", cfg, "ipopt", None)]
    if jit:
        rows.append(("ipopt", "jit", cfg, "ipopt", IpoptOptions(jit=True)))
    rows += [
        ("sqp", "default", cfg, "sqp", None),
        ("gradient-scaled", "default", cfg, "gradient-scaled", None),
        ("distributed ipopt", "default", cfg.replace(mode="distributed"), "ipopt", None),
        ("gradient", "published", cfg, "gradient", GradientOptions(**gjit)),
    ]
    for name, (_, alt) in SWITCHES.items():
        opts = GradientOptions(**{name: alt}, **gjit)
        rows.append(("gradient", opts.setting(), cfg, "gradient", opts))
    rows.append(("gradient", "monotone log-det", cfg, "gradient", GradientOptions(**MONOTONE_LOGDET, **gjit)))
    if settings is not None:
        unknown = set(settings) - {r[1] for r in rows if r[0] == "gradient"}
        if unknown:
            raise SystemExit(f"--gradient-rows: no such setting {sorted(unknown)}")
        rows = [r for r in rows if r[0] != "gradient" or r[1] in settings]
    return rows


def _share(J_ref, J_ipopt, J):
    gain = J_ref - J_ipopt
    ok = gain > 1e-9 * np.abs(J_ref)
    return (J_ref - J)[ok] / gain[ok]


def summarise(results, reference, J_U0, J_shift, windows):
    """Per row the table's statistics over every replayed state (warm-up excluded); ``windows`` names
    each state's window (for the per-window median share over U0)."""
    J_ipopt = np.array([sol.cost for _, sol in results[reference]])
    windows = np.asarray(windows)
    rows = []
    for (solver, setting), res in results.items():
        t = np.array([dt for dt, _ in res]) * 1e3
        it = np.array([sol.iterations for _, sol in res])
        J = np.array([sol.cost for _, sol in res])
        s0, s1 = _share(J_U0, J_ipopt, J), _share(J_shift, J_ipopt, J)
        rows.append(
            {
                "solver": solver,
                "setting": setting,
                "median_ms": float(np.median(t)),
                "p95_ms": float(np.percentile(t, 95)),
                "iterations_median": float(np.median(it)),
                "share_median": float(np.median(s0)) if s0.size else float("nan"),
                "share_p10": float(np.percentile(s0, 10)) if s0.size else float("nan"),
                "share_shift_median": float(np.median(s1)) if s1.size else float("nan"),
                "share_shift_p10": float(np.percentile(s1, 10)) if s1.size else float("nan"),
                "failures": int(sum(not sol.success for _, sol in res)),
                "stopped_by_budget": int(sum(sol.status in ("max_iter", "max_time") for _, sol in res)),
                "safety_limit_hits": int(sum(sol.status == "safety_limit" for _, sol in res)),
                "states": len(res),
                "share_median_by_window": {
                    w: float(np.median(_share(J_U0[m], J_ipopt[m], J[m]))) if m.any() else float("nan")
                    for w in WINDOWS
                    for m in [windows == w]
                },
            }
        )
    return rows


def print_table(rows, n_u0, n_shift):
    head = ("med ms", "p95 ms", "med it", "fail", "budget", "U0 med", "U0 p10", "shift med", "shift p10")
    print("  " + f"{'solver':<18}{'setting':<22}" + "".join(f"{h:>10}" for h in head))
    for r in rows:
        cells = (
            f"{r['median_ms']:.2f}",
            f"{r['p95_ms']:.2f}",
            f"{r['iterations_median']:.0f}",
            f"{r['failures']:d}",
            f"{r['stopped_by_budget'] + r['safety_limit_hits']:d}",
            *(f"{100 * r[k]:.1f}%" for k in SHARES),
        )
        print("  " + f"{r['solver']:<18}{r['setting']:<22}" + "".join(f"{c:>10}" for c in cells))
    print(
        f"  (share of IPOPT's improvement over U0 on {n_u0} states, over the loop's shifted plan on "
        f"{n_shift} states where IPOPT improves on it; budget: the states a budget or the safety "
        "limit stopped)"
    )


def print_windows(rows):
    print("\n  median share of IPOPT's improvement over U0, by window")
    print("  " + f"{'solver':<18}{'setting':<22}" + "".join(f"{w:>17}" for w in WINDOWS))
    for r in rows:
        cells = (f"{100 * r['share_median_by_window'][w]:.1f}%" for w in WINDOWS)
        print("  " + f"{r['solver']:<18}{r['setting']:<22}" + "".join(f"{c:>17}" for c in cells))


def first_steps(cfg, measured, settings):
    """Per window and gradient setting: the median over its states of the first step the method
    takes from U0, ``Delta0 max |dH/du_v|`` (m/s) and ``Delta0 max |dH/du_omega|`` (rad/s), of the
    first UAV's descent (the scale the fixed step Delta0 meets)."""
    out = {}
    for label, opts in settings:
        solver = make_solver(cfg, "gradient", opts)
        f = solver.descents[0]
        for w in WINDOWS:
            steps = []
            for s in (s for s in measured if s[1] == w):
                snap = Snapshot(s[3].uav_states, s[3].target_mean, s[3].target_cov, s[4])
                _, g = f(f.problem.straight_plan().ravel(), f.problem.pack(snap))
                g = np.abs(g.reshape(-1, 2)) * opts.step0
                steps.append(g.max(axis=0))
            out[(label, w)] = np.median(steps, axis=0)
    print("\n  first step from U0, Delta0 max|dH/du| (speed m/s, turn rate rad/s), median by window")
    print("  " + f"{'setting':<22}" + "".join(f"{w:>26}" for w in WINDOWS))
    for label, _ in settings:
        cells = (f"{out[(label, w)][0]:.2g} / {out[(label, w)][1]:.2g}" for w in WINDOWS)
        print("  " + f"{label:<22}" + "".join(f"{c:>26}" for c in cells))
    return {f"{label} | {w}": v.tolist() for (label, w), v in out.items()}


def main(
    window: int = 20,
    seed: int = 0,
    jit: bool | None = None,
    drivers=DRIVERS,
    json_path=None,
    max_iter=2000,
    settings=None,
    max_time=None,
):
    """Record the driving loops, replay their windows through every row, print (and write) the table."""
    jit = have_compiler() if jit is None else jit
    with one_core():
        return _main(window, seed, jit, drivers, json_path, max_iter, settings, max_time)


def _main(window, seed, jit, drivers, json_path, max_iter=2000, settings=None, max_time=None):
    cfg = None
    states = []  # (driver, window name, index in window, snapshot, shifted plan), warm-ups flagged
    for driver in drivers:
        cfg, windows, fallbacks, wall = record(driver, window, seed, jit)
        print(f"  recorded the {driver} loop ({wall:.0f} s, {fallbacks} fallbacks)")
        for name, items in windows.items():
            n_warm = len(items) - window
            states += [(driver, name, i - n_warm, *item) for i, item in enumerate(items)]
    cfg = PlannerConfig.model_validate(cfg.model_dump(include=set(PlannerConfig.model_fields)))
    print(
        f"\nNMPC solvers on {SCENARIO}: 2 UAVs, N_p = {cfg.horizon}, criterion {cfg.criterion}; "
        f"loops driven by {', '.join(drivers)}; windows of {window} steps at "
        + ", ".join(f"{n} ({t:g} s)" for n, t in WINDOWS.items())
        + f"; {len(drivers) * len(WINDOWS) * window} states; one core"
        + ("; gradient rows compiled" if jit else "")
        + f"; gradient budget {max_iter} iterations per descent"
        + ("" if max_time is None else f" and {max_time * 1e3:g} ms per solve")
    )
    results = {}
    for solver_name, setting, c, name, opts in rows_for(cfg, jit, max_iter, settings, max_time):
        t0 = time.perf_counter()
        solver = make_solver(c, name, opts)
        build = time.perf_counter() - t0
        res = []
        for driver in drivers:
            for wname in WINDOWS:
                seq = [(s[3], s[4]) for s in states if s[0] == driver and s[1] == wname]
                marks = [s[2] for s in states if s[0] == driver and s[1] == wname]
                res += [r for r, i in zip(replay(solver, seq), marks, strict=True) if i >= 0]
        results[(solver_name, setting)] = res
        took = time.perf_counter() - t0
        print(f"  {solver_name} {setting}: built in {build:.1f} s, replayed in {took:.0f} s")
    measured = [s for s in states if s[2] >= 0]
    pb = Problem(cfg)
    ss = SingleShooting(pb)
    J_U0 = np.array([ss.cost(pb.straight_plan(), pb.pack(s[3])) for s in measured])
    J_shift = np.array(
        [ss.cost(s[4] if s[4] is not None else pb.straight_plan(), pb.pack(s[3])) for s in measured]
    )
    rows = summarise(results, ("ipopt", "default"), J_U0, J_shift, [s[1] for s in measured])
    J_ipopt = np.array([sol.cost for _, sol in results[("ipopt", "default")]])
    n0, n1 = (int(np.sum(J - J_ipopt > 1e-9 * np.abs(J))) for J in (J_U0, J_shift))
    print_table(rows, n0, n1)
    print_windows(rows)
    steps = first_steps(
        cfg,
        measured,
        [
            ("published", GradientOptions()),
            ("criterion=logdet", GradientOptions(criterion="logdet")),
            ("model=cv6", GradientOptions(model="cv6")),
            ("monotone log-det", GradientOptions(**MONOTONE_LOGDET)),
        ],
    )
    if json_path:
        with open(json_path, "w") as f:
            stamp = {
                "command": "python benchmarks/bench_nmpc.py " + " ".join(sys.argv[1:]),
                "git": provenance.git_revision(),
                "versions": provenance.versions(),
                "date": provenance.now(),
            }
            body = {
                "rows": rows,
                "first_steps": steps,
                "gradient_max_iter": max_iter,
                "gradient_max_time_s": max_time,
                "provenance": stamp,
            }
            json.dump(body, f, indent=1)
        print(f"  wrote {json_path}")
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window", type=int, default=20, help="replayed steps per window (default 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--drivers", nargs="+", default=list(DRIVERS), choices=DRIVERS)
    ap.add_argument("--no-jit", action="store_true", help="no compiled functions (IPOPT row, gradient rows)")
    ap.add_argument("--json", metavar="FILE", help="also write the table as JSON")
    ap.add_argument(
        "--gradient-rows",
        metavar="SETTING,...",
        help="only these gradient rows, by setting: published, criterion=logdet, costate=exact, ... "
        "(default: all; with --gradient-max-iter unlimited a row can take hours)",
    )
    ap.add_argument(
        "--gradient-max-iter",
        default="2000",
        help="the gradient rows' iteration budget per descent (default 2000; unlimited: the paper's rule "
        "Delta <= eps alone, with the safety limit of 10^6, reported)",
    )
    ap.add_argument(
        "--gradient-max-time",
        type=float,
        metavar="SECONDS",
        help="the gradient rows' wall-time budget per solve, shared by the per-UAV descents (default none)",
    )
    a = ap.parse_args()
    budget = "unlimited" if a.gradient_max_iter == "unlimited" else int(a.gradient_max_iter)
    rows = None if a.gradient_rows is None else [r.strip() for r in a.gradient_rows.split(",")]
    if a.gradient_max_time is not None and not a.gradient_max_time > 0:
        ap.error(f"--gradient-max-time {a.gradient_max_time}: must be a positive time in seconds")
    jit = False if a.no_jit else None
    main(a.window, a.seed, jit, tuple(a.drivers), a.json, budget, rows, a.gradient_max_time)
