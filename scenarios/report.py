"""`cooptrack reproduce attitude`: every section 6.1 scenario, then one Markdown report whose tables
follow the layout of the paper's Tables 2 (6.1a), 4 (6.1b), 5 (6.1c) and 7 (6.1d), with our numbers."""

from __future__ import annotations

import math
import time
from pathlib import Path

from estimation.attitude import METHODS
from scenarios.config import ScenarioError
from scenarios.output import atomic_write
from scenarios.runner import run_scenario
from scenarios.scenario import load, shipped
from scenarios.tables import markdown_table

FAMILY = {
    "a": ["paper-6.1a"],
    "b": ["paper-6.1b-1", "paper-6.1b-2", "paper-6.1b-3", "paper-6.1b-4"],
    "c": ["paper-6.1c"],
    "d": ["paper-6.1d-1", "paper-6.1d-2", "paper-6.1d-3", "paper-6.1d-4"],
}
LABEL = {"navigation": "navigation", "corrected": "attitude correction", "static": "static"}


def _method_table(summary):
    m = summary["metrics"]
    header = (
        "method",
        "position RMSE, horizontal (m)",
        "position RMSE at final time (m)",
        "velocity RMSE (m/s)",
        "localisation RMSE, 3-D (m)",
    )
    rows = [
        (
            LABEL[k],
            f"{m[k]['rmse_pos_m']:.1f}",
            f"{m[k]['rmse_pos_final_m']:.1f}",
            f"{m[k]['rmse_vel_mps']:.3f}",
            f"{m[k]['rmse_pos_3d_m']:.1f}",
        )
        for k in METHODS
    ]
    return markdown_table(header, rows)


def _sweep_table(summaries, label, values):
    header = (label, *(f"{LABEL[k]} (m)" for k in METHODS), *(f"{LABEL[k]}, 3-D (m)" for k in METHODS))
    rows = [
        (
            value,
            *(f"{s['metrics'][k]['rmse_pos_m']:.1f}" for k in METHODS),
            *(f"{s['metrics'][k]['rmse_pos_3d_m']:.1f}" for k in METHODS),
        )
        for value, s in zip(values, summaries, strict=True)
    ]
    return markdown_table(header, rows)


def _deg(x):
    return f"{math.degrees(x):g}°"


# (title, scenarios, the swept value or None for a per-method table)
TABLES = [
    ("Table 2 — 6.1(a), constant attitude errors 0.05°", FAMILY["a"], None),
    (
        "Table 4 — 6.1(b), attitude error (systematic = random std)",
        FAMILY["b"],
        ("attitude error", lambda cfg: _deg(cfg.uavs[0].attitude.systematic[0])),
    ),
    ("Table 5 — 6.1(c), time-varying attitude error (MARG + Madgwick, 100 s)", FAMILY["c"], None),
    (
        "Table 7 — 6.1(d), target-observation angle systematic error (random 0.2°)",
        FAMILY["d"],
        ("angle systematic error", lambda cfg: _deg(cfg.uavs[0].target_sensor.angle_systematic[0])),
    ),
]


def reproduce_attitude(out, overrides=(), executor=None, progress=True, labels=None) -> Path:
    """Run every section 6.1 scenario (with ``overrides``) into ``out/NAME``; write ``out/report.md``."""
    out = Path(out)
    available = shipped()
    scenarios = {}
    for name in (n for names in FAMILY.values() for n in names if n in available):
        try:  # every scenario is checked before any runs
            scenarios[name] = load(name, overrides, labels)
        except ScenarioError as e:
            raise ScenarioError(f"{name}: {e}") from None
    summaries, timing = {}, {}
    for name, sc in scenarios.items():
        t0 = time.perf_counter()
        summaries[name] = run_scenario(sc, out / name, executor, progress=progress)
        timing[name] = time.perf_counter() - t0
    configs = {name: sc.config for name, sc in scenarios.items()}
    lines = [
        "# Reproduction of the paper's section 6.1 (attitude correction and localisation)",
        "",
        "Our numbers, in the layout of the paper's tables. Position RMSE is the tracked target's "
        "horizontal position over all runs and the steps after each scenario's start-up transient "
        "(excluded; listed under each table); the 3-D figure is the raw localisation. The tracking "
        "filter is the CV cubature information filter (see docs/attitude.md).",
        "",
    ]
    if overrides:
        lines += ["Overrides applied to every scenario: " + ", ".join(f"`{o}`" for o in overrides), ""]
    for title, names, sweep in TABLES:
        names = [n for n in names if n in summaries]
        if not names:
            continue
        if sweep is None:
            body = _method_table(summaries[names[0]])
        else:
            label, value = sweep
            body = _sweep_table([summaries[n] for n in names], label, [value(configs[n]) for n in names])
        lines += [f"## {title}", "", body, ""]
        for n in names:
            sm = summaries[n]
            lines.append(
                f"- `{n}`: {sm['runs']} runs, seed {sm['seed']}, transient {sm['transient_s']:g} s "
                f"of {sm['duration_s']:g} s, {timing[n]:.0f} s wall time; figures in `{n}/figures/`"
            )
        lines.append("")
    path = out / "report.md"
    text = "\n".join(lines)
    atomic_write(path, lambda f: f.write(text.encode()))
    print(f"report: {path}")
    return path
