"""How far the corrected localisation is off with no random error at all, along recorded paths.

    python docs/data/correction_leak.py FOLDER [--run R] [--every N]

FOLDER is a finished closed-loop run folder (``cooptrack run paper-6.2a``): its run R's UAV paths
are flown again with every random error set to zero, so each UAV sees the target and the platform
through its systematic offsets alone. At every N-th step each UAV corrects its attitude and
localises the target; the script prints, per UAV, the mean and the RMS of the corrected
localisation's horizontal error for both correction weights (``correction.weights = "covariance"``
and ``"paper"``), with every offset, without the platform sensor's range offset, and with that
offset and the attitude offsets alone.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from estimation.attitude import localise
from scenarios.experiments import closed_loop as cl
from scenarios.experiments.common import correction_tools
from scenarios.experiments.replay import folder_config
from scenarios.scenario import from_data


def _only(cfg: dict, keep: set[str]) -> dict:
    """``cfg`` with the systematic offsets not in ``keep`` set to zero (``"target"``, ``"platform
    range"``, ``"platform angles"``, ``"attitude"``)."""
    cfg = json.loads(json.dumps(cfg))
    for u in cfg["uavs"]:
        if "target" not in keep:
            u["target_sensor"]["range_systematic"] = 0.0
            u["target_sensor"]["angle_systematic"] = [0.0, 0.0]
        if "platform range" not in keep:
            u["platform_sensor"]["range_systematic"] = 0.0
        if "platform angles" not in keep:
            u["platform_sensor"]["angle_systematic"] = [0.0, 0.0]
        if "attitude" not in keep:
            u["attitude"]["systematic"] = [0.0, 0.0, 0.0]
    return cfg


ALL = {"target", "platform range", "platform angles", "attitude"}
#: the offsets of each row: all, all but the platform range, the platform range with the attitude
CASES = {
    "all": ALL,
    "all but the platform sensor's range": ALL - {"platform range"},
    "the platform sensor's range and the attitude": {"platform range", "attitude"},
}


def leak(cfg, states, every: int) -> np.ndarray:
    """``(steps, n)`` horizontal error (m) of each UAV's corrected localisation along ``states``
    (``(K + 1, n, 5)``), every ``every``-th step, with no random error."""
    sensing = cl.Sensing(cfg, [0])
    width = sensing.draws.width
    sensing.draws.at = lambda k: np.zeros((1, width))  # every white error zero
    corrector, _ = correction_tools(cfg.correction, len(cfg.platforms))
    correction = cl.Correction(cfg, corrector)
    out = []
    for k in range(0, len(states), every):
        seen = sensing.step(k, states[k][None])
        att, _ = correction.step(seen)
        X = localise(seen.rtk, att, seen.z_target)  # (1, n, 3)
        out.append(np.hypot(*(X[0, :, :2] - seen.target[:2]).T))
    return np.array(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--run", type=int, default=0)
    ap.add_argument("--every", type=int, default=10)
    a = ap.parse_args(argv)
    data, source, _ = folder_config(a.folder)
    with np.load(a.folder / "runs" / f"run-{a.run:05d}.npz") as z:
        states = z["uav/states"]
    rows = []
    for offsets, keep in CASES.items():
        for weights in ("covariance", "paper"):
            d2 = _only(data, keep)
            d2["correction"]["weights"] = weights
            cfg = from_data(d2, source).config
            e = leak(cfg, states, a.every)
            for i, u in enumerate(cfg.uavs):
                rows.append((offsets, weights, u.name, e[:, i].mean(), np.sqrt(np.mean(e[:, i] ** 2))))
    print(f"{a.folder}, run {a.run}, every {a.every}-th step, no random error")
    print("| offsets | correction.weights | UAV | mean horizontal error (m) | RMS (m) |")
    print("|---|---|---|---|---|")
    for offsets, weights, name, mean, rms in rows:
        print(f"| {offsets} | `{weights}` | {name} | {mean:.1f} | {rms:.1f} |")


if __name__ == "__main__":
    main()
