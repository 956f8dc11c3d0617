"""The planner's solve time against its horizon: every transcription x solver on the same states.

1. **Record** the closed loop of the scenario file ``tracking-6.2a`` (IPOPT, N_p = 9) with its two
   UAVs and with a third one starting between them, keeping the planner's inputs (UAV states, fused
   estimate and covariance) in the four windows of ``bench_nmpc`` (start, spreading, turn 1, turn 2),
   ``window`` steps each after five warm-up steps.
2. **Replay** every window at every horizon through every row, on one core, in the same run: each
   window's states in order, the first cold and every next one warm-started from the row's own
   previous solution shifted (the warm-up states are solved, not counted).
3. **Report** per row the median and p95 wall time of the whole ``solve`` call, the median
   iterations, the failures (and their messages), the time relative to the same row at
   N_p = 9, and the median relative cost gap ``(J - J_ref) / |J_ref|`` to IPOPT on the condensed
   transcription (the two transcriptions pose the same problem: their gap is the solvers'
   tolerance). ``default`` marks the row ``make_solver`` builds for a planner with the default
   solver and ``transcription = "auto"``.

Rows: ``ipopt`` condensed and lifted, ``fatrop`` (lifted), ``sqp`` condensed and on the
information-form lifted transcription (``lifted-information``). Timings are
printed, never asserted. ``python benchmarks/bench_horizon.py [--horizons 5,9,15,20,30,40]
[--uavs 2,3] [--window 50] [--json FILE] [--figure PNG]``;
``--replot FILE.json --figure PNG`` redraws the figure of an earlier run.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter

import numpy as np
from bench_nmpc import WINDOWS, one_core, record, replay

from nmpc.problem import PlannerConfig
from nmpc.solvers import DEFAULT_SOLVER, make_solver

HORIZONS = (5, 9, 15, 20, 30, 40)
UAVS = (2, 3)
ROWS = (
    ("ipopt", "condensed"),
    ("ipopt", "lifted"),
    ("fatrop", "lifted"),
    ("sqp", "condensed"),
    ("sqp", "lifted-information"),
)
REFERENCE = ("ipopt", "condensed")


def recorded(n_uav: int, window: int, seed: int):
    """The planner configuration and ``[(window name, index in window, snapshot)]`` (warm-ups < 0)."""
    cfg, windows, _, wall = record("ipopt", window, seed, third_uav=n_uav == 3)
    states = []
    for name, items in windows.items():
        n_warm = len(items) - window
        states += [(name, i - n_warm, snap) for i, (snap, _) in enumerate(items)]
    cfg = PlannerConfig.model_validate(cfg.model_dump(include=set(PlannerConfig.model_fields)))
    print(f"  recorded the {n_uav}-UAV loop ({wall:.0f} s)")
    return cfg, states


def run_row(cfg: PlannerConfig, solver: str, states):
    """Build ``solver`` for ``cfg`` and replay every window; returns the counted ``[(seconds, Solution)]``
    and the build time."""
    t0 = time.perf_counter()
    s = make_solver(cfg, solver)
    build = time.perf_counter() - t0
    out = []
    for w in WINDOWS:
        seq = [(snap, None) for name, _, snap in states if name == w]
        marks = [i for name, i, _ in states if name == w]
        out += [r for r, i in zip(replay(s, seq), marks, strict=True) if i >= 0]
    return out, build


def is_default(solver: str, transcription: str, horizon: int) -> bool:
    lifted = PlannerConfig(horizon=horizon).lifted
    return solver == DEFAULT_SOLVER and transcription == ("lifted" if lifted else "condensed")


def main(horizons=HORIZONS, uavs=UAVS, window: int = 50, seed: int = 0, json_path=None, rows=ROWS):
    with one_core():
        return _main(horizons, uavs, window, seed, json_path, rows)


def _main(horizons, uavs, window, seed, json_path, rows):
    table = []
    for n_uav in uavs:
        base, states = recorded(n_uav, window, seed)
        n_states = sum(i >= 0 for _, i, _ in states)
        print(
            f"\nPlanner solve time vs horizon on tracking-6.2a: {n_uav} UAVs, criterion {base.criterion}, "
            f"{n_states} warm-chained states in {len(WINDOWS)} windows; one core"
        )
        for N in horizons:
            ref = None
            for solver, transcription in rows:
                cfg = base.replace(horizon=N, transcription=transcription)
                res, build = run_row(cfg, solver, states)
                t = np.array([dt for dt, _ in res]) * 1e3
                J = np.array([sol.cost for _, sol in res])
                if (solver, transcription) == REFERENCE:
                    ref = J
                gap = float(np.median((J - ref) / np.abs(ref))) if ref is not None else float("nan")
                table.append(
                    {
                        "solver": solver,
                        "transcription": transcription,
                        "horizon": N,
                        "n_uav": n_uav,
                        "median_ms": float(np.median(t)),
                        "p95_ms": float(np.percentile(t, 95)),
                        "iterations_median": float(np.median([sol.iterations for _, sol in res])),
                        "failures": int(sum(not sol.success for _, sol in res)),
                        "budget_stops": int(sum(sol.success and sol.status != "converged" for _, sol in res)),
                        "failure_messages": dict(
                            Counter(f"{sol.status}: {sol.message}" for _, sol in res if not sol.success)
                        ),
                        "cost_gap_median": gap,
                        "build_s": build,
                        "states": len(res),
                        "default": is_default(solver, transcription, N),
                    }
                )
                print_row(table[-1], table)
    print_summary(table)
    if json_path:
        with open(json_path, "w") as f:
            json.dump({"rows": table}, f, indent=1)
        print(f"  wrote {json_path}")
    return table


def _at9(row, table):
    for r in table:
        if (r["solver"], r["transcription"], r["n_uav"], r["horizon"]) == (
            row["solver"],
            row["transcription"],
            row["n_uav"],
            9,
        ):
            return r["median_ms"]
    return float("nan")


def print_row(r, table):
    ratio = r["median_ms"] / _at9(r, table)
    ratio = f"x{ratio:5.2f} of N_p=9" if np.isfinite(ratio) else "(no N_p=9 row)"
    print(
        f"  N_p={r['horizon']:>3} {r['solver']:<7}{r['transcription']:<10}"
        f"{r['median_ms']:>9.2f} ms median {r['p95_ms']:>9.2f} ms p95 {r['iterations_median']:>5.0f} it"
        f"{r['failures']:>4d} fail  {ratio}  gap {r['cost_gap_median']:+.1e}"
        f"  build {r['build_s']:.1f} s" + ("  (default)" if r["default"] else "")
    )
    for msg, count in r.get("failure_messages", {}).items():
        print(f"      {count} x {msg}")


def print_summary(table):
    """The default choice's time per horizon, relative to the default at N_p = 9."""
    for n_uav in sorted({r["n_uav"] for r in table}):
        d = {r["horizon"]: r for r in table if r["n_uav"] == n_uav and r["default"]}
        if 9 not in d:
            continue
        r9 = d[9]["median_ms"]
        cells = ", ".join(
            f"N_p={N}: {r['median_ms']:.1f} ms (x{r['median_ms'] / r9:.2f})" for N, r in sorted(d.items())
        )
        print(f"  default planner, {n_uav} UAVs: {cells}")


