"""`cooptrack reproduce attitude | tracking`: every scenario of a family of the paper's experiments,
then one Markdown report in the layout of the paper's tables, with our numbers: Tables 2 (6.1a),
4 (6.1b), 5 (6.1c) and 7 (6.1d) for ``attitude``; Tables 11-13 (6.2a-c) for ``tracking``."""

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
        "position RMSE, last 10 % of the run (m)",
        f"position RMSE, t ≥ {summary['transient_s']:g} s (m)",
        "position RMSE at final time (m)",
        "velocity RMSE (m/s)",
        "localisation RMSE, 3-D (m)",
    )
    rows = [
        (
            LABEL[k],
            f"**{m[k]['rmse_pos_end_m']:.1f}**",
            f"{m[k]['rmse_pos_m']:.1f}",
            f"{m[k]['rmse_pos_final_m']:.1f}",
            f"{m[k]['rmse_vel_mps']:.3f}",
            f"{m[k]['rmse_pos_3d_m']:.1f}",
        )
        for k in METHODS
    ]
    return markdown_table(header, rows)


def _sweep_table(summaries, label, values):
    transient = summaries[0]["transient_s"]
    header = (
        label,
        *(f"{LABEL[k]}, last 10 % (m)" for k in METHODS),
        *(f"{LABEL[k]}, t ≥ {transient:g} s (m)" for k in METHODS),
        *(f"{LABEL[k]}, 3-D (m)" for k in METHODS),
    )
    rows = [
        (
            value,
            *(f"**{s['metrics'][k]['rmse_pos_end_m']:.1f}**" for k in METHODS),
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


def _run_family(names, out, overrides, executor, progress, labels):
    """Load every scenario first (a bad override fails before any run, naming the scenario), then run
    each into ``out/NAME``. Returns ``(scenarios, summaries, wall seconds)`` by name."""
    scenarios = {}
    for name in names:
        try:
            scenarios[name] = load(name, overrides, labels)
        except ScenarioError as e:
            raise ScenarioError(f"{name}: {e}") from None
    summaries, timing = {}, {}
    for name, sc in scenarios.items():
        t0 = time.perf_counter()
        summaries[name] = run_scenario(sc, Path(out) / name, executor, progress=progress)
        timing[name] = time.perf_counter() - t0
    return scenarios, summaries, timing


def _timing(summary: dict, wall: float) -> str:
    """The time a scenario took: its wall time, and when runs were resumed from an earlier
    invocation, the compute time of all its runs (each counted with the time it was computed in)."""
    p = summary["provenance"]
    text = f"{_duration(wall)} wall time"
    if p.get("runs_resumed"):
        text += (
            f" ({p['runs_resumed']} of {p['runs']} runs resumed; compute over all runs "
            f"{_duration(p.get('compute_time_s', 0.0))}, summed over the cores)"
        )
    return text


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


def _write_report(out, lines) -> Path:
    path = Path(out) / "report.md"
    text = "\n".join(lines)
    atomic_write(path, lambda f: f.write(text.encode()))
    print(f"report: {path}")
    return path


def _overrides_line(overrides):
    return (
        ["Overrides applied to every scenario: " + ", ".join(f"`{o}`" for o in overrides), ""]
        if overrides
        else []
    )


def reproduce_attitude(out, overrides=(), executor=None, progress=True, labels=None) -> Path:
    """Run every section 6.1 scenario (with ``overrides``) into ``out/NAME``; write ``out/report.md``."""
    names = [n for names in FAMILY.values() for n in names if n in shipped()]
    scenarios, summaries, timing = _run_family(names, out, overrides, executor, progress, labels)
    configs = {name: sc.config for name, sc in scenarios.items()}
    lines = [
        "# Reproduction of the paper's section 6.1 (attitude correction and localisation)",
        "",
        "Our numbers, in the layout of the paper's tables. The headline figure (bold) is the tracked "
        "target's horizontal position RMSE over all runs and the last 10 % of each run: the error the "
        "filter has converged to, the reading of the paper's figures that its tables agree with best "
        "(its static column within a few per cent in every cell). The average over the "
        "steps after the start-up transient (listed under each table) still holds part of the "
        "convergence and reads up to 55 % higher; the error at the final time is a single, noisier "
        "sample of the converged one. Both follow, and the 3-D figure is the raw localisation. The "
        "tracking filter is the CV cubature information filter (see docs/attitude.md).",
        "",
        *_overrides_line(overrides),
    ]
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
                f"of {sm['duration_s']:g} s, {_timing(sm, timing[n])}; figures in `{n}/figures/`"
            )
        lines.append("")
    return _write_report(out, lines)


TRACKING = {
    "paper-6.2a": "Table 11 — 6.2(a), two UAVs, attitude errors 0.1°",
    "paper-6.2b": "Table 12 — 6.2(b), two UAVs, attitude errors 0.2°",
    "paper-6.2c": "Table 13 — 6.2(c), three UAVs, attitude errors 0.2°",
}


def tracking_table(summary) -> str:
    """A section 6.2 table in the paper's layout: each UAV's navigation and corrected tracks, then the
    fused one; position and velocity RMSE over the whole run, after the transient and at the end."""
    rows = []
    for name, v in summary["metrics"].items():
        method, _, uav = name.partition("/")
        label = {
            "navigation": "navigation",
            "corrected": "attitude correction",
            "fused": "fusion (all UAVs)",
        }[method]
        rows.append(
            (
                f"{label}{', ' + uav if uav else ''}",
                f"{v['rmse_pos_whole_m']:.1f}",
                f"{v['rmse_pos_m']:.1f}",
                f"{v['rmse_pos_final_m']:.1f}",
                f"{v['rmse_vel_whole_mps']:.3f}",
                f"{v['rmse_vel_mps']:.3f}",
                f"{v['rmse_vel_final_mps']:.3f}",
            )
        )
    tr = f"t >= {summary['transient_s']:g} s"
    header = (
        "method",
        "position RMSE, whole run (m)",
        f"{tr} (m)",
        "at the final time (m)",
        "velocity RMSE, whole run (m/s)",
        f"{tr} (m/s)",
        "at the final time (m/s)",
    )
    return markdown_table(header, rows)


def reproduce_tracking(out, overrides=(), executor=None, progress=True, labels=None) -> Path:
    """Run the section 6.2 closed-loop scenarios into ``out/NAME``; write ``out/report.md``."""
    names = [n for n in TRACKING if n in shipped()]
    scenarios, summaries, timing = _run_family(names, out, overrides, executor, progress, labels)
    structures = {sc.config.fusion for sc in scenarios.values()}
    fusion = (
        "the central IMM-CIF on the sum of the UAVs' local corrected filters' mode-weighted information "
        "contributions (the paper's eq. 46-47)"
        if structures == {"local-information"}
        else "the central IMM-CIF on all UAVs' corrected localisations"
    )
    lines = [
        "# Reproduction of the paper's section 6.2 (the closed loop: planning, correction, fusion)",
        "",
        "Our numbers, in the layout of the paper's Tables 11-13. Position RMSE is the track's horizontal "
        "position over all runs; the whole-run figure (every step from t = 0) is the one in the paper's "
        "layout, as the paper's text mentions no start-up exclusion, and beside it the figure after the "
        "start-up transient, which the start's unknown velocity does not dominate, and the one at the "
        "final time. Navigation and attitude correction are each UAV's local IMM-CIF on its own "
        f"localisations; fusion is {fusion}, the estimate the planner uses.",
        "",
        *_overrides_line(overrides),
    ]
    for name, title in TRACKING.items():
        if name not in summaries:
            continue
        s = summaries[name]
        g, p = s["geometry"], s["planner"]
        seps = ", ".join(
            f"{pair}: {a:.0f}° at the start, {b:.0f}° at the end, {c:.0f}° on average"
            for pair, a, b, c in zip(
                g.get("pairs", []),
                g.get("los_separation_initial_deg", []),
                g.get("los_separation_final_deg", []),
                g.get("los_separation_mean_deg", []),
                strict=True,
            )
        )
        segs = "; ".join(
            f"{x['segment']} {x['start_s']:g}-{x['end_s']:g} s: {x['nees_mean']:.1f}"
            for x in s["nees"]["segments"]
            if x["nees_mean"] is not None
        )
        lines += [
            f"## {title}",
            "",
            tracking_table(s),
            "",
            f"- line-of-sight separation ({', '.join(g.get('pairs', []))}): {seps}",
            f"- fused NEES (4 if consistent): {s['nees']['fused_mean']:.1f} overall; {segs}",
            f"- planner `{p['solver']}`: {p['solve_ms_median']:.2f} ms median, {p['solve_ms_p95']:.2f} ms "
            f"p95, {p['iterations_median']:g} iterations median, {p['failures']} failures and "
            f"{p['fallbacks']} fallbacks in {p['steps']} steps; closest approach "
            f"{g['min_range_m'] / 1e3:.1f} km",
            f"- `{name}`: {s['runs']} runs, seed {s['seed']}, transient {s['transient_s']:g} s of "
            f"{s['duration_s']:g} s, {_timing(s, timing[name])}; figures in `{name}/figures/`",
            "",
        ]
    return _write_report(out, lines)
