"""The study of the planner's rate weight: fused accuracy against the smoothness of the commands.

    python docs/data/commands_study.py SWEEP_FOLDER --json docs/data/commands-6.2a.json \
        --figure docs/img/commands-6.2a.png
    python docs/data/commands_study.py - --json - --tradeoff docs/img/commands-tradeoff.png \
        docs/data/commands-6.2a.json docs/data/commands-6.2b.json docs/data/commands-6.2c.json

SWEEP_FOLDER is a finished ``cooptrack sweep SCENARIO --grid planner.rate_weight=...`` of a
closed-loop scenario. Each row is one point: the fused position RMSE after the transient (and the
paired change against the first point, with a bootstrap 95 % interval over the runs, before and
after the time ``t90`` the first point's lines of sight are 90 deg apart on average), the fused
NEES, the commands' variation per step (``planner.command_variation``), the planner's fallbacks,
solve times and iterations, and the UAVs' mean range to the target after ``t90``. The JSON is what
``docs/closed-loop.md``'s table is rendered from (``make docs``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path

import numpy as np

BOOT = 4000


def _runs(folder: Path) -> list[dict]:
    """The arrays the study reads of every run, and ``code``, the commit that computed it."""
    keys = ("fused/pos2", "uav/states", "truth/xy")
    out = []
    for f in sorted((folder / "runs").glob("run-*.npz")):
        with np.load(f) as z:
            run = {k: z[k] for k in keys}
            run["code"] = json.loads(str(z["__meta__"])).get("code", {}).get("commit", "")
        out.append(run)
    return out


def _separation_deg(run) -> np.ndarray:
    """The angle between the first two UAVs' lines of sight to the target, per step (deg)."""
    d = run["truth/xy"][:, None, :] - run["uav/states"][:, :, :2]
    a = np.arctan2(d[..., 1], d[..., 0])
    return np.degrees(np.abs(np.angle(np.exp(1j * (a[:, 0] - a[:, 1])))))


def _paired(ref, runs, sel, rng) -> tuple[float, float, float]:
    """The change of the RMSE over ``sel`` against ``ref`` (same runs, same seeds), in %, and its
    bootstrap 95 % interval over the runs."""
    a = np.array([r["fused/pos2"][sel].mean() for r in ref])
    b = np.array([r["fused/pos2"][sel].mean() for r in runs])
    i = rng.integers(0, len(a), (BOOT, len(a)))
    boot = np.sqrt(b[i].mean(axis=1) / a[i].mean(axis=1)) - 1.0
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return float(100 * (np.sqrt(b.mean() / a.mean()) - 1)), float(100 * lo), float(100 * hi)


def study(folder: Path) -> dict:
    sweep = json.loads((folder / "sweep.json").read_text())
    points = sweep["sweep"]["points"]
    rows = sweep["rows"]
    summaries = [json.loads((folder / "points" / p / "summary.json").read_text()) for p in points]
    runs = [_runs(folder / "points" / p) for p in points]
    s0 = summaries[0]
    dt = s0["provenance"]["config"]["time"]["dt"]
    t = np.arange(runs[0][0]["fused/pos2"].size) * dt
    transient = s0["transient_s"]
    sep = np.mean([_separation_deg(r) for r in runs[0]], axis=0)
    t90 = float(t[np.argmax(sep >= 89.5)])
    before, after = (t >= transient) & (t < t90), t >= t90
    rng = np.random.default_rng(0)
    out = []
    for p, row, s, rs in zip(points, rows, summaries, runs, strict=True):
        ranges = [
            np.hypot(*(r["truth/xy"][:, None, :] - r["uav/states"][..., :2]).transpose(2, 0, 1)) for r in rs
        ]
        pl = s["planner"]
        out.append(
            {
                "point": p,
                "rate_weight": row["planner.rate_weight"],
                "runs": row["runs"],
                "rmse_pos_m": row["metrics.fused.rmse_pos_m"],
                "rmse_ci": [
                    row["metrics.fused.rmse_pos_m ci95 low"],
                    row["metrics.fused.rmse_pos_m ci95 high"],
                ],
                "rmse_vel_mps": row["metrics.fused.rmse_vel_mps"],
                "rmse_vel_ci": [
                    row["metrics.fused.rmse_vel_mps ci95 low"],
                    row["metrics.fused.rmse_vel_mps ci95 high"],
                ],
                "change_before_pct": _paired(runs[0], rs, before, rng),
                "change_after_pct": _paired(runs[0], rs, after, rng),
                "nees": s["nees"]["fused_mean"],
                "variation_speed": pl["command_variation"]["speed"],
                "variation_turn": pl["command_variation"]["turn_rate"],
                "fallbacks": pl["fallbacks"],
                "steps": pl["steps"],
                "solve_ms_median": pl["solve_ms_median"],
                "solve_ms_p95": pl["solve_ms_p95"],
                "iterations_median": pl["iterations_median"],
                "range_after_km": float(np.mean([d[after].mean() for d in ranges]) / 1e3),
                "code": sorted({r["code"] for r in rs}),
            }
        )
    try:
        here = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    except OSError:
        here = ""
    return {
        "scenario": sweep["sweep"]["source"],
        "name": s0["scenario"],
        "overrides": [o for o in sweep["sweep"]["overrides"] if not o.startswith("planner.rate_weight")],
        "transient_s": transient,
        "t90_s": t90,
        "runs_code": sorted({c for r in out for c in r["code"]}),
        "summarised_at": here,
        "command": f"cooptrack sweep {s0['scenario']} --grid planner.rate_weight="
        + ",".join(p.split("=", 1)[1] for p in points)
        + f" --runs {out[0]['runs']} --workers 2 --set planner.solver=codegen",
        "rows": out,
    }


