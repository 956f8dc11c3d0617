"""The scenario file: its common tables, reading it (TOML, ``--set`` overrides) and one-line errors.

Every experiment's configuration is a :class:`ScenarioConfig` subclass whose tables are the typed
settings objects the code itself takes (``estimation`` and ``nmpc`` configs); validation is theirs.
A validation error becomes a :class:`ScenarioError` whose one-line message names the key path as
written in the file (``uavs[0].attitude.systematic_deg``), the value given and what is allowed.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import stat
import tomllib
from pathlib import Path
from typing import Annotated, get_args, get_origin

import numpy as np
from pydantic import AfterValidator, BaseModel, Field, Tag, ValidationError, model_validator

from estimation.config import (
    Config,
    NonNegativeFloat,
    PositiveFloat,
    discriminator_key,
    field_type,
    is_union,
    non_default,
    unwrap,
)

#: Longest run (time steps per run) and most runs a scenario may ask for; the file and the CLI share them.
MAX_STEPS = 1_000_000
MAX_RUNS = 100_000
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


class ScenarioError(ValueError):
    """A scenario file or override that is not valid (one line, names the key)."""


def _check_name(v: str) -> str:
    if not _NAME.fullmatch(v):
        raise ValueError(
            f"{v!r} is not a valid name: use 1-64 letters, digits, '.', '_' or '-', starting with a "
            "letter or digit (it names folders and files)"
        )
    return v


Name = Annotated[str, AfterValidator(_check_name)]


class Time(Config):
    """The simulated time span."""

    duration: PositiveFloat
    """Length of one run (s)."""
    dt: Annotated[float, Field(ge=1e-3, le=100.0)]
    """Sample time (s)."""

    @property
    def steps(self) -> int:
        """Number of steps after t = 0."""
        return int(round(self.duration / self.dt))

    @property
    def times(self) -> np.ndarray:
        """The sample times ``k dt``, k = 0 .. steps (s)."""
        return np.arange(self.steps + 1) * self.dt

    @model_validator(mode="after")
    def _fits(self):
        if self.dt > self.duration:
            raise ValueError(f"dt = {self.dt:g} s: must be <= duration ({self.duration:g} s)")
        if not math.isclose(self.steps * self.dt, self.duration, rel_tol=1e-9):
            raise ValueError(
                f"duration = {self.duration:g} s: must be a whole number of steps of dt ({self.dt:g} s)"
            )
        if self.steps > MAX_STEPS:
            raise ValueError(
                f"duration / dt = {self.steps:.3g} steps: must be <= {MAX_STEPS} steps per run "
                "(shorten the duration or lengthen dt)"
            )
        return self


class MonteCarlo(Config):
    """How many seeded runs, from which base seed (run r uses the seed of (seed, r))."""

    runs: Annotated[int, Field(ge=1, le=MAX_RUNS)] = 100
    """Number of Monte-Carlo runs."""
    seed: Annotated[int, Field(ge=0, lt=2**63)] = 0
    """Base seed."""


class Metrics(Config):
    """How the one-number metrics are formed."""

    transient_s: NonNegativeFloat = 100.0
    """Start-up span excluded from the time-averaged RMSE (s); the final-time RMSE is reported too."""


class ScenarioConfig(Config):
    """What every scenario file has; an experiment adds its own tables."""

    name: Name
    """Scenario name (the default output folder is ``out/NAME``)."""
    description: str = ""
    """One line shown by ``cooptrack list`` and in the reports."""
    experiment: str
    """Which experiment runs the file."""
    time: Time
    """The simulated time span."""
    monte_carlo: MonteCarlo = MonteCarlo()
    """Run count and base seed."""
    metrics: Metrics = Metrics()
    """How the one-number metrics are formed."""

    @model_validator(mode="after")
    def _transient_inside_the_run(self):
        if self.metrics.transient_s >= self.time.duration:
            raise ValueError(
                f"metrics.transient_s = {self.metrics.transient_s:g} s: must be < time.duration "
                f"({self.time.duration:g} s); a shortened run needs a shorter transient too, e.g. "
                f"--set metrics.transient_s={_round(self.time.duration / 5):g}"
            )
        return self


def _round(x: float) -> float:
    """``x`` to one significant digit (a value to suggest)."""
    return float(f"{x:.1g}")


def unique_names(items, what: str):
    """Raise if the ``name`` of ``items`` repeat (for model validators)."""
    names = [i.name for i in items]
    if len(set(names)) != len(names):
        raise ValueError(f"{what}: names must be unique, got {names}")


# ---- reading ------------------------------------------------------------------------------------
#: Largest scenario file read (bytes): the shipped ones are 2-5 kB.
MAX_TOML_BYTES = 2**20
#: Largest ``summary.json`` read (bytes): a closed-loop one is about 20 kB.
MAX_SUMMARY_BYTES = 64 * 2**20


def regular_file_problem(path: Path, limit: int) -> str:
    """Why ``path`` may not be read (``""`` if it may): it must be a regular file (a symlink to
    one is one) of at most ``limit`` bytes. A device, a FIFO or a folder is never opened: ``/dev/zero``
    would be read without end, a FIFO would block."""
    try:
        st = os.stat(path)
    except OSError as e:
        return f"cannot read ({e.strerror or e})"
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file"
    if st.st_size > limit:
        return f"{st.st_size} bytes, more than the {limit} such a file may have"
    return ""


def read_regular(path: Path, limit: int) -> bytes:
    """The bytes of ``path``, a regular file of at most ``limit`` bytes, or a one-line ScenarioError."""
    why = regular_file_problem(path, limit)
    if not why:
        try:
            with open(path, "rb") as f:
                data = f.read(limit + 1)
            if len(data) <= limit:
                return data
            why = f"more than the {limit} bytes such a file may have"
        except OSError as e:
            why = f"cannot read ({e.strerror or e})"
    raise ScenarioError(f"{path}: {why}")


def read_toml(path: Path) -> dict:
    """The parsed TOML document of ``path`` (UTF-8 without BOM), or a one-line ScenarioError."""
    data = read_regular(path, MAX_TOML_BYTES)
    if data.startswith(b"\xef\xbb\xbf"):
        raise ScenarioError(f"{path}: starts with a byte-order mark (BOM); save it as UTF-8 without BOM")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(
            f"{path}: not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start}); save it as UTF-8"
        ) from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: malformed TOML: {e}") from None
    if not doc:
        raise ScenarioError(
            f"{path}: no keys (an empty file, or comments only); a scenario file has at least name, "
            "experiment and a [time] table (`cooptrack config paper-6.2a` prints a whole one)"
        )
    return doc


def parse_value(text: str):
    """A value of ``--set``/``--grid`` as data: its TOML reading (``3``, ``0.5``, ``"ipopt"``,
    ``[1, 2]``), or the text itself, a bare string, when it is not TOML."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_override(data: dict, assignment: str) -> None:
    """Apply ``key.path=value`` in place (value in TOML syntax, or a bare string; list items by
    index: ``uavs.0.name``). Setting ``x`` removes ``x_deg`` and vice versa: the override wins."""
    if "=" not in assignment:
        raise ScenarioError(f"--set {assignment!r}: expected key=value")
    key, text = (s.strip() for s in assignment.split("=", 1))
    value = parse_value(text)
    parts = key.split(".")
    if not all(parts):
        raise ScenarioError(f"--set {assignment!r}: empty part in the key")
    node = data
    for i, part in enumerate(parts[:-1]):
        where = ".".join(parts[: i + 1])
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(f"--set {key}: {where} is not an index of a list of {len(node)}")
            node = node[int(part)]
        else:
            node = node.setdefault(part, {})
        if not isinstance(node, dict | list):
            raise ScenarioError(f"--set {key}: {where} is not a table")
    last = parts[-1]
    if isinstance(node, list):
        where = ".".join(parts[:-1])
        raise ScenarioError(f"--set {key}: {where} is a list; set it whole (--set {where}=[...])")
    twin = last[:-4] if last.endswith("_deg") else f"{last}_deg"
    node.pop(twin, None)
    node[last] = value


