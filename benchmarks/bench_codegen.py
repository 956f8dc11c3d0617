"""The generated C planner (``nmpc.codegen``) against the Python IPOPT and SQP paths, on the same states.

1. **Record** the closed loop of ``tracking-6.2a`` (IPOPT, N_p = 9), with its two UAVs and with a
   third one between them, keeping the planner's inputs in the four windows of ``bench_nmpc``
   (``window`` steps each after five warm-up steps).
2. **Build** the generated planner for each configuration (2 UAVs at N_p = 9 and 15, 3 UAVs at 9):
   generation and compile time (unless cached), the size of the generated C and of the libraries, the
   static library's text + data (binutils' ``size``: what a program linking it takes), the workspace.
3. **Replay** every window, on one core, in the same run, through the C planner (called through
   ctypes: the time is that of the C call), the Python ``sqp`` and ``ipopt`` solvers; each chain
   starts cold and warm-starts every next state from the row's own previous plan, shifted.
4. **Report** median, p95 and p99 solve time, median iterations, failures, and the share of IPOPT's
   cost improvement over straight flight, ``(J_U0 - J) / (J_U0 - J_ipopt)``: its median and the
   fraction of states where it reaches 95 %.

Extra rows: a real-time-iteration style limit of 2 SQP iterations per step; for 2 UAVs at
N_p = 9 also of 1, and ``-O1``. Timings are printed, never asserted. ``python benchmarks/bench_codegen.py
[--window 50] [--json FILE]``; ``--sizes`` only builds (into an empty ``--build-dir`` for the build
times) and reports what each planner costs to build and to carry.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import time
from pathlib import Path

import numpy as np
from bench_horizon import recorded
from bench_nmpc import WINDOWS, one_core, replay

from nmpc import codegen
from nmpc.problem import Problem, shift_plan
from nmpc.single_shooting import SingleShooting
from nmpc.solvers import CodegenOptions, make_solver
from nmpc.solvers.codegen import build
from scenarios.scenario import load

CONFIGS = ((2, 9), (2, 15), (3, 9))
EXTRA = (
    ("-O1", {"cflags": "-O1"}),
    ("RTI, 1 iteration", {"max_iter": 1, "warm_after_max_iter": True}),
    ("RTI, 2 iterations", {"max_iter": 2, "warm_after_max_iter": True}),
)


def chains(states):
    """Per window, its ``[(snapshot, index in window)]`` in order (warm-ups < 0)."""
    return {w: [(snap, i) for name, i, snap in states if name == w] for w in WINDOWS}


def chain_python(solver, windows):
    """Each window's states through ``solver`` (``bench_nmpc.replay``); the counted ones'
    ``(seconds, cost, iterations, success)``."""
    out = []
    for items in windows.values():
        results = replay(solver, [(snap, None) for snap, _ in items])
        out += [
            (dt, s.cost, s.iterations, s.success)
            for (dt, s), (_, i) in zip(results, items, strict=True)
            if i >= 0
        ]
    return out


def chain_c(planner, ss, pb, windows):
    out = []
    for items in windows.values():
        plan = None
        for snap, i in items:
            warm = None if plan is None else shift_plan(plan)
            t0 = time.perf_counter()
            r = planner.solve(snap.uav_states, snap.target_mean, snap.target_cov, warm)
            dt = time.perf_counter() - t0
            plan = r["plan"] if r["status"] in ("converged", "max_iter") else None
            if i >= 0:
                ok = r["status"] == "converged"
                out.append((dt, ss.cost(r["plan"], pb.pack(snap)), r["iterations"], ok))
    return out


def row(label, res, J_u0, J_ref, extra=None):
    t = np.array([r[0] for r in res]) * 1e3
    J = np.array([r[1] for r in res])
    gain = J_u0 - J_ref
    ok = gain > 1e-9 * np.abs(J_u0)
    share = (J_u0[ok] - J[ok]) / gain[ok]
    return {
        "row": label,
        "median_ms": float(np.median(t)),
        "p95_ms": float(np.percentile(t, 95)),
        "p99_ms": float(np.percentile(t, 99)),
        "iterations_median": float(np.median([r[2] for r in res])),
        "failures": int(sum(not r[3] for r in res)),
        "share_median": float(np.median(share)),
        "share_95_fraction": float(np.mean(share >= 0.95)),
        "states": len(res),
        **(extra or {}),
    }


def built(cfg, opts: CodegenOptions):
    """The planner built (or found in ``opts.build_dir``) and what it costs: the build's time (``None``
    when it was cached: clear the folder to measure it), the generated C, the shared library, the
    static library's text and data (what a program linking it takes) and the workspace."""
    t0 = time.perf_counter()
    folder = build(cfg, opts)
    took = time.perf_counter() - t0
    planner = codegen.GeneratedPlanner(folder / "libctp.so", cfg)
    size = planner.lib.ctp_work_size
    size.restype = ctypes.c_size_t
    sections = codegen.object_size(folder / "libctp.a") or {}
    info = {
        "build_s": took if took > 1.0 else None,  # a cache hit takes milliseconds
        "c_bytes": (folder / "ctp_casadi.c").stat().st_size + (folder / "ctp.c").stat().st_size,
        "lib_bytes": (folder / "libctp.so").stat().st_size,
        "text_bytes": sections.get("text"),
        "data_bytes": sections.get("data"),
        "work_bytes": int(size()),
    }
    return planner, info


