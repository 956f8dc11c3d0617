"""Figures (matplotlib, Agg): labelled axes with units, saved as PNG."""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import to_rgb  # noqa: E402
from matplotlib.ticker import (  # noqa: E402
    FuncFormatter,
    Locator,
    LogLocator,
    MaxNLocator,
    NullFormatter,
    NullLocator,
)

from scenarios.output import save_figure  # noqa: E402

MODE_COLOURS = {"CV": "tab:blue", "CA": "tab:orange", "CT": "tab:green"}
#: Background shadings: the target's turns and the start-up transient (left out of the numbers).
TURN_SHADE = "#fbedd3"
TRANSIENT_SHADE = "0.86"
TURN_LABEL = "target turn"
TRANSIENT_LABEL = "start-up transient (not in the numbers)"
#: Bounds and reference lines: above the data, in a style no curve has.
BOUND_STYLE = {"color": "tab:red", "lw": 1.1, "ls": (0, (5, 3)), "zorder": 4}
REFERENCE_STYLE = {"color": "0.35", "lw": 0.8, "ls": (0, (5, 3)), "zorder": 4}
#: Dash patterns of curves that may lie on one another (see :func:`_stacked`).
DASHES = ("-", (0, (6, 2)), (0, (2, 1.5)), (0, (8, 2, 2, 2)), (0, (4, 1.5)), (0, (1, 1)), (0, (10, 3)))
MARKERS = ("o", "s", "D", "^", "v", "P", "X")


def _stacked(i: int, n: int, lw: float = 1.0, step: float = 0.7) -> dict:
    """Line properties of the ``i``-th of ``n`` curves that may lie on one another (solvers that plan
    alike, modes of equal probability, a fused track as good as a local one): the first widest and
    lowest, each next one thinner, above it and in its own dash pattern, so that a curve covered by
    later ones still shows on both sides of them and through their gaps."""
    return {"lw": lw + step * (n - 1 - i), "ls": DASHES[i % len(DASHES)], "zorder": 2 + 0.01 * i}


def _darker(colour, f: float = 0.45):
    """``colour`` mixed with ``f`` black (a second curve of the same UAV, drawn over the first)."""
    return tuple((1 - f) * c for c in to_rgb(colour))


def _legend_outside(fig, ax=None, where="outside right upper", **kw):
    """One legend of ``ax``'s (or the figure's first axes') curves beside the axes, where it covers
    no data; ``where`` as ``fig.legend``'s ``loc`` under constrained layout."""
    handles, labels = (ax or fig.axes[0]).get_legend_handles_labels()
    return fig.legend(handles, labels, loc=where, fontsize=8, **kw)


class _LogTicks(Locator):
    """Labelled ticks of a log axis at 1-9, 1-2-3-5, 1-2-5 or 1-3 times the powers of ten, at the
    powers or at every k-th power: the densest set whose labels stay apart at the axis's length
    (labelling every minor tick, as ``%g`` minor formatters do, crowds the labels of an axis that
    spans a decade or two into one another)."""

    SUBS = ((1, 2, 3, 4, 5, 6, 7, 8, 9), (1, 2, 3, 5), (1, 2, 5), (1, 3), (1,))

    def __call__(self):
        return self.tick_values(*self.axis.get_view_interval())

    def _fits(self, ticks, length_pt: float, lo: float, hi: float) -> bool:
        """Whether the labels of ``ticks`` (inside the view) keep a label's size apart."""
        if ticks.size < 2:
            return True
        gaps = np.diff(np.log10(ticks)) * length_pt / (hi - lo)
        size = self._fontsize()
        if self.axis.axis_name == "x":
            need = max(0.62 * len(f"{v:g}") for v in ticks) * size + 0.8 * size
        else:
            need = 1.6 * size
        return bool(gaps.min() >= need)

    def _fontsize(self) -> float:
        from matplotlib.font_manager import FontProperties

        return FontProperties(
            size=matplotlib.rcParams[f"{self.axis.axis_name}tick.labelsize"]
        ).get_size_in_points()

    def _length_pt(self) -> float:
        ax = self.axis.axes
        box = ax.get_position(original=False)
        w, h = ax.figure.get_size_inches()
        return 72.0 * (box.width * w if self.axis.axis_name == "x" else box.height * h)

    def tick_values(self, vmin, vmax):
        vmin, vmax = sorted((float(vmin), float(vmax)))
        if not (math.isfinite(vmax) and vmax > 0):
            return np.array([])
        vmin = vmin if math.isfinite(vmin) and vmin > 0 else vmax / 10
        lo, hi = math.log10(vmin), math.log10(max(vmax, vmin * (1 + 1e-9)))
        length = self._length_pt()
        decades = np.arange(math.floor(lo) - 1, math.ceil(hi) + 1)
        for subs in self.SUBS:
            ticks = np.array([s * 10.0**d for d in decades for s in subs])
            inside = ticks[(ticks >= vmin * (1 - 1e-9)) & (ticks <= vmax * (1 + 1e-9))]
            if not self._fits(inside, length, lo, hi):
                continue
            if inside.size >= 2 or subs != self.SUBS[0]:
                return ticks
            # narrower than the gap of any two of the finest set: nice linear values
            return MaxNLocator(nbins=3, steps=[1, 2, 2.5, 5, 10]).tick_values(vmin, vmax)
        need = (2.0 if self.axis.axis_name == "y" else 4.5) * self._fontsize()
        stride = max(1, math.ceil(need * (hi - lo) / length))
        first = math.floor(math.floor(lo) / stride) * stride
        return 10.0 ** np.arange(first - stride, math.ceil(hi) + 2 * stride, stride)


