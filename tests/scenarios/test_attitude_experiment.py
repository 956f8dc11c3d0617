"""The section 6.1 experiment: its headline figure and the paper's unstated choices as options."""

import numpy as np
import pytest

from scenarios.experiments import attitude, closed_loop
from scenarios.metrics import rmse_end
from scenarios.scenario import load

SHORT = ["time.duration=40", "metrics.transient_s=10"]


def test_rmse_end_averages_over_the_last_tenth_of_the_run():
    t = np.arange(101) * 0.5  # 0 .. 50 s: the last 10 % is t >= 45 s, 11 steps
    sq = np.arange(2 * 101, dtype=float).reshape(2, 101) ** 2
    want = np.sqrt(np.mean(sq[:, t >= 45.0]))
    assert rmse_end(sq, t) == pytest.approx(want, rel=1e-15)
    assert rmse_end(sq, t, 1.0) == pytest.approx(np.sqrt(sq.mean()), rel=1e-15)
    assert rmse_end(sq, t) != pytest.approx(np.sqrt(np.mean(sq[:, t >= 40.0])))
    with pytest.raises(ValueError, match="fraction"):
        rmse_end(sq, t, 0.0)


def test_the_summary_headline_is_the_end_of_run_rmse_of_the_tracked_position():
    cfg = load("paper-6.1a", SHORT).config
    results = [attitude.run_once(cfg, s) for s in (1, 2)]
    summary = attitude.summarise(cfg, results)
    for m, v in summary["metrics"].items():
        sq = np.stack([r[f"UAV/{m}/track_pos2"] for r in results])
        assert v["rmse_pos_end_m"] == pytest.approx(rmse_end(sq, cfg.time.times), rel=1e-12)
    assert "last 10 %" in attitude.table(summary).splitlines()[4]


def _run(overrides, seed=7):
    return attitude.run_once(load("paper-6.1a", SHORT + overrides).config, seed)


def _same_except(a, b, changed):
    """Every array equal but those whose key contains one of ``changed``, which must differ."""
    for k in a:
        if any(c in k for c in changed):
            assert not np.allclose(a[k], b[k]), k
        else:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_per_run_random_attitude_error_is_held_and_changes_nothing_else():
    white, held = _run([]), _run(['uavs.0.attitude.random_model="per-run"'])
    e = held["UAV/attitude/nav_err"]
    np.testing.assert_allclose(e, np.broadcast_to(white["UAV/attitude/nav_err"][0], e.shape), atol=1e-15)
    _same_except(white, held, ["navigation", "corrected", "nav_err"])


def test_negative_roll_bias_changes_the_navigation_attitude_by_twice_the_offset_and_nothing_else():
    base = _run([])
    flipped = _run(["uavs.0.attitude.systematic_deg=[0.05, 0.05, -0.05]"])
    d = flipped["UAV/attitude/nav_err"] - base["UAV/attitude/nav_err"]
    np.testing.assert_allclose(d, np.broadcast_to([0.0, 0.0, -2 * np.radians(0.05)], d.shape), atol=1e-15)
    _same_except(base, flipped, ["navigation", "corrected", "nav_err"])


@pytest.mark.parametrize(
    "override",
    [
        'uavs.0.attitude.init="ecompass"',
        "uavs.0.attitude.gyro_bias_std_deg=0.3",
        "uavs.0.attitude.mag_noise_std=2e-6",
    ],
)
def test_each_imu_setting_changes_the_navigation_attitude_and_nothing_else(override):
    args = ["time.duration=20", "metrics.transient_s=5"]
    base = attitude.run_once(load("paper-6.1c", args).config, 3)
    other = attitude.run_once(load("paper-6.1c", [*args, override]).config, 3)
    _same_except(base, other, ["navigation", "corrected", "nav_err"])


def test_per_run_attitude_error_in_the_closed_loop_holds_the_first_steps_error():
    over = ["time.duration=3", "metrics.transient_s=1"]
    cfg = load("paper-6.2a", [*over, 'uavs.0.attitude.random_model="per-run"']).config
    white = closed_loop.run_once(load("paper-6.2a", over).config, 5)
    held = closed_loop.run_once(cfg, 5)
    for k in white:
        if k != "planner/solve_ms":  # wall time
            np.testing.assert_array_equal(white[k][:1], held[k][:1], err_msg=k)  # step 0: the same draw
    assert not np.array_equal(white["navigation/uav1/loc3d2"][1:], held["navigation/uav1/loc3d2"][1:])
    np.testing.assert_array_equal(white["navigation/uav2/loc3d2"][:2], held["navigation/uav2/loc3d2"][:2])
