"""Figures (matplotlib, Agg): labelled axes with units, saved as PNG."""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from scenarios.output import save_figure  # noqa: E402

MODE_COLOURS = {"CV": "tab:blue", "CA": "tab:orange", "CT": "tab:green"}


def _shade_turns(ax, turns, t_end):
    """Shade the turn windows that fall inside [0, t_end] and label them."""
    ax.set_xlim(0.0, t_end)
    for w in turns:
        if w.start >= t_end or w.end <= 0.0:
            continue
        ax.axvspan(max(w.start, 0.0), min(w.end, t_end), color="0.9", zorder=0)
        label = "right turn" if w.rate < 0 else "left turn"
        ax.text(
            (max(w.start, 0.0) + min(w.end, t_end)) / 2,
            0.97,
            label,
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize=8,
            color="0.35",
        )


def tracking_figure(path: Path, run: dict, t, pos_rmse, vel_rmse, turns, runs: int) -> Path:
    """Truth vs. estimate of one run (x-y, km) and the Monte-Carlo RMSE over time.

    ``run``: ``truth_xy (K, 2)``, ``est_xy (K, 2)`` and ``uav_xy (K, n_uav, 2)``."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), constrained_layout=True)
    X, E = run["truth_xy"], run["est_xy"]
    ax = axes[0]
    ax.plot(X[:, 0] / 1e3, X[:, 1] / 1e3, "k-", lw=2, label="truth")
    ax.plot(
        E[:, 0] / 1e3,
        E[:, 1] / 1e3,
        "-",
        color="tab:red",
        lw=0.8,
        alpha=0.8,
        label="IMM-CIF estimate",
    )
    ax.plot(X[0, 0] / 1e3, X[0, 1] / 1e3, "ko", ms=5)
    ax.annotate(
        "start",
        (X[0, 0] / 1e3, X[0, 1] / 1e3),
        textcoords="offset points",
        xytext=(6, -10),
        fontsize=8,
    )
    ax.set(xlabel="east x (km)", ylabel="north y (km)", title="Target: truth vs. estimate (run 0)")
    u = run["uav_xy"]
    rng_km = np.hypot(X[:, None, 0] - u[..., 0], X[:, None, 1] - u[..., 1]) / 1e3
    starts = ", ".join(f"({a / 1e3:.1f}, {b / 1e3:.1f})" for a, b in u[0])
    ax.text(
        0.98,
        0.03,
        f"UAV range {rng_km.min():.0f}-{rng_km.max():.0f} km\n(UAVs from {starts} km)",
        transform=ax.transAxes,
        ha="right",
        va="bottom",
        fontsize=8,
        color="0.35",
    )
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[1]
    ax.semilogy(t, pos_rmse, color="tab:red")
    _shade_turns(ax, turns, t[-1])
    ax.set(
        xlabel="time (s)",
        ylabel="horizontal position RMSE (m)",
        title=f"Position RMSE over {runs} runs",
    )
    ax.grid(alpha=0.3, which="both")
    ax = axes[2]
    ax.semilogy(t, vel_rmse, color="tab:purple")
    _shade_turns(ax, turns, t[-1])
    ax.set(xlabel="time (s)", ylabel="velocity RMSE (m/s)", title=f"Velocity RMSE over {runs} runs")
    ax.grid(alpha=0.3, which="both")
    return save_figure(fig, path)


def modes_figure(path: Path, t, mu_mean, mu_run, names, turns, runs: int) -> Path:
    """Mode probabilities over time: Monte-Carlo mean (bold) and run 0 (thin)."""
    fig, ax = plt.subplots(figsize=(10, 4), constrained_layout=True)
    _shade_turns(ax, turns, t[-1])
    for j, name in enumerate(names):
        c = MODE_COLOURS.get(name)
        ax.plot(t, mu_run[:, j], color=c, lw=0.5, alpha=0.35)
        ax.plot(t, mu_mean[:, j], color=c, lw=2, label=f"{name} (mean of {runs} runs)")
    top = min(1.0, max(0.5, 1.15 * float(np.max(mu_run))))
    ax.set(
        xlabel="time (s)",
        ylabel="mode probability (-)",
        ylim=(0, top),
        title="IMM mode probabilities (bold: mean over runs, thin: run 0)",
    )
    ax.legend(loc="lower right", fontsize=8, ncol=3)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def nees_figure(path: Path, t, nees: dict, names, band, turns, transient_s, title: str, runs: int) -> Path:
    """NEES (4 degrees of freedom) over time of every track, averaged over the runs, against the 95 %
    band of the run count; the turn windows shaded."""
    from matplotlib.ticker import LogLocator

    fig, ax = plt.subplots(figsize=(11, 4.6), constrained_layout=True)
    _shade_turns(ax, turns, t[-1])
    ax.axvspan(0, transient_s, color="0.92", zorder=0)
    ax.axhspan(*band, color="tab:green", alpha=0.18, zorder=0, label=f"95 % band for {runs} runs")
    ax.axhline(4.0, color="tab:green", lw=0.8)
    styles = {"navigation": "--", "corrected": "-"}
    for i, name in enumerate(names):
        c = UAV_COLOURS[i % len(UAV_COLOURS)]
        for m, ls in styles.items():
            ax.semilogy(t, nees[f"{m}/{name}"], ls, color=c, lw=0.9, label=f"{m}, {name}")
    ax.semilogy(t, nees["fused"], color="k", lw=1.8, label="fused")
    ax.set_xlim(0, t[-1])
    ax.yaxis.set_major_locator(LogLocator(base=10))
    ax.yaxis.set_minor_locator(LogLocator(base=10, subs=(2, 5)))
    ax.yaxis.set_major_formatter(plt.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(plt.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set(xlabel="time (s)", ylabel="NEES of (x, vx, y, vy) (-)")
    ax.set_title(f"{title}\nNEES averaged over {runs} runs (4 if consistent; grey: transient)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", fontsize=8)
    return save_figure(fig, path)


METHOD_COLOURS = {"navigation": "tab:red", "corrected": "tab:blue", "static": "tab:green"}


def _smooth_rmse(rmse, window):
    """RMSE over a sliding window of ``window`` samples (from the per-step RMSE curve)."""
    k = max(1, min(window, len(rmse)))
    ms = np.convolve(rmse**2, np.ones(k) / k, mode="valid")
    return np.sqrt(ms), k


def rmse_methods_figure(path: Path, t, curves: dict, transient_s: float, title: str, runs: int) -> Path:
    """RMSE over time per localisation method: tracked horizontal position and raw 3-D localisation
    (the latter over a sliding window: single samples are dominated by the random error)."""
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.4), constrained_layout=True)
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    window = max(1, int(round(0.05 * (t[-1] - t[0]) / dt)))
    for m, c in curves.items():
        col = METHOD_COLOURS.get(m)
        axes[0].semilogy(t, c["track_pos2"], color=col, label=m)
        sm, k = _smooth_rmse(c["loc_pos3d2"], window)
        axes[1].plot(t[k - 1 :], sm, color=col, label=m)
    labels = (
        "tracked target, horizontal position RMSE (m)",
        f"raw localisation, 3-D position RMSE (m),\nover a sliding {window * dt:g} s window",
    )
    for ax, what in zip(axes, labels, strict=True):
        ax.axvspan(t[0], transient_s, color="0.92", zorder=0)
        ax.text(
            transient_s / 2,
            0.97,
            "transient",
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize=8,
            color="0.4",
        )
        ax.set(xlabel="time (s)", ylabel=what)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle(f"{title}: RMSE over {runs} runs")
    return save_figure(fig, path)


def attitude_error_figure(path: Path, t, errs, title: str) -> Path:
    """Navigation attitude error (yaw, pitch, roll) over time: run 0 and the RMS over runs, in degrees."""
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True, constrained_layout=True)
    deg = np.rad2deg(errs)
    rms = np.sqrt(np.mean(deg**2, axis=0))
    for j, (ax, name) in enumerate(zip(axes, ("yaw", "pitch", "roll"), strict=True)):
        ax.plot(t, deg[0, :, j], lw=0.8, color="tab:blue", label="run 0")
        ax.plot(t, rms[:, j], lw=1.6, color="k", label=f"RMS over {len(errs)} runs")
        ax.axhline(0, color="0.5", lw=0.6, ls="--")
        ax.set_ylabel(f"{name} error (deg)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title)
    return save_figure(fig, path)


UAV_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")


def trajectories_figure(path: Path, t, uav_xy, truth_xy, est_xy, platforms_xy, names, title: str) -> Path:
    """One run: the UAV and target trajectories (km) with the platforms and the start points; the
    target alone with the fused estimate; and the fused estimate's position error over time (the
    estimate hides under the truth at the scale of the scene)."""
    fig = plt.figure(figsize=(15, 6.5), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.25, 1))
    ax = fig.add_subplot(grid[:, 0])
    for i, name in enumerate(names):
        c = UAV_COLOURS[i % len(UAV_COLOURS)]
        ax.plot(uav_xy[:, i, 0] / 1e3, uav_xy[:, i, 1] / 1e3, color=c, lw=1.2, label=f"{name}")
        ax.plot(uav_xy[0, i, 0] / 1e3, uav_xy[0, i, 1] / 1e3, "o", color=c, ms=6)
    ax.plot(truth_xy[:, 0] / 1e3, truth_xy[:, 1] / 1e3, "k-", lw=2, label="target")
    ax.plot(truth_xy[0, 0] / 1e3, truth_xy[0, 1] / 1e3, "ko", ms=6)
    ax.plot(platforms_xy[:, 0] / 1e3, platforms_xy[:, 1] / 1e3, "k^", ms=9, label="cooperative platform")
    ax.plot([], [], "o", color="0.4", label="start points")
    ax.set(xlabel="east x (km)", ylabel="north y (km)", title=f"{title}: UAVs and target")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    zoom = fig.add_subplot(grid[0, 1])
    zoom.plot(truth_xy[:, 0] / 1e3, truth_xy[:, 1] / 1e3, "k-", lw=2, label="truth")
    zoom.plot(est_xy[:, 0] / 1e3, est_xy[:, 1] / 1e3, "-", color="tab:red", lw=0.8, label="fused estimate")
    zoom.set(xlabel="east x (km)", ylabel="north y (km)", title="the target: truth and fused estimate")
    zoom.set_aspect("equal", adjustable="datalim")
    zoom.grid(alpha=0.3)
    zoom.legend(fontsize=8)
    err = fig.add_subplot(grid[1, 1])
    err.semilogy(t, np.hypot(*(est_xy - truth_xy).T), color="tab:red", lw=0.8)
    err.set(xlabel="time (s)", ylabel="position error (m)", title="fused estimate: horizontal position error")
    err.yaxis.set_major_formatter(plt.FuncFormatter(lambda v, _: f"{v:g}"))
    err.set_xlim(0, t[-1])
    err.grid(alpha=0.3, which="both")
    return save_figure(fig, path)


def los_figure(path: Path, t, sep, pairs, title: str) -> Path:
    """Angle between the UAVs' lines of sight to the target over time: the mean over the runs and the
    band from the smallest to the largest run (run 0 alone would hide under the mean where the runs
    fly alike)."""
    fig, ax = plt.subplots(figsize=(10, 4), constrained_layout=True)
    for j, pair in enumerate(pairs):
        c = UAV_COLOURS[j % len(UAV_COLOURS)]
        ax.fill_between(t, sep[:, :, j].min(axis=0), sep[:, :, j].max(axis=0), color=c, alpha=0.2, lw=0)
        ax.plot(t, sep[:, :, j].mean(axis=0), color=c, lw=2, label=f"{pair} (mean of {len(sep)} runs)")
    for ref in (60, 90, 120):
        ax.axhline(ref, color="0.6", lw=0.7, ls="--")
    ax.set(xlabel="time (s)", ylabel="line-of-sight separation (deg)", ylim=(0, 180), xlim=(0, t[-1]))
    ax.set_yticks(range(0, 181, 30))
    ax.set_title(f"{title}: angle between the UAVs' lines of sight to the target (shaded: the runs' range)")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def rmse_tracks_figure(path: Path, t, curves: dict, names, transient_s: float, title: str, runs: int) -> Path:
    """Position and velocity RMSE over time of the navigation, corrected and fused tracks (log axes)."""
    from matplotlib.ticker import LogLocator

    fig, axes = plt.subplots(1, 2, figsize=(14, 4.8), constrained_layout=True)
    styles = {"navigation": "--", "corrected": "-"}
    for ax, what, unit in zip(axes, ("pos", "vel"), ("m", "m/s"), strict=True):
        for i, name in enumerate(names):
            c = UAV_COLOURS[i % len(UAV_COLOURS)]
            for m, ls in styles.items():
                ax.semilogy(t, curves[f"{m}/{name} {what} ({unit})"], ls, color=c, lw=1, label=f"{m}, {name}")
        ax.semilogy(t, curves[f"fused {what} ({unit})"], color="k", lw=2, label="fused")
        ax.axvspan(0, transient_s, color="0.92", zorder=0)
        ax.set_xlim(0, t[-1])
        ax.yaxis.set_major_locator(LogLocator(base=10))
        ax.yaxis.set_minor_locator(LogLocator(base=10, subs=(2, 5)))
        ax.yaxis.set_minor_formatter(plt.FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_major_formatter(plt.FuncFormatter(lambda v, _: f"{v:g}"))
        label = "horizontal position RMSE (m)" if what == "pos" else "velocity RMSE (m/s)"
        ax.set(xlabel="time (s)", ylabel=label)
        ax.grid(alpha=0.3, which="both")
    # one legend under both panels: inside an axis it would hide the early part of a curve
    handles, labels = axes[0].get_legend_handles_labels()
    ncol = min(len(labels), 7)
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=8, frameon=False)
    fig.suptitle(f"{title}: RMSE over {runs} runs (grey: start-up transient)")
    return save_figure(fig, path)


def controls_figure(path: Path, t, controls, names, uav_cfg, title: str) -> Path:
    """Speed and turn-rate commands of run 0 over time, with their bounds."""
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True, constrained_layout=True)
    for i, name in enumerate(names):
        c = UAV_COLOURS[i % len(UAV_COLOURS)]
        ls = "-" if i == 0 else (0, (4, 2 * i))  # dashed after the first: lines on a bound stay visible
        axes[0].plot(t, controls[:, i, 0], color=c, lw=1.2, ls=ls, label=name)
        axes[1].plot(t, np.degrees(controls[:, i, 1]), color=c, lw=1.2, ls=ls, label=name)
    for ax, lo, hi in (
        (axes[0], uav_cfg.u_lower[0], uav_cfg.u_upper[0]),
        (axes[1], np.degrees(uav_cfg.u_lower[1]), np.degrees(uav_cfg.u_upper[1])),
    ):
        for b in (lo, hi):
            ax.axhline(b, color="tab:red", lw=0.8, ls="--", zorder=0)
        pad = 0.08 * (hi - lo)
        ax.set_ylim(lo - pad, hi + pad)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[0].set_ylabel("speed command u_v (m/s)")
    axes[1].set_ylabel("turn-rate command u_ω (deg/s)")
    axes[1].set_xlabel("time (s)")
    axes[1].set_xlim(0, t[-1] if len(t) else 1)
    fig.suptitle(f"{title}: the planner's commands, run 0 (dashed: bounds)")
    return save_figure(fig, path)


def solve_time_figure(path: Path, t, solve_ms, solver: str, title: str) -> Path:
    """The planner's solve time per step: run 0, and the median and 95th percentile over runs."""
    fig, ax = plt.subplots(figsize=(10, 4), constrained_layout=True)
    ax.plot(t, solve_ms[0], color="0.6", lw=0.5, label="run 0")
    ax.plot(t, np.median(solve_ms, axis=0), color="tab:blue", lw=1.2, label=f"median of {len(solve_ms)} runs")
    ax.plot(t, np.percentile(solve_ms, 95, axis=0), color="tab:red", lw=1.0, label="95th percentile")
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(plt.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(plt.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set(xlabel="time (s)", ylabel=f"{solver} solve time (ms)", xlim=(0, t[-1] if len(t) else 1))
    ax.set_title(f"{title}: planner solve time per step")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return save_figure(fig, path)


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def sweep_figure(path: Path, rows, key: str, others, metrics, headline: dict, title: str) -> Path:
    """Each of ``metrics`` (a panel each, labelled by ``headline``) against the swept ``key``, one line
    per combination of the ``others``' values, with the rows' 95 % intervals as error bars."""
    xs = list(dict.fromkeys(json_key(r[key]) for r in rows))
    numeric = all(_is_number(r[key]) for r in rows)
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(json_key(r[o]) for o in others), []).append(r)
    n = max(len(metrics), 1)
    cols = min(n, 2)
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(5.2 * cols, 3.6 * nrows), squeeze=False)
    for ax, m in zip(axes.flat, metrics, strict=False):
        for g, members in groups.items():
            members = sorted(members, key=lambda r: r[key] if numeric else xs.index(json_key(r[key])))
            x = [r[key] if numeric else xs.index(json_key(r[key])) for r in members]
            y = np.array([np.nan if r.get(m) is None else r[m] for r in members], dtype=float)
            lo = np.array([_number(r.get(f"{m} ci95 low")) for r in members])
            hi = np.array([_number(r.get(f"{m} ci95 high")) for r in members])
            label = ", ".join(f"{o} = {v}" for o, v in zip(others, g, strict=True)) or None
            if np.isfinite(lo).any():
                err = np.vstack([np.clip(y - lo, 0, None), np.clip(hi - y, 0, None)])
                ax.errorbar(x, y, yerr=np.nan_to_num(err), marker="o", capsize=3, label=label)
            else:
                ax.plot(x, y, marker="o", label=label)
        ax.set_xlabel(key)
        ax.set_ylabel(headline[m][0])
        if not numeric:
            ax.set_xticks(range(len(xs)), xs)
        elif len(xs) <= 12:
            ax.set_xticks(sorted({r[key] for r in rows}))
        ax.grid(alpha=0.3)
        if len(groups) > 1:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(metrics) :]:
        ax.set_visible(False)
    fig.suptitle(f"{title}: sweep of {key}" + (" (bars: 95 % interval over runs)" if metrics else ""))
    fig.tight_layout()
    return save_figure(fig, path)