def _log_axis(axis) -> None:
    """A log axis labelled in plain numbers (``%g``) at ticks whose labels never collide
    (:class:`_LogTicks`), with unlabelled minor ticks; call after the axis is made logarithmic."""
    axis.set_major_locator(_LogTicks())
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_locator(LogLocator(base=10, subs="auto"))
    axis.set_minor_formatter(NullFormatter())


def _shade_transient(ax, start, transient_s, label: bool = True):
    """Shade the start-up transient (named in the legend with ``label``)."""
    named = {"label": TRANSIENT_LABEL} if label else {}
    ax.axvspan(start, transient_s, color=TRANSIENT_SHADE, lw=0, zorder=0, **named)


def _shade_turns(ax, turns, t_end):
    """Shade the turn windows that fall inside [0, t_end] and label them (the first one in the
    legend)."""
    ax.set_xlim(0.0, t_end)
    first = True
    for w in turns:
        if w.start >= t_end or w.end <= 0.0:
            continue
        named = {"label": TURN_LABEL} if first else {}
        ax.axvspan(max(w.start, 0.0), min(w.end, t_end), color=TURN_SHADE, lw=0, zorder=0, **named)
        first = False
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


def _truth_and_estimate(ax, truth_xy, est_xy, est_label):
    """The truth (thin black) over the estimate (a wide translucent red line): at the scene's scale
    they coincide, and a thin estimate over a wide truth reads as the truth alone."""
    ax.plot(truth_xy[:, 0] / 1e3, truth_xy[:, 1] / 1e3, "-", color="k", lw=0.9, zorder=3, label="truth")
    ax.plot(
        est_xy[:, 0] / 1e3,
        est_xy[:, 1] / 1e3,
        "-",
        color="tab:red",
        lw=4.0,
        alpha=0.5,
        solid_capstyle="butt",
        zorder=2,
        label=est_label,
    )


