"""Figures (matplotlib, Agg): labelled axes with units, saved as PNG."""

from __future__ import annotations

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
    ax.set_title(f"{title}: NEES averaged over {runs} runs (4 if consistent; grey: transient)")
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
    """Angle between the UAVs' lines of sight to the target over time: run 0 (thin) and the mean."""
    fig, ax = plt.subplots(figsize=(10, 4), constrained_layout=True)
    for j, pair in enumerate(pairs):
        c = UAV_COLOURS[j % len(UAV_COLOURS)]
        ax.plot(t, sep[0, :, j], color=c, lw=0.6, alpha=0.5)
        ax.plot(t, sep[:, :, j].mean(axis=0), color=c, lw=2, label=f"{pair} (mean of {len(sep)} runs)")
    for ref in (60, 90, 120):
        ax.axhline(ref, color="0.6", lw=0.7, ls="--")
    ax.set(xlabel="time (s)", ylabel="line-of-sight separation (deg)", ylim=(0, 180), xlim=(0, t[-1]))
    ax.set_yticks(range(0, 181, 30))
    ax.set_title(f"{title}: angle between the UAVs' lines of sight to the target (thin: run 0)")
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