def _number(v) -> float:
    return np.nan if v is None else float(v)


def json_key(v) -> str:
    """A swept value as a label (lists and tables in their JSON form)."""
    return v if isinstance(v, str) else json.dumps(v)


SOLVER_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink")


def _ms_axis(axis):
    axis.set_major_formatter(plt.FuncFormatter(lambda v, _: f"{v:g}"))


def compare_rmse_figure(path: Path, t, errors: dict, transient_s: float, title: str) -> Path:
    """Fused position and velocity RMSE over the runs against time, one line per solver;
    ``errors[solver] = (pos2 (runs, K1), vel2 (runs, K1))``."""
    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True, constrained_layout=True)
    for i, (solver, (pos2, vel2)) in enumerate(errors.items()):
        c = SOLVER_COLOURS[i % len(SOLVER_COLOURS)]
        axes[0].semilogy(t, np.sqrt(pos2.mean(axis=0)), color=c, lw=1.0, label=f"{solver} ({len(pos2)} runs)")
        axes[1].semilogy(t, np.sqrt(vel2.mean(axis=0)), color=c, lw=1.0, label=solver)
    for ax, label in zip(axes, ("fused position RMSE (m)", "fused velocity RMSE (m/s)"), strict=True):
        ax.axvline(transient_s, color="0.5", lw=0.8, ls=":")
        ax.set_ylabel(label)
        _ms_axis(ax.yaxis)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{title} (dotted: end of the transient)")
    axes[1].set(xlabel="time (s)", xlim=(0, t[-1]))
    return save_figure(fig, path)


