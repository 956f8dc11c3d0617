import numpy as np
import pytest

from nmpc import uav
from scenarios.experiments import common, tracking
from scenarios.experiments.closed_loop import nees_band
from scenarios.runner import run_scenario, run_seed
from scenarios.scenario import load

# one worker computes the module's fixtures, not each (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("tracking")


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


# the published gradient runs to its iteration cap every step (11 s here); the closed loop's own test
# checks the same for it with 2 and 3 UAVs, so here it is a slow check
@pytest.mark.parametrize(
    "solver", ["ipopt", "sqp", "gradient-scaled", pytest.param("gradient", marks=pytest.mark.slow)]
)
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


@pytest.mark.figures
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


# The IMM's consistency through the turns at long range (docs/estimation.md, "Consistency through
# the turns"): the demo geometry up to the end of the straight after the right turn, 8 seeded runs.
_OLD_IMM = ["filter.q_ca=1e-5", "filter.q_ct=1e-5", "filter.p_stay=0.95", "filter.acc_floor=1e-6"]


def _segment_nees_and_rmse(overrides, runs=8, duration=850):
    cfg = load("tracking-1uav", [f"time.duration={duration}", *overrides]).config
    results = [tracking.run_once(cfg, run_seed(cfg.monte_carlo.seed, r)) for r in range(runs)]
    keep = cfg.time.times >= cfg.metrics.transient_s
    nees = np.stack([r["nees"] for r in results])
    pos2 = np.stack([r["pos2"] for r in results])
    out = {}
    for label, a, _, sel in common.segment_masks(cfg):
        s = sel & keep
        out[(label, a)] = (nees[:, s].mean(), np.sqrt(pos2[:, s].mean()))
    return out


@pytest.fixture(scope="module")
def shipped_and_old_imm():
    return _segment_nees_and_rmse([]), _segment_nees_and_rmse(_OLD_IMM)


@pytest.mark.slow  # with the next one 13 s of Monte Carlo; the 20-run test below checks the turns
def test_imm_nees_stays_within_twice_nominal_through_the_turn_with_the_shipped_settings(shipped_and_old_imm):
    shipped, old = shipped_and_old_imm
    nees_turn, _ = shipped[("right turn", 350.0)]
    assert nees_turn <= 2 * 4.0
    assert old[("right turn", 350.0)][0] > 2 * 4.0  # negative control: the old settings fail it


@pytest.mark.slow
def test_imm_is_not_overconfident_on_the_straight_segments_and_no_less_accurate(shipped_and_old_imm):
    shipped, old = shipped_and_old_imm
    _, upper = nees_band(8)
    for key in (("straight", 0.0), ("straight", 650.0)):
        nees_s, rmse_s = shipped[key]
        assert nees_s <= upper
        assert rmse_s <= 1.05 * old[key][1]


@pytest.mark.slow
def test_imm_nees_in_both_turns_of_the_whole_demo_over_twenty_runs():
    shipped = _segment_nees_and_rmse([], runs=20, duration=1500)
    old = _segment_nees_and_rmse(_OLD_IMM, runs=20, duration=1500)
    _, upper = nees_band(20)
    for key, (nees_s, rmse_s) in shipped.items():
        if key[0] == "straight":
            assert nees_s <= upper and rmse_s <= 1.05 * old[key][1]
        else:
            assert nees_s <= 2 * 4.0
    assert old[("right turn", 350.0)][0] > 2 * 4.0
