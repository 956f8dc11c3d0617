"""The figures show what they claim: every named curve visible where curves lie on one another,
bounds and reference lines over the data, legends off the data, turns and transient told apart,
tick labels apart. Each figure is kept instead of saved and inspected as matplotlib objects and as
rendered pixels (a curve is visible if hiding it changes the picture)."""

import itertools
import math
from pathlib import Path
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from scenarios import plots  # noqa: E402
from scenarios.sweep import interval  # noqa: E402

T = np.arange(0.0, 1500.0, 0.5)
TURNS = [
    SimpleNamespace(start=350.0, end=650.0, rate=-0.0035),
    SimpleNamespace(start=850.0, end=1150.0, rate=0.0035),
]
UAV = SimpleNamespace(u_lower=np.array([90.0, -np.radians(20)]), u_upper=np.array([110.0, np.radians(20)]))


@pytest.fixture
def kept(monkeypatch):
    """The figures the drawing functions would save, kept open (and closed after the test)."""
    figs = []

    def keep(fig, path):
        fig.set_dpi(72)  # one pixel a point: a quicker picture, the same sizes in points
        figs.append(fig)
        return Path(path)

    monkeypatch.setattr(plots, "save_figure", keep)
    yield figs
    for f in figs:
        plt.close(f)


# ---- what is seen ----------------------------------------------------------------------------------
def _pixels(fig):
    fig.canvas.draw()
    fig.set_layout_engine("none")  # laid out once: the pictures differ by the hidden artist alone
    return np.asarray(fig.canvas.buffer_rgba(), dtype=float)[..., :3] / 255


def _changed(a, b) -> int:
    return int((np.abs(a - b).max(axis=-1) > 0.15).sum())


def visible_share(artist, rivals, full=None) -> float:
    """The share of ``artist``'s pixels that show in its figure: those that change when it is hidden,
    against those it changes with the ``rivals`` (the curves that could cover it) hidden; ``full``:
    the figure's picture with everything shown, if drawn already."""
    fig = artist.figure
    full = _pixels(fig) if full is None else full
    artist.set_visible(False)
    without = _pixels(fig)
    shown = [r.get_visible() for r in rivals]
    for r in rivals:
        r.set_visible(False)
    none = _pixels(fig)
    artist.set_visible(True)
    alone = _pixels(fig)
    for r, v in zip(rivals, shown, strict=True):
        r.set_visible(v)
    own = _changed(alone, none)
    assert own > 0, f"{artist.get_label()} draws nothing"
    return _changed(full, without) / own


def named_lines(ax) -> dict[str, Line2D]:
    return {ln.get_label(): ln for ln in ax.get_lines() if not ln.get_label().startswith("_")}


def assert_every_curve_visible(ax, labels, share=0.25):
    lines = named_lines(ax)
    assert set(labels) <= set(lines), f"curves {set(labels) - set(lines)} missing from {sorted(lines)}"
    full = _pixels(ax.figure)
    for label in labels:
        rivals = [ln for ln in ax.get_lines() if ln is not lines[label]]
        got = visible_share(lines[label], rivals, full)
        assert got >= share, f"{label!r}: only {100 * got:.0f} % of it shows"


def legends(fig):
    return [*fig.legends, *(ax.get_legend() for ax in fig.axes if ax.get_legend() is not None)]


