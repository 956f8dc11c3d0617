import numpy as np
import pytest

from nmpc import uav
from scenarios.experiments import common, tracking
from scenarios.runner import run_scenario, run_seed
from scenarios.scenario import load


def test_ct_mode_probability_rises_during_the_turns_of_the_paper_truth():
    cfg = load("tracking-1uav").config
    t = np.arange(cfg.time.steps + 1) * cfg.time.dt
    turn = ((t > 400) & (t < 650)) | ((t > 900) & (t < 1150))
    straight = ((t > 150) & (t < 350)) | ((t > 700) & (t < 850)) | (t > 1250)
    mu_turn, mu_straight = [], []
    for seed in range(3):
        mu = tracking.run_once(cfg, seed)["mu"]
        mu_turn.append(mu[turn, 2].mean())
        mu_straight.append(mu[straight, 2].mean())
        assert mu_turn[-1] > mu_straight[-1] + 0.01
    assert np.mean(mu_turn) > np.mean(mu_straight) + 0.015


def test_straight_flight_is_the_constant_velocity_line():
    cfg = load("tracking-1uav", ["time.duration=50", "metrics.transient_s=0"]).config
    out = tracking.run_once(cfg, 1)
    t = np.arange(cfg.time.steps + 1) * cfg.time.dt
    np.testing.assert_array_equal(
        out["uav_xy"][:, 0], np.column_stack([16200.0 + 100.0 * t, np.full_like(t, 11700.0)])
    )


def test_segments_follow_the_turn_windows():
    cfg = load("tracking-1uav").config
    assert common.segments(cfg) == [
        ("straight", 0.0, 350.0),
        ("right turn", 350.0, 650.0),
        ("straight", 650.0, 850.0),
        ("left turn", 850.0, 1150.0),
        ("straight", 1150.0, 1500.0),
    ]
    short = load("tracking-1uav", ["time.duration=500"]).config
    assert common.segments(short) == [("straight", 0.0, 350.0), ("right turn", 350.0, 500.0)]


def test_a_turn_window_between_two_samples_adds_no_empty_segment(tmp_path, recwarn):
    sc = load(
        "tracking-1uav",
        [
            "time.duration=20",
            "time.dt=1",
            "metrics.transient_s=2",
            "monte_carlo.runs=1",
            "target.turns=[{start=5.2, end=5.4, rate_deg=1}]",
        ],
    )
    s = run_scenario(sc, tmp_path, progress=False)
    assert [g["segment"] for g in s["segments"]] == ["straight", "straight"]
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


@pytest.mark.parametrize("solver", ["ipopt", "sqp", "gradient-scaled", "gradient"])
def test_a_planned_loop_applies_bounded_controls_through_the_uav_model(solver):
    sc = load("tracking-6.2a", ["time.duration=30", "metrics.transient_s=5", f'planner.solver="{solver}"'])
    cfg = sc.config
    out = tracking.run_once(cfg, run_seed(0, 0))
    u = out["controls"]
    assert np.all(u >= cfg.planner.uav.u_lower - 1e-12) and np.all(u <= cfg.planner.uav.u_upper + 1e-12)
    # the UAVs flew exactly the model's rollout of the applied controls
    x0 = common.initial_states(cfg.uavs, cfg.target)
    states = uav.rollout(x0, u.transpose(1, 0, 2), cfg.planner.uav)
    np.testing.assert_allclose(out["uav_xy"].transpose(1, 0, 2), states[..., :2], rtol=0, atol=1e-9)
    assert np.all(np.isfinite(out["nees"])) and np.all(out["solve_ms"] > 0)
    if solver == "ipopt":
        assert out["fallback"].sum() == 0
        assert np.ptp(u[:, :, 1]) > 0  # the planner turns the UAVs, not straight flight


def test_a_planned_run_reports_planner_statistics(tmp_path):
    sc = load("tracking-6.2a", ["time.duration=20", "metrics.transient_s=5", "monte_carlo.runs=2"])
    s = run_scenario(sc, tmp_path, progress=False)
    p = s["planner"]
    assert p["solver"] == "ipopt" and p["steps"] == 2 * 40 and p["fallbacks"] == 0
    assert 0 < p["solve_ms_median"] <= p["solve_ms_p95"]
    assert "Planner (ipopt), 80 solves" in (tmp_path / "table.md").read_text()
    assert (tmp_path / "figures" / "tracking.png").stat().st_size > 10_000


def test_the_planner_takes_each_uavs_sensor_noise_when_asked():
    """``planner.measurement_noise = "localisation"`` passes every UAV's sensor R: equal to the
    fixed sigma_r, sigma_theta here, so the plan is the fixed one (up to the solver's tolerance)."""
    base = ["time.duration=5", "metrics.transient_s=1"]
    fixed = tracking.run_once(load("tracking-6.2a", base).config, run_seed(0, 0))
    cfg = load("tracking-6.2a", [*base, 'planner.measurement_noise="localisation"']).config
    own = tracking.run_once(cfg, run_seed(0, 0))
    np.testing.assert_allclose(own["controls"], fixed["controls"], rtol=0, atol=1e-6)
    assert own["fallback"].sum() == 0
