"""Measured tables in the docs that cannot go stale silently: each is rendered from the JSON file the
measurement wrote, kept beside the docs (``docs/data/``), and checked against it.

A table is marked in the Markdown by a comment on the line before it::

    <!-- table: KIND data/FILE.json -->
    | ... the table ... |

``KIND`` names a renderer of :data:`RENDERERS` (how the JSON's rows become the table), the path is
relative to the Markdown file. ``python -m scenarios.doctables docs`` rewrites every marked table
from its JSON; ``--check`` changes nothing and lists every table that differs from its JSON (the
test suite runs it), so an edited number, a re-measured JSON whose table was not regenerated, or a
table whose JSON is gone fails.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from scenarios import compare
from scenarios.tables import markdown_table

MARKER = re.compile(r"^<!-- table: (?P<kind>[\w-]+) (?P<path>\S+) -->$")


def closed_loop_stages(data) -> str:
    """``benchmarks/bench_closed_loop.py --json``: ms per run-step by stage, per planner and batch."""
    stages = list(data[0]["stages_ms_per_run_step"])
    head = ("planner", "R", *[("rest" if s == "the rest" else s) for s in stages], "total")
    body = [
        (
            r["solver"],
            str(r["batch"]),
            *[compare.number(r["stages_ms_per_run_step"][s], ".3f") for s in stages],
            compare.number(r["ms_per_run_step"], ".2f"),
        )
        for r in data
    ]
    return _right(markdown_table(head, body, align=False), len(head), first=1)


def compare_loop(data) -> str:
    """``cooptrack compare`` (``compare.json`` of the closed-loop mode): the table of ``compare.md``."""
    return compare.loop_table(data["rows"], data["compare"]["config"]["metrics"]["transient_s"])


def compare_snapshots(data) -> str:
    """``cooptrack compare --snapshots`` (``compare.json``): the table of ``compare.md``."""
    return compare.snapshot_table(data["rows"])


def compare_shares(data) -> str:
    """``cooptrack compare --snapshots`` (``compare.json``): the share of the reference's gain over
    straight flight at each wall-time budget, per solver and window."""
    return compare.shares_table(data["budget_shares"])


def _setting(r) -> str:
    return "–" if r["setting"] == "default" else r["setting"]


#: the benchmark's shares of IPOPT's improvement, in the table's order
SHARES = ("share_median", "share_p10", "share_shift_median", "share_shift_p10")


def bench_nmpc(data) -> str:
    """``benchmarks/bench_nmpc.py --json``: every row's time, iterations, stops and shares of IPOPT's
    improvement over U0 and over the loop's shifted plan."""
    head = (
        "solver",
        "setting",
        "median ms",
        "p95 ms",
        "median it",
        "failures",
        "budget stops",
        "share over U0, median",
        "10th pct",
        "share over the shifted plan, median",
        "10th pct",
    )
    body = [
        (
            r["solver"],
            _setting(r),
            compare.number(r["median_ms"], ".1f"),
            compare.number(r["p95_ms"], ".1f"),
            f"{r['iterations_median']:.0f}",
            str(r["failures"]),
            f"{r['stopped_by_budget']}"
            + (f" + {r['safety_limit_hits']} safety" if r["safety_limit_hits"] else ""),
            *[compare.percent(r[k]) for k in SHARES],
        )
        for r in data["rows"]
    ]
    return _right(markdown_table(head, body, align=False), len(head), first=2)


def bench_nmpc_windows(data) -> str:
    """``benchmarks/bench_nmpc.py --json``: every row's median share over U0, by window."""
    windows = list(data["rows"][0]["share_median_by_window"])
    head = ("solver", "setting", *windows)
    body = [
        (r["solver"], _setting(r), *[compare.percent(r["share_median_by_window"][w]) for w in windows])
        for r in data["rows"]
    ]
    return _right(markdown_table(head, body, align=False), len(head), first=2)


def bench_nmpc_first_steps(data) -> str:
    """``benchmarks/bench_nmpc.py --json``: the first step the paper's method takes from U0 (speed in
    m/s / turn rate in rad/s), median per setting and window."""
    cells: dict[str, dict[str, list[float]]] = {}
    for key, value in data["first_steps"].items():
        setting, window = key.split(" | ")
        cells.setdefault(setting, {})[window] = value
    windows = list(next(iter(cells.values())))
    head = ("setting", *windows)
    body = [(s, *[f"{by[w][0]:.1g} / {by[w][1]:.1g}" for w in windows]) for s, by in cells.items()]
    return _right(markdown_table(head, body, align=False), len(head), first=1)