def solve_time_ecdf_figure(path: Path, solve_ms: dict, title: str) -> Path:
    """The distribution of the solve times of each solver (share of solves faster than a time)."""
    fig, ax = plt.subplots(figsize=(10, 4.5), constrained_layout=True)
    for i, (solver, ms) in enumerate(solve_ms.items()):
        c = SOLVER_COLOURS[i % len(SOLVER_COLOURS)]
        x = np.sort(np.asarray(ms, dtype=float))
        y = np.arange(1, x.size + 1) / x.size
        ax.step(x, y, where="post", color=c, lw=1.2, label=f"{solver}: median {np.median(x):.3g} ms")
        ax.plot(np.median(x), 0.5, "o", color=c, ms=5)
    ax.set_xscale("log")
    _ms_axis(ax.xaxis)
    ax.set(xlabel="solve time (ms)", ylabel="share of solves at most this long", ylim=(0, 1.02))
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return save_figure(fig, path)


def compare_trajectories_figure(path: Path, uav_xy: dict, truth_xy, names, title: str) -> Path:
    """One run under each solver side by side (columns): the whole scene with the target (top) and
    the UAVs' paths alone at a common scale (bottom), in km; dots: start points."""
    n = len(uav_xy)
    fig, axes = plt.subplots(2, n, figsize=(4.6 * n, 8.6), squeeze=False, constrained_layout=True)
    paths = np.concatenate([xy.reshape(-1, 2) for xy in uav_xy.values()]) / 1e3
    lo, hi = paths.min(axis=0), paths.max(axis=0)
    half = 0.55 * max(hi - lo) + 0.5
    mid = (lo + hi) / 2
    for col, (solver, xy) in enumerate(uav_xy.items()):
        for row, ax in enumerate(axes[:, col]):
            for i, name in enumerate(names):
                c = UAV_COLOURS[i % len(UAV_COLOURS)]
                ax.plot(xy[:, i, 0] / 1e3, xy[:, i, 1] / 1e3, color=c, lw=1.0, label=name)
                ax.plot(xy[0, i, 0] / 1e3, xy[0, i, 1] / 1e3, "o", color=c, ms=4)
            if row == 0:
                ax.plot(truth_xy[:, 0] / 1e3, truth_xy[:, 1] / 1e3, "k-", lw=2, label="target")
                ax.set_title(f"{solver}: the scene")
                ax.set_aspect("equal", adjustable="datalim")
            else:
                ax.set(xlim=(mid[0] - half, mid[0] + half), ylim=(mid[1] - half, mid[1] + half))
                ax.set_aspect("equal", adjustable="box")
                ax.set_title(f"{solver}: the UAVs' paths")
            ax.set(xlabel="east x (km)", ylabel="north y (km)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{title} (dots: start points)")
    return save_figure(fig, path)


