import numpy as np
import pytest
from pydantic import ValidationError

from estimation import fim, models
from nmpc import uav
from nmpc.problem import PlannerConfig, Problem, Snapshot, shift_plan
from nmpc.single_shooting import SingleShooting

from .conftest import small_config


def _random_plan(problem, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(problem.uav.u_lower, problem.uav.u_upper, (problem.n_free, problem.N, 2))


@pytest.mark.parametrize("kind", fim.CRITERIA)
@pytest.mark.parametrize("planning_model", ["cv6", "cv4"])
def test_plan_cost_equals_the_fim_horizon_cost_of_the_rolled_out_positions(snapshot2, kind, planning_model):
    """The problem's cost is estimation.fim's horizon cost (numpy) at the planned positions."""
    pb = Problem(small_config(criterion=kind, planning_model=planning_model))
    plan = _random_plan(pb)
    p = pb.pack(snapshot2)
    xs = uav.rollout(snapshot2.uav_states, plan, pb.uav)
    uav_xy = np.hstack([xs[i, 1:, :2] for i in range(2)])
    x, P = snapshot2.target_mean, snapshot2.target_cov
    if planning_model == "cv4":
        x, P = models.reduce_to_cv4(x, P)
    M = pb.model
    expected = fim.horizon_cost(x, P, uav_xy, M.F, M.Q, pb.config.R, M.pos_index, kind)
    assert SingleShooting(pb).cost(plan, p) == pytest.approx(expected, rel=1e-12, abs=1e-10)


def _per_uav_noise():
    """Two different, correlated range/bearing covariances (m^2, m rad, rad^2)."""
    R1 = np.array([[25.0, 0.01], [0.01, np.deg2rad(0.3) ** 2]])
    R2 = np.array([[100.0, -0.02], [-0.02, np.deg2rad(0.15) ** 2]])
    return np.stack([R1, R2])


@pytest.mark.parametrize("mode", ["joint", "distributed"])
def test_localisation_noise_enters_the_cost_as_each_uavs_own_r(snapshot2, mode):
    """With measurement_noise = "localisation" the cost is fim's horizon cost with one R per UAV,
    read from the parameters; with every R equal to the fixed one it is the fixed-noise cost."""
    R, s = _per_uav_noise(), snapshot2
    pb = Problem(small_config(measurement_noise="localisation", mode=mode))
    plan = _random_plan(pb, 3)
    snap = Snapshot(snapshot2.uav_states, snapshot2.target_mean, snapshot2.target_cov, None, R)
    xs = uav.rollout(snapshot2.uav_states, plan, pb.uav)
    uav_xy = np.hstack([xs[i, 1:, :2] for i in range(2)])
    M = pb.model
    expected = fim.horizon_cost(s.target_mean, s.target_cov, uav_xy, M.F, M.Q, list(R), M.pos_index, "D")
    assert SingleShooting(pb).cost(plan, pb.pack(snap)) == pytest.approx(expected, rel=1e-12, abs=1e-10)
    fixed = Problem(small_config())
    same = Snapshot(snap.uav_states, snap.target_mean, snap.target_cov, None, np.stack([fixed.config.R] * 2))
    J_fixed = SingleShooting(fixed).cost(plan, fixed.pack(snapshot2))
    assert SingleShooting(pb).cost(plan, pb.pack(same)) == pytest.approx(J_fixed, rel=1e-12)
    # the noisier UAV's observations are worth less: swapping the R changes the cost
    swapped = Snapshot(snap.uav_states, snap.target_mean, snap.target_cov, None, R[::-1])
    assert abs(SingleShooting(pb).cost(plan, pb.pack(swapped)) - expected) > 1e-3


def test_measurement_cov_is_checked_against_the_configuration(snapshot2):
    s = snapshot2
    loc = Problem(small_config(measurement_noise="localisation"))
    with pytest.raises(ValueError, match=r"measurement_cov \(n_uav, 2, 2\) = \(2, 2, 2\) is required"):
        loc.pack(s)
    with pytest.raises(ValueError, match=r"measurement_cov must have shape \(2, 2, 2\), got \(2, 2\)"):
        loc.pack(Snapshot(s.uav_states, s.target_mean, s.target_cov, None, np.eye(2)))
    bad = _per_uav_noise()
    bad[1, 1, 1] = -1.0
    with pytest.raises(ValueError, match=r"measurement_cov\[1\] must be symmetric positive definite"):
        loc.pack(Snapshot(s.uav_states, s.target_mean, s.target_cov, None, bad))
    with pytest.raises(ValueError, match="measurement_cov is a parameter only with measurement_noise"):
        Problem(small_config()).pack(Snapshot(s.uav_states, s.target_mean, s.target_cov, None, bad))


def test_effort_rate_and_soft_terms_add_to_the_cost(snapshot2):
    plan = _random_plan(Problem(small_config()), 1)
    base = Problem(small_config())
    p = base.pack(snapshot2)
    J0 = SingleShooting(base).cost(plan, p)
    z = (plan - base.uav.u_center) / base.uav.u_halfwidth
    eff = Problem(small_config(effort_weight=0.3))
    assert SingleShooting(eff).cost(plan, p) - J0 == pytest.approx(0.3 * np.sum(z**2), rel=1e-9)
    rate = Problem(small_config(rate_weight=0.2))
    prev = (snapshot2.uav_states[:, 3:] - base.uav.u_center) / base.uav.u_halfwidth
    dz = np.diff(np.concatenate([prev[:, None, :], z], axis=1), axis=1)
    assert SingleShooting(rate).cost(plan, p) - J0 == pytest.approx(0.2 * np.sum(dz**2), rel=1e-9)
    # a stand-off far beyond the current range is violated at every step: rho (1 - r^2 / r_min^2)
    r_min = 2e5
    soft = Problem(small_config(standoff=r_min, soft_weight=5.0))
    xs = uav.rollout(snapshot2.uav_states, plan, base.uav)
    tgt = np.array([np.linalg.matrix_power(base.model.F, m) @ snapshot2.target_mean for m in range(1, 7)])
    r2 = np.sum((xs[:, 1:, :2] - tgt[None, :, [0, 3]]) ** 2, axis=-1)
    assert SingleShooting(soft).cost(plan, p) - J0 == pytest.approx(5.0 * np.sum(1 - r2 / r_min**2), rel=1e-9)


def test_pack_reads_back_the_free_uav_states_and_the_fixed_uav_trajectories(snapshot2):
    cfg = small_config()
    plan = _random_plan(Problem(cfg), 2)
    snap = Snapshot(snapshot2.uav_states, snapshot2.target_mean, snapshot2.target_cov, plan)
    sub = Problem(cfg, free=(1,))
    p = sub.pack(snap)
    blocks = sub.layout.unpack(p)
    np.testing.assert_array_equal(blocks["x_init"], snap.uav_states[[1]].T)
    np.testing.assert_allclose(blocks["fixed_xy"], uav.rollout(snap.uav_states[0], plan[0], cfg.uav)[1:, :2])
    # the sub-problem's cost of UAV 1's plan equals the joint cost of both plans
    joint = Problem(cfg)
    J_joint = SingleShooting(joint).cost(plan, joint.pack(snap))
    assert SingleShooting(sub).cost(plan[[1]], p) == pytest.approx(J_joint, rel=1e-12)


def test_shift_plan_drops_the_first_control_and_repeats_the_last():
    plan = np.arange(2 * 4 * 2, dtype=float).reshape(2, 4, 2)
    s = shift_plan(plan)
    np.testing.assert_array_equal(s[:, :3], plan[:, 1:])
    np.testing.assert_array_equal(s[:, 3], plan[:, 3])


def test_snapshot_from_information_inverts_y(snapshot2):
    Y = np.linalg.inv(snapshot2.target_cov)
    s = Snapshot.from_information(snapshot2.uav_states, snapshot2.target_mean, Y)
    np.testing.assert_allclose(s.target_cov, snapshot2.target_cov, rtol=1e-8, atol=1e-10)
    with pytest.raises(ValueError, match="target_information must be symmetric positive definite"):
        Snapshot.from_information(snapshot2.uav_states, snapshot2.target_mean, -Y)


@pytest.mark.parametrize(
    "kwargs, error",
    [
        ({"n_uav": 0}, ("greater_than_equal", {"ge": 1})),
        ({"n_uav": 17}, ("less_than_equal", {"le": 16})),
        ({"horizon": 2.5}, ("int_type", None)),
        ({"criterion": "E"}, ("literal_error", None)),
        ({"planning_model": "ca"}, ("literal_error", None)),
        ({"mode": "central"}, ("literal_error", None)),
        ({"standoff": -5.0}, ("greater_than_equal", {"ge": 0})),
        ({"sigma_theta": 0.0}, ("greater_than", {"gt": 0})),
        ({"soft_weight": float("inf")}, ("finite_number", None)),
        ({"effort_weight": -1.0}, ("greater_than_equal", {"ge": 0})),
    ],
)
def test_bad_planner_config_names_the_field_and_its_range(kwargs, error):
    with pytest.raises(ValidationError) as e:
        PlannerConfig(**kwargs)
    (err,) = e.value.errors()
    assert err["loc"] == tuple(kwargs) and err["type"] == error[0]
    if error[1] is not None:
        assert err["ctx"] == error[1]


def test_bad_snapshot_names_the_field(snapshot2, problem2):
    s = snapshot2
    with pytest.raises(ValueError, match=r"uav_states must have shape \(2, 5\)"):
        problem2.check_snapshot(Snapshot(s.uav_states[:1], s.target_mean, s.target_cov))
    with pytest.raises(ValueError, match="target_mean must have shape"):
        problem2.check_snapshot(Snapshot(s.uav_states, s.target_mean[:5], s.target_cov))
    with pytest.raises(ValueError, match="target_cov must be symmetric positive definite"):
        problem2.check_snapshot(Snapshot(s.uav_states, s.target_mean, -s.target_cov))
    bad = s.uav_states.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="uav_states must be finite"):
        problem2.check_snapshot(Snapshot(bad, s.target_mean, s.target_cov))
    with pytest.raises(ValueError, match=r"plan must have shape \(2, 9, 2\)"):
        problem2.check_snapshot(Snapshot(s.uav_states, s.target_mean, s.target_cov, np.zeros((2, 3, 2))))
    with pytest.raises(ValueError, match=r"free must be distinct UAV indices in \[0, 1\]"):
        Problem(PlannerConfig(), free=(2,))