def main(
    window: int = 50,
    seed: int = 0,
    json_path=None,
    build_dir: str = "codegen_cache",
    configs=CONFIGS,
    transcription: str = "condensed",
):
    with one_core():
        return _main(window, seed, json_path, build_dir, configs, transcription)


def _main(window, seed, json_path, build_dir, configs, transcription):
    rows, states = [], {}
    for n_uav, N in configs:
        if n_uav not in states:
            base, flat = recorded(n_uav, window, seed)
            states[n_uav] = base, chains(flat)
        base, windows = states[n_uav]
        cfg = base.replace(horizon=N, transcription="condensed")
        pb = Problem(cfg)
        ss = SingleShooting(pb)
        counted = [snap for items in windows.values() for snap, i in items if i >= 0]
        J_u0 = np.array([ss.cost(pb.straight_plan(), pb.pack(s)) for s in counted])
        ipopt = chain_python(make_solver(cfg, "ipopt"), windows)
        cfg = cfg.replace(transcription=transcription)  # the generated planner's and its Python sqp's
        J_ref = np.array([r[1] for r in ipopt])
        print(f"\n{n_uav} UAVs, N_p = {N}, {transcription}: {len(counted)} warm-chained states; one core")
        variants = [("codegen", {})] + (list(EXTRA) if (n_uav, N) == (2, 9) else [EXTRA[-1]])
        sqp = chain_python(make_solver(cfg, "sqp"), windows)
        table = [row("python ipopt", ipopt, J_u0, J_ref), row("python sqp", sqp, J_u0, J_ref)]
        for label, kw in variants:
            planner, info = built(cfg, CodegenOptions(build_dir=build_dir, **kw))
            name = "C " + ("sqp" if not kw else label)
            table.append(row(name, chain_c(planner, ss, pb, windows), J_u0, J_ref, info))
            planner.close()
        for r in table:
            r.update(n_uav=n_uav, horizon=N, transcription=transcription)
            print_row(r)
        rows += table
    if json_path:
        Path(json_path).write_text(json.dumps({"rows": rows}, indent=1))
        print(f"  wrote {json_path}")
    return rows


def sizes(build_dir: str, configs=CONFIGS, transcription: str = "condensed") -> list[dict]:
    """Build only (no recording, no solves): each configuration's planner at the default flags, with
    what it costs to build and to carry (:func:`built`)."""
    base = codegen.check_config(load("tracking-6.2a").config.planner)
    rows = []
    for n_uav, N in configs:
        cfg = base.replace(n_uav=n_uav, horizon=N, transcription=transcription)
        planner, info = built(cfg, CodegenOptions(build_dir=build_dir))
        planner.close()
        took = "cached" if info["build_s"] is None else f"{info['build_s']:.0f} s"
        print(
            f"{n_uav} UAVs, N_p = {N}, {transcription}: build {took}, C {info['c_bytes'] / 1e6:.1f} MB,"
            f" lib {info['lib_bytes'] / 1e6:.1f} MB, text {info['text_bytes'] / 1e6:.2f} MB,"
            f" data {info['data_bytes'] / 1e3:.1f} kB, workspace {info['work_bytes'] / 1e3:.0f} kB"
        )
        rows.append({"n_uav": n_uav, "horizon": N, "transcription": transcription, **info})
    return rows


def print_row(r):
    build = ""
    if "c_bytes" in r:
        took = "cached" if r["build_s"] is None else f"{r['build_s']:.0f} s"
        linked = None if r["text_bytes"] is None else r["text_bytes"] + r["data_bytes"]
        text = "" if linked is None else f", text + data {linked / 1e6:.2f} MB"
        build = (
            f"  build {took}, C {r['c_bytes'] / 1e6:.1f} MB,"
            f" lib {r['lib_bytes'] / 1e6:.1f} MB{text},"
            f" workspace {r['work_bytes'] / 1e3:.0f} kB"
        )
    print(
        f"  {r['row']:<22}{r['median_ms']:>8.3f} ms median {r['p95_ms']:>8.3f} p95"
        f" {r['p99_ms']:>8.3f} p99"
        f"{r['iterations_median']:>5.0f} it{r['failures']:>4d} fail  share {100 * r['share_median']:6.2f} %,"
        f" >= 95 % on {100 * r['share_95_fraction']:5.1f} % of states" + build
    )


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window", type=int, default=50, help="counted steps per window (default 50)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    ap.add_argument("--build-dir", default="codegen_cache", help="folder of the built planners")
    ap.add_argument(
        "--configs",
        default=",".join(f"{n}x{N}" for n, N in CONFIGS),
        help="UAVs x horizon, comma-separated (default 2x9,2x15,3x9)",
    )
    ap.add_argument("--sizes", action="store_true", help="only build, and report sizes and build times")
    ap.add_argument(
        "--transcription",
        choices=("condensed", "lifted-information"),
        default="condensed",
        help="the generated planner's (and its Python sqp's) transcription; IPOPT stays condensed",
    )
    a = ap.parse_args()
    configs = tuple(tuple(int(v) for v in c.split("x")) for c in a.configs.split(","))
    if a.sizes:
        rows = sizes(a.build_dir, configs, a.transcription)
        if a.json:
            Path(a.json).write_text(json.dumps({"rows": rows}, indent=1))
    else:
        main(a.window, a.seed, a.json, a.build_dir, configs, a.transcription)
