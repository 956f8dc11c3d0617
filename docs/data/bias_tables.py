"""The tables of docs/bias-aware-fusion.md from finished run folders of the closed loop.

    python docs/data/bias_tables.py REFERENCE FOLDER...

Every folder is a ``cooptrack run`` of the same scenario and seeds; REFERENCE is the one the fused
RMSE of the others is compared with, run by run (a paired bootstrap over the runs gives the 95 %
interval of the ratio of the RMSEs). Everything is computed from the saved runs (``runs/*.npz``)
after the scenario's transient: the fused NEES of (x, vx, y, vy) per straight segment and in the
turns, the share of straight steps whose run-averaged NEES is inside the 95 % band of the run count,
the position-only and velocity-only NEES (2 dof), the local tracks' RMSE and the planner's fallbacks.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import chi2


def load(folder: Path):
    s = json.loads((folder / "summary.json").read_text())
    runs = [np.load(p) for p in sorted((folder / "runs").glob("run-*.npz"))]
    return s, {k: np.stack([r[k] for r in runs]) for k in runs[0].files if k != "__meta__"}


def masks(s, K):
    t = np.linspace(0.0, s["duration_s"], K)
    keep = t >= s["transient_s"]
    segs = [(x["segment"], (t >= x["start_s"]) & (t < x["end_s"] if x["end_s"] < t[-1] else t <= t[-1]) & keep)
            for x in s["nees"]["segments"]]
    straight = np.any([m for lab, m in segs if lab == "straight"], axis=0)
    turns = np.any([m for lab, m in segs if lab != "straight"] or [np.zeros(K, bool)], axis=0)
    return keep, segs, straight, turns


def ratio(a, b, draws=4000, seed=0):
    """RMSE ratio of per-run mean squares a over b (paired), with a bootstrap 95 % interval."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(a), (draws, len(a)))
    boot = np.sqrt(a[idx].sum(axis=1) / b[idx].sum(axis=1))
    return np.sqrt(a.sum() / b.sum()), *np.percentile(boot, [2.5, 97.5])


def row(folder: Path, ref_ms):
    s, d = load(folder)
    R, K = d["fused/nees"].shape
    keep, segs, straight, turns = masks(s, K)
    lo, hi = chi2.ppf([0.025, 0.975], 4 * R) / R
    ms = d["fused/pos2"][:, keep].mean(axis=1)
    nees = d["fused/nees"]
    per_step = nees.mean(axis=0)
    uavs = s["uavs"]
    out = {
        "name": folder.name,
        "runs": R,
        "rmse": float(np.sqrt(ms.mean())),
        "ratio": ratio(ms, ref_ms) if ref_ms is not None else None,
        "nees_straight_segments": [float(nees[:, m].mean()) for lab, m in segs if lab == "straight" and m.any()],
        "nees_straight": float(nees[:, straight].mean()),
        "nees_turns": float(nees[:, turns].mean()) if turns.any() else None,
        "inside_straight": float(np.mean((per_step[straight] >= lo) & (per_step[straight] <= hi))),
        "pos_vel_straight": [float(d[f"fused/nees_{p}"][:, straight].mean()) for p in ("pos", "vel")],
        "pos_vel_turns": [float(d[f"fused/nees_{p}"][:, turns].mean()) for p in ("pos", "vel")] if turns.any() else None,
        "corrected": [float(np.sqrt(d[f"corrected/{u}/pos2"][:, keep].mean())) for u in uavs],
        "corrected_nees": [float(d[f"corrected/{u}/nees"][:, straight].mean()) for u in uavs],
        "navigation": [float(np.sqrt(d[f"navigation/{u}/pos2"][:, keep].mean())) for u in uavs],
        "fallbacks": int(d["planner/fallback"].sum()),
        "band": (float(lo), float(hi)),
    }
    ratios = s["consistency"].get("bias_std_ratio")
    if ratios:
        out["bias_std_ratio"] = ratios
    return out, ms


def main(folders):
    ref, ref_ms = row(Path(folders[0]), None)
    rows = [ref] + [row(Path(f), ref_ms)[0] for f in folders[1:]]
    print(f"band of {ref['runs']} runs: [{ref['band'][0]:.2f}, {ref['band'][1]:.2f}]; reference {ref['name']}")
    print("| configuration | fused RMSE (m) | vs reference | fused NEES, each straight | turns | straight steps in band "
          "| pos / vel NEES, straight | turns | corrected RMSE (m) | corrected NEES, straight | navigation RMSE (m) | fallbacks |")
    print("|" + "---|" * 12)
    for r in rows:
        rat = "—" if r["ratio"] is None else f"{100 * (r['ratio'][0] - 1):+.0f} % [{100 * (r['ratio'][1] - 1):+.0f}, {100 * (r['ratio'][2] - 1):+.0f}]"
        f = lambda v: " / ".join(f"{x:.1f}" for x in v)
        turns = "—" if r["nees_turns"] is None else f"{r['nees_turns']:.1f}"
        pvt = "—" if r["pos_vel_turns"] is None else f(r["pos_vel_turns"])
        print(f"| {r['name']} | {r['rmse']:.1f} | {rat} | {f(r['nees_straight_segments'])} | {turns} | "
              f"{r['inside_straight']:.2f} | {f(r['pos_vel_straight'])} | {pvt} | {' / '.join(f'{x:.0f}' for x in r['corrected'])} | "
              f"{' / '.join(f'{x:.0f}' for x in r['corrected_nees'])} | {' / '.join(f'{x:.0f}' for x in r['navigation'])} | {r['fallbacks']} |")
    for r in rows:
        if "bias_std_ratio" in r:
            v = r["bias_std_ratio"]
            best = sorted(v.items(), key=lambda kv: kv[1])[:4]
            print(f"{r['name']}: bias_std_ratio {min(v.values()):.2f}-{max(v.values()):.2f}; smallest: "
                  + ", ".join(f"{k} {x:.2f}" for k, x in best))


if __name__ == "__main__":
    main(sys.argv[1:])