def validate(model: type[BaseModel], data: dict, labels: dict[str, str] | None = None):
    """``model`` validated from ``data``, or a ScenarioError naming the first bad key.

    ``labels`` maps a key path to where its value came from (e.g. ``{"monte_carlo.runs": "--runs"}``).
    """
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise ScenarioError(error_line(e.errors(include_url=False)[0], model, data, labels or {})) from None


# ---- one-line messages ---------------------------------------------------------------------------
def _step(tp, item):
    """The type one loc item deeper, and whether that item is a union tag (not a key the user wrote)."""
    tp, meta = unwrap(tp)
    origin = get_origin(tp)
    if is_union(tp):
        members = {}
        for arg in get_args(tp):
            inner, m = unwrap(arg)
            tags = [x.tag for x in m if isinstance(x, Tag)]
            if tags:
                members[tags[0]] = inner
            elif inner is not type(None):
                members[None] = inner
        if item in members:
            return members[item], True
        return _step(members.get(None), item)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        f = tp.model_fields.get(item)
        if f is None:
            return None, False
        return field_type(f), False
    if origin in (list, tuple):
        args = get_args(tp)
        return (args[0] if args else None), False
    return None, False


def _tuple_length(tp):
    tp, _ = unwrap(tp)
    args = get_args(tp)
    return len(args) if get_origin(tp) is tuple and Ellipsis not in args else None


