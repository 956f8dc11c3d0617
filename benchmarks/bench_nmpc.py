"""The planner's solvers on recorded states of the paper's section 6.2(a) geometry (2 UAVs, N_p = 9).

1. **Record**: the closed loop of the scenario file ``tracking-6.2a`` from t = 0 — the section 6.2
   target (from (95, 95) km at (10, 10) m/s), UAV1 at (16.2, 11.7) km and UAV2 at (11.7, 16.2) km
   heading at the target's start, range/bearing (5 m, 0.2 deg) fused in the IMM-CIF, its IPOPT
   planner in the loop — storing every step's UAV states, fused estimate and covariance.
2. **Replay** the same recorded states through each solver in turn, each warm-started from its own
   previous solution shifted by one step (what the controller does), on one core, in the same run.
   Reported per solver: median/p95 wall time of the whole ``solve`` call, median/p95 iterations,
   failures (``success`` false), and the share of IPOPT's cost improvement over straight flight
   ``(J_straight - J_solver) / (J_straight - J_ipopt)`` it reaches (median and 5th percentile).

Timings are printed, never asserted. ``python benchmarks/bench_nmpc.py --steps 300``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from nmpc.problem import PlannerConfig, Snapshot
from nmpc.single_shooting import SingleShooting
from nmpc.solution import WarmStart
from nmpc.solvers import IpoptOptions, make_solver
from scenarios.experiments import tracking
from scenarios.scenario import load

SCENARIO = "tracking-6.2a"
SOLVER_NAMES = ("ipopt", "sqp", "gradient-scaled", "gradient")


def pin_one_core():
    """Run on a single core where the OS allows it; returns the previous affinity (or None)."""
    try:
        before = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {min(before)})
        return before
    except (AttributeError, OSError):
        return None


def restore_affinity(before):
    if before is not None:
        os.sched_setaffinity(0, before)


def record(steps: int, seed: int = 0):
    """The scenario's closed loop over ``steps`` steps; returns its planner settings, the
    :class:`Snapshot` s the planner was given, and the run's fallback count."""
    cfg = load(SCENARIO).config
    cfg = cfg.replace(
        time=cfg.time.replace(duration=steps * cfg.time.dt), metrics=cfg.metrics.replace(transient_s=0)
    )
    snaps = []

    def keep(k, states, filt):
        if k < steps:  # the planner is called at steps 0 .. steps - 1
            snaps.append(Snapshot(states.copy(), filt.x.copy(), filt.P.copy()))

    out = tracking.run_once(cfg, seed, on_step=keep)
    return cfg.planner, snaps, int(out["fallback"].sum())


def replay(solver, snaps):
    """Solve every snapshot in order, warm-starting from the previous solution (shifted)."""
    out, prev = [], None
    for snap in snaps:
        warm = WarmStart.from_solution(prev) if (prev is not None and prev.success) else None
        t0 = time.perf_counter()
        sol = solver.solve(snap, warm)
        out.append((time.perf_counter() - t0, sol))
        prev = sol
    return out


def summarise(results, snaps, problem):
    """Rows of the table: per solver the timing/iteration statistics and the cost-improvement share."""
    single = SingleShooting(problem)
    J_straight = np.array([single.cost(problem.straight_plan(), problem.pack(s)) for s in snaps])
    J_ipopt = np.array([sol.cost for _, sol in results["ipopt"]])
    gain = J_straight - J_ipopt
    valid = gain > 1e-9 * np.abs(J_straight)
    rows = []
    for name, res in results.items():
        t = np.array([dt for dt, _ in res]) * 1e3
        it = np.array([sol.iterations for _, sol in res])
        fails = sum(not sol.success for _, sol in res)
        J = np.array([sol.cost for _, sol in res])
        share = (J_straight - J)[valid] / gain[valid]
        rows.append(
            {
                "solver": name,
                "median_ms": float(np.median(t)),
                "p95_ms": float(np.percentile(t, 95)),
                "median_it": float(np.median(it)),
                "p95_it": float(np.percentile(it, 95)),
                "failures": int(fails),
                "share_median": float(np.median(share)) if share.size else float("nan"),
                "share_p5": float(np.percentile(share, 5)) if share.size else float("nan"),
                "n": len(res),
            }
        )
    return rows, int(valid.sum())


