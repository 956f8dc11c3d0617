"""The closed loop's Monte Carlo: what a run-step costs, stage by stage, when R runs advance together.

1. **Stages** (the default): one batch of R runs of ``paper-6.2a`` (``--duration`` s, default 150)
   for R in ``--batches`` (1, 8, 32, 100) and each of ``--solvers`` (codegen, ipopt), on one core;
   the wall time and the milliseconds per run-step of every stage of the loop
   (:data:`scenarios.experiments.loop.STAGES`). Solvers are built (and cached) before the clock
   starts.
2. **Filters** (``--compare-bias``): the same for ``filter.bias`` = white, consider and estimate
   (the ``sqp`` planner, so that the planner's share does not hide the filters'), with each stage's
   ratio to white, all measured in that one invocation; ``--compare-noise-point`` the same for
   ``noise_point`` = measurements and prediction.
3. **Goals** (``--goals``): the Monte Carlos the toolkit is judged by, timed end to end on
   ``--workers`` processes: 200 runs of paper-6.2a with the generated planner and with IPOPT (JIT),
   ``make demo``'s runs, and the horizon sweep of docs/sweeps.md (8 runs at N_p = 5 ... 17), each
   into a fresh folder.

``--json FILE`` writes the rows ``{solver, batch, runs, wall_s, ms_per_run_step, ...}``. Printed,
never asserted. ``python benchmarks/bench_closed_loop.py [--goals] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench_nmpc import one_core  # noqa: E402

from scenarios.experiments.loop import STAGES  # noqa: E402
from scenarios.runner import run_seed  # noqa: E402
from scenarios.scenario import load  # noqa: E402

SOLVERS = ("codegen", "ipopt")
BATCHES = (1, 8, 32, 100)


def _scenario(name, solver, duration=None, extra=()):
    overrides = [f'planner.solver="{solver}"', *extra]
    if duration is not None:
        overrides += [f"time.duration={duration}", f"metrics.transient_s={min(100.0, duration / 2)}"]
    return load(name, overrides)


def stages(scenario="paper-6.2a", solvers=SOLVERS, batches=BATCHES, duration=150.0, extra=()) -> list[dict]:
    """One batch per (solver, R) on one core: wall time and ms per run-step of every stage."""
    rows = []
    for solver in solvers:
        sc = _scenario(scenario, solver, duration, extra)
        cfg = sc.config
        steps = cfg.time.steps + 1
        sc.experiment.run_batch(_scenario(scenario, solver, 1.0, extra).config, [0])  # build the solver
        for R in batches:
            seconds = dict.fromkeys(STAGES, 0.0)

            def add(step, seconds=seconds):
                for stage, s in step.seconds.items():
                    seconds[stage] += s

            with one_core():
                t0 = time.perf_counter()
                sc.experiment.run_batch(cfg, [run_seed(cfg.monte_carlo.seed, r) for r in range(R)], add)
                wall = time.perf_counter() - t0
            per = {k: 1e3 * v / (steps * R) for k, v in seconds.items()}
            per["the rest"] = 1e3 * (wall - sum(seconds.values())) / (steps * R)
            rows.append(
                {
                    "solver": solver,
                    "overrides": list(extra),
                    "batch": R,
                    "runs": R,
                    "steps": steps,
                    "wall_s": wall,
                    "ms_per_run_step": 1e3 * wall / (steps * R),
                    "stages_ms_per_run_step": per,
                }
            )
            print(f"  {solver:<8} R = {R:<4} {wall:8.1f} s  {1e3 * wall / (steps * R):7.3f} ms per run-step")
    return rows


def print_stages(rows) -> None:
    names = [*STAGES, "the rest"]
    print(f"\nms per run-step by stage (one core; {rows[0]['steps']} steps per run)")
    print(f"  {'solver':<9}{'R':>5}" + "".join(f"{n:>15}" for n in names) + f"{'total':>10}")
    for r in rows:
        cells = "".join(f"{r['stages_ms_per_run_step'][n]:>15.3f}" for n in names)
        print(f"  {r['solver']:<9}{r['batch']:>5}{cells}{r['ms_per_run_step']:>10.3f}")


def compare(key, values, scenario="paper-6.2a", batches=(8,), duration=300.0, solver="sqp"):
    """Per-stage ms per run-step for every value of the scenario ``key`` (the ``sqp`` planner, so
    that the planner's share does not hide the others'), with ratios to the first value, all
    measured in this one invocation."""
    rows = {v: stages(scenario, [solver], batches, duration, [f'{key}="{v}"']) for v in values}
    names = [*STAGES, "the rest", "total"]
    for i, R in enumerate(batches):
        print(f"\n{key} comparison, {scenario}, R = {R}: ms per run-step (ratio to {values[0]})")
        print(f"  {'stage':<16}" + "".join(f"{v:>22}" for v in values))
        for n in names:
            cells = []
            for v in values:
                r = rows[v][i]
                ms = r["ms_per_run_step"] if n == "total" else r["stages_ms_per_run_step"][n]
                base = rows[values[0]][i]
                b = base["ms_per_run_step"] if n == "total" else base["stages_ms_per_run_step"][n]
                cells.append(f"{ms:>13.3f} {f'({ms / b:.2f}x)' if b > 0 else '':>8}")
            print(f"  {n:<16}" + "".join(cells))
    return [r for v in values for r in rows[v]]


def compare_bias(
    scenario="paper-6.2a", batches=(8,), duration=300.0, modes=("white", "consider", "estimate")
):
    """:func:`compare` over ``filter.bias``."""
    return compare("filter.bias", modes, scenario, batches, duration)


def compare_noise_point(scenario="paper-6.2a", batches=(8,), duration=300.0):
    """:func:`compare` over ``noise_point``: the localisation's noise at the measurements or at the
    receiving filters' predictions (one more evaluation per receiving filter)."""
    return compare("noise_point", ("measurements", "prediction"), scenario, batches, duration)