def snapshot_cost_figure(path: Path, solve_ms: dict, above: dict, title: str) -> Path:
    """Cost reached against time spent on the same states: per solver, every state (dots) and the
    medians (large marker); a cost at the best is drawn on the bottom line."""
    fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    gaps = np.concatenate([g[np.isfinite(g)] for g in above.values()])
    positive = gaps[gaps > 0]
    floor = max(float(positive.min()) / 3, 1e-12) if positive.size else 1e-6
    for i, solver in enumerate(solve_ms):
        c = SOLVER_COLOURS[i % len(SOLVER_COLOURS)]
        ms, gap = np.asarray(solve_ms[solver]), np.asarray(above[solver])
        ok = np.isfinite(gap)
        y = np.maximum(gap[ok], floor)
        ax.scatter(ms[ok], y, s=4, color=c, alpha=0.25, lw=0)
        ax.scatter(
            np.median(ms),
            max(float(np.median(gap[ok])), floor) if ok.any() else floor,
            s=90,
            color=c,
            edgecolor="k",
            zorder=3,
            label=f"{solver} (median)",
        )
    ax.axhline(floor, color="0.5", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    _ms_axis(ax.xaxis)
    ax.set(xlabel="solve time (ms)", ylabel="cost J above the best solver's at the same state")
    ax.set_title(f"{title}\n(dotted line: at the best, or less than {floor:.0e} above it)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def anytime_figure(path: Path, curves: list[dict], axis: str, title: str) -> Path:
    """Anytime curves (:func:`scenarios.anytime.summarise`): per window of the loop, the cost above
    the best known cost against the wall-time or iteration budget, each solver's median with its
    10th-90th percentile band; a gap below the floor is drawn on it."""
    rows = [r for r in curves if r["axis"] == axis]
    windows = list(dict.fromkeys(r["window"] for r in rows))
    solvers = list(dict.fromkeys(r["solver"] for r in rows))
    gaps = np.array([r[k] for r in rows for k in ("gap_median", "gap_p10", "gap_p90")], dtype=float)
    positive = gaps[np.isfinite(gaps) & (gaps > 0)]
    floor = max(float(positive.min()) / 3, 1e-12) if positive.size else 1e-9
    fig, axes = plt.subplots(
        1, len(windows), figsize=(3.6 * len(windows) + 1, 4), sharey=True, constrained_layout=True
    )
    axes = np.atleast_1d(axes)
    for ax, w in zip(axes, windows, strict=True):
        for i, s in enumerate(solvers):
            sel = [r for r in rows if r["window"] == w and r["solver"] == s]
            x = np.array([r["x"] for r in sel], dtype=float) * (1e3 if axis == "time_s" else 1.0)
            med, lo, hi = (
                np.maximum(np.array([r[k] for r in sel], dtype=float), floor)
                for k in ("gap_median", "gap_p10", "gap_p90")
            )
            if axis == "iterations":
                x = np.maximum(x, 0.5)  # iteration 0 (the start) drawn at 0.5 on the log axis
            c = SOLVER_COLOURS[i % len(SOLVER_COLOURS)]
            ax.plot(x, med, color=c, lw=1.5, label=s)
            ax.fill_between(x, lo, hi, color=c, alpha=0.15, lw=0)
        ax.axhline(floor, color="0.5", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"{w} ({sel[0]['states'] if sel else 0} states)", fontsize=10)
        ax.set_xlabel(
            "wall-time budget per solve (ms)" if axis == "time_s" else "iteration budget (0 drawn at 0.5)"
        )
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("cost J above the best known (log det units)")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside right center", fontsize=8)
    fig.suptitle(
        f"{title}\n(median and 10-90 % band over the states; dotted line: at most {floor:.0e} above)",
        fontsize=10,
    )
    return save_figure(fig, path)


def profile_figure(path: Path, profiles: list[dict], title: str) -> Path:
    """Dolan-More performance profiles: per tolerance, the share of states each solver reaches within
    it in at most alpha times the fastest solver's time, against alpha."""
    tols = list(dict.fromkeys(r["tolerance"] for r in profiles))
    solvers = list(dict.fromkeys(r["solver"] for r in profiles))
    fig, axes = plt.subplots(1, len(tols), figsize=(5.5 * len(tols), 4), sharey=True, constrained_layout=True)
    axes = np.atleast_1d(axes)
    for ax, tol in zip(axes, tols, strict=True):
        for i, s in enumerate(solvers):
            sel = [r for r in profiles if r["tolerance"] == tol and r["solver"] == s]
            ax.step([r["alpha"] for r in sel], [100 * r["share"] for r in sel], where="post",
                    color=SOLVER_COLOURS[i % len(SOLVER_COLOURS)], lw=1.5, label=s)  # fmt: skip
        ax.set_xscale("log")
        ax.set_ylim(-2, 102)
        ax.set(
            xlabel="time ratio to the fastest solver on the state (alpha)",
            title=f"{100 * (1 - tol):g} % of the gain over straight flight ({sel[0]['states']} states)",
        )
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("states solved within alpha (%)")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside right center", fontsize=8)
    fig.suptitle(f"{title}\nperformance profiles (Dolan and More)", fontsize=10)
    return save_figure(fig, path)
