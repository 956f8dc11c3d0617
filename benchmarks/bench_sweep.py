"""Throughput of a sweep on each executor, Dask's overhead per task, and what N machines would give.

1. **Runs per minute** of one small sweep (``tracking-6.2a``, N_p = 5 and 9, 60 s = 120 steps per
   run unless ``--duration`` says otherwise) run
   into fresh folders on one process (serial), two processes and a two-worker local Dask cluster;
   with and without starting the pool or the cluster.
2. **Overhead per task**: trivial tasks through each executor (the executor's own cost per task),
   and the client's cost of saving one ``paper-6.2a`` run file (every result is written by the
   client as it arrives).
3. **Scaling**: the measured cost of one ``paper-6.2a`` run on a core and the measured per-task
   costs on the client give the throughput of N machines of W workers, and the size at which the
   client (saving runs, the scheduler's round trip) becomes the limit.

Printed, never asserted. ``python benchmarks/bench_sweep.py [--runs 12] [--duration 60] [--paper-run-s S]``.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from scenarios import runner  # noqa: E402
from scenarios.executors import DaskExecutor, ProcessExecutor, SerialExecutor  # noqa: E402
from scenarios.scenario import load  # noqa: E402
from scenarios.sweep import run_sweep  # noqa: E402

GRID = {"planner.horizon": ["5", "9"]}


def _executors(workers=2):
    yield "serial (1 process)", SerialExecutor
    yield f"process pool ({workers})", lambda: ProcessExecutor(workers)
    yield f"Dask LocalCluster ({workers} x 1 thread)", lambda: DaskExecutor(workers)


def throughput(runs: int, duration: float = 60.0) -> dict:
    """Runs per minute of the same sweep on each executor (fresh output folders)."""
    overrides = [f"time.duration={duration}", "metrics.transient_s=10", f"monte_carlo.runs={runs}"]
    n = runs * len(GRID["planner.horizon"])
    steps = load("tracking-6.2a", overrides).config.time.steps
    print(f"sweep of tracking-6.2a over planner.horizon = 5, 9: {n} runs of {steps} steps")
    print(f"  {'executor':<34}{'wall s':>8}{'runs/min':>10}{'start s':>9}{'runs/min w/o start':>20}")
    out = {}
    for name, make in _executors():
        folder = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
        try:
            t0 = time.perf_counter()
            with make() as ex:
                started = time.perf_counter()
                if isinstance(ex, DaskExecutor):
                    ex._connect()  # the cluster's start, measured apart
                elif isinstance(ex, ProcessExecutor):
                    list(ex.map(abs, range(ex.workers)))  # the pool spawned (kept for the block)
                start = time.perf_counter() - started
                run_sweep("tracking-6.2a", GRID, folder, ex, False, overrides=overrides)
            wall = time.perf_counter() - t0
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        body = wall - start
        out[name] = 60 * n / wall
        print(f"  {name:<34}{wall:>8.1f}{60 * n / wall:>10.1f}{start:>9.1f}{60 * n / body:>20.1f}")
    base = out["serial (1 process)"]
    print("  speed-up over serial: " + ", ".join(f"{k} {v / base:.2f}x" for k, v in out.items()))
    return out


def overhead(tasks: int = 400) -> dict:
    """Seconds per trivial task through each executor (its own cost per task)."""
    print(f"overhead per task: {tasks} trivial tasks through each executor (cluster already running)")
    out = {}
    for name, make in _executors():
        with make() as ex:
            list(ex.map(abs, range(4)))  # warm: the pool or the cluster started
            t0 = time.perf_counter()
            list(ex.map(abs, range(tasks)))
            out[name] = (time.perf_counter() - t0) / tasks
        print(f"  {name:<34}{1e3 * out[name]:>8.3f} ms per task")
    return out


def save_cost(repeats: int = 5) -> tuple[float, float]:
    """The client's seconds to save one ``paper-6.2a`` run file, and its size (MiB)."""
    sc = load("paper-6.2a")
    shapes = sc.experiment.outputs(sc.config)
    rng = np.random.default_rng(0)
    arrays = {k: rng.standard_normal(s) for k, s in shapes.items()}
    folder = Path(tempfile.mkdtemp(prefix="bench-save-"))
    try:
        t0 = time.perf_counter()
        for r in range(repeats):
            runner._save(folder / f"run-{r}.npz", arrays, {"run": r})
        seconds = (time.perf_counter() - t0) / repeats
        size = (folder / "run-0.npz").stat().st_size / 2**20
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    print(f"client: saving one paper-6.2a run file ({size:.1f} MiB) takes {1e3 * seconds:.1f} ms")
    return seconds, size


def scaling(run_s: float, per_task: float, save_s: float, workers: int = 2) -> None:
    """Throughput of N machines of ``workers`` workers from the measured costs."""
    client = per_task + save_s
    limit = run_s / client
    print(
        f"scaling: a paper-6.2a run costs {run_s:.0f} s on one core; the client spends "
        f"{1e3 * client:.1f} ms per run (Dask round trip {1e3 * per_task:.2f} ms + saving "
        f"{1e3 * save_s:.1f} ms)"
    )
    for machines in (1, 4, 16, 64):
        w = machines * workers
        print(f"  {machines:>3} machines x {workers} workers: {60 * w / run_s:>8.1f} runs/min")
    print(
        f"  the client saturates at about {limit:.0f} busy workers ({60 / client:.0f} runs/min); "
        "beyond that, more machines add nothing"
    )


def main(runs: int = 12, paper_run_s: float | None = None, duration: float = 60.0) -> None:
    throughput(runs, duration)
    print()
    per_task = overhead()
    print()
    save_s, _ = save_cost()
    if paper_run_s is None:
        from scenarios.experiments import closed_loop

        cfg = load("paper-6.2a").config
        t0 = time.perf_counter()
        closed_loop.run_once(cfg, runner.run_seed(cfg.monte_carlo.seed, 0))
        paper_run_s = time.perf_counter() - t0
    print()
    scaling(paper_run_s, per_task[next(k for k in per_task if k.startswith("Dask"))], save_s)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=12, help="runs per sweep point (default 12)")
    ap.add_argument("--duration", type=float, default=60.0, help="seconds simulated per run (default 60)")
    ap.add_argument("--paper-run-s", type=float, help="seconds of one paper-6.2a run (default: measure one)")
    args = ap.parse_args()
    main(args.runs, args.paper_run_s, args.duration)