def assert_legends_cover_no_line(fig):
    """No legend box crosses or holds a drawn line (curves, bounds, reference lines) or a title."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    found = legends(fig)
    assert found, "no legend"
    titles = [fig._suptitle] + [ax.title for ax in fig.axes]
    for leg in found:
        box = leg.get_window_extent(r)
        for title in titles:
            if title is not None and title.get_text():
                assert not box.overlaps(title.get_window_extent(r)), f"the legend covers {title.get_text()!r}"
        for ax in fig.axes:
            for ln in ax.get_lines():
                if not ln.get_visible() or len(ln.get_xdata()) == 0:
                    continue
                path = ln.get_transform().transform_path(ln.get_path())
                clipped = path.clip_to_bbox(ax.get_window_extent(r))
                assert not clipped.intersects_bbox(box, filled=False), (
                    f"the legend covers {ln.get_label()!r} in {ax.get_title() or ax.get_ylabel()!r}"
                )


def tick_label_boxes(axis):
    """The window extents of the tick labels drawn on ``axis`` (major and minor, inside the view)."""
    fig = axis.axes.figure
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    lo, hi = sorted(axis.get_view_interval())
    out = []
    for locs, ticks in (
        (axis.get_majorticklocs(), axis.get_major_ticks),
        (axis.get_minorticklocs(), axis.get_minor_ticks),
    ):
        for loc, tick in zip(locs, ticks(len(locs)), strict=True):
            label = tick.label1
            if lo * (1 - 1e-9) <= loc <= hi * (1 + 1e-9) and label.get_visible() and label.get_text():
                out.append((label.get_text(), label.get_window_extent(r)))
    return out


def assert_tick_labels_apart(axis, at_least=2):
    boxes = tick_label_boxes(axis)
    assert len(boxes) >= at_least, f"only {[t for t, _ in boxes]} labelled"
    for (a, ba), (b, bb) in itertools.combinations(boxes, 2):
        assert not ba.overlaps(bb), f"tick labels {a!r} and {b!r} overlap"


def seen_colour(patch):
    """A patch's colour as drawn over white."""
    r, g, b, a = to_rgba(patch.get_facecolor())
    return np.array([r, g, b]) * a + (1 - a)


# ---- controls.png ----------------------------------------------------------------------------------
TC = T[:800]  # 400 s: chatter enough for the commands to fill their panels


