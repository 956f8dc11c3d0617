"""Wall time of one full closed-loop run of ``paper-6.2a`` (1500 s, 3000 steps, 2 UAVs) and where it
goes, per step: sensing, attitude correction, localisation, the local filters, the fused filter, the
planner and the UAV dynamics. One core; printed, never asserted. ``python benchmarks/bench_closed_loop.py``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_nmpc import pin_one_core, restore_affinity  # noqa: E402

from scenarios.experiments import closed_loop  # noqa: E402
from scenarios.runner import run_seed  # noqa: E402
from scenarios.scenario import load  # noqa: E402


def main(scenario="paper-6.2a", overrides=(), seed_run=0):
    before = pin_one_core()
    try:
        cfg = load(scenario, list(overrides)).config
        timings = {}
        t0 = time.perf_counter()
        closed_loop.run_once(cfg, run_seed(cfg.monte_carlo.seed, seed_run), timings)
        wall = time.perf_counter() - t0
    finally:
        restore_affinity(before)
    steps = cfg.time.steps + 1
    print(
        f"closed loop {scenario} {' '.join(overrides)}: {len(cfg.uavs)} UAVs, {steps} steps, "
        f"planner {cfg.planner.solver}; one run {wall:.2f} s on one core"
    )
    print(f"  {'stage':<16}{'s/run':>8}{'ms/step':>10}{'share':>8}")
    rest = wall - sum(timings.values())
    for stage, s in [*((k, timings.get(k, 0.0)) for k in closed_loop.STAGES), ("the rest", rest)]:
        print(f"  {stage:<16}{s:>8.2f}{1e3 * s / steps:>10.3f}{100 * s / wall:>7.1f}%")
    return wall, timings


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-6.2a")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args()
    main(a.scenario, a.overrides)