def tracking_figure(path: Path, run: dict, t, pos_rmse, vel_rmse, turns, runs: int) -> Path:
    """Truth vs. estimate of one run (x-y, km) and the Monte-Carlo RMSE over time.

    ``run``: ``truth_xy (K, 2)``, ``est_xy (K, 2)`` and ``uav_xy (K, n_uav, 2)``."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), constrained_layout=True)
    X, E = run["truth_xy"], run["est_xy"]
    ax = axes[0]
    _truth_and_estimate(ax, X, E, "IMM-CIF estimate")
    ax.plot(X[0, 0] / 1e3, X[0, 1] / 1e3, "ko", ms=5, zorder=3)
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
    for ax, rmse, colour, label, what in (
        (axes[1], pos_rmse, "tab:red", "horizontal position RMSE (m)", "Position"),
        (axes[2], vel_rmse, "tab:purple", "velocity RMSE (m/s)", "Velocity"),
    ):
        ax.semilogy(t, rmse, color=colour, zorder=2)
        _shade_turns(ax, turns, t[-1])
        _log_axis(ax.yaxis)
        ax.set(xlabel="time (s)", ylabel=label, title=f"{what} RMSE over {runs} runs")
        ax.grid(alpha=0.3, which="both")
    return save_figure(fig, path)


def modes_figure(path: Path, t, mu_mean, mu_run, names, turns, runs: int) -> Path:
    """Mode probabilities over time: Monte-Carlo mean (bold) and run 0 (thin). Modes of nearly
    equal probability (CA and CT on a straight leg) lie on one another: each mean is drawn thinner
    and in its own dash pattern above the previous one (:func:`_stacked`)."""
    fig, ax = plt.subplots(figsize=(11, 4), constrained_layout=True)
    _shade_turns(ax, turns, t[-1])
    for j, name in enumerate(names):
        ax.plot(t, mu_run[:, j], color=MODE_COLOURS.get(name), lw=0.5, alpha=0.35, zorder=1.5)
    for j, name in enumerate(names):
        style = _stacked(j, len(names), lw=1.0, step=0.9)
        ax.plot(
            t, mu_mean[:, j], color=MODE_COLOURS.get(name), **style, label=f"{name} (mean of {runs} runs)"
        )
    top = min(1.0, max(0.5, 1.15 * float(np.max(mu_run))))
    ax.set(
        xlabel="time (s)",
        ylabel="mode probability (-)",
        ylim=(0, top),
        title="IMM mode probabilities (bold: mean over runs, thin: run 0)",
    )
    ax.grid(alpha=0.3)
    _legend_outside(fig, ax)
    return save_figure(fig, path)


#: Line properties of the local tracks and the fused one on the NEES and RMSE figures: the fused
#: track widest and lowest, each UAV's corrected track over it and its navigation track (a darker
#: shade, dashed) thinnest on top, so that tracks that agree still all show.
TRACK_STYLES = {
    "fused": {"color": "k", "lw": 2.8, "ls": "-", "zorder": 2},
    "corrected": {"lw": 1.5, "ls": "-", "zorder": 2.1},
    "navigation": {"lw": 0.8, "ls": (0, (4, 1.5)), "zorder": 2.2},
}


def _track_lines(ax, t, names, curve, what=""):
    """The fused track's curve, then every UAV's corrected and navigation track's (``curve(m, name)``)."""
    ax.plot(t, curve("fused", None), **TRACK_STYLES["fused"], label="fused")
    for i, name in enumerate(names):
        c = UAV_COLOURS[i % len(UAV_COLOURS)]
        for m, colour in (("corrected", c), ("navigation", _darker(c))):
            ax.plot(t, curve(m, name), color=colour, **TRACK_STYLES[m], label=f"{m}, {name}")