def _allowed_keys(tp) -> list[str]:
    tp, _ = unwrap(tp)
    if not (isinstance(tp, type) and issubclass(tp, BaseModel)):
        return []
    keys = []
    for name in tp.model_fields:
        keys.append(name)
        if issubclass(tp, Config) and name in tp.angle_fields():
            keys.append(f"{name}_deg")
    return keys


def _fmt(x):
    return f"{x:g}" if isinstance(x, float) else str(x)


def _show(v) -> str:
    """A value as the user wrote it: TOML's ``true``/``false`` for booleans, else its repr."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return "[" + ", ".join(_show(x) for x in v) + "]"
    return repr(v)


#: Longest value quoted in a message (characters); a longer one is cut.
MAX_SHOWN = 60


def _short(text: str) -> str:
    return text if len(text) <= MAX_SHOWN else text[:MAX_SHOWN] + " ..."


def error_line(err: dict, model, raw: dict, labels: dict[str, str]) -> str:
    """One line for one pydantic error: the key path as written, the value given, what is allowed."""
    loc, kind, ctx = err["loc"], err["type"], err.get("ctx", {})
    path, node, tp, in_degrees = "", raw, model, False
    parent_tp = model
    for item in loc:
        nxt, is_tag = _step(tp, item)
        if is_tag:  # a union's variant: not a key the user wrote
            tp = nxt
            continue
        parent_tp, tp = tp, nxt
        if isinstance(item, int):
            path += f"[{item}]"
            node = node[item] if isinstance(node, list | tuple) and item < len(node) else None
            continue
        if isinstance(node, dict) and item not in node and f"{item}_deg" in node:
            item, in_degrees = f"{item}_deg", True
        path += f".{item}" if path else item
        node = node.get(item) if isinstance(node, dict) else None
    key_path = re.sub(r"\[(\d+)\]", r".\1", path)
    source = labels.get(key_path)
    value = node if node is not None else err.get("input")
    shown = f"{path} = {_short(_show(value))}" + (f" (from {source})" if source else "")

    def limit(x):
        return _fmt(math.degrees(x) if in_degrees else x)

    if kind == "missing":
        if loc and isinstance(loc[-1], int):  # a vector too short
            n = _tuple_length(parent_tp)
            return f"{path.rsplit('[', 1)[0]}: must be a list of {n} numbers"
        return f"{path}: missing required key"
    if kind == "extra_forbidden":
        allowed = ", ".join(sorted(_allowed_keys(parent_tp)))
        return f"{path}: unknown key (allowed here: {allowed})"
    bounds = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}
    if kind in bounds:
        bound = next(iter(ctx.values()))
        return f"{shown}: must be {bounds[kind]} {limit(bound)}"
    if kind in ("too_short", "too_long", "tuple_type"):
        n = _tuple_length(tp)
        if n:
            return f"{shown}: must be a list of {n} numbers"
        if "min_length" in ctx and kind == "too_short":
            n = ctx["min_length"]
            return f"{path}: must have at least {n} entr{'y' if n == 1 else 'ies'}"
        return f"{shown}: must be a list"
    if kind == "union_tag_invalid":
        key = discriminator_key(tp)
        tag_path = f"{path}.{key}" if path else key
        tag = node.get(key) if isinstance(node, dict) else ctx.get("tag")
        return f"{tag_path} = {_show(tag)}: must be one of {ctx.get('expected_tags')}"
    if kind == "union_tag_not_found":
        return f"{shown}: must be a table"
    simple = {
        "finite_number": "must be finite",
        "int_type": "must be an integer",
        "int_from_float": "must be an integer",
        "float_type": "must be a number",
        "bool_type": "must be true or false",
        "string_type": "must be a string",
        "literal_error": f"must be one of {ctx.get('expected')}",
        "model_type": "must be a table",
        "dict_type": "must be a table",
        "list_type": "must be a list",
    }
    if kind == "list_type" and isinstance(value, dict):
        table = key_path
        return (
            f"{path}: a table ([{table}]) where a list is expected; write each entry as [[{table}]] "
            "(an array of tables)"
        )
    if kind in simple:
        return f"{shown}: {simple[kind]}"
    message = str(ctx.get("error", err["msg"])) if kind == "value_error" else err["msg"]
    if not path:
        return message
    model_level = isinstance(unwrap(tp)[0], type) and issubclass(unwrap(tp)[0], BaseModel)
    # a model's own check names its key relative to the model: "mu0 = ..." becomes "filter.mu0 = ..."
    return f"{path}.{message}" if model_level and re.match(r"\w+ ", message) else f"{path}: {message}"


# ---- the fingerprint of a configuration ------------------------------------------------------------
#: The version of the fingerprint's meaning: bump it when a default changes what a run computes (a
#: folder made under the old default must not resume under the new one). Adding a key whose default
#: keeps the old behaviour needs nothing: the fingerprint holds only the values that differ from
#: their defaults (:func:`estimation.config.non_default`), so earlier folders keep theirs.
SCHEMA = 1


#: What a fingerprint leaves out: the run count, the name, the description and the metrics (which
#: only shape the summary).
UNFINGERPRINTED = ("monte_carlo.runs", "name", "description", "metrics")


def fingerprinted(config: BaseModel) -> dict:
    """What :func:`fingerprint` hashes: the configuration's values that differ from their defaults,
    without :data:`UNFINGERPRINTED`."""
    cfg = non_default(config)
    cfg.get("monte_carlo", {}).pop("runs", None)
    for key in ("name", "description", "metrics"):
        cfg.pop(key, None)
    return cfg


def fingerprint(config: BaseModel) -> str:
    """Hash of everything that determines a run's result: the schema version and
    :func:`fingerprinted`."""
    cfg = fingerprinted(config)
    return hashlib.sha256(json.dumps({"schema": SCHEMA, "config": cfg}, sort_keys=True).encode()).hexdigest()[
        :16
    ]


def _flat(data, prefix="") -> dict:
    if isinstance(data, dict):
        out = {}
        for k, v in data.items():
            out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(data, list) and any(isinstance(v, dict) for v in data):
        out = {}
        for i, v in enumerate(data):
            out.update(_flat(v, f"{prefix}[{i}]"))
        return out
    return {prefix: data}


def differences(
    theirs: dict, ours: dict, missing: str = "its default", most: int = 3, added=True, unchanged=()
) -> str:
    """The keys whose values differ between two configurations (nested data), as ``key = A there,
    B here``, at most ``most`` of them (and how many more), leaving out :data:`UNFINGERPRINTED`; a
    key one side lacks shows ``missing``; with ``added`` false, keys only ``ours`` has (options
    added since ``theirs`` was written) are left out; ``unchanged``: keys ``ours`` has alone that
    are known to behave as before they existed (as :data:`ADDED`: ``{key: value}``), left out
    when at that value. ``""`` if none differ."""
    a, b = _flat(theirs), _flat(ours)
    skip = tuple(UNFINGERPRINTED)
    unchanged = dict(unchanged)

    def same_as_before(k):
        return k not in a and k in unchanged and b.get(k) == unchanged[k]

    keys = [
        k
        for k in sorted(set(a) | (set(b) if added else set(a)))
        if a.get(k, missing) != b.get(k, missing)
        and not any(k == s or k.startswith(s + ".") for s in skip)
        and not same_as_before(k)
    ]
    shown = [
        f"{k} = {_short(json.dumps(a[k]) if k in a else missing)} there, "
        f"{_short(json.dumps(b[k]) if k in b else missing)} here"
        for k in keys[:most]
    ]
    more = f" and {len(keys) - most} more" if len(keys) > most else ""
    return "; ".join(shown) + more


#: Keys added before the fingerprint held only non-default values (:func:`legacy_fingerprint`), with
#: the value that behaves as before they existed.
ADDED = {
    "replay": None,
    "correction.weights": "covariance",
    "fusion": "central",
    "filter.q_rate": 3e-6,
    "filter.q_ctr": 1e-5,
    "planner.options.max_time": None,
    "planner.options.trace": False,
    "fused_filter": None,
    "planner.max_violation": None,
}


def legacy_fingerprint(config: BaseModel) -> str:
    """The fingerprint folders were made with until schema 1: every resolved value (defaults
    included), without the keys of :data:`ADDED` while they have their earlier behaviour. Accepted
    beside :func:`fingerprint`, so that those folders still resume, replot and replay."""
    cfg = config.model_dump(mode="json")
    cfg["monte_carlo"].pop("runs", None)
    for key in ("name", "description", "metrics"):
        cfg.pop(key, None)
    for key, before in ADDED.items():  # at their earlier behaviour, as if they did not exist
        *tables, last = key.split(".")
        table = cfg
        for t in tables:
            table = table.get(t) if isinstance(table, dict) else None
        if isinstance(table, dict) and last in table and table[last] == before:
            del table[last]
    return hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:16]


def fingerprints(config: BaseModel) -> tuple[str, str]:
    """The fingerprints a folder of ``config`` may carry: :func:`fingerprint`, then the legacy one."""
    return fingerprint(config), legacy_fingerprint(config)
