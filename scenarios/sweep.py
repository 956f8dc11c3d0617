"""Parameter sweeps: a grid of overrides over one scenario, every point a seeded Monte Carlo.

``--grid key=v1,v2,...`` (repeatable) gives each swept key its values (TOML syntax, as ``--set``);
the points are every combination of them, or with ``zip`` the i-th value of every key together.
Every point is validated before any run starts, so that a wrong key or value fails at once, naming
it. All points' runs are one batch on the executor (:func:`scenarios.runner.run_points`); point
``key=value+...`` is a whole run folder under ``OUT/points/`` (its runs, ``summary.json``,
``table.md``; ``cooptrack plot`` draws its figures).

The sweep's table has one row per point: the swept values, the run count, the experiment's headline
numbers (``HEADLINE``) with their 95 % interval over runs, then every other number of the point's
summary under its flattened key (``metrics.fused.rmse_pos_m``, ``planner.solve_ms_p95``, ...). It is
rewritten as each point finishes (``OUT/sweep.csv``, ``OUT/sweep.jsonl``, ``OUT/sweep.md``); the
figures plot each headline number against each swept key, one line per value of the other keys.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import optimize, special, stats

from scenarios import plots
from scenarios.config import ScenarioError, parse_value
from scenarios.output import atomic_write, make_folder, prepare_output
from scenarios.runner import Point, json_ready, provenance_record, run_points
from scenarios.scenario import Scenario, load
from scenarios.tables import markdown_table

#: Summary entries that are not numbers of the point (they are in its own summary.json).
SKIP = ("provenance", "definitions", "figures")


@dataclass(frozen=True, eq=False)
class SweepPoint:
    """One point: the swept ``values`` (key -> the value's text), its validated ``scenario`` and the
    name of its folder under ``OUT/points``."""

    values: dict[str, str]
    scenario: Scenario
    folder: str


def split_values(text: str) -> list[str]:
    """``"5,7,[1, 2],'a,b'"`` -> ``["5", "7", "[1, 2]", "'a,b'"]``: commas inside brackets, braces
    or quotes do not split."""
    out, depth, quote, cur = [], 0, None, []
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def parse_grid(items: list[str]) -> dict[str, list[str]]:
    """``["planner.horizon=5,9", ...]`` -> ``{"planner.horizon": ["5", "9"], ...}``, or a ScenarioError
    naming the item."""
    grid: dict[str, list[str]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ScenarioError(f"--grid {item!r}: expected key=value1,value2,...")
        if key in grid:
            raise ScenarioError(f"--grid {key}: given twice; list all its values in one --grid")
        values = split_values(text)
        if any(v == "" for v in values):
            raise ScenarioError(f"--grid {item!r}: an empty value")
        if len(set(values)) != len(values):
            raise ScenarioError(f"--grid {key}: a value is repeated ({text})")
        grid[key] = values
    if not grid:
        raise ScenarioError("--grid: give at least one key=value1,value2,...")
    return grid


def combinations(grid: dict[str, list[str]], zipped: bool) -> list[dict[str, str]]:
    """The points of the grid: every combination (the last key varying fastest), or with ``zipped``
    the i-th values together (all keys then need the same number of values)."""
    keys = list(grid)
    if zipped:
        lengths = {k: len(v) for k, v in grid.items()}
        if len(set(lengths.values())) > 1:
            given = ", ".join(f"{k} has {n}" for k, n in lengths.items())
            raise ScenarioError(f"--zip: every --grid needs the same number of values ({given})")
        return [dict(zip(keys, vals, strict=True)) for vals in zip(*grid.values(), strict=True)]
    return [dict(zip(keys, vals, strict=True)) for vals in itertools.product(*grid.values())]


def folder_name(values: dict[str, str]) -> str:
    """A point's folder: ``key=value+key=value``, with characters a file name should not hold replaced."""
    name = "+".join(f"{k}={v}" for k, v in values.items())
    return re.sub(r"[^A-Za-z0-9._=,+\-]", "_", name)[:200]


def sweep_points(name, grid, zipped=False, overrides=(), labels=None) -> list[SweepPoint]:
    """Every point of the sweep, validated: a ScenarioError names the first bad key or value."""
    points = []
    for values in combinations(grid, zipped):
        assignments = [f"{k}={v}" for k, v in values.items()]
        marks = {**(labels or {}), **{k: f"--grid {k}={v}" for k, v in values.items()}}
        try:
            sc = load(name, [*overrides, *assignments], marks)
        except ScenarioError as e:
            raise ScenarioError(re.sub(r"^--set ", "--grid ", str(e))) from None
        points.append(SweepPoint(values, sc, folder_name(values)))
    folders = [p.folder for p in points]
    if len(set(folders)) != len(folders):
        raise ScenarioError(
            "--grid: two points would share a folder; their values differ only in punctuation"
        )
    return points


# ---- the table -----------------------------------------------------------------------------------
def flatten(summary, prefix: str = "") -> dict[str, float]:
    """The numbers of a summary under dotted keys, list items by index (``nees.segments.0.nees_mean``,
    as ``--set`` names them); strings and the top-level :data:`SKIP` entries left out."""
    items = summary.items() if isinstance(summary, dict) else enumerate(summary)
    out = {}
    for k, v in items:
        if not prefix and k in SKIP:
            continue
        key = f"{prefix}{k}"
        if isinstance(v, dict | list | tuple):
            out.update(flatten(v, f"{key}."))
        elif isinstance(v, bool):
            out[key] = float(v)
        elif isinstance(v, int | float):
            out[key] = float(v)
    return out


def interval(values, kind: str, p: float = 0.95) -> tuple[float, float]:
    """The ``p`` interval of a Monte-Carlo number from its per-run values, inside the number's range.

    ``"mean"``: the mean over runs of a positive per-run value, itself a mean of chi-square
    variables (a NEES averaged over a run's steps): the values are taken as gamma distributed (a
    scaled chi-square; its degrees of freedom, 4 K for a consistent track over K independent steps,
    are not known: the steps are correlated and the track's scale is what is measured) and the
    interval is the profile-likelihood one of the gamma mean (:func:`_gamma_mean_interval`):
    positive and as skewed as the values, so one diverged run widens it upwards only. Values below
    zero (a signed quantity, with no range to respect) get the Student-t interval of the mean.
    ``"rms"``, an RMSE: the same interval of the mean square (each run's RMSE squared is its mean
    square; equal steps per run make their mean the pooled one), square-rooted. NaN with fewer
    than two runs."""
    if kind not in ("mean", "rms"):
        raise ValueError(f"interval kind {kind!r}: expected 'mean' or 'rms'")
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return math.nan, math.nan
    x = v**2 if kind == "rms" else v
    lo, hi = _t_interval(x, p) if (x < 0).any() else _gamma_mean_interval(x, p)
    if kind == "rms":
        return math.sqrt(lo), math.sqrt(hi)
    return lo, hi


def _t_interval(x, p: float) -> tuple[float, float]:
    half = stats.t.ppf(0.5 + p / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return float(x.mean() - half), float(x.mean() + half)


def _gamma_shape(c: float) -> float:
    """The gamma shape k with ``log k - digamma(k) = c`` (c > 0); it lies in (1/(2c), 1/c)."""

    def f(k):
        g = 0.5 / k + 1 / (12 * k**2) - 1 / (120 * k**4) if k > 1e4 else math.log(k) - special.digamma(k)
        return g - c

    return optimize.brentq(f, 0.5 / c, 1.0 / c, xtol=1e-14 / c, rtol=1e-13)


def _gamma_loglik(k: float, c: float) -> float:
    """Per value and up to a constant, the gamma log-likelihood of shape ``k`` at a mean whose
    ``c = log mean + m / mean - 1 - mean(log x)`` (m = mean(x)): ``k log k - lgamma(k) - k (c + 1)``
    written through Stirling's remainder, which stays exact for large k."""
    stirling = (
        special.gammaln(k) - ((k - 0.5) * math.log(k) - k) if k < 1e4 else 1 / (12 * k) - 1 / (360 * k**3)
    )
    return 0.5 * math.log(k) - stirling - k * c


def _gamma_mean_interval(x, p: float) -> tuple[float, float]:
    """The ``p`` profile-likelihood interval of the mean of gamma-distributed ``x`` (shape unknown):
    the means whose likelihood ratio statistic, maximised over the shape, stays below
    ``n log(1 + t^2 / (n - 1))`` (t: the Student quantile), the threshold that gives the exact
    t-interval for normal values and tends to chi-square(1)'s quantile as n grows; for chi-square
    values of any degrees of freedom it covers p from two runs on (tests/scenarios/test_sweep.py).
    A value at zero puts the lower end there; values spread by less than 1e-6 of their mean are
    normal to all purposes (the t-interval)."""
    n, m = x.size, float(x.mean())
    if (x == 0).any():
        return 0.0, _t_interval(x, p)[1]
    mean_log_ratio = float(np.mean(np.log(x / m)))  # -c at the mean, >= 0 by Jensen
    c_hat = -mean_log_ratio
    if c_hat < 5e-13:  # the coefficient of variation below 1e-6
        return _t_interval(x, p)
    top = _gamma_loglik(_gamma_shape(c_hat), c_hat)
    crit = n * math.log1p(stats.t.ppf(0.5 + p / 2, n - 1) ** 2 / (n - 1))

    def excess(mu):
        r = m / mu
        c = c_hat + (r - 1) - math.log(r)
        return 2 * n * (top - _gamma_loglik(_gamma_shape(c), c)) - crit

    lo = m / 2
    while excess(lo) < 0:
        lo /= 2
    hi = 2 * m
    while excess(hi) < 0:
        hi *= 2
    return optimize.brentq(excess, lo, m, rtol=1e-12), optimize.brentq(excess, m, hi, rtol=1e-12)


def point_row(point: SweepPoint, summary: dict, results: list[dict]) -> dict:
    """The table row of a finished point (its swept values, then its numbers)."""
    sc = point.scenario
    exp = sc.experiment
    numbers = flatten(summary)
    row: dict = {"point": point.folder, **{k: parse_value(v) for k, v in point.values.items()}}
    row["runs"] = sc.config.monte_carlo.runs
    headline = {k: v for k, v in getattr(exp, "HEADLINE", {}).items() if k in numbers}
    per_run = [flatten(exp.summarise(sc.config, [r])) for r in results] if headline else []
    for key, (_, kind) in headline.items():
        row[key] = numbers.pop(key)
        if kind is not None:
            row[f"{key} ci95 low"], row[f"{key} ci95 high"] = interval([r.get(key) for r in per_run], kind)
    numbers.pop("runs", None)
    numbers.pop("seed", None)
    row.update(numbers)
    row["compute_time_s"] = summary["provenance"].get("compute_time_s")
    return row


def write_table(out: Path, rows: list[dict], header_lines: list[str], headline: dict, keys) -> None:
    """``sweep.csv`` (every column), ``sweep.jsonl`` (one JSON object per point) and ``sweep.md`` (the
    swept values and the headline numbers)."""
    text = csv_text(rows)
    atomic_write(out / "sweep.csv", lambda f: f.write(text.encode()))
    lines = "".join(json.dumps(json_ready(r), allow_nan=False) + "\n" for r in rows)
    atomic_write(out / "sweep.jsonl", lambda f: f.write(lines.encode()))
    atomic_write(out / "sweep.md", lambda f: f.write(markdown(rows, header_lines, headline, keys).encode()))


def csv_text(rows: list[dict]) -> str:
    """A CSV of flat rows: every key a column (in order of appearance), empty for missing or NaN."""
    columns = list(dict.fromkeys(c for r in rows for c in r))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    return buf.getvalue()


def _cell(v):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    if isinstance(v, float):
        return f"{v:.9g}"
    if isinstance(v, list | dict):
        return json.dumps(v)
    return v


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def markdown(rows: list[dict], header_lines: list[str], headline: dict, keys: list[str]) -> str:
    cols = [k for k in headline if any(k in r for r in rows)]
    table_rows = []
    for r in rows:
        cells = [_fmt(r[k]) for k in keys] + [str(r["runs"])]
        for k in cols:
            lo, hi = r.get(f"{k} ci95 low"), r.get(f"{k} ci95 high")
            ci = f" [{_fmt(lo)}, {_fmt(hi)}]" if lo is not None and math.isfinite(lo) else ""
            cells.append(_fmt(r.get(k)) + ci)
        table_rows.append(cells)
    head = [*keys, "runs", *(headline[k][0] for k in cols)]
    note = "Brackets: 95 % interval over runs." if any(headline[k][1] for k in cols) else ""
    return "\n".join([*header_lines, "", markdown_table(head, table_rows), "", note]).rstrip() + "\n"


# ---- running -------------------------------------------------------------------------------------
def run_sweep(
    name: str,
    grid: dict[str, list[str]],
    out,
    executor=None,
    progress=True,
    zipped=False,
    overrides=(),
    labels=None,
    on_point_done=None,
    on_run_done=None,
) -> tuple[list[dict], list[Path]]:
    """Run (or resume) the sweep into ``out``; its rows (in point order) and its figures.
    ``on_point_done(point, summary, results)`` is called as each point finishes;
    ``on_run_done(point index, run)`` after each computed run is saved."""
    t0 = time.perf_counter()
    points = sweep_points(name, grid, zipped, overrides, labels)
    out = prepare_output(out, runs=False)
    keys = list(grid)
    exp = points[0].scenario.experiment
    headline = getattr(exp, "HEADLINE", {})
    rows: list[dict | None] = [None] * len(points)
    header = header_lines(points[0].scenario, grid, zipped, len(points))

    def done(j, summary, results):
        rows[j] = point_row(points[j], summary, results)
        write_table(out, [r for r in rows if r is not None], header, headline, keys)
        if on_point_done:
            on_point_done(points[j], summary, results)

    batch = [Point(p.scenario, out / "points" / p.folder) for p in points]
    run_points(batch, executor, progress, on_run_done, done, figures=False, desc=points[0].scenario.name)
    record = provenance_record(points[0].scenario, resumed=0, wall=time.perf_counter() - t0)
    record.pop("runs_resumed")
    record.update({"grid": grid, "zip": zipped, "points": [p.folder for p in points]})
    record["compute_time_s"] = float(sum(r.get("compute_time_s") or 0.0 for r in rows))
    text = json.dumps(json_ready({"sweep": record, "rows": rows}), indent=2, allow_nan=False) + "\n"
    atomic_write(out / "sweep.json", lambda f: f.write(text.encode()))
    figures = sweep_figures(out, rows, keys, headline, points[0].scenario.name, zipped)
    return rows, figures


def header_lines(scenario: Scenario, grid, zipped: bool, n_points: int) -> list[str]:
    from scenarios import provenance

    cfg = scenario.config
    join = " zipped with " if zipped else " x "
    swept = join.join(f"`{k}` in {', '.join(vals)}" for k, vals in grid.items())
    fixed = ", ".join(f"`{o}`" for o in scenario.overrides if o.split("=", 1)[0].strip() not in grid)
    return [
        f"# Sweep of {scenario.name}: {n_points} points, {cfg.monte_carlo.runs} runs each, seed "
        f"{cfg.monte_carlo.seed}",
        "",
        f"- swept: {swept}; other overrides: {fixed or 'none'}",
        f"- {cfg.time.duration:g} s at dt = {cfg.time.dt:g} s per run",
        f"- {provenance.code_line()}; {provenance.now()}",
    ]


def sweep_figures(out: Path, rows, keys, headline: dict, title: str, zipped=False) -> list[Path]:
    """One figure per swept key: every headline number against it, a line per value of the others
    (zipped keys vary together: one line)."""
    folder = make_folder(out / "figures")
    metrics = [k for k in headline if any(k in r for r in rows)]
    paths = []
    for key in keys:
        others = [] if zipped else [k for k in keys if k != key]
        path = folder / f"sweep-{re.sub(r'[^A-Za-z0-9_.-]', '_', key)}.png"
        paths.append(plots.sweep_figure(path, rows, key, others, metrics, headline, title))
    return paths
