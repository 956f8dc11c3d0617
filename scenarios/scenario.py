"""Loading scenarios: a TOML file is the whole experiment (shipped ones live in ``scenarios/files``)."""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

from nmpc.solvers import DEFAULT_SOLVER
from scenarios.config import (
    ADDED,  # noqa: F401 - re-exported: the keys added before schema 1
    ScenarioConfig,
    ScenarioError,
    apply_override,
    fingerprinted,
    fingerprints,
    read_toml,
    validate,
)
from scenarios.experiments import EXPERIMENTS

FILES = Path(__file__).resolve().parent / "files"
#: Tables whose ``options`` are those of their ``solver``, and that solver's default.
SOLVER_TABLES = {"planner": DEFAULT_SOLVER}


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated experiment: its typed ``config``, where it came from, the overrides applied and
    ``labels``, which flag set which key (for messages: ``{"monte_carlo.runs": "--runs"}``)."""

    config: ScenarioConfig
    source: str
    overrides: tuple[str, ...] = ()
    labels: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def description(self) -> str:
        return self.config.description

    @property
    def experiment(self):
        return EXPERIMENTS[self.config.experiment]

    def resolved(self) -> dict:
        """The whole configuration, defaults included, as JSON-ready data (SI units)."""
        return self.config.model_dump(mode="json")

    def fingerprint(self) -> str:
        """Hash of everything that determines a run's result (:func:`scenarios.config.fingerprint`)."""
        return self.fingerprints()[0]

    def fingerprints(self) -> tuple[str, ...]:
        """The fingerprints a run folder of this scenario may carry: the current one, then the
        legacy one of folders made before schema 1 (:func:`scenarios.config.fingerprints`). Computed
        once (the configuration is frozen): every run's task header asks for them."""
        return self._fingerprints

    @cached_property
    def _fingerprints(self) -> tuple[str, ...]:
        return fingerprints(self.config)

    def fingerprinted(self) -> dict:
        """What the fingerprint hashes (:func:`scenarios.config.fingerprinted`), computed once."""
        return self._fingerprinted

    @cached_property
    def _fingerprinted(self) -> dict:
        return fingerprinted(self.config)

    def resolved_data(self) -> dict:
        """:meth:`resolved`, computed once (do not modify it)."""
        return self._resolved

    @cached_property
    def _resolved(self) -> dict:
        return self.resolved()


def shipped() -> dict[str, Path]:
    """Shipped scenario names and their files."""
    return {p.stem: p for p in sorted(FILES.glob("*.toml"))}


def from_data(data: dict, source: str, overrides=(), labels=None) -> Scenario:
    """Validate a parsed document (after applying ``key=value`` overrides to a copy of it).

    A table's ``options`` belong to its ``solver``: when an override changes a table's solver (e.g.
    ``planner.solver=gradient`` on a file whose options are IPOPT's), the file's options of that table
    are dropped, so the new solver starts from its own defaults (plus any options the overrides set)."""
    original = data
    data = _overridden(original, overrides)
    changed = [
        table
        for table, default in SOLVER_TABLES.items()
        if isinstance(original.get(table), dict)
        and "options" in original[table]
        and isinstance(data.get(table), dict)
        and data[table].get("solver", default) != original[table].get("solver", default)
    ]
    if changed:
        original = copy.deepcopy(original)
        for table in changed:
            del original[table]["options"]
        data = _overridden(original, overrides)
    kind = data.get("experiment")
    if not isinstance(kind, str) or kind not in EXPERIMENTS:
        allowed = ", ".join(map(repr, EXPERIMENTS))
        raise ScenarioError(
            "experiment: missing required key" + f" (one of {allowed})"
            if kind is None
            else f"experiment = {kind!r}: must be one of {allowed}"
        )
    config = validate(EXPERIMENTS[kind].Config, data, labels)
    return Scenario(config, source, tuple(overrides), dict(labels or {}))


def _overridden(data: dict, overrides) -> dict:
    data = copy.deepcopy(data)
    for o in overrides:
        apply_override(data, o)
    return data


def load(name_or_path: str, overrides=(), labels=None) -> Scenario:
    """Load a shipped scenario by name or a file by path, apply ``key=value`` overrides, validate.

    ``labels``: where override values came from, for the messages (``{"monte_carlo.runs": "--runs"}``).
    """
    files = shipped()
    path = files.get(name_or_path) or Path(name_or_path)
    if path.exists() and not path.is_file():
        raise ScenarioError(f"scenario {name_or_path!r}: not a regular file (a TOML file or a shipped name)")
    if not path.is_file():
        known = ", ".join(files)
        raise ScenarioError(f"scenario {name_or_path!r}: no such shipped scenario or file (shipped: {known})")
    source = f"shipped scenario {name_or_path}" if name_or_path in files else str(path)
    return from_data(read_toml(path), source, overrides, labels)


def replay(folder, overrides=(), labels=None) -> Scenario:
    """The replay of a finished closed-loop run folder (:mod:`scenarios.experiments.replay`): the
    folder's configuration with ``replay`` set to the folder, then ``overrides`` (the filter, the
    noise point, the correction, the metrics, fewer runs)."""
    from scenarios.experiments.replay import folder_config

    try:
        config, source, _ = folder_config(folder)
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    here = f"replay={json.dumps(str(folder))}"
    return from_data(config, f"replay of {folder} ({source})", (here, *overrides), labels)
