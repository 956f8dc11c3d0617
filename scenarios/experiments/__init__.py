"""The experiments a scenario file can run, and the protocol they follow.

An experiment is a module with a configuration model and functions over plain data; the
runner (:mod:`scenarios.runner`) knows nothing else about it:

* ``Config``: the pydantic model of its scenario files (a :class:`scenarios.config.ScenarioConfig`);
* ``outputs(config) -> {name: shape}``: the arrays one run returns (the runner checks saved runs
  against it);
* ``run_once(config, seed) -> {name: array}``: one seeded Monte-Carlo run;
* optionally ``run_batch(config, seeds) -> [{name: array}, ...]``: several runs computed together
  (the loops of :mod:`scenarios.experiments.loop` step them in lockstep), each exactly as
  ``run_once`` gives it; the runner uses it when present;
* ``summarise(config, results) -> dict``: the JSON-ready numbers of a list of runs, with a
  ``metrics`` entry;
* ``curves(config, results) -> {name: (K,) array}``: per-time curves (RMSE over the runs), saved as
  ``OUT/curves.csv``;
* ``table(summary) -> str``: Markdown for ``table.md`` and the terminal;
* ``figures(config, summary, results, folder) -> [paths]``: PNG figures;
* ``HEADLINE``: ``{flattened summary key: (label with unit, "rms" | "mean" | None)}``, the numbers a
  sweep plots and gives 95 % intervals over runs for: ``"rms"`` an RMSE, ``"mean"`` the mean over
  runs of a per-run value, positive like a NEES (:func:`scenarios.sweep.interval`), ``None`` none;
* with a planner, ``planner_view(config, result) -> {name: array}``: one run as a solver comparison
  reads it (the fused track's ``pos2``/``vel2``, ``uav_xy``, ``truth_xy`` and the planner's per-step
  ``solve_ms``, ``iterations``, ``failed``, ``fallback``, ``cost``, ``violation``); ``run_once`` then
  also takes ``observer``, called with every step's record (:class:`scenarios.experiments.loop.Step`,
  whose ``snapshot()`` is the planner's input).

Adding an experiment is adding a module here and a line in :data:`EXPERIMENTS`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from scenarios.config import ScenarioConfig
from scenarios.experiments import attitude, closed_loop, tracking


class Experiment(Protocol):
    Config: type[ScenarioConfig]

    def outputs(self, config) -> dict[str, tuple[int, ...]]: ...

    def run_once(self, config, seed: int) -> dict[str, np.ndarray]: ...

    def summarise(self, config, results: list[dict]) -> dict: ...

    def curves(self, config, results: list[dict]) -> dict[str, np.ndarray]: ...

    def table(self, summary: dict) -> str: ...

    def figures(self, config, summary: dict, results: list[dict], folder: Path) -> list[Path]: ...

    HEADLINE: dict[str, tuple[str, str | None]]


EXPERIMENTS: dict[str, Experiment] = {"attitude": attitude, "tracking": tracking, "closed-loop": closed_loop}
