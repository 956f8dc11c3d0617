"""Time per attitude correction for each solver (same data, same run), and a whole Monte Carlo of
paper-6.1a on two workers."""

from __future__ import annotations

import tempfile
import time

import numpy as np

from estimation import sensors
from estimation.attitude import SOLVERS, AttitudeCorrector, CorrectionConfig, ErrorModel, pack_params


def _params(n, seed=0):
    rng = np.random.default_rng(seed)
    uav = np.tile([5e3, 10e3, 2e3], (n, 1))
    att = np.tile([np.pi / 2, 0.0, 0.0], (n, 1))
    plat = np.tile([5e3, 0.0, 0.0], (n, 1))
    ep = sensors.SphericalErrors(angle_systematic_deg=[0.01, 0.01], angle_random_std_deg=[0.01, 0.01])
    ea = sensors.AttitudeErrors(systematic_deg=[0.05] * 3, random_std_deg=[0.05] * 3)
    zc = sensors.observe(plat, uav, att, ep, rng)
    em = ErrorModel.from_errors(np.ones(3), ep, [ep], ea)
    return pack_params(
        sensors.rtk_position(uav, 1.0, rng),
        sensors.navigation_attitude(att, ea, rng),
        zc[:, None],
        plat[:, None],
        em,
        1e-6,
    )


def per_call(n=400):
    P = _params(n)
    rows = {}
    for solver in SOLVERS:
        c = AttitudeCorrector(CorrectionConfig(solver=solver))
        c.correct(P[:, 0])  # warm-up
        m = n if solver in ("gauss-newton", "sqp") else n // 4
        t0 = time.perf_counter()
        for k in range(m):
            c.correct(P[:, k])
        rows[solver] = (time.perf_counter() - t0) / m
    c = AttitudeCorrector()
    c.correct_many(P)
    t0 = time.perf_counter()
    c.correct_many(P)
    rows["gauss-newton, mapped over a run"] = (time.perf_counter() - t0) / n
    return rows


def monte_carlo(runs=100, workers=2):
    from scenarios.executors import ProcessExecutor
    from scenarios.runner import run_scenario
    from scenarios.scenario import load

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        run_scenario(
            load("paper-6.1a", [f"monte_carlo.runs={runs}"]), d, ProcessExecutor(workers), progress=False
        )
        return time.perf_counter() - t0


def main():
    rows = per_call()
    print("Attitude correction, one platform, time per call (same data, same run)")
    print(f"  {'solver':<34}{'us/call':>10}{'vs ipopt':>10}")
    for name, t in rows.items():
        print(f"  {name:<34}{t * 1e6:>10.1f}{rows['ipopt'] / t:>9.0f}x")
    t = monte_carlo()
    print(f"cooptrack run paper-6.1a, 100 runs, 2 workers: {t:.1f} s wall time ({t / 100:.2f} s/run)")


if __name__ == "__main__":
    main()