def _timed_run(name, overrides, runs, workers, batch=None) -> dict:
    """One Monte Carlo into a fresh folder; its wall time, and the runs' compute time."""
    from scenarios.executors import make_executor
    from scenarios.runner import run_scenario

    sc = load(name, [*overrides, f"monte_carlo.runs={runs}"])
    folder = Path(tempfile.mkdtemp(prefix="bench-closed-loop-"))
    try:
        t0 = time.perf_counter()
        with make_executor(workers, batch=batch) as ex:
            summary = run_scenario(sc, folder, ex, progress=False)
        wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    steps = sc.config.time.steps + 1
    compute = summary["provenance"]["compute_time_s"]
    return {
        "runs": runs,
        "wall_s": wall,
        "compute_s": compute,
        "ms_per_run_step": 1e3 * compute / (runs * steps),
        "solve_ms_median": summary["planner"]["solve_ms_median"],
    }


def goals(workers=2, skip_ipopt_200=False) -> list[dict]:
    """The Monte Carlos of the goals, end to end on ``workers`` processes (``skip_ipopt_200``: leave
    out the 200 IPOPT runs, e.g. when ``cooptrack reproduce tracking`` measures them)."""
    from nmpc.solvers import make_solver
    from scenarios.sweep import run_sweep

    rows = []
    cache = Path(tempfile.mkdtemp(prefix="bench-codegen-cache-"))  # the build is counted, once
    codegen = ['planner.solver="codegen"', f'planner.options.build_dir="{cache}"']
    t0 = time.perf_counter()
    make_solver(load("paper-6.2a", codegen).config.planner)
    build_s = time.perf_counter() - t0
    rows.append({"goal": "build of paper-6.2a's generated planner", "solver": "codegen", "wall_s": build_s})
    print(f"  build of paper-6.2a's generated planner (generate and compile): {build_s:.1f} s")
    cases = [
        ("200 runs of paper-6.2a, generated planner", "codegen", codegen, 200),
        ("200 runs of paper-6.2a, IPOPT (JIT)", "ipopt", ["planner.options.jit=true"], 200),
        ("make demo: 6 runs of paper-6.2a, IPOPT", "ipopt", [], 6),
    ]
    if skip_ipopt_200:
        cases.pop(1)
    for label, solver, overrides, runs in cases:
        r = _timed_run("paper-6.2a", overrides, runs, workers)
        rows.append({"goal": label, "solver": solver, "batch": "auto", **r})
        print(f"  {label}: {r['wall_s'] / 60:.1f} min wall, {r['ms_per_run_step']:.2f} ms per run-step")
    folder = Path(tempfile.mkdtemp(prefix="bench-closed-loop-sweep-"))
    try:
        from scenarios.executors import make_executor

        t0 = time.perf_counter()
        with make_executor(workers) as ex:
            grid = {"planner.horizon": [str(h) for h in (5, 7, 9, 11, 13, 15, 17)]}
            run_sweep("paper-6.2a", grid, folder, ex, False, False, ["monte_carlo.runs=8"])
        wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(folder, ignore_errors=True)
        shutil.rmtree(cache, ignore_errors=True)
    label = "horizon sweep of paper-6.2a, 7 points x 8 runs, IPOPT"
    rows.append({"goal": label, "solver": "ipopt", "batch": "auto", "runs": 56, "wall_s": wall})
    print(f"  {label}: {wall / 60:.1f} min wall")
    return rows


def main(goals_too=False, json_path=None, **kw) -> list[dict]:
    print("closed loop, one batch of R runs stepped together (paper-6.2a)")
    rows = stages(**kw)
    print_stages(rows)
    if goals_too:
        print("\ngoals, end to end on 2 workers")
        rows += goals()
    if json_path:
        Path(json_path).write_text(json.dumps(rows, indent=1) + "\n")
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-6.2a")
    ap.add_argument("--duration", type=float, default=150.0, help="seconds simulated per run (stages)")
    ap.add_argument("--batches", default=",".join(map(str, BATCHES)), help="R values, comma-separated")
    ap.add_argument("--solvers", default=",".join(SOLVERS))
    ap.add_argument("--goals", action="store_true", help="also time the Monte Carlos of the goals (~1 h)")
    ap.add_argument("--compare-bias", action="store_true", help="white vs consider vs estimate filters")
    ap.add_argument(
        "--compare-noise-point",
        action="store_true",
        help="the localisation's noise at the measurements vs the prediction",
    )
    ap.add_argument("--no-stages", action="store_true", help="only the goals")
    ap.add_argument("--skip-ipopt-200", action="store_true", help="goals without the 200 IPOPT runs")
    ap.add_argument("--json", dest="json_path", metavar="FILE")
    a = ap.parse_args()
    if a.compare_bias or a.compare_noise_point:
        run = compare_bias if a.compare_bias else compare_noise_point
        rows = run(a.scenario, [int(b) for b in a.batches.split(",")], a.duration)
        if a.json_path:
            Path(a.json_path).write_text(json.dumps(rows, indent=1) + "\n")
    elif a.no_stages:
        rows = goals(skip_ipopt_200=a.skip_ipopt_200)
        if a.json_path:
            Path(a.json_path).write_text(json.dumps(rows, indent=1) + "\n")
    else:
        main(
            a.goals,
            a.json_path,
            scenario=a.scenario,
            solvers=a.solvers.split(","),
            batches=[int(b) for b in a.batches.split(",")],
            duration=a.duration,
        )
