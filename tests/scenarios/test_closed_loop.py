"""The section 6.2 closed loop: it runs with every solver, keeps the controls in their box, flies the
UAV model's rollout, orders the estimates as the paper does, and is deterministic and resumable."""

import numpy as np
import pytest

from nmpc import uav
from nmpc.solvers import SOLVERS
from scenarios import report
from scenarios.executors import ProcessExecutor, SerialExecutor
from scenarios.experiments import closed_loop, common
from scenarios.runner import run_scenario, run_seed
from scenarios.scenario import load

SHORT = ["time.duration=60", "metrics.transient_s=10"]
BRIEF = ["time.duration=30", "metrics.transient_s=5"]  # 60 planner steps: the bounds and the rollout


def _numbers(summary):
    return {k: v for k, v in summary.items() if k != "provenance"}


@pytest.mark.parametrize("scenario", ["paper-6.2a", "paper-6.2c"])  # 2 and 3 UAVs
@pytest.mark.parametrize("solver", sorted(set(SOLVERS) - {"codegen"}))  # codegen: tests/nmpc/test_codegen.py
def test_the_loop_runs_with_every_solver_inside_the_bounds_on_the_model_rollout(scenario, solver):
    extra = ["planner.options.max_iter=60"] if solver.startswith("gradient") else []  # a short test
    cfg = load(scenario, [*BRIEF, f'planner.solver="{solver}"', *extra]).config
    out = closed_loop.run_once(cfg, run_seed(0, 0))
    u = out["planner/controls"]
    box = cfg.planner.uav
    assert np.all(u >= box.u_lower - 1e-12) and np.all(u <= box.u_upper + 1e-12)
    # the UAVs flew exactly the model's rollout of the applied controls
    x0 = common.initial_states(cfg.uavs, cfg.target)
    rollout = uav.rollout(x0, u.transpose(1, 0, 2), box)
    np.testing.assert_allclose(out["uav/states"].transpose(1, 0, 2), rollout, rtol=0, atol=1e-9)
    finite = [k for k in out if k not in ("planner/solve_ms", "planner/cost")]
    assert all(np.all(np.isfinite(out[k])) for k in finite)
    # a failed solve never stops the loop: its step flew the fallback plan, which has no cost of its own
    failed = out["planner/failed"] == 1
    assert np.all(out["planner/fallback"][failed] == 1)
    assert np.all(np.isfinite(out["planner/cost"][~failed])) and np.all(np.isnan(out["planner/cost"][failed]))
    if solver == "ipopt":
        assert out["planner/fallback"].sum() == 0


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_the_loop_runs_on_the_lifted_transcription_at_a_long_horizon(solver):
    cfg = load("paper-6.2a", [*BRIEF, f'planner.solver="{solver}"', "planner.horizon=20"]).config
    assert cfg.planner.lifted  # auto lifts from N_p = 12
    out = closed_loop.run_once(cfg, run_seed(0, 0))
    u = out["planner/controls"]
    box = cfg.planner.uav
    assert np.all(u >= box.u_lower - 1e-12) and np.all(u <= box.u_upper + 1e-12)
    assert out["planner/fallback"].sum() == 0 and out["planner/failed"].sum() == 0


@pytest.mark.slow  # a Monte-Carlo check, 18 s
def test_fusion_beats_correction_beats_navigation():
    sc = load("paper-6.2a", ["time.duration=300", "metrics.transient_s=50", "monte_carlo.runs=2"])
    results = [closed_loop.run_once(sc.config, run_seed(sc.config.monte_carlo.seed, r)) for r in range(2)]
    m = closed_loop.summarise(sc.config, results)["metrics"]
    fused = m["fused"]["rmse_pos_m"]
    for name in ("uav1", "uav2"):
        corrected, navigation = m[f"corrected/{name}"]["rmse_pos_m"], m[f"navigation/{name}"]["rmse_pos_m"]
        assert fused < 0.6 * corrected and corrected < 0.8 * navigation, (fused, corrected, navigation)


