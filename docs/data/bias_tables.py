"""The tables of docs/bias-aware-fusion.md from finished run folders of the closed loop.

    python docs/data/bias_tables.py [--rows] REFERENCE FOLDER...

Every folder is a ``cooptrack run`` of one scenario with the same seeds; REFERENCE is the one the
fused RMSE of the others is compared with, run by run (the ratio of the RMSEs and its 95 % interval
from a paired bootstrap over the runs). Everything is computed from the saved runs
(``runs/*.npz``) after the scenario's transient: the fused NEES of (x, vx, y, vy) on each straight
segment and in the turns, the share of straight steps whose run-averaged NEES lies inside the 95 %
band of the run count, the position-only and velocity-only NEES (2 dof each), the local tracks'
RMSE and NEES, and the planner's fallbacks. A folder named ``paper-6.2X-NOISEPOINT-OFFSETS-FILTER``
(``-signed`` for the signed turns, ``-rate`` for CTR) is shown in those columns, any other by its
name. ``--rows`` prints the rows alone, to append to another table's.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
from scipy.stats import chi2

NAME = re.compile(
    r"paper-(6\.2[a-c])-(measurements|prediction)-(fixed|drawn)-(white|consider|estimate)(-signed|-rate)?$"
)


def load(folder: Path):
    s = json.loads((folder / "summary.json").read_text())
    runs = [np.load(p) for p in sorted((folder / "runs").glob("run-*.npz"))]
    return s, {k: np.stack([r[k] for r in runs]) for k in runs[0].files if k != "__meta__"}


def masks(s, K):
    """(after the transient, [(label, mask)] per segment, straight mask, turns mask) over K steps."""
    t = np.linspace(0.0, s["duration_s"], K)
    keep = t >= s["transient_s"]
    segs = [
        (x["segment"], (t >= x["start_s"]) & ((t < x["end_s"]) | (x["end_s"] >= t[-1])) & keep)
        for x in s["nees"]["segments"]
    ]
    straight = np.any([m for lab, m in segs if lab == "straight"], axis=0)
    turns = np.any([m for lab, m in segs if lab != "straight"] or [np.zeros(K, bool)], axis=0)
    return keep, segs, straight, turns


def ratio(a, b, draws=4000, seed=0):
    """RMSE ratio of the per-run mean squares ``a`` over ``b`` (paired), with a bootstrap 95 % interval."""
    idx = np.random.default_rng(seed).integers(0, len(a), (draws, len(a)))
    boot = np.sqrt(a[idx].sum(axis=1) / b[idx].sum(axis=1))
    return np.sqrt(a.sum() / b.sum()), *np.percentile(boot, [2.5, 97.5])


def row(folder: Path, ref_ms):
    s, d = load(folder)
    R, K = d["fused/nees"].shape
    keep, segs, straight, turns = masks(s, K)
    lo, hi = chi2.ppf([0.025, 0.975], 4 * R) / R
    ms = d["fused/pos2"][:, keep].mean(axis=1)
    nees, uavs = d["fused/nees"], s["uavs"]
    per_step = nees.mean(axis=0)[straight]
    out = {
        "name": folder.name,
        "runs": R,
        "band": (float(lo), float(hi)),
        "rmse": float(np.sqrt(ms.mean())),
        "ratio": None if ref_ms is None else ratio(ms, ref_ms),
        "straights": [float(nees[:, m].mean()) for lab, m in segs if lab == "straight" and m.any()],
        "turns": float(nees[:, turns].mean()) if turns.any() else None,
        "inside": float(np.mean((per_step >= lo) & (per_step <= hi))),
        "pos_vel": [float(d[f"fused/nees_{p}"][:, straight].mean()) for p in ("pos", "vel")],
        "corrected": [float(np.sqrt(d[f"corrected/{u}/pos2"][:, keep].mean())) for u in uavs],
        "corrected_nees": [float(d[f"corrected/{u}/nees"][:, straight].mean()) for u in uavs],
        "navigation": [float(np.sqrt(d[f"navigation/{u}/pos2"][:, keep].mean())) for u in uavs],
        "fallbacks": int(d["planner/fallback"].sum()),
        "bias_std_ratio": s["consistency"].get("bias_std_ratio"),
    }
    return out, ms


def _join(values, fmt):
    return " / ".join(format(v, fmt) for v in values)


def _label(name):
    m = NAME.match(name)
    if not m:
        return [name, "", "", "", ""]
    sc, point, offsets, bias, turn = m.groups()
    return [f"6.2({sc[-1]})", offsets, f"`{bias}`", point, turn[1:] if turn else "axis"]


def main(folders, rows_only=False):
    """Print the table (``rows_only``: its rows alone, to append to another table's); the turn-model
    column only where a row has other turns than CA/CT(|Omega|)."""
    ref, ref_ms = row(Path(folders[0]), None)
    rows = [ref] + [row(Path(f), ref_ms)[0] for f in folders[1:]]
    lo, hi = ref["band"]
    turn_column = any(_label(r["name"])[4] != "axis" for r in rows)
    header = [
        "scenario", "offsets", "filter", "noise at", "turns", "fused RMSE (m)", "vs reference",
        "fused NEES, each straight", "in the turns", "straight steps in band", "pos / vel NEES, straight",
        "corrected RMSE (m)", "corrected NEES, straight", "navigation RMSE (m)", "planner fallbacks",
    ]  # fmt: skip
    if not turn_column:
        del header[4]
    if not rows_only:
        print(f"band of {ref['runs']} runs: [{lo:.2f}, {hi:.2f}]; reference {ref['name']}")
        print("| " + " | ".join(header) + " |")
        print("|" + "---|" * len(header))
    for r in rows:
        vs = (
            "—"
            if r["ratio"] is None
            else "{:+.0f} % [{:+.0f}, {:+.0f}]".format(*(100 * (x - 1) for x in r["ratio"]))
        )
        label = _label(r["name"])
        cells = [
            *(label if turn_column else label[:4]),
            f"{r['rmse']:.1f}",
            vs,
            _join(r["straights"], ".1f"),
            "—" if r["turns"] is None else f"{r['turns']:.1f}",
            f"{r['inside']:.2f}",
            _join(r["pos_vel"], ".1f"),
            _join(r["corrected"], ".0f"),
            _join(r["corrected_nees"], ".0f"),
            _join(r["navigation"], ".0f"),
            str(r["fallbacks"]),
        ]
        print("| " + " | ".join(cells) + " |")
    for r in [] if rows_only else rows:
        if r["bias_std_ratio"]:
            v = r["bias_std_ratio"]
            best = ", ".join(f"{k} {x:.2f}" for k, x in sorted(v.items(), key=lambda kv: kv[1])[:4])
            print(
                f"{r['name']}: bias_std_ratio {min(v.values()):.2f}-{max(v.values()):.2f}; smallest: {best}"
            )


if __name__ == "__main__":
    args = sys.argv[1:]
    main([a for a in args if a != "--rows"], rows_only="--rows" in args)
