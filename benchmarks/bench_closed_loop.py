"""Wall time of one full closed-loop run of ``paper-6.2a`` (1500 s, 3000 steps, 2 UAVs) and where it
goes, per step: sensing, attitude correction, localisation, the local filters, the fused filter, the
planner and the UAV dynamics. One core; printed, never asserted. ``python benchmarks/bench_closed_loop.py``.

``--compare-bias`` runs the same seed with ``filter.bias`` = white, consider and estimate (the
planner on the ``sqp`` solver, so that the planner's share does not hide the filters') and prints
each stage's ms per step with its ratio to white, all measured in that one invocation.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_nmpc import one_core  # noqa: E402

from scenarios.experiments import closed_loop  # noqa: E402
from scenarios.experiments.loop import STAGES  # noqa: E402
from scenarios.runner import run_seed  # noqa: E402
from scenarios.scenario import load  # noqa: E402


def main(scenario="paper-6.2a", overrides=(), seed_run=0):
    with one_core():
        cfg = load(scenario, list(overrides)).config
        timings = {}

        def add(step):
            for stage, seconds in step.seconds.items():
                timings[stage] = timings.get(stage, 0.0) + seconds

        t0 = time.perf_counter()
        closed_loop.run_once(cfg, run_seed(cfg.monte_carlo.seed, seed_run), observer=add)
        wall = time.perf_counter() - t0
    steps = cfg.time.steps + 1
    print(
        f"closed loop {scenario} {' '.join(overrides)}: {len(cfg.uavs)} UAVs, {steps} steps, "
        f"planner {cfg.planner.solver}; one run {wall:.2f} s on one core"
    )
    print(f"  {'stage':<16}{'s/run':>8}{'ms/step':>10}{'share':>8}")
    rest = wall - sum(timings.values())
    for stage, s in [*((k, timings.get(k, 0.0)) for k in STAGES), ("the rest", rest)]:
        print(f"  {stage:<16}{s:>8.2f}{1e3 * s / steps:>10.3f}{100 * s / wall:>7.1f}%")
    return wall, timings


def compare_bias(scenario="paper-6.2a", overrides=(), modes=("white", "consider", "estimate")):
    """Per-stage ms/step of one run for every ``filter.bias`` mode, and the ratio to the first."""
    rows = {}
    for mode in modes:
        wall, timings = main(scenario, [*overrides, 'planner.solver="sqp"', f'filter.bias="{mode}"'])
        rows[mode] = {**timings, "total": wall}
        print()
    steps = load(scenario, list(overrides)).config.time.steps + 1
    stages = [*STAGES, "total"]
    print(f"filter.bias comparison, {scenario}: ms per step (ratio to {modes[0]})")
    print(f"  {'stage':<16}" + "".join(f"{m:>22}" for m in modes))
    for stage in stages:
        cells = []
        for m in modes:
            ms = 1e3 * rows[m].get(stage, 0.0) / steps
            base = 1e3 * rows[modes[0]].get(stage, 0.0) / steps
            ratio = f"({ms / base:.2f}x)" if base > 0 else ""
            cells.append(f"{ms:>13.3f} {ratio:>8}")
        print(f"  {stage:<16}" + "".join(cells))
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-6.2a")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--compare-bias", action="store_true", help="white vs consider vs estimate filters")
    a = ap.parse_args()
    if a.compare_bias:
        compare_bias(a.scenario, a.overrides)
    else:
        main(a.scenario, a.overrides)