def test_the_summary_has_every_track_planner_and_geometry(tmp_path):
    s = run_scenario(load("paper-6.2c", [*SHORT, "monte_carlo.runs=1"]), tmp_path, progress=False)
    keys = {f"{m}/uav{i}" for m in ("navigation", "corrected") for i in (1, 2, 3)} | {"fused"}
    assert set(s["metrics"]) == keys
    for v in s["metrics"].values():
        assert set(v) >= {"rmse_pos_m", "rmse_vel_mps", "rmse_pos_final_m", "rmse_pos_3d_m"}
    run = np.load(tmp_path / "runs" / "run-00000.npz")
    for track in ("fused", "corrected/uav3"):  # the whole run: every step from t = 0, the start included
        m = s["metrics"][track]
        assert m["rmse_pos_whole_m"] == pytest.approx(np.sqrt(np.mean(run[f"{track}/pos2"])), rel=1e-12)
        assert m["rmse_vel_whole_mps"] == pytest.approx(np.sqrt(np.mean(run[f"{track}/vel2"])), rel=1e-12)
        k = round(10 / 0.5)  # SHORT's transient, dt
        assert m["rmse_pos_m"] == pytest.approx(np.sqrt(np.mean(run[f"{track}/pos2"][k:])), rel=1e-12)
    table = report.tracking_table(s).splitlines()  # the reproduction's layout: the whole run first
    assert table[0].split("|")[2:5] == [
        " position RMSE, whole run (m) ",
        " t >= 10 s (m) ",
        " at the final time (m) ",
    ]
    fused = next(r for r in table if r.startswith("| fusion"))
    assert fused.split("|")[2].strip() == f"{s['metrics']['fused']['rmse_pos_whole_m']:.1f}"
    assert set(s["planner"]) >= {
        "solve_ms_median",
        "solve_ms_p95",
        "iterations_median",
        "failures",
        "fallbacks",
    }
    g = s["geometry"]
    assert g["pairs"] == ["uav1-uav2", "uav1-uav3", "uav2-uav3"] and len(g["los_separation_final_deg"]) == 3
    assert 0 < g["min_range_m"] and [x["segment"] for x in s["nees"]["segments"]] == ["straight"]
    c = s["consistency"]
    lo, hi = c["band_95"]
    assert c["filter_bias"] == "white" and c["dof"] == 4 and lo < 4 < hi
    assert set(c["fused"]) == {
        "nees_straight",
        "nees_turns",
        "inside_band",
        "inside_band_straight",
        "inside_band_turns",
        *(f"nees_{part}_{seg}" for part in ("pos", "vel") for seg in ("straight", "turns")),
    }
    assert "corrected/uav3" in c and c["band_95_2dof"][0] < 2 < c["band_95_2dof"][1]
    pa = s["platform_angle"]
    assert pa["bins_deg"] == [0, 30, 60, 90, 120, 150, 180] and sum(pa["uav3"]["share"]) == pytest.approx(1.0)
    header = (tmp_path / "curves.csv").read_text().splitlines()[0]
    assert header.startswith('"t (s)","navigation/uav1 pos (m)"') and '"fused vel (m/s)"' in header


@pytest.mark.slow  # 19 s; the pool and the resume are also checked in test_loop_batch.py and test_runner.py
def test_results_do_not_depend_on_the_workers_and_a_resume_gives_the_same_summary(tmp_path):
    sc = load("paper-6.2a", ["time.duration=20", "metrics.transient_s=5", "monte_carlo.runs=3"])
    one = run_scenario(sc, tmp_path / "w1", SerialExecutor(), progress=False)
    two = run_scenario(sc, tmp_path / "w2", ProcessExecutor(2), progress=False)
    for key in ("metrics", "nees", "geometry"):
        assert one[key] == two[key]
    for key in ("iterations_median", "failures", "fallbacks"):  # (solve times are measurements)
        assert one["planner"][key] == two["planner"][key]
    (tmp_path / "w1" / "runs" / "run-00001.npz").unlink()
    again = run_scenario(sc, tmp_path / "w1", progress=False)
    assert _numbers(again)["metrics"] == one["metrics"] and again["provenance"]["runs_resumed"] == 2


def test_los_separation_is_the_angle_between_the_bearings():
    uav_xy = np.array([[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]]])
    sep = common.los_separation(uav_xy, np.array([[10.0, 10.0]]))
    np.testing.assert_allclose(sep, [[45.0, 45.0, 90.0]])


@pytest.mark.slow
@pytest.mark.parametrize("scenario, expected", [("paper-6.2a", [90.0]), ("paper-6.2c", [60.0, 120.0, 60.0])])
def test_the_lines_of_sight_spread_towards_the_optimal_angles(scenario, expected):
    """Two UAVs' lines of sight settle near 90 deg apart, three UAVs' near 60/120 deg
    (docs/closed-loop.md)."""
    cfg = load(scenario).config
    out = closed_loop.run_once(cfg, run_seed(cfg.monte_carlo.seed, 0))
    sep = common.los_separation(out["uav/states"][..., :2], out["truth/xy"])
    late = np.sort(sep[-200:].mean(axis=0))
    np.testing.assert_allclose(late, np.sort(expected), atol=20.0)
    assert np.all(sep[0] < 10.0)  # they start almost on one line