def _chatter(n_uav=2):
    """Commands that chatter between their bounds in the second half (every UAV alike)."""
    k = TC.size
    c = np.zeros((k, n_uav, 2))
    c[:, :, 0] = 110.0
    flip = np.where(np.arange(k) % 2 == 0, 1.0, -1.0)[:, None]
    c[k // 2 :, :, 0] = 100.0 + 10.0 * flip[k // 2 :]
    c[k // 2 :, :, 1] = np.radians(20) * flip[k // 2 :]
    return c


def _bound_lines(ax, bounds):
    return [ln for ln in ax.get_lines() if len(ln.get_ydata()) and np.allclose(ln.get_ydata(), bounds[0])] + [
        ln for ln in ax.get_lines() if len(ln.get_ydata()) and np.allclose(ln.get_ydata(), bounds[1])
    ]


def test_the_command_bounds_are_drawn_over_the_chattering_commands(kept):
    plots.controls_figure(Path("c.png"), TC, _chatter(), ["uav1", "uav2"], UAV, "test")
    (fig,) = kept
    limits = [(90.0, 110.0), (-20.0, 20.0)]
    seen, full, checked = 0, _pixels(fig), set()
    for ax in fig.axes:
        which = [lim for lim in limits if ax.get_ylim()[0] < lim[0] and lim[1] < ax.get_ylim()[1]]
        if not ax.has_data() or not which or which[0] in checked:
            continue  # one speed and one turn-rate panel (the others are drawn alike)
        checked.add(which[0])
        bounds = _bound_lines(ax, which[0])
        assert len(bounds) == 2, f"{ax.get_ylabel()}: bound lines not found"
        data = [ln for ln in ax.get_lines() if ln not in bounds]
        assert data
        for b in bounds:
            assert b.get_zorder() > max(ln.get_zorder() for ln in data), "a bound is under the commands"
            assert all(b.get_linestyle() != ln.get_linestyle() for ln in data)
            assert visible_share(b, data, full) > 0.9
        seen += 1
    assert seen == 2


def test_the_controls_legend_covers_no_command_or_bound(kept):
    plots.controls_figure(Path("c.png"), TC, _chatter(), ["uav1", "uav2"], UAV, "test")
    assert_legends_cover_no_line(kept[0])


def test_every_uavs_commands_show_where_the_uavs_command_alike(kept):
    plots.controls_figure(Path("c.png"), TC, _chatter(3), ["uav1", "uav2", "uav3"], UAV, "test")
    (fig,) = kept
    full = _pixels(fig)
    for name in ("uav1", "uav2", "uav3"):
        mine = [(ax, ln) for ax in fig.axes for ln in ax.get_lines() if ln.get_label() == name]
        assert len(mine) == 2, f"{name}: a speed and a turn-rate curve"
        ax, ln = mine[1]  # the turn rate, which chatters across the whole panel
        assert visible_share(ln, [o for o in ax.get_lines() if o is not ln], full) > 0.5


# ---- modes.png -------------------------------------------------------------------------------------
def test_every_mode_shows_when_two_have_the_same_probability(kept):
    rng = np.random.default_rng(0)
    ca = 0.325 + 0.01 * np.sin(T / 50)
    mu = np.column_stack([1 - 2 * ca, ca, ca])  # CA and CT alike, as in the paper's 6.2(a)
    run = np.clip(mu + 0.01 * rng.standard_normal(mu.shape), 0, 1)
    plots.modes_figure(Path("m.png"), T, mu, run, ["CV", "CA", "CT"], TURNS, 6)
    (fig,) = kept
    (ax,) = fig.axes
    means = [label for label in named_lines(ax) if label.split()[0] in ("CV", "CA", "CT")]
    assert len(means) == 3
    assert_every_curve_visible(ax, means)
    assert_legends_cover_no_line(fig)


# ---- nees.png --------------------------------------------------------------------------------------
def _nees_figure(kept):
    wave = np.sin(T / 80)
    nees = {"navigation/uav1": 20 + 5 * wave, "navigation/uav2": 60 + 5 * wave}
    nees["corrected/uav1"] = nees["navigation/uav1"].copy()  # the correction changing nothing
    nees["corrected/uav2"] = 5 + 3 * wave
    nees["fused"] = nees["corrected/uav1"].copy()  # and the fused track as consistent as a local one
    plots.nees_figure(Path("n.png"), T, nees, ["uav1", "uav2"], (2.9, 5.4), TURNS, 100.0, "test", 6)
    (fig,) = kept
    return fig, fig.axes[0]


def _span(ax, start, end):
    found = [
        p
        for p in ax.patches
        if math.isclose(p.get_x(), start) and math.isclose(p.get_x() + p.get_width(), end)
    ]
    assert len(found) == 1, f"no single shading over [{start}, {end}] s"
    return found[0]


def test_the_turns_and_the_transient_are_shaded_differently_and_named(kept):
    fig, ax = _nees_figure(kept)
    turn, transient = _span(ax, 350.0, 650.0), _span(ax, 0.0, 100.0)
    assert np.linalg.norm(seen_colour(turn) - seen_colour(transient)) > 0.12
    entries = {t.get_text() for leg in legends(fig) for t in leg.get_texts()}
    for patch in (turn, transient):
        assert patch.get_label() in entries
    assert turn.get_label() != transient.get_label()


def test_the_fused_nees_and_a_local_one_show_where_they_are_equal(kept):
    _, ax = _nees_figure(kept)
    assert_every_curve_visible(ax, ["fused", "corrected, uav1", "navigation, uav1"])


# ---- solve-time.png and the other log axes -------------------------------------------------------------
@pytest.mark.parametrize("lo, hi", [(6.0, 400.0), (0.5, 3.0), (2.1, 2.9), (0.02, 3e4), (40.0, 90.0)])
def test_the_solve_time_labels_never_collide(kept, lo, hi):
    rng = np.random.default_rng(1)
    ms = np.exp(rng.uniform(np.log(lo), np.log(hi), (3, T.size - 1)))
    plots.solve_time_figure(Path("s.png"), T[:-1], ms, "ipopt", "test")
    (fig,) = kept
    assert_tick_labels_apart(fig.axes[0].yaxis)
    assert_legends_cover_no_line(fig)


@pytest.mark.parametrize("lo, hi", [(1.5, 60.0), (0.3, 3000.0), (4.0, 9.0)])
def test_the_solve_time_distribution_labels_never_collide(kept, lo, hi):
    rng = np.random.default_rng(2)
    ms = {s: np.exp(rng.uniform(np.log(lo), np.log(hi), 500)) for s in ("ipopt", "fatrop")}
    plots.solve_time_ecdf_figure(Path("e.png"), ms, "test")
    assert_tick_labels_apart(kept[0].axes[0].xaxis)


@pytest.mark.slow  # a guard: these axes labelled apart before the tick locator too
def test_the_nees_and_rmse_log_axes_label_apart(kept):
    fig, ax = _nees_figure(kept)
    assert_tick_labels_apart(ax.yaxis)
    curves = {
        f"{m}/{u} {w} ({unit})": np.geomspace(300, 3, T.size)
        for m in ("navigation", "corrected")
        for u in ("uav1", "uav2")
        for w, unit in (("pos", "m"), ("vel", "m/s"))
    }
    curves.update(
        {f"fused {w} ({unit})": np.geomspace(100, 8, T.size) for w, unit in (("pos", "m"), ("vel", "m/s"))}
    )
    plots.rmse_tracks_figure(Path("r.png"), T, curves, ["uav1", "uav2"], 100.0, "test", 6)
    for a in kept[1].axes:
        assert_tick_labels_apart(a.yaxis)


# ---- rmse.png ----------------------------------------------------------------------------------------
def test_a_navigation_track_shows_where_its_corrected_track_equals_it(kept):
    curves = {}
    for u, scale in (("uav1", 1.0), ("uav2", 1.5)):
        for w, unit in (("pos", "m"), ("vel", "m/s")):
            c = scale * (2 + np.sin(T / 60)) * (100 if w == "pos" else 1)
            curves[f"navigation/{u} {w} ({unit})"] = c
            curves[f"corrected/{u} {w} ({unit})"] = c.copy()
    for w, unit in (("pos", "m"), ("vel", "m/s")):
        curves[f"fused {w} ({unit})"] = curves[f"corrected/uav1 {w} ({unit})"].copy()
    plots.rmse_tracks_figure(Path("r.png"), T, curves, ["uav1", "uav2"], 100.0, "test", 6)
    (fig,) = kept
    for ax in fig.axes:
        labels = [*(f"{m}, {u}" for m in ("navigation", "corrected") for u in ("uav1", "uav2")), "fused"]
        assert_every_curve_visible(ax, labels)


# ---- trajectories.png --------------------------------------------------------------------------------
def _truth_and_estimate():
    truth = np.column_stack([95e3 + 10 * T, 95e3 + 10 * T + 2e3 * np.sin(T / 300)])
    return truth, truth + 5.0  # 5 m off: one line at the scene's scale


def _truth_over_estimate(ax, truth_label, est_label):
    lines = named_lines(ax)
    truth, est = lines[truth_label], lines[est_label]
    assert truth.get_zorder() > est.get_zorder(), "the estimate is drawn over the truth"
    assert est.get_linewidth() >= 3 * truth.get_linewidth(), "the estimate does not show beside the truth"
    assert visible_share(truth, [est]) > 0.5
    assert visible_share(est, [truth]) > 0.5


def test_the_fused_estimate_shows_beside_the_truth_it_follows(kept):
    truth, est = _truth_and_estimate()
    uav = np.stack([truth - 80e3, truth - [0, 90e3]], axis=1)
    plots.trajectories_figure(Path("t.png"), T, uav, truth, est, np.zeros((1, 2)), ["uav1", "uav2"], "test")
    (fig,) = kept
    zoom = [ax for ax in fig.axes if {"truth", "fused estimate"} <= set(named_lines(ax))]
    assert len(zoom) == 1
    _truth_over_estimate(zoom[0], "truth", "fused estimate")


def test_the_tracking_figure_shows_the_estimate_beside_the_truth(kept):
    truth, est = _truth_and_estimate()
    run = {"truth_xy": truth, "est_xy": est, "uav_xy": np.stack([truth - 80e3], axis=1)}
    rmse = 10 + np.sin(T / 50)
    plots.tracking_figure(Path("t.png"), run, T, rmse, rmse / 20, TURNS, 6)
    _truth_over_estimate(kept[0].axes[0], "truth", "IMM-CIF estimate")


# ---- los-separation.png ----------------------------------------------------------------------------
def test_every_pair_and_the_reference_angles_show_on_the_line_of_sight_figure(kept):
    sep = np.broadcast_to(np.minimum(T / 10, 90.0)[None, :, None], (4, T.size, 3)).copy()
    pairs = ["uav1-uav2", "uav1-uav3", "uav2-uav3"]
    plots.los_figure(Path("l.png"), T, sep, pairs, "test")
    (fig,) = kept
    (ax,) = fig.axes
    labels = [label for label in named_lines(ax) if label.split()[0] in pairs]
    assert len(labels) == 3
    assert_every_curve_visible(ax, labels)
    ref = [ln for ln in ax.get_lines() if len(ln.get_ydata()) and np.allclose(ln.get_ydata(), 90.0)]
    assert ref, "no 90 deg reference line"
    assert visible_share(ref[0], [ln for ln in ax.get_lines() if ln is not ref[0]]) > 0.5
    assert_legends_cover_no_line(fig)


# ---- compare figures ---------------------------------------------------------------------------------
SOLVERS = ("ipopt", "sqp", "codegen")


def test_every_solver_shows_where_the_solvers_track_alike(kept):
    rng = np.random.default_rng(3)
    wobble = np.apply_along_axis(
        np.convolve, 1, rng.standard_normal((2, T.size + 19)), np.ones(20) / 4, "valid"
    )
    pos2 = (10 + wobble) ** 2  # errors that wander over some tens of steps, as a track's do
    errors = {s: (pos2, pos2 / 400) for s in SOLVERS}  # the same runs under every solver
    plots.compare_rmse_figure(Path("c.png"), T, errors, 100.0, "test")
    (fig,) = kept
    for ax in fig.axes:
        labels = [label for label in named_lines(ax) if label.split()[0] in SOLVERS]
        assert len(labels) == len(SOLVERS)
        assert_every_curve_visible(ax, labels)
    assert_legends_cover_no_line(fig)


@pytest.mark.slow  # 1-5 s of redraws; the same check as on compare-rmse, on another figure
def test_every_solver_shows_on_the_solve_time_distribution_when_they_are_alike(kept):
    ms = np.exp(np.random.default_rng(4).normal(2, 0.5, 800))
    plots.solve_time_ecdf_figure(Path("e.png"), dict.fromkeys(SOLVERS, ms), "test")
    ax = kept[0].axes[0]
    assert_every_curve_visible(ax, [label for label in named_lines(ax) if label.split(":")[0] in SOLVERS])


@pytest.mark.slow  # 1-5 s of redraws; the same check as on compare-rmse, on another figure
def test_every_solver_shows_on_the_performance_profiles_when_they_tie(kept):
    alphas = np.geomspace(1, 1e4, 30)
    profiles = [
        {
            "tolerance": tol,
            "solver": s,
            "alpha": a,
            "share": 1.0 if tol > 1e-4 else min(1.0, a / 10),
            "states": 400,
        }
        for tol in (1e-6, 1e-3)
        for s in SOLVERS
        for a in alphas
    ]
    plots.profile_figure(Path("p.png"), profiles, "test")
    (fig,) = kept
    for ax in fig.axes:
        assert_every_curve_visible(ax, [s for s in SOLVERS], share=0.2)


@pytest.mark.slow  # 1-5 s of redraws; the same check as on compare-rmse, on another figure
def test_every_solver_shows_on_the_anytime_curves_when_they_tie(kept):
    curves = [
        {
            "axis": "time_s",
            "window": w,
            "solver": s,
            "x": x,
            "gap_median": g,
            "gap_p10": g,
            "gap_p90": g,
            "states": 200,
        }
        for w in ("start", "spreading")
        for s in SOLVERS
        for x, g in zip(np.geomspace(1e-4, 10, 20), np.geomspace(1e-4, 1e-12, 20), strict=True)
    ]
    plots.anytime_figure(Path("a.png"), curves, "time_s", "test")
    for ax in kept[0].axes:
        assert_every_curve_visible(ax, list(SOLVERS), share=0.2)


# ---- the sweep figure --------------------------------------------------------------------------------
def _sweep_rows(nees_per_run):
    """Rows of a 3 x 2 sweep: the NEES of each point from its runs' values, with its interval."""
    rows = []
    for h, w in itertools.product((5, 7, 9), (0.2, 0.35)):
        v = np.asarray(nees_per_run) * (1 + h / 50)
        lo, hi = interval(v, "mean")
        rows.append(
            {
                "planner.horizon": h,
                "omega": w,
                "nees": float(v.mean()),
                "nees ci95 low": lo,
                "nees ci95 high": hi,
            }
        )
    return rows


def test_the_sweep_error_bars_are_the_rows_intervals_and_stay_positive(kept):
    rows = _sweep_rows([2.0, 3.0, 2.5, 3.0, 200.0, 2.0])  # one run far off, as a diverged track
    headline = {"nees": ("fused NEES (4 if consistent)", "mean")}
    plots.sweep_figure(Path("s.png"), rows, "planner.horizon", ["omega"], ["nees"], headline, "test")
    ax = kept[0].axes[0]
    ends = sorted(
        (round(float(y), 9) for c in ax.collections for seg in c.get_segments() for _, y in seg),
    )
    want = sorted(round(float(r[k]), 9) for r in rows for k in ("nees ci95 low", "nees ci95 high"))
    assert ends == pytest.approx(want)
    assert min(ends) > 0
    fig = kept[0]
    fig.canvas.draw()
    title = fig._suptitle.get_window_extent(fig.canvas.get_renderer())
    assert fig.bbox.x0 <= title.x0 and title.x1 <= fig.bbox.x1, "the title is cut off"


def test_every_line_of_a_sweep_shows_where_the_lines_are_equal(kept):
    rows = _sweep_rows([4.0, 4.5, 5.0, 3.5])  # the NEES does not depend on omega
    headline = {"nees": ("fused NEES (4 if consistent)", "mean")}
    plots.sweep_figure(Path("s.png"), rows, "planner.horizon", ["omega"], ["nees"], headline, "test")
    ax = kept[0].axes[0]
    assert_every_curve_visible(ax, ["omega = 0.2", "omega = 0.35"])


def test_a_sweep_over_decades_is_drawn_on_a_log_axis_with_every_value_labelled(kept):
    """0, 1e-4, ..., 0.1 on a linear axis put four labels on top of each other at 0."""
    values = [0.0, 1e-4, 1e-3, 1e-2, 1e-1]
    rows = [
        {"w": v, "nees": 4.0 + i, "nees ci95 low": 3.5 + i, "nees ci95 high": 4.5 + i}
        for i, v in enumerate(values)
    ]
    plots.sweep_figure(Path("s.png"), rows, "w", [], ["nees"], {"nees": ("NEES", "mean")}, "test")
    ax = kept[-1].axes[0]
    assert ax.get_xscale() == "symlog"
    assert [t for t, _ in tick_label_boxes(ax.xaxis)] == ["0", "0.0001", "0.001", "0.01", "0.1"]
    assert_tick_labels_apart(ax.xaxis, at_least=5)
    assert plots._sweep_scale([1e-3, 1e-1]) == ("log", 1e-3)
    assert plots._sweep_scale([5, 9, 13, 17]) == ("linear", None)