#: the folder names docs/data/bias_tables.py labels by their parts (any other is shown by its name)
BIAS_FOLDER = re.compile(
    r"paper-(6\.2[a-c])-(measurements|prediction)-(fixed|drawn)-(white|consider|estimate)"
    r"(-signed|-rate|-fused-rate)?$"
)
#: the turns column of a folder name's suffix (``-fused-rate``: CV/CTR in the fused filter alone)
BIAS_TURNS = {None: "axis", "-signed": "signed", "-rate": "rate", "-fused-rate": "fused rate"}


def _bias_label(name: str) -> list[str]:
    m = BIAS_FOLDER.match(name)
    if not m:
        return [name, "", "", "", ""]
    sc, point, offsets, bias, turn = m.groups()
    return [f"6.2({sc[-1]})", offsets, f"`{bias}`", point, BIAS_TURNS[turn]]


def bias_fusion(data) -> str:
    """``docs/data/bias_tables.py --json``: per run folder of every group the fused RMSE and its
    paired ratio to the group's reference's, the fused NEES by segment, the share of straight steps
    in the band, the position- and velocity-only NEES, the local tracks and the planner's
    fallbacks; the turn model's column only where a row has other turns than CA/CT(|Omega|)."""
    rows = [r for g in data["groups"] for r in g["rows"]]
    labels = [_bias_label(r["name"]) for r in rows]
    turns = any(lab[4] not in ("axis", "") for lab in labels)  # "": a row shown by its name
    head = [
        "scenario", "offsets", "filter", "noise at", "turns", "fused RMSE (m)", "vs reference",
        "fused NEES, each straight", "in the turns", "straight steps in band", "pos / vel NEES, straight",
        "corrected RMSE (m)", "corrected NEES, straight", "navigation RMSE (m)", "planner fallbacks",
    ]  # fmt: skip

    def join(values, fmt):
        return " / ".join(format(v, fmt) for v in values)

    body = []
    for r, label in zip(rows, labels, strict=True):
        vs = (
            "—"
            if r["ratio"] is None
            else "{:+.0f} % [{:+.0f}, {:+.0f}]".format(*(100 * (x - 1) for x in r["ratio"]))
        )
        body.append(
            [
                *(label if turns else label[:4]),
                f"{r['rmse']:.1f}",
                vs,
                join(r["straights"], ".1f"),
                "—" if r["turns"] is None else f"{r['turns']:.1f}",
                f"{r['inside']:.2f}",
                join(r["pos_vel"], ".1f"),
                join(r["corrected"], ".0f"),
                join(r["corrected_nees"], ".0f"),
                join(r["navigation"], ".0f"),
                str(r["fallbacks"]),
            ]
        )
    if not turns:
        del head[4]
    return markdown_table(head, body, align=False)


def commands_study(data) -> str:
    """``docs/data/commands_study.py --json``: per rate weight the fused RMSE and its paired change
    before and after the lines of sight reach 90 deg, the velocity RMSE, the NEES, the commands'
    variation per step, the planner's fallbacks, solve times and iterations, and the UAVs' range
    after 90 deg."""
    head = [
        "rate_weight", "fused RMSE (m)", "change before 90°", "change after 90°", "velocity RMSE (m/s)",
        "fused NEES",
        "speed change per step", "turn-rate change per step", "fallbacks", "solve median / p95 (ms)",
        "iterations (median)", "range after 90° (km)",
    ]  # fmt: skip

    def change(c):
        return "—" if c[1] == c[2] == 0.0 else "{:+.1f} % [{:+.1f}, {:+.1f}]".format(*c)

    body = [
        [
            f"{r['rate_weight']:g}",
            f"{r['rmse_pos_m']:.2f} [{r['rmse_ci'][0]:.2f}, {r['rmse_ci'][1]:.2f}]",
            change(r["change_before_pct"]),
            change(r["change_after_pct"]),
            f"{r['rmse_vel_mps']:.3f} [{r['rmse_vel_ci'][0]:.3f}, {r['rmse_vel_ci'][1]:.3f}]",
            f"{r['nees']:.1f}",
            f"{r['variation_speed']:.4f}",
            f"{r['variation_turn']:.4f}",
            f"{r['fallbacks']} of {r['steps']}",
            f"{r['solve_ms_median']:.2f} / {r['solve_ms_p95']:.2f}",
            f"{r['iterations_median']:g}",
            f"{r['range_after_km']:.0f}",
        ]
        for r in data["rows"]
    ]
    return markdown_table(head, body, align=False)