def test_the_consider_filters_carry_the_systematic_errors_that_the_white_ones_ignore():
    base = [*SHORT, 'planner.solver="sqp"']
    white = closed_loop.run_once(load("paper-6.2a", base).config, run_seed(0, 0))
    cfg = load("paper-6.2a", [*base, 'filter.bias="consider"']).config
    consider = closed_loop.run_once(cfg, run_seed(0, 0))
    # the same draws; the consider filters carry the biases' effect, so their NEES is smaller
    for key in ("fused/nees", "corrected/uav1/nees", "navigation/uav2/nees"):
        assert consider[key][20:].mean() < 0.5 * white[key][20:].mean(), key
    assert np.all(np.isfinite(consider["fused/pos2"]))
    # a marginal's NEES is at most the joint's (its Schur complement), and differs from it
    for run in (white, consider):
        for track in ("fused", "corrected/uav1"):
            joint = run[f"{track}/nees"]
            for part in ("pos", "vel"):
                e = run[f"{track}/nees_{part}"]
                assert np.all(e >= 0) and np.all(e <= joint * (1 + 1e-9)) and np.any(e < 0.99 * joint)


def test_estimated_biases_report_how_much_each_run_told_about_them(tmp_path):
    overrides = [*SHORT, 'planner.solver="sqp"', 'filter.bias="estimate"', "monte_carlo.runs=1"]
    scenario = load("paper-6.2a", overrides)
    s = run_scenario(scenario, tmp_path, progress=False)
    ratio = s["consistency"]["bias_std_ratio"]
    assert len(ratio) == 2 * (3 + 3 + 3) and list(ratio)[:2] == ["uav1 target range", "uav1 target azimuth"]
    assert all(0.0 < r <= 1.0 + 1e-9 for r in ratio.values()), ratio
    assert all(np.isfinite(v["rmse_pos_m"]) for v in s["metrics"].values())


def test_drawn_systematic_errors_change_only_the_offsets():
    """``systematic = "drawn"`` draws the offsets from their own stream: with every configured offset
    zero the run is the fixed run exactly; with the paper's offsets the runs differ."""
    zero = [
        f"uavs.{i}.{key}={value}"
        for i in (0, 1)
        for key, value in (
            ("target_sensor.range_systematic", "0.0"),
            ("target_sensor.angle_systematic", "[0.0, 0.0]"),
            ("platform_sensor.range_systematic", "0.0"),
            ("platform_sensor.angle_systematic", "[0.0, 0.0]"),
            ("attitude.systematic", "[0.0, 0.0, 0.0]"),
        )
    ]
    base = ["time.duration=10", "metrics.transient_s=2", 'planner.solver="sqp"']
    runs = {
        (offsets, mode): closed_loop.run_once(
            load("paper-6.2a", [*base, *offsets, f'systematic="{mode}"']).config, run_seed(0, 0)
        )
        for offsets in ((), tuple(zero))
        for mode in ("fixed", "drawn")
    }
    for key in ("fused/pos2", "corrected/uav1/loc3d2", "planner/controls"):
        np.testing.assert_array_equal(runs[(tuple(zero), "drawn")][key], runs[(tuple(zero), "fixed")][key])
    key = "corrected/uav1/loc3d2"
    assert not np.array_equal(runs[((), "drawn")][key], runs[((), "fixed")][key])


def test_the_localisation_aware_planner_gets_each_uavs_own_noise():
    """``planner.measurement_noise = "localisation"``: the loop runs, and the plan changes because
    the corrected localisations' noise is not the sensors' (same draws, so the first step's
    measurements are the same)."""
    base = [*SHORT, 'planner.solver="sqp"']
    fixed = closed_loop.run_once(load("paper-6.2a", base).config, run_seed(0, 0))
    cfg = load("paper-6.2a", [*base, 'planner.measurement_noise="localisation"']).config
    loc = closed_loop.run_once(cfg, run_seed(0, 0))
    assert loc["corrected/uav1/loc3d2"][0] == fixed["corrected/uav1/loc3d2"][0]
    assert not np.allclose(loc["planner/controls"], fixed["planner/controls"])
    assert loc["planner/fallback"].sum() == 0 and np.all(np.isfinite(loc["fused/pos2"]))