def nees_figure(path: Path, t, nees: dict, names, band, turns, transient_s, title: str, runs: int) -> Path:
    """NEES (4 degrees of freedom) over time of every track, averaged over the runs, against the 95 %
    band of the run count; the turn windows and the start-up transient shaded (differently)."""
    fig, ax = plt.subplots(figsize=(11, 4.6), constrained_layout=True)
    _shade_turns(ax, turns, t[-1])
    _shade_transient(ax, 0, transient_s)
    ax.axhspan(*band, color="tab:green", alpha=0.18, lw=0, zorder=0.5, label=f"95 % band for {runs} runs")
    ax.axhline(4.0, color="tab:green", lw=0.8, zorder=1)
    _track_lines(ax, t, names, lambda m, name: nees["fused" if name is None else f"{m}/{name}"])
    ax.set_yscale("log")
    ax.set_xlim(0, t[-1])
    _log_axis(ax.yaxis)
    ax.set(xlabel="time (s)", ylabel="NEES of (x, vx, y, vy) (-)")
    ax.set_title(f"{title}\nNEES averaged over {runs} runs (4 if consistent)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    _legend_outside(fig, ax)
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
    target alone with the fused estimate (a wide translucent line under the thin truth); and the
    fused estimate's position error over time (the estimate lies on the truth at the scale of the
    scene)."""
    fig = plt.figure(figsize=(15, 6.5), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.25, 1))
    ax = fig.add_subplot(grid[:, 0])
    for i, name in enumerate(names):
        c = UAV_COLOURS[i % len(UAV_COLOURS)]
        ax.plot(uav_xy[:, i, 0] / 1e3, uav_xy[:, i, 1] / 1e3, color=c, lw=1.2, label=f"{name}")
        ax.plot(uav_xy[0, i, 0] / 1e3, uav_xy[0, i, 1] / 1e3, "o", color=c, ms=6)
    ax.plot(truth_xy[:, 0] / 1e3, truth_xy[:, 1] / 1e3, "k-", lw=2, zorder=3, label="target")
    ax.plot(truth_xy[0, 0] / 1e3, truth_xy[0, 1] / 1e3, "ko", ms=6, zorder=3)
    ax.plot(platforms_xy[:, 0] / 1e3, platforms_xy[:, 1] / 1e3, "k^", ms=9, label="cooperative platform")
    ax.plot([], [], "o", color="0.4", label="start points")
    ax.set(xlabel="east x (km)", ylabel="north y (km)", title=f"{title}: UAVs and target")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    zoom = fig.add_subplot(grid[0, 1])
    _truth_and_estimate(zoom, truth_xy, est_xy, "fused estimate")
    zoom.set(xlabel="east x (km)", ylabel="north y (km)", title="the target: truth and fused estimate")
    zoom.set_aspect("equal", adjustable="datalim")
    zoom.grid(alpha=0.3)
    zoom.legend(fontsize=8)
    err = fig.add_subplot(grid[1, 1])
    err.semilogy(t, np.hypot(*(est_xy - truth_xy).T), color="tab:red", lw=0.8)
    err.set(xlabel="time (s)", ylabel="position error (m)", title="fused estimate: horizontal position error")
    _log_axis(err.yaxis)
    err.set_xlim(0, t[-1])
    err.grid(alpha=0.3, which="both")
    return save_figure(fig, path)


def los_figure(path: Path, t, sep, pairs, title: str) -> Path:
    """Angle between the UAVs' lines of sight to the target over time: the mean over the runs and the
    band from the smallest to the largest run (run 0 alone would hide under the mean where the runs
    fly alike); pairs that fly alike stacked (:func:`_stacked`), the reference angles over them."""
    fig, ax = plt.subplots(figsize=(11, 4), constrained_layout=True)
    for j, pair in enumerate(pairs):
        c = UAV_COLOURS[j % len(UAV_COLOURS)]
        ax.fill_between(t, sep[:, :, j].min(axis=0), sep[:, :, j].max(axis=0), color=c, alpha=0.2, lw=0)
        style = _stacked(j, len(pairs), lw=1.4, step=0.9)
        ax.plot(t, sep[:, :, j].mean(axis=0), color=c, **style, label=f"{pair} (mean of {len(sep)} runs)")
    for ref in (60, 90, 120):
        ax.axhline(ref, **REFERENCE_STYLE)
    ax.set(xlabel="time (s)", ylabel="line-of-sight separation (deg)", ylim=(0, 180), xlim=(0, t[-1]))
    ax.set_yticks(range(0, 181, 30))
    ax.set_title(f"{title}: angle between the UAVs' lines of sight to the target (shaded: the runs' range)")
    ax.grid(alpha=0.3)
    _legend_outside(fig, ax)
    return save_figure(fig, path)


def rmse_tracks_figure(path: Path, t, curves: dict, names, transient_s: float, title: str, runs: int) -> Path:
    """Position and velocity RMSE over time of the navigation, corrected and fused tracks (log axes);
    tracks that agree drawn one over the other (:data:`TRACK_STYLES`)."""
    fig, axes = plt.subplots(1, 2, figsize=(14, 4.8), constrained_layout=True)
    for ax, what, unit in zip(axes, ("pos", "vel"), ("m", "m/s"), strict=True):
        _track_lines(
            ax,
            t,
            names,
            lambda m, name, w=what, u=unit: curves[
                f"fused {w} ({u})" if name is None else f"{m}/{name} {w} ({u})"
            ],
        )
        _shade_transient(ax, 0, transient_s)
        ax.set_yscale("log")
        ax.set_xlim(0, t[-1])
        _log_axis(ax.yaxis)
        label = "horizontal position RMSE (m)" if what == "pos" else "velocity RMSE (m/s)"
        ax.set(xlabel="time (s)", ylabel=label)
        ax.grid(alpha=0.3, which="both")
    # one legend under both panels: inside an axis it would hide the early part of a curve
    handles, labels = axes[0].get_legend_handles_labels()
    ncol = min(len(labels), 7)
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=8, frameon=False)
    fig.suptitle(f"{title}: RMSE over {runs} runs")
    return save_figure(fig, path)


def controls_figure(path: Path, t, controls, names, uav_cfg, title: str) -> Path:
    """Speed and turn-rate commands of run 0 over time (held over each step), a row per UAV (the
    UAVs' commands lie on one another where they fly alike, and at the bounds), with the bounds
    drawn over the commands and the share of steps at a bound in each panel's title."""
    n = len(names)
    fig, axes = plt.subplots(
        n, 2, figsize=(14, 1.3 + 2.1 * n), sharex=True, sharey="col", squeeze=False, constrained_layout=True
    )
    lower, upper, deg = uav_cfg.u_lower, uav_cfg.u_upper, 180 / np.pi
    commands = (
        ("speed", "u_v (m/s)", 1.0, lower[0], upper[0]),
        ("turn rate", "u_ω (deg/s)", deg, deg * lower[1], deg * upper[1]),
    )
    for i, name in enumerate(names):
        c = UAV_COLOURS[i % len(UAV_COLOURS)]
        for j, (what, unit, scale, lo, hi) in enumerate(commands):
            ax = axes[i, j]
            u = scale * controls[:, i, j]
            ax.plot(t, u, color=c, lw=0.7, drawstyle="steps-post", zorder=2, label=name)
            for b in (lo, hi):
                ax.axhline(b, **BOUND_STYLE, label="bounds")
            pad = 0.08 * (hi - lo)
            ax.set_ylim(lo - pad, hi + pad)
            tol = 1e-3 * (hi - lo)
            at = np.mean(np.isclose(u, lo, atol=tol) | np.isclose(u, hi, atol=tol)) if len(u) else 0.0
            ax.set_title(f"{name}: {what}, at a bound in {100 * at:.0f} % of steps", fontsize=9)
            ax.set_ylabel(f"{what} command {unit}")
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    axes[-1, 0].set_xlim(0, t[-1] if len(t) else 1)
    handles = [axes[i, 0].get_lines()[0] for i in range(n)] + [axes[0, 0].get_lines()[1]]
    fig.legend(handles, [*names, "bounds"], loc="outside lower center", ncol=n + 1, fontsize=8, frameon=False)
    fig.suptitle(f"{title}: the planner's commands, run 0")
    return save_figure(fig, path)


def solve_time_figure(path: Path, t, solve_ms, solver: str, title: str) -> Path:
    """The planner's solve time per step: run 0 (thin, on top), and the median and 95th percentile
    over runs."""
    fig, ax = plt.subplots(figsize=(11, 4), constrained_layout=True)
    ax.plot(
        t,
        np.median(solve_ms, axis=0),
        color="tab:blue",
        lw=1.4,
        zorder=2,
        label=f"median of {len(solve_ms)} runs",
    )
    ax.plot(
        t, np.percentile(solve_ms, 95, axis=0), color="tab:red", lw=1.0, zorder=2.1, label="95th percentile"
    )
    ax.plot(t, solve_ms[0], color="0.35", lw=0.5, zorder=2.2, label="run 0")
    ax.set_yscale("log")
    _log_axis(ax.yaxis)
    ax.set(xlabel="time (s)", ylabel=f"{solver} solve time (ms)", xlim=(0, t[-1] if len(t) else 1))
    ax.set_title(f"{title}: planner solve time per step")
    ax.grid(alpha=0.3, which="both")
    _legend_outside(fig, ax)
    return save_figure(fig, path)


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def sweep_figure(path: Path, rows, key: str, others, metrics, headline: dict, title: str) -> Path:
    """Each of ``metrics`` (a panel each, labelled by ``headline``) against the swept ``key``, one line
    per combination of the ``others``' values, with the rows' 95 % intervals (the table's) as error
    bars; the lines set a little apart along ``key`` and stacked (:func:`_stacked`), so that lines
    of equal values all show."""
    xs = list(dict.fromkeys(json_key(r[key]) for r in rows))
    numeric = all(_is_number(r[key]) for r in rows)
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(json_key(r[o]) for o in others), []).append(r)
    n = max(len(metrics), 1)
    cols = min(n, 2)
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(
        nrows, cols, figsize=(5.2 * cols, 3.6 * nrows + 0.4), squeeze=False, layout="constrained"
    )
    scale = _sweep_scale([r[key] for r in rows]) if numeric else ("linear", None)
    if scale[0] == "linear":
        span = (max(r[key] for r in rows) - min(r[key] for r in rows) if numeric else len(xs) - 1) or 1.0
    else:  # values over decades: lines set apart by a share of a decade, not of the span
        span = math.log10(max(abs(r[key]) for r in rows) / scale[1]) or 1.0
    for ax, m in zip(axes.flat, metrics, strict=False):
        for gi, (g, members) in enumerate(groups.items()):
            members = sorted(members, key=lambda r: r[key] if numeric else xs.index(json_key(r[key])))
            shift = 0.015 * span * (gi - (len(groups) - 1) / 2)
            x = np.array([r[key] if numeric else xs.index(json_key(r[key])) for r in members], dtype=float)
            x = x + shift if scale[0] == "linear" else x * 10**shift
            y = np.array([np.nan if r.get(m) is None else r[m] for r in members], dtype=float)
            lo = np.array([_number(r.get(f"{m} ci95 low")) for r in members])
            hi = np.array([_number(r.get(f"{m} ci95 high")) for r in members])
            label = ", ".join(f"{o} = {v}" for o, v in zip(others, g, strict=True)) or None
            c = SOLVER_COLOURS[gi % len(SOLVER_COLOURS)]
            style = _stacked(gi, len(groups), lw=1.2, step=0.9)
            ms = 4 + 2.5 * (len(groups) - 1 - gi) ** 0.5 if len(groups) > 1 else 5
            marker = MARKERS[gi % len(MARKERS)]
            ax.plot(x, y, color=c, marker=marker, ms=ms, **style, **({"label": label} if label else {}))
            if np.isfinite(lo).any():
                err = np.vstack([np.clip(y - lo, 0, None), np.clip(hi - y, 0, None)])
                ax.errorbar(
                    x, y, yerr=np.nan_to_num(err), fmt="none", ecolor=c, capsize=3, zorder=style["zorder"]
                )
        ax.set_xlabel(key + ("" if scale[0] == "linear" else f" ({scale[0]} scale)"))
        ax.set_ylabel(headline[m][0])
        if scale[0] == "symlog":
            ax.set_xscale("symlog", linthresh=scale[1], linscale=0.5)
        elif scale[0] == "log":
            ax.set_xscale("log")
        if not numeric:
            ax.set_xticks(range(len(xs)), xs)
        elif len(xs) <= 12:
            values = sorted({r[key] for r in rows})
            ax.set_xticks(values, [f"{v:g}" for v in values])
            ax.xaxis.set_minor_locator(NullLocator())
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(metrics) :]:
        ax.set_visible(False)
    if len(groups) > 1 and metrics:
        handles, labels = axes.flat[0].get_legend_handles_labels()
        fig.legend(
            handles, labels, loc="outside lower center", ncol=min(len(labels), 4), fontsize=8, frameon=False
        )
    note = "\n(bars: 95 % interval over runs)" if metrics else ""  # on its own line: one panel is narrow
    fig.suptitle(f"{title}: sweep of {key}{note}", fontsize=11)
    return save_figure(fig, path)