def plot(table, path):
    """Log-log median solve time against N_p, one panel per UAV count, one line per row; the default
    choice drawn thick, and a line of slope 1 through the default at N_p = 9."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    uavs = sorted({r["n_uav"] for r in table})
    fig, axes = plt.subplots(1, len(uavs), figsize=(5.2 * len(uavs), 4.2), sharey=True, squeeze=False)
    styles = {
        ("ipopt", "condensed"): ("C0", "o"),
        ("ipopt", "lifted"): ("C1", "s"),
        ("fatrop", "lifted"): ("C2", "^"),
        ("sqp", "condensed"): ("C3", "v"),
    }
    for ax, n_uav in zip(axes[0], uavs, strict=True):
        rows = [r for r in table if r["n_uav"] == n_uav]
        for key in dict.fromkeys((r["solver"], r["transcription"]) for r in rows):
            rs = sorted(
                (r for r in rows if (r["solver"], r["transcription"]) == key), key=lambda r: r["horizon"]
            )
            color, marker = styles.get(key, ("k", "x"))
            ax.loglog(
                [r["horizon"] for r in rs],
                [r["median_ms"] for r in rs],
                marker=marker,
                color=color,
                lw=1.2,
                label=f"{key[0]}, {key[1]}",
            )
        d = sorted((r for r in rows if r["default"]), key=lambda r: r["horizon"])
        ax.loglog(
            [r["horizon"] for r in d],
            [r["median_ms"] for r in d],
            color="k",
            lw=3.5,
            alpha=0.25,
            label="default (transcription = auto)",
        )
        d9 = [r for r in d if r["horizon"] == 9]
        if d9:
            N = np.array([9, max(r["horizon"] for r in rows)])
            ax.loglog(N, d9[0]["median_ms"] * N / 9, "k--", lw=1, label="linear from the default at N_p = 9")
        ax.set_xlabel("horizon N_p (steps of 0.5 s)")
        ax.set_title(f"{n_uav} UAVs, tracking-6.2a states, warm-chained")
        ax.grid(True, which="both", alpha=0.3)
        hs = sorted({r["horizon"] for r in rows})
        ax.set_xticks(hs)
        ax.set_xticklabels([str(h) for h in hs])
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    axes[0][0].set_ylabel("median solve time (ms, one core)")
    axes[0][-1].legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"  wrote {path}")


def parse_ints(s: str) -> tuple[int, ...]:
    return tuple(int(x) for x in s.split(",") if x)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizons", type=parse_ints, default=HORIZONS, help="comma-separated N_p values")
    ap.add_argument("--uavs", type=parse_ints, default=UAVS, help="comma-separated UAV counts (2, 3)")
    ap.add_argument("--window", type=int, default=50, help="counted steps per window (default 50)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    ap.add_argument("--figure", metavar="PNG", help="also plot solve time against N_p (log-log)")
    ap.add_argument("--replot", metavar="JSON", help="only plot the rows of an earlier --json run")
    a = ap.parse_args()
    if a.replot:
        with open(a.replot) as f:
            rows = json.load(f)["rows"]
        for r in rows:  # the default is the current rule's, whatever it was when measured
            r["default"] = is_default(r["solver"], r["transcription"], r["horizon"])
        print_summary(rows)
        plot(rows, a.figure or "horizon-scaling.png")
    else:
        table = main(a.horizons, a.uavs, a.window, a.seed, a.json)
        if a.figure:
            plot(table, a.figure)
