"""Each track's horizontal position RMSE per segment of the target's path (straights and turns).

    python docs/data/segment_rmse.py FOLDER [FOLDER ...] [--velocity]

FOLDER is a finished closed-loop run folder (``cooptrack run paper-6.2a``). The segments are the
scenario's turn windows and the straights between them (the NEES segments of its summary); the
first segment starts after ``metrics.transient_s``. Prints one Markdown row per folder and track:
the RMSE over all runs and the steps of each segment (m; with ``--velocity`` the velocity's, m/s).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def segments(cfg: dict) -> list[tuple[str, float, float]]:
    """``(label, start, end)`` of the straights and turns of the target's path, after the transient."""
    t0, end = cfg["metrics"]["transient_s"], cfg["time"]["duration"]
    out, t = [], t0
    for turn in sorted(cfg["target"]["turns"], key=lambda x: x["start"]):
        if turn["start"] > t:
            out.append(("straight", t, turn["start"]))
        side = "right" if turn["rate"] < 0 else "left"
        out.append((f"{side} turn", max(turn["start"], t), turn["end"]))
        t = turn["end"]
    if t < end:
        out.append(("straight", t, end))
    return out


def table(folder: Path, quantity: str = "pos2") -> list[str]:
    cfg = json.loads((folder / "summary.json").read_text())["provenance"]["config"]
    t = np.arange(round(cfg["time"]["duration"] / cfg["time"]["dt"]) + 1) * cfg["time"]["dt"]
    files = sorted((folder / "runs").glob("run-*.npz"))
    segs = segments(cfg)
    tracks = [f"{m}/{u['name']}/{quantity}" for m in ("navigation", "corrected") for u in cfg["uavs"]]
    tracks.append(f"fused/{quantity}")
    fmt = "{:.0f}" if quantity == "pos2" else "{:.2f}"
    sq = {k: [] for k in tracks}
    for f in files:
        with np.load(f) as z:
            for k in tracks:
                sq[k].append(z[k])
    rows = []
    for k in tracks:
        e2 = np.stack(sq[k])  # runs x steps, squared horizontal error
        cells = [fmt.format(np.sqrt(e2[:, (t >= a) & (t < b)].mean())) for _, a, b in segs]
        rows.append(f"| {folder} | {k.rsplit('/', 1)[0].replace('/', ' ')} | " + " | ".join(cells) + " |")
    head = "| folder | track | " + " | ".join(f"{s} {a:g}-{b:g} s" for s, a, b in segs) + " |"
    return [head, "|" + "---|" * (len(segs) + 2), *rows, f"({len(files)} runs)"]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--velocity", action="store_true", help="the velocity's RMSE instead of the position's")
    args = ap.parse_args(argv)
    for folder in args.folders:
        print("\n".join(table(folder, "vel2" if args.velocity else "pos2")), end="\n\n")


if __name__ == "__main__":
    main()