#: Swept values whose largest is this many times their smallest non-zero magnitude or more are
#: drawn on a log axis (symlog when a value is 0 or negative: linear within the smallest magnitude).
LOG_SPAN = 100.0


def _sweep_scale(values) -> tuple[str, float | None]:
    """``("linear", None)``, ``("log", smallest)`` or ``("symlog", smallest non-zero magnitude)``
    for the swept numeric ``values``."""
    v = np.abs(np.asarray(values, dtype=float))
    nonzero = v[v > 0]
    if nonzero.size < 2 or nonzero.max() / nonzero.min() < LOG_SPAN:
        return "linear", None
    return ("log" if np.all(np.asarray(values, dtype=float) > 0) else "symlog"), float(nonzero.min())


def _number(v) -> float:
    return np.nan if v is None else float(v)


def json_key(v) -> str:
    """A swept value as a label (lists and tables in their JSON form)."""
    return v if isinstance(v, str) else json.dumps(v)


SOLVER_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink")


def compare_rmse_figure(path: Path, t, errors: dict, transient_s: float, title: str) -> Path:
    """Fused position and velocity RMSE over the runs against time, one line per solver, stacked
    (:func:`_stacked`: solvers that plan alike give the same curves);
    ``errors[solver] = (pos2 (runs, K1), vel2 (runs, K1))``."""
    fig, axes = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True, constrained_layout=True)
    for i, (solver, (pos2, vel2)) in enumerate(errors.items()):
        c = SOLVER_COLOURS[i % len(SOLVER_COLOURS)]
        style = _stacked(i, len(errors), lw=0.8, step=0.7)
        axes[0].plot(t, np.sqrt(pos2.mean(axis=0)), color=c, **style, label=f"{solver} ({len(pos2)} runs)")
        axes[1].plot(t, np.sqrt(vel2.mean(axis=0)), color=c, **style, label=solver)
    for ax, label in zip(axes, ("fused position RMSE (m)", "fused velocity RMSE (m/s)"), strict=True):
        ax.axvline(transient_s, color="0.5", lw=0.8, ls=":")
        ax.set_ylabel(label)
        ax.set_yscale("log")
        _log_axis(ax.yaxis)
        ax.grid(alpha=0.3, which="both")
    _legend_outside(fig, axes[0])
    axes[0].set_title(f"{title} (dotted: end of the transient)")
    axes[1].set(xlabel="time (s)", xlim=(0, t[-1]))
    return save_figure(fig, path)