RENDERERS = {
    "bias-fusion": bias_fusion,
    "commands-study": commands_study,
    "closed-loop-stages": closed_loop_stages,
    "compare-loop": compare_loop,
    "compare-snapshots": compare_snapshots,
    "compare-shares": compare_shares,
    "bench-nmpc": bench_nmpc,
    "bench-nmpc-windows": bench_nmpc_windows,
    "bench-nmpc-first-steps": bench_nmpc_first_steps,
}


def _right(table: str, columns: int, first: int) -> str:
    """``table`` with the columns from ``first`` on right-aligned (``---:``)."""
    lines = table.splitlines()
    lines[1] = "|" + "|".join(["---"] * first + ["---:"] * (columns - first)) + "|"
    return "\n".join(lines)


def tables(path: Path) -> list[tuple[int, int, str, Path, str]]:
    """The marked tables of a Markdown file: ``(first line, end line, kind, json path, current text)``
    (0-based line indices; the table runs from the line after the marker to before ``end``)."""
    lines = path.read_text().splitlines()
    out = []
    for i, line in enumerate(lines):
        m = MARKER.match(line.strip())
        if not m:
            continue
        end = i + 1
        while end < len(lines) and lines[end].startswith("|"):
            end += 1
        out.append((i + 1, end, m["kind"], path.parent / m["path"], "\n".join(lines[i + 1 : end])))
    return out


def render(kind: str, source: Path) -> str:
    """The table ``kind`` renders from the JSON file ``source`` (a ValueError names what is wrong)."""
    if kind not in RENDERERS:
        raise ValueError(f"unknown table kind {kind!r} (one of {', '.join(RENDERERS)})")
    try:
        data = json.loads(source.read_text())
    except OSError as e:
        raise ValueError(f"{source}: {e.strerror}") from None
    return render_data(kind, data)


def render_data(kind: str, data) -> str:
    """The table ``kind`` renders from the JSON document ``data``."""
    if kind not in RENDERERS:
        raise ValueError(f"unknown table kind {kind!r} (one of {', '.join(RENDERERS)})")
    return RENDERERS[kind](data)


def check(paths) -> list[str]:
    """One line per marked table that differs from its JSON (empty: every table is current)."""
    problems = []
    for path in _markdown(paths):
        for first, _, kind, source, text in tables(path):
            try:
                want = render(kind, source)
            except ValueError as e:
                problems.append(f"{path}:{first}: {e}")
                continue
            if want != text:
                problems.append(
                    f"{path}:{first}: the {kind} table differs from {source.name}{_first_diff(text, want)}"
                )
    return problems


def _first_diff(have: str, want: str) -> str:
    for a, b in zip(have.splitlines(), want.splitlines(), strict=False):
        if a != b:
            return f" (the docs: {a.strip()!r}; the JSON: {b.strip()!r})"
    return " (a different number of rows)"


def write(paths) -> list[Path]:
    """Rewrite every marked table from its JSON; the files changed."""
    changed = []
    for path in _markdown(paths):
        lines = path.read_text().splitlines()
        for first, end, kind, source, _ in reversed(tables(path)):
            lines[first:end] = render(kind, source).splitlines()
        text = "\n".join(lines) + "\n"
        if text != path.read_text():
            path.write_text(text)
            changed.append(path)
    return changed


def _markdown(paths):
    for p in map(Path, paths):
        yield from sorted(p.rglob("*.md")) if p.is_dir() else [p]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Render the docs' measured tables from their JSON files.")
    ap.add_argument("paths", nargs="+", help="Markdown files or folders")
    ap.add_argument("--check", action="store_true", help="change nothing; list the tables that differ")
    args = ap.parse_args(argv)
    if args.check:
        problems = check(args.paths)
        print(
            "\n".join(problems) or "every marked table equals its JSON",
            file=sys.stderr if problems else sys.stdout,
        )
        return 1 if problems else 0
    for path in write(args.paths):
        print(f"{path}: tables rewritten from their JSON")
    return 0


if __name__ == "__main__":
    sys.exit(main())