def print_table(rows, n_valid):
    head = ("solver", "median ms", "p95 ms", "med it", "p95 it", "fail", "share med", "share p5")
    print("  " + f"{head[0]:<20}" + "".join(f"{h:>10}" for h in head[1:]))
    for r in rows:
        cells = (
            f"{r['median_ms']:.2f}",
            f"{r['p95_ms']:.2f}",
            f"{r['median_it']:.0f}",
            f"{r['p95_it']:.0f}",
            f"{r['failures']:d}",
            f"{100 * r['share_median']:.2f}%",
            f"{100 * r['share_p5']:.2f}%",
        )
        print("  " + f"{r['solver']:<20}" + "".join(f"{c:>10}" for c in cells))
    print(f"  (share of IPOPT's improvement over straight flight, over {n_valid} states where it improves)")


def build(cfg: PlannerConfig, solvers, jit: bool, distributed: bool):
    """``[(label, solver)]`` in table order, IPOPT first (the reference)."""
    specs = [("ipopt", cfg, "ipopt", None)]
    if jit:
        specs.append(("ipopt (jit -O1)", cfg, "ipopt", IpoptOptions(jit=True)))
    specs += [(name, cfg, name, None) for name in solvers if name != "ipopt"]
    if distributed:
        specs.append(("distributed ipopt", cfg.replace(mode="distributed"), "ipopt", None))
    built = []
    for label, c, name, opts in specs:
        t0 = time.perf_counter()
        built.append((label, make_solver(c, name, opts)))
        print(f"  built {label} in {time.perf_counter() - t0:.2f} s")
    return built


def main(
    steps: int = 300,
    solvers=SOLVER_NAMES,
    seed: int = 0,
    jit: bool = False,
    distributed: bool = True,
    start: int = 0,
):
    """Record ``start + steps`` closed-loop states, replay the last ``steps`` through every solver."""
    before = pin_one_core()
    try:
        return _main(steps, solvers, seed, jit, distributed, start)
    finally:
        restore_affinity(before)


def _main(steps, solvers, seed, jit, distributed, start):
    t0 = time.perf_counter()
    cfg, snaps, fallbacks = record(start + steps, seed)
    snaps = snaps[start:]
    T = cfg.uav.T_s
    print(
        f"\nNMPC solvers, paper section 6.2(a): 2 UAVs, N_p = {cfg.horizon}, T_s = {T} s, "
        f"criterion {cfg.criterion}; {len(snaps)} recorded states, "
        f"t = {start * T:g}-{(start + steps - 1) * T:g} s "
        f"(closed loop of {SCENARIO} recorded in {time.perf_counter() - t0:.1f} s, "
        f"{fallbacks} fallbacks); one core"
    )
    built = build(cfg, solvers, jit, distributed)
    results = {}
    for label, solver in built:
        replay(solver, snaps[:5])  # warm-up: first calls allocate
        results[label] = replay(solver, snaps)
    rows, n_valid = summarise(results, snaps, built[0][1].problem)
    print_table(rows, n_valid)
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--steps", type=int, default=300, help="recorded states to replay (>= 200 for the report)"
    )
    ap.add_argument("--start", type=int, default=0, help="first replayed step of the recorded closed loop")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--solvers", nargs="+", default=list(SOLVER_NAMES), choices=SOLVER_NAMES)
    ap.add_argument("--jit", action="store_true", help="add IPOPT on compiled NLP functions (cached)")
    ap.add_argument("--no-distributed", action="store_true", help="skip the distributed-mode row")
    a = ap.parse_args()
    main(a.steps, tuple(a.solvers), a.seed, a.jit, not a.no_distributed, a.start)
