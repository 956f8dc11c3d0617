"""The tables of docs/bias-aware-fusion.md from finished run folders of the closed loop.

    python docs/data/bias_tables.py [--json OUT] [--group] REFERENCE FOLDER... [--group REFERENCE FOLDER...]

Every folder is a ``cooptrack run`` of one scenario with the same seeds; REFERENCE is the one the
fused RMSE of the others is compared with, run by run (the ratio of the RMSEs and its 95 % interval
from a paired bootstrap over the runs). Everything is computed from the saved runs
(``runs/*.npz``) after the scenario's transient: the fused NEES of (x, vx, y, vy) on each straight
segment and in the turns, the share of straight steps whose run-averaged NEES lies inside the 95 %
band of the run count, the position-only and velocity-only NEES (2 dof each), the local tracks'
RMSE and NEES, and the planner's fallbacks; printed beside the table, each row's shares of straight
steps below and above the band, straight by straight. A folder named
``paper-6.2X-NOISEPOINT-OFFSETS-FILTER`` (``-signed`` for the signed turns, ``-rate`` for CTR,
``-fused-rate`` for CTR in the fused filter alone) is shown in those columns, any other by its name.
``--group REFERENCE FOLDER...`` (repeated) puts several groups, each with its own reference, into
one table; ``--json OUT`` writes them with each folder's command and commit, from which
``make docs`` renders a marked table (``<!-- table: bias-fusion data/OUT -->``,
:func:`scenarios.doctables.bias_fusion`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from scenarios.doctables import render_data


def load(folder: Path):
    """The folder's summary, its runs' arrays stacked, and the commits that computed its runs."""
    s = json.loads((folder / "summary.json").read_text())
    runs = [np.load(p) for p in sorted((folder / "runs").glob("run-*.npz"))]
    commits = sorted({str(json.loads(str(r["__meta__"]))["code"].get("commit"))[:7] for r in runs})
    return s, {k: np.stack([r[k] for r in runs]) for k in runs[0].files if k != "__meta__"}, commits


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
    s, d, computed = load(folder)
    R, K = d["fused/nees"].shape
    keep, segs, straight, turns = masks(s, K)
    lo, hi = chi2.ppf([0.025, 0.975], 4 * R) / R
    ms = d["fused/pos2"][:, keep].mean(axis=1)
    nees, uavs = d["fused/nees"], s["uavs"]
    step = nees.mean(axis=0)  # the run-averaged NEES of every step
    per_step = step[straight]
    out = {
        "name": folder.name,
        "runs": R,
        "band": (float(lo), float(hi)),
        "rmse": float(np.sqrt(ms.mean())),
        "ratio": None if ref_ms is None else ratio(ms, ref_ms),
        "straights": [float(nees[:, m].mean()) for lab, m in segs if lab == "straight" and m.any()],
        "turns": float(nees[:, turns].mean()) if turns.any() else None,
        "inside": float(np.mean((per_step >= lo) & (per_step <= hi))),
        "outside": [  # per straight, the shares of its steps below and above the band
            [float(np.mean(step[m] < lo)), float(np.mean(step[m] > hi))]
            for lab, m in segs
            if lab == "straight" and m.any()
        ],
        "pos_vel": [float(d[f"fused/nees_{p}"][:, straight].mean()) for p in ("pos", "vel")],
        "corrected": [float(np.sqrt(d[f"corrected/{u}/pos2"][:, keep].mean())) for u in uavs],
        "corrected_nees": [float(d[f"corrected/{u}/nees"][:, straight].mean()) for u in uavs],
        "navigation": [float(np.sqrt(d[f"navigation/{u}/pos2"][:, keep].mean())) for u in uavs],
        "fallbacks": int(d["planner/fallback"].sum()),
        "bias_std_ratio": s["consistency"].get("bias_std_ratio"),
        "command": command(s),
        "commit": commit(s, computed),
    }
    return out, ms


def command(s) -> str:
    """The command that made a folder, from its summary's provenance (a run or a replay)."""
    prov = s["provenance"]
    sets = [o for o in prov["overrides"] if not o.startswith(("monte_carlo.runs=", "replay="))]
    replay = next((o.split("=", 1)[1].strip('"') for o in prov["overrides"] if o.startswith("replay=")), None)
    head = f"cooptrack replay {Path(replay).name}" if replay else f"cooptrack run {s['scenario']}"
    return " ".join([head, f"--runs {s['runs']}", *(f"--set '{o}'" for o in sets)])


def commit(s, computed=()) -> str:
    """The short commit a folder was made at ("(modified)" with local changes); where its runs were
    computed at other commits (a folder that resumed runs copied from another), those commits."""
    git = s["provenance"]["git"]
    made = (git["commit"] or "unknown")[:7]
    if computed and list(computed) != [made]:
        return ", ".join(computed) + f" (runs; summary {made})"
    return made + (" (modified)" if git["dirty"] else "")


def measure(folders) -> dict:
    """One group of rows, the first folder the reference, each with its command and commit."""
    ref, ref_ms = row(Path(folders[0]), None)
    rows = [ref] + [row(Path(f), ref_ms)[0] for f in folders[1:]]
    return {"reference": ref["name"], "band": ref["band"], "rows": rows}


def main(argv):
    """Print the table of one or more groups (``--group REFERENCE FOLDER...``, each compared with its
    own reference; without ``--group`` the folders are one group); ``--json OUT`` also writes the
    groups, with each folder's command and commit, for ``make docs``."""
    out = None
    if "--json" in argv:
        i = argv.index("--json")
        out = Path(argv[i + 1])
        del argv[i : i + 2]
    groups, current = [], None
    for a in argv:
        if a == "--group":
            current = []
            groups.append(current)
        elif current is None:
            current = [a]
            groups.append(current)
        else:
            current.append(a)
    data = {
        "command": "python docs/data/bias_tables.py " + " ".join(argv),
        "groups": [measure(g) for g in groups],
    }
    if out is not None:
        out.write_text(json.dumps(data, indent=1) + "\n")
    for g in data["groups"]:
        lo, hi = g["band"]
        print(f"band of {g['rows'][0]['runs']} runs: [{lo:.2f}, {hi:.2f}]; reference {g['reference']}")
    print(render_data("bias-fusion", data))
    for g in data["groups"]:
        for r in g["rows"]:
            shares = "; ".join(f"{100 * b:.0f} % below, {100 * a:.0f} % above" for b, a in r["outside"])
            print(f"{r['name']}: straight steps outside the band, straight by straight: {shares}")
            if r["bias_std_ratio"]:
                v = r["bias_std_ratio"]
                best = ", ".join(f"{k} {x:.2f}" for k, x in sorted(v.items(), key=lambda kv: kv[1])[:4])
                lo, hi = min(v.values()), max(v.values())
                print(f"{r['name']}: bias_std_ratio {lo:.2f}-{hi:.2f}; smallest: {best}")


if __name__ == "__main__":
    main(sys.argv[1:])