def solve_time_ecdf_figure(path: Path, solve_ms: dict, title: str) -> Path:
    """The distribution of the solve times of each solver (share of solves faster than a time),
    stacked (:func:`_stacked`), each median marked in its own shape."""
    fig, ax = plt.subplots(figsize=(10, 4.5), constrained_layout=True)
    for i, (solver, ms) in enumerate(solve_ms.items()):
        c = SOLVER_COLOURS[i % len(SOLVER_COLOURS)]
        x = np.sort(np.asarray(ms, dtype=float))
        y = np.arange(1, x.size + 1) / x.size
        style = _stacked(i, len(solve_ms), lw=1.0, step=0.7)
        ax.step(x, y, where="post", color=c, **style, label=f"{solver}: median {np.median(x):.3g} ms")
        ax.plot(np.median(x), 0.5, MARKERS[i % len(MARKERS)], color=c, ms=5, mec="k", mew=0.5, zorder=3)
    ax.set_xscale("log")
    _log_axis(ax.xaxis)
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
        ax.scatter(  # each solver's shape, smaller for each next: medians on one another all show
            np.median(ms),
            max(float(np.median(gap[ok])), floor) if ok.any() else floor,
            s=110 * 0.8**i,
            marker=MARKERS[i % len(MARKERS)],
            color=c,
            edgecolor="k",
            zorder=3 + 0.01 * i,
            label=f"{solver} (median)",
        )
    ax.axhline(floor, color="0.5", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    _log_axis(ax.xaxis)
    ax.set(xlabel="solve time (ms)", ylabel="cost J above the best solver's at the same state")
    ax.set_title(f"{title}\n(dotted line: at the best, or less than {floor:.0e} above it)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def anytime_figure(path: Path, curves: list[dict], axis: str, title: str) -> Path:
    """Anytime curves (:func:`scenarios.anytime.summarise`): per window of the loop, the cost above
    the best known cost against the wall-time or iteration budget, each solver's median with its
    10th-90th percentile band; a gap below the floor is drawn on it (solvers there stacked,
    :func:`_stacked`)."""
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
            ax.plot(x, med, color=c, **_stacked(i, len(solvers), lw=1.0, step=0.6), label=s)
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
    it in at most alpha times the fastest solver's time, against alpha (solvers that tie stacked,
    :func:`_stacked`)."""
    tols = list(dict.fromkeys(r["tolerance"] for r in profiles))
    solvers = list(dict.fromkeys(r["solver"] for r in profiles))
    fig, axes = plt.subplots(1, len(tols), figsize=(5.5 * len(tols), 4), sharey=True, constrained_layout=True)
    axes = np.atleast_1d(axes)
    for ax, tol in zip(axes, tols, strict=True):
        for i, s in enumerate(solvers):
            sel = [r for r in profiles if r["tolerance"] == tol and r["solver"] == s]
            ax.step(
                [r["alpha"] for r in sel],
                [100 * r["share"] for r in sel],
                where="post",
                color=SOLVER_COLOURS[i % len(SOLVER_COLOURS)],
                **_stacked(i, len(solvers), lw=1.0, step=0.6),
                label=s,
            )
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