def test_the_papers_local_information_fusion_with_one_uav_and_one_model_is_that_uavs_corrected_track():
    from scenarios.config import read_toml
    from scenarios.scenario import from_data, shipped

    data = read_toml(shipped()["paper-6.2a"])
    data["uavs"] = data["uavs"][:1]
    data["filter"] = {"model": "cv", "q": 1e-4}
    data["fusion"] = "local-information"
    cfg = from_data(
        data, "one UAV", ["time.duration=40", "metrics.transient_s=10", 'planner.solver="sqp"']
    ).config
    out = closed_loop.run_once(cfg, run_seed(0, 0))
    # the same arithmetic but for I's symmetrisation when it is handed over
    np.testing.assert_allclose(out["fused/pos2"], out["corrected/uav1/pos2"], rtol=1e-6)
    np.testing.assert_allclose(out["fused/nees"], out["corrected/uav1/nees"], rtol=1e-6)


@pytest.mark.slow  # 2 x 300 s of closed loop; the estimation tests check the fusion itself
def test_the_papers_local_information_fusion_tracks_like_the_central_one():
    runs = {}
    for fusion in ("central", "local-information"):
        over = ["time.duration=300", "metrics.transient_s=20", 'planner.solver="sqp"', f'fusion="{fusion}"']
        sc = load("paper-6.2a", over)
        runs[fusion] = closed_loop.run_once(sc.config, run_seed(0, 0))
    c, li = runs["central"], runs["local-information"]
    for key in ("uav/states", "corrected/uav1/pos2"):  # the same local tracks; the plans may part later
        np.testing.assert_array_equal(li[key][:2], c[key][:2])
    rmse = {f: np.sqrt(r["fused/pos2"][40:].mean()) for f, r in runs.items()}
    corrected = min(np.sqrt(li[f"corrected/uav{i}/pos2"][40:].mean()) for i in (1, 2))
    assert rmse["local-information"] < 0.6 * corrected  # fusing two lines of sight pays as much
    assert rmse["local-information"] == pytest.approx(rmse["central"], rel=0.05)


def test_the_papers_fusion_takes_white_filters_only():
    from scenarios.config import ScenarioError

    with pytest.raises(ScenarioError, match='fusion = "local-information": the paper\'s fusion takes white'):
        load("paper-6.2a", ['fusion="local-information"', 'filter.bias="consider"'])


def test_the_rate_turn_runs_the_closed_loop_in_every_bias_mode_through_a_turn():
    """``filter.turn = "rate"`` (CV and CTR, a nonlinear model) in the loop's local and fused filters,
    white, consider and estimate, through a turn that starts at 10 s: finite tracks, two modes, and
    the fused track within 1.5 times the RMSE of CA/CT(|Omega|) on the same draws."""
    base = [
        "time.duration=30",
        "metrics.transient_s=10",
        'planner.solver="sqp"',
        "target.turns=[{start=10.0, end=30.0, rate_deg=-0.2}]",
    ]
    for bias in ("white", "consider", "estimate"):
        axis = closed_loop.run_once(
            load("paper-6.2a", [*base, f'filter.bias="{bias}"']).config, run_seed(0, 0)
        )
        cfg = load(
            "paper-6.2a", [*base, f'filter.bias="{bias}"', 'filter.turn="rate"', "filter.mu0=[0.5, 0.5]"]
        ).config
        assert cfg.filter.names == ("CV", "CTR") and cfg.filter.p_stay == (0.95, 0.95)
        rate = closed_loop.run_once(cfg, run_seed(0, 0))
        assert rate["fused/mu"].shape[1] == 2 and np.allclose(rate["fused/mu"].sum(axis=1), 1.0)
        for key in ("fused/pos2", "corrected/uav1/pos2", "navigation/uav2/nees"):
            assert np.all(np.isfinite(rate[key])), (bias, key)
        a, r = (np.sqrt(run["fused/pos2"][20:].mean()) for run in (axis, rate))
        assert r < 1.5 * a, (bias, r, a)