def figure(folder: Path, data: dict, path: Path, shown=("0", "1e-4")) -> None:
    """Run 0's turn-rate commands of the first UAV at two rate weights, and the fused RMSE over the
    runs (a 20 s moving average) at every rate weight, against time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 7), sharex=True, layout="constrained")
    t90 = data["t90_s"]
    for value, style in zip(shown, ("-", "--"), strict=True):
        with np.load(folder / "points" / f"planner.rate_weight={value}" / "runs" / "run-00000.npz") as z:
            u = z["planner/controls"][:, 0, 1]
        t = np.arange(u.size) * 0.5
        top.plot(t, np.degrees(u), style, lw=0.9, label=f"rate_weight = {value}")
    top.axhline(20.0, color="0.3", ls=":", lw=1.0)
    top.axhline(-20.0, color="0.3", ls=":", lw=1.0, label="bounds (±20 deg/s)")
    top.set_ylabel("uav1 turn-rate command (deg/s)")
    top.set_title("run 0: the first UAV's turn-rate command")
    top.legend(loc="lower left", fontsize=8, ncol=3)
    for p in data["rows"]:
        runs = _runs(folder / "points" / p["point"])
        mse = np.mean([r["fused/pos2"] for r in runs], axis=0)
        w = 40  # 20 s
        kernel = np.ones(w)
        smooth = np.sqrt(np.convolve(mse, kernel, "same") / np.convolve(np.ones_like(mse), kernel, "same"))
        t = np.arange(mse.size) * 0.5
        bottom.plot(t, smooth, lw=1.0, label=f"rate_weight = {p['rate_weight']:g}")
    for ax in (top, bottom):
        ax.axvline(t90, color="k", lw=0.8, alpha=0.5)
        ax.grid(alpha=0.3)
    bottom.set_ylim(0.0, 30.0)
    bottom.text(t90 + 8, 28.5, "lines of sight 90° apart", va="top", fontsize=8)
    bottom.set_xlim(data["transient_s"], None)
    bottom.set_ylabel("fused position RMSE (m, 20 s average)")
    bottom.set_xlabel("time (s)")
    bottom.set_title(f"fused RMSE over {data['rows'][0]['runs']} runs (the same at every weight before 90°)")
    bottom.legend(loc="upper right", fontsize=8, ncol=2)
    fig.suptitle(f"{data['name']}, generated planner: the rate weight against the commands' chatter")
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def tradeoff_figure(studies: list[dict], path: Path) -> None:
    """Against the rate weight, per scenario: the turn-rate command's change per step, the fused
    position's paired change after 90 deg and the fused velocity RMSE's change (both against
    ``rate_weight = 0``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), layout="constrained")
    # stacked: the first scenario widest and lowest, each next thinner on top with its own dashes
    styles = (
        {"marker": "o", "ms": 9, "lw": 3.5, "ls": "-", "alpha": 0.55, "zorder": 2},
        {"marker": "s", "ms": 6, "lw": 2.0, "ls": "--", "alpha": 0.9, "zorder": 3},
        {"marker": "^", "ms": 5, "lw": 1.2, "ls": ":", "alpha": 1.0, "zorder": 4},
        {"marker": "D", "ms": 4, "lw": 1.0, "ls": "-.", "alpha": 1.0, "zorder": 5},
    )
    for data, st in zip(studies, styles, strict=False):
        rows = data["rows"]
        w = [r["rate_weight"] for r in rows]
        ref = rows[0]
        lo_hi = np.array([r["change_after_pct"][1:] for r in rows])
        after = np.array([r["change_after_pct"][0] for r in rows])
        axes[0].plot(w, [100 * r["variation_turn"] for r in rows], **st, label=data["name"])
        axes[1].errorbar(w, after, yerr=[after - lo_hi[:, 0], lo_hi[:, 1] - after], capsize=3, **st)
        axes[2].plot(w, [100 * (r["rmse_vel_mps"] / ref["rmse_vel_mps"] - 1) for r in rows], **st)
    labels = (
        "turn-rate command's change per step\n(% of its range, t >= 100 s)",
        "fused position RMSE after 90°,\nchange against rate_weight = 0 (%)",
        "fused velocity RMSE, t >= 100 s,\nchange against rate_weight = 0 (%)",
    )
    values = sorted({r["rate_weight"] for d in studies for r in d["rows"]})
    for ax, label in zip(axes, labels, strict=True):
        ax.set_xscale("symlog", linthresh=min(v for v in values if v > 0), linscale=0.5)
        ax.set_xticks(values, [f"{v:g}" for v in values])
        ax.set_xlabel("planner.rate_weight (symlog scale)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_yscale("log")
    for ax in axes[1:]:
        ax.axhline(0.0, color="k", lw=0.8)
    axes[0].legend(fontsize=8)
    fig.suptitle(
        "The rate weight: the commands' chatter against the fused track (generated planner, 20 runs each)"
    )
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("folder", type=Path)
    p.add_argument("--json", type=Path, required=True)
    p.add_argument("--figure", type=Path, help="also draw the study's figure (PNG)")
    p.add_argument(
        "--tradeoff",
        nargs="+",
        type=Path,
        metavar="PNG JSON",
        help="draw the trade-off figure PNG of the studies' JSON files instead (no folder read)",
    )
    args = p.parse_args(argv)
    if args.tradeoff:
        tradeoff_figure([json.loads(f.read_text()) for f in args.tradeoff[1:]], args.tradeoff[0])
        return 0
    data = study(args.folder)
    args.json.write_text(json.dumps(data, indent=1) + "\n")
    if args.figure:
        figure(args.folder, data, args.figure)
    for r in data["rows"]:
        print(r["point"], f"{r['rmse_pos_m']:.2f}", r["change_after_pct"], r["variation_turn"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
