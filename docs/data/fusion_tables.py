"""The two fusion structures side by side, from two ``cooptrack reproduce tracking`` folders.

    python docs/data/fusion_tables.py CENTRAL_FOLDER LOCAL_INFORMATION_FOLDER

Each folder holds ``paper-6.2a``, ``paper-6.2b`` and ``paper-6.2c`` run folders (``summary.json``).
Prints one Markdown row per scenario and structure (the scenarios both folders hold): the fused
position RMSE after the transient, over the whole run and at the final time, the fused velocity
RMSE after the transient, the fused NEES and each UAV's corrected track.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

NAMES = ("paper-6.2a", "paper-6.2b", "paper-6.2c")


def row(name: str, label: str, folder: Path) -> str:
    s = json.loads((folder / name / "summary.json").read_text())
    m = s["metrics"]
    f = m["fused"]
    uavs = [u["name"] for u in s["provenance"]["config"]["uavs"]]
    corrected = " / ".join(f"{m[f'corrected/{u}']['rmse_pos_m']:.1f}" for u in uavs)
    cells = (
        f"{f['rmse_pos_m']:.2f}",
        f"{f['rmse_pos_whole_m']:.1f}",
        f"{f['rmse_pos_final_m']:.1f}",
        f"{f['rmse_vel_mps']:.3f}",
        f"{s['nees']['fused_mean']:.1f}",
        corrected,
    )
    short = name.removeprefix("paper-")
    return f"| {short[:3]}({short[3:]}) | {label} | " + " | ".join(cells) + " |"


def main(argv=None) -> None:
    central, local = map(Path, (argv or sys.argv[1:]))
    print(
        "| scenario | fusion | fused, t ≥ 100 s (m) | whole run (m) | final (m) | fused velocity (m/s) | "
        "fused NEES | corrected, per UAV (m) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name in NAMES:
        if (central / name / "summary.json").exists() and (local / name / "summary.json").exists():
            print(row(name, "`central`", central))
            print(row(name, "`local-information`", local))


if __name__ == "__main__":
    main()