def test_the_fused_filter_takes_its_own_models_and_the_local_filters_keep_theirs():
    """``fused_filter``: its keys replace ``filter``'s for the fused filter alone. In the central
    fusion the fused filter does not see the local filters, and the planner plans on it: so with a
    fused CV/CTR the fused track and the paths are those of CV/CTR everywhere, bit for bit, while the
    local tracks are CA/CT's (the same as without ``fused_filter`` at the first step, before the plans
    part)."""
    base = [
        "time.duration=30",
        "metrics.transient_s=10",
        'planner.solver="sqp"',
        'filter.bias="consider"',
        "target.turns=[{start=10.0, end=30.0, rate_deg=-0.2}]",
    ]
    rate = ['turn="rate"', "mu0=[0.5, 0.5]", "p_stay=[0.998, 0.97]"]
    cfgs = {
        "everywhere": load("paper-6.2a", [*base, *(f"filter.{k}" for k in rate)]).config,
        "fused": load("paper-6.2a", [*base, *(f"fused_filter.{k}" for k in rate)]).config,
        "axis": load("paper-6.2a", base).config,
    }
    f = cfgs["fused"]
    assert f.filter.names == ("CV", "CA", "CT") and f.fused.names == ("CV", "CTR")
    assert f.fused.init_vel_std == f.filter.init_vel_std == 20.0  # the rest is filter's
    assert f.fused.bias == "consider" and cfgs["axis"].fused is cfgs["axis"].filter
    cv = load("paper-6.2a", [*base, 'fused_filter.model="cv"']).config.fused  # another variant:
    assert cv.names == ("CV",) and (cv.q, cv.init_vel_std, cv.bias) == (1e-6, 20.0, "consider")  # its keys
    out = {k: closed_loop.run_once(c, run_seed(0, 0)) for k, c in cfgs.items()}
    for key in ("fused/pos2", "fused/nees", "fused/mu", "uav/states", "planner/controls"):
        np.testing.assert_array_equal(out["fused"][key], out["everywhere"][key])
    local = "corrected/uav2/nees"
    assert out["fused"][local][0] == out["axis"][local][0]
    assert not np.allclose(out["fused"][local], out["everywhere"][local])


def test_the_fused_filter_settings_are_checked_in_one_line():
    from scenarios.config import ScenarioError

    cases = {
        r"fused_filter.mu0 = \[0.3, 0.3, 0.4\]: needs one value per mode": ['fused_filter.turn="rate"'],
        r'fused_filter.bias = "consider": the fused filter takes': ['fused_filter.bias="consider"'],
        'fusion = "local-information": .* fused_filter must be left out': [
            'fusion="local-information"',
            'fused_filter.turn="rate"',
            "fused_filter.mu0=[0.5, 0.5]",
        ],
        "fused_filter.q_ctr = -1: must be > 0": ["fused_filter.q_ctr=-1"],
    }
    for message, overrides in cases.items():
        with pytest.raises(ScenarioError, match=message):
            load("paper-6.2a", overrides)


def test_real_time_iterations_are_flown_and_recorded_as_budget_stops_within_max_violation():
    """One SQP iteration per step: every step ends at the iteration limit. Without a limit each is
    flown and recorded as a budget stop; with max_violation below their violations they are
    fallbacks, and the steps whose violation is within it are flown."""
    base = [*BRIEF, 'planner.solver="sqp"', "planner.options.max_iter=1"]
    free = closed_loop.run_once(load("paper-6.2a", base).config, run_seed(0, 0))
    stop, fallback, viol = (free[f"planner/{k}"] for k in ("budget_stop", "fallback", "violation"))
    assert stop.sum() >= 0.9 * stop.size and np.all(fallback[stop == 1] == 0)
    limit = float(np.median(viol[stop == 1]))
    assert limit > 0
    capped = closed_loop.run_once(
        load("paper-6.2a", [*base, f"planner.max_violation={limit!r}"]).config, run_seed(0, 0)
    )
    stop_c, fb_c, viol_c = (capped[f"planner/{k}"] for k in ("budget_stop", "fallback", "violation"))
    assert np.all(viol_c[stop_c == 1] <= limit) and np.all(fb_c[viol_c > limit] == 1)
    assert 0 < stop_c.sum() < stop_c.size and fb_c.sum() > 0
    summary = closed_loop.summarise(load("paper-6.2a", base).config, [free])
    assert summary["planner"]["budget_stops"] == int(stop.sum())


def test_max_violation_is_checked_in_one_line():
    from scenarios.config import ScenarioError

    with pytest.raises(ScenarioError, match="planner.max_violation = 0: must be > 0"):
        load("paper-6.2a", ["planner.max_violation=0"])
