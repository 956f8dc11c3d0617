"""Replays of a finished closed-loop run folder: its UAVs fly their recorded paths again while the
sensing, the attitude correction, the localisation and every filter run anew, e.g. with other filter
settings.

A run of the closed loop draws its random numbers from its own seed's stream, and none of them
depends on the filters or the planner, so run ``r`` of a replay sees exactly the measurements run
``r`` of the folder saw along the same paths. With the folder's own settings a replay therefore
reproduces the recorded run bit for bit; with other filter settings it shows what those filters make
of the same data, the planner's influence on the geometry held fixed (the planner is not run: its
recorded outputs are copied). What may change is :data:`MAY_DIFFER`; everything else decides the
paths or the draws and must be the folder's.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from nmpc.controller import BatchStep
from scenarios.config import (
    MAX_SUMMARY_BYTES,
    ScenarioError,
    fingerprints,
    read_regular,
    regular_file_problem,
)
from scenarios.experiments.common import PLANNER_KEYS, planner_entries

#: the keys a replay may set differently from the folder it replays (dotted: one key of a table)
MAY_DIFFER = (
    "name",
    "description",
    "filter",
    "fused_filter",
    "fusion",
    "noise_point",
    "correction",
    "metrics",
    "replay",
    "monte_carlo.runs",
)


def folder_config(folder: Path) -> tuple[dict, str, str]:
    """``(configuration, source, fingerprint)`` of a finished run folder, from its ``summary.json``;
    a ``ValueError`` in one line if there is none."""
    path = Path(folder) / "summary.json"
    try:
        p = json.loads(read_regular(path, MAX_SUMMARY_BYTES))["provenance"]
        return p["config"], str(p["source"]), str(p["fingerprint"])
    except ScenarioError as e:  # missing, not a regular file, too large, unreadable
        why = str(e).removeprefix(f"{path}: ").removeprefix("cannot read (").removesuffix(")")
    except (ValueError, KeyError, TypeError) as e:
        why = f"{type(e).__name__}: {e}"
    raise ValueError(f"{path}: not the summary of a finished run folder ({why})")


def _first_difference(ours, theirs, path=""):
    """The first dotted key whose values differ, outside :data:`MAY_DIFFER`, with both values."""
    if path.removeprefix(".") in MAY_DIFFER:
        return None
    if isinstance(ours, dict) and isinstance(theirs, dict):
        for k in sorted(set(ours) | set(theirs)):
            d = _first_difference(ours.get(k), theirs.get(k), f"{path}.{k}")
            if d is not None:
                return d
        return None
    if isinstance(ours, list) and isinstance(theirs, list) and len(ours) == len(theirs):
        for i, (a, b) in enumerate(zip(ours, theirs, strict=True)):
            d = _first_difference(a, b, f"{path}.{i}")
            if d is not None:
                return d
        return None
    return None if ours == theirs else (path.removeprefix("."), ours, theirs)


def check(cfg) -> None:
    """``ValueError`` (one line) unless ``cfg`` may replay the folder ``cfg.replay``: a finished run
    folder of the same experiment, whose configuration still reads as it did (its fingerprint), equal
    to ``cfg`` outside :data:`MAY_DIFFER`, with at least ``cfg.monte_carlo.runs`` runs."""
    folder = cfg.replay
    data, _, fingerprint = folder_config(folder)
    if data.get("experiment") != cfg.experiment:
        raise ValueError(f"replay = {str(folder)!r}: a run folder of experiment {data.get('experiment')!r}")
    theirs = type(cfg).model_validate(data)
    if fingerprint not in fingerprints(theirs):
        raise ValueError(
            f"replay = {str(folder)!r}: its configuration no longer gives the runs it was made for "
            "(the configuration's keys changed since); rerun it first"
        )
    d = _first_difference(cfg.model_dump(mode="json"), theirs.model_dump(mode="json"))
    if d is not None:
        key, a, b = d
        allowed = ", ".join(k for k in MAY_DIFFER if k not in ("name", "description", "replay"))
        raise ValueError(
            f"replay = {str(folder)!r}: {key} = {a!r} differs from the folder's {b!r}; a replay flies "
            f"the recorded paths with the recorded draws, so only {allowed} may differ"
        )
    if cfg.monte_carlo.runs > theirs.monte_carlo.runs:
        raise ValueError(
            f"monte_carlo.runs = {cfg.monte_carlo.runs}: the replayed folder {str(folder)!r} has "
            f"{theirs.monte_carlo.runs} runs (1 to {theirs.monte_carlo.runs} allowed)"
        )


#: Largest run file a replay opens to read its header (bytes).
MAX_RUN_FILE_BYTES = 4 * 2**30


def recorded_runs(folder: Path, seeds) -> list[dict[str, np.ndarray]]:
    """The saved arrays of the folder's runs of ``seeds``, in that order (found by the seed in each
    run file's header); a ``ValueError`` naming the first seed the folder has no run of."""
    by_seed = {}
    for path in sorted((Path(folder) / "runs").glob("run-*.npz")):
        if regular_file_problem(path, MAX_RUN_FILE_BYTES):
            continue  # a device, a FIFO, a folder: never opened
        try:
            with np.load(path) as z:
                by_seed[int(json.loads(str(z["__meta__"]))["seed"])] = path
        except (OSError, ValueError, EOFError, KeyError, TypeError):
            continue  # unreadable: as if missing
    out = []
    for s in seeds:
        if s not in by_seed:
            raise ValueError(
                f"replay = {str(folder)!r}: no saved run of seed {s} (run files in {folder}/runs)"
            )
        with np.load(by_seed[s]) as z:
            out.append({k: z[k] for k in z.files if k != "__meta__"})
    return out


class FlownPlans:
    """The planner stage of a replay: at each step the recorded controls and planner outputs of
    every run of the batch (no plan is solved; the applied control stands for the plan)."""

    def __init__(self, runs: list[dict]):
        entries = [planner_entries(r, "planner/") for r in runs]  # an older folder's: NaN for what it lacks
        self.rec = {k: np.stack([e[k] for e in entries]) for k in PLANNER_KEYS}
        self.rec["controls"] = np.stack([r["planner/controls"] for r in runs])

    def close(self) -> None:
        pass

    def step(self, k, states, fused, measured) -> BatchStep:
        c = self.rec["controls"][:, k]
        return BatchStep(
            controls=c, plans=c[:, :, None], **{key: self.rec[key][:, k] for key in PLANNER_KEYS}
        )


class FlownPaths:
    """The dynamics stage of a replay: the UAV states every run of the batch recorded at the next step."""

    def __init__(self, runs: list[dict]):
        self.states = np.stack([r["uav/states"] for r in runs])  # (R, K + 1, n, 5)

    @property
    def start(self) -> np.ndarray:
        return self.states[:, 0]

    def step(self, k, states, plan):
        return self.states[:, k + 1]
