"""The lifted transcription poses the condensed problem: same optimum, a feasible start equal to the
numpy recursion, every stage's constraints on its own variables, and every solver's answer to it."""

import casadi as ca
import numpy as np
import pytest
from pydantic import TypeAdapter, ValidationError

from estimation import fim, models
from estimation.measurement import range_bearing_noise
from nmpc.lifted import LiftedInformation, LiftedShooting, unvech, vech, vech_index
from nmpc.problem import LIFTED_FROM, PlannerConfig, Problem, Snapshot, lifted_block
from nmpc.shooting import MultipleShooting
from nmpc.single_shooting import SingleShooting
from nmpc.solvers import SOLVERS, PlannerSettings, make_solver
from nmpc.solvers._common import transcription
from scenarios.experiments import tracking
from scenarios.scenario import load

from .conftest import fused_track, small_config

# one worker computes the module's fixtures, not each (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("lifted")

TIGHT = {"tol": 1e-10, "acceptable_tol": 1e-10, "max_iter": 300}


@pytest.fixture(scope="module")
def snapshot3():
    states, x, P, _ = fused_track(3, 120, seed=2)
    return Snapshot(states, x, P)


def _same_optimum(cfg, snap, solver="ipopt", options=TIGHT):
    a = make_solver(cfg.replace(transcription="condensed"), "ipopt", TIGHT).solve(snap)
    b = make_solver(cfg.replace(transcription="lifted"), solver, options).solve(snap)
    assert a.status == b.status == "converged", (a.message, b.message)
    assert b.cost == pytest.approx(a.cost, rel=1e-9, abs=1e-9)
    # the criterion is flat along the speed where the turn rates saturate: compare in bound units
    h = cfg.uav.u_halfwidth
    assert np.max(np.abs(a.plan - b.plan) / h) < 1e-3
    assert b.violation < 1e-6
    return a, b


@pytest.fixture(scope="module")
def recorded():
    """The planner's inputs at t = 5 s and 20 s of the tracking-6.2a closed loop (IPOPT, N_p = 9):
    the UAVs turning apart, then flying across their lines of sight."""
    cfg = load("tracking-6.2a", ["time.duration=20", "metrics.transient_s=0"]).config
    kept = {}

    def on_step(step):
        if step.k in (10, 40):
            kept[step.k] = step.snapshot()

    tracking.run_once(cfg, 0, observer=on_step)
    return [kept[10], kept[40]]


@pytest.mark.parametrize("horizon", [5, 9, pytest.param(15, marks=pytest.mark.slow)])  # 15: 4-5 s
def test_the_same_optimum_on_states_recorded_in_the_closed_loop(horizon, recorded):
    for snap in recorded:
        _same_optimum(PlannerConfig(horizon=horizon), snap)


@pytest.mark.parametrize("criterion", ["D", "A", "D-pos", "A-pos"])
@pytest.mark.parametrize("horizon", [5, 9, pytest.param(15, marks=pytest.mark.slow)])  # 15: 1.5 s each
def test_lifted_and_condensed_give_the_same_plan_and_cost(criterion, horizon, turned_snapshot2):
    _same_optimum(PlannerConfig(horizon=horizon, criterion=criterion), turned_snapshot2)


@pytest.mark.parametrize("horizon", [5, 9, pytest.param(15, marks=pytest.mark.slow)])  # 15: 4-5 s
def test_the_same_optimum_from_straight_flight_with_two_and_three_uavs(horizon, snapshot2, snapshot3):
    _same_optimum(PlannerConfig(horizon=horizon), snapshot2)
    _same_optimum(PlannerConfig(n_uav=3, horizon=horizon), snapshot3)


def test_the_same_optimum_with_effort_rate_soft_constraints_cv4_and_localisation_noise(turned_snapshot2):
    s = turned_snapshot2
    R = np.stack([np.diag([25.0, 1e-5]), np.diag([100.0, 4e-5])])
    snap = Snapshot(s.uav_states, s.target_mean, s.target_cov, None, R)
    cfg = small_config(
        effort_weight=0.3,
        rate_weight=2.0,
        separation=6_500.0,  # the UAVs are 6.0 km apart and 109.5 km from the target: both bind
        standoff=109_400.0,
        measurement_noise="localisation",
    )
    a, b = _same_optimum(cfg, snap)
    _same_optimum(cfg.replace(planning_model="cv4", rate_weight=0.0), snap)


def test_fatrop_reaches_the_same_optimum(turned_snapshot2, snapshot3):
    tight = {"tol": 1e-10, "acceptable_tol": 1e-10, "max_iter": 300}
    _same_optimum(PlannerConfig(horizon=9), turned_snapshot2, "fatrop", tight)
    _same_optimum(PlannerConfig(n_uav=3, horizon=15, criterion="A-pos"), snapshot3, "fatrop", tight)


def _random_start(cfg, snapshot, cls):
    """The transcription ``cls`` of ``cfg`` and its start from a random plan: ``(problem, single
    shooting, transcription, plan, p, rolled-out states, w)``."""
    pb = Problem(cfg)
    ss, tr = SingleShooting(pb), cls(pb)
    rng = np.random.default_rng(0)
    plan = cfg.uav.u_center + cfg.uav.u_halfwidth * rng.uniform(-1, 1, (2, cfg.horizon, 2))
    p = pb.pack(snapshot)
    states = ss.states(plan, p)
    return pb, ss, tr, plan, p, states, tr.initial_guess(plan, states, p)


def test_the_start_is_feasible_and_its_covariances_are_the_numpy_recursion(turned_snapshot2):
    cfg = small_config(rate_weight=1.0, standoff=1000.0, transcription="lifted")
    pb, ss, ls, plan, p, states, w = _random_start(cfg, turned_snapshot2, LiftedShooting)
    assert ls.violation(w, p) < 1e-12
    np.testing.assert_allclose(ls.plan_from(w), plan, rtol=0, atol=1e-12)
    # each stage's covariance variable is the numpy recursion of the plan's positions, scaled
    snap = pb.check_snapshot(turned_snapshot2)
    m = pb.model
    xy = np.concatenate([states[j, 1:, :2] for j in range(2)], axis=1)
    truth = fim.horizon_covariance(snap.target_mean, snap.target_cov, xy, m.F, m.Q, cfg.R, m.pos_index)
    idx = list(pb.lifted_index)
    d = np.sqrt(np.diag(snap.target_cov))[idx]
    rows, cols = np.array(vech_index(len(idx))).T
    for k, (_, P) in enumerate(truth):
        Pb = P[np.ix_(idx, idx)]
        np.testing.assert_allclose(w[ls.iP[k]] * d[rows] * d[cols], Pb[rows, cols], rtol=1e-9, atol=1e-9)
    # and the lifted cost there is the problem's cost
    f = ca.Function("f", [ls.w, pb.p], [ls.J])
    assert float(f(w, p)) == pytest.approx(ss.cost(plan, p), rel=1e-12)


def test_every_constraint_of_a_stage_involves_only_that_stage_and_the_one_before():
    cfg = small_config(rate_weight=1.0, separation=1000.0, horizon=5)
    ls = LiftedShooting(Problem(cfg.replace(transcription="lifted")))
    sp = ca.jacobian(ls.g, ls.w).sparsity()
    rows, cols = np.array(sp.get_triplet())
    stride = ls.nu_stage + ls.nx_stage
    g_stride = ls.nx_stage + ls.problem.n_soft_per_step
    stage_of_row, stage_of_col = rows // g_stride, cols // stride
    # stage k's rows touch U_k and X_{k+1} (stage k's block) and X_k (the end of block k - 1)
    assert np.all((stage_of_col == stage_of_row) | (stage_of_col == stage_of_row - 1))
    # the Hessian of the Lagrangian is block banded: no coupling beyond neighbouring stages
    lam = ca.SX.sym("lam", ls.ng)
    H = ca.hessian(ls.J + ca.dot(lam, ls.g), ls.w)[0].sparsity()
    r, c = np.array(H.get_triplet())
    assert np.max(np.abs(r // stride - c // stride)) <= 1


def test_the_carried_block_is_position_velocity_only_where_the_rest_is_reset_every_step():
    assert lifted_block(models.cv(0.5, 1e-6)) == (0, 1, 3, 4)  # the acceleration is reset
    assert lifted_block(models.cv4(0.5, 1e-6)) == (0, 1, 2, 3)
    assert lifted_block(models.ca(0.5, 1e-5)) == tuple(range(6))  # acceleration drives position
    assert lifted_block(models.cv(0.5, 1e-6, acc_floor=0.0)) == tuple(range(6))  # no constant block
    # the cv6 horizon covariance is exactly blockdiag(P_pv, Q_acc) from the first step on
    states, x, P, _ = fused_track(2, 120)
    m = models.cv(0.5, 1e-6)
    xy = np.tile(states[:, :2].ravel(), (4, 1))
    R = range_bearing_noise(5.0, np.deg2rad(0.2))
    for _, Pm in fim.horizon_covariance(x, P, xy, m.F, m.Q, R, m.pos_index):
        np.testing.assert_array_equal(Pm[np.ix_([0, 1, 3, 4], [2, 5])], 0.0)
        np.testing.assert_allclose(Pm[np.ix_([2, 5], [2, 5])], m.Q[np.ix_([2, 5], [2, 5])], rtol=1e-12)


def test_vech_round_trip():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 4))
    A = A + A.T
    v = vech(A, 4)
    assert v.shape == (10, 1) and len(vech_index(4)) == 10
    np.testing.assert_array_equal(np.asarray(ca.evalf(unvech(np.asarray(v).ravel(), 4))), A)


def test_shifted_multipliers_move_one_stage_up(turned_snapshot2):
    ls = LiftedShooting(Problem(small_config(transcription="lifted", separation=1000.0)))
    lam_x, lam_g = np.arange(ls.nw, dtype=float), np.arange(ls.ng, dtype=float)
    sx, sg = ls.shift(lam_x, lam_g, 1)
    stride, g_stride = ls.nu_stage + ls.nx_stage, ls.nx_stage + ls.problem.n_soft_per_step
    N = ls.problem.N
    np.testing.assert_array_equal(sx[: (N - 1) * stride], lam_x[stride:])
    np.testing.assert_array_equal(sx[(N - 1) * stride :], lam_x[(N - 1) * stride :])
    np.testing.assert_array_equal(sg[: (N - 1) * g_stride], lam_g[g_stride:])


def test_auto_lifts_from_its_threshold_and_the_factory_follows():
    assert not PlannerConfig(horizon=LIFTED_FROM - 1).lifted and PlannerConfig(horizon=LIFTED_FROM).lifted
    assert PlannerConfig(horizon=5, transcription="lifted").lifted
    assert not PlannerConfig(horizon=40, transcription="condensed").lifted
    assert type(transcription(Problem(small_config(transcription="lifted")))) is LiftedShooting
    assert type(transcription(Problem(small_config(transcription="lifted-information")))) is LiftedInformation
    assert type(transcription(Problem(small_config()))) is MultipleShooting
    # sqp's auto is condensed at every horizon (it has no covariance-form lifted transcription)
    assert not make_solver(PlannerConfig(horizon=LIFTED_FROM), "sqp").problem.lifted


@pytest.mark.parametrize("value", ["auto", "condensed", "lifted", "lifted-information"])
@pytest.mark.parametrize("name", sorted(set(SOLVERS) - {"codegen"}))  # codegen: test_codegen.py
def test_every_solver_accepts_the_transcription_or_refuses_it_in_one_line(name, value, snapshot2):
    cfg = PlannerConfig(horizon=4, transcription=value)
    accepted = {
        "ipopt": ("auto", "condensed", "lifted", "lifted-information"),
        "fatrop": ("auto", "lifted"),
        "sqp": ("auto", "condensed", "lifted-information"),
    }.get(name, ("auto", "condensed"))
    if value in accepted:
        sol = make_solver(cfg, name, {"max_iter": 3}).solve(snapshot2)
        assert sol.plan.shape == (2, 4, 2) and np.isfinite(sol.cost)
        lifted = name == "fatrop" or (name in ("ipopt", "sqp") and value.startswith("lifted"))
        assert make_solver(cfg, name).problem.lifted == lifted
        assert make_solver(cfg, name).problem.config.information_form == (value == "lifted-information")
        return
    with pytest.raises(ValueError) as e:
        make_solver(cfg, name)
    msg = str(e.value)
    assert "\n" not in msg and f"planner.transcription = {value!r}" in msg and name in msg
    # a scenario's planner table is refused when it is loaded, naming the field
    with pytest.raises(ValidationError, match="planner.transcription"):
        TypeAdapter(PlannerSettings).validate_python({"solver": name, "transcription": value})


def test_distributed_planning_on_the_lifted_transcription(snapshot2):
    cfg = small_config(mode="distributed")
    a = make_solver(cfg.replace(transcription="condensed"), "ipopt", TIGHT).solve(snapshot2)
    b = make_solver(cfg.replace(transcription="lifted"), "ipopt", TIGHT).solve(snapshot2)
    assert b.success and b.cost == pytest.approx(a.cost, rel=1e-8)


# ---- the information form (LiftedInformation) and sqp on it ---------------------------------------
def _sqp_information_optimum(cfg, snap):
    """sqp on the information form reaches the condensed IPOPT optimum (the same plan and cost)."""
    a = make_solver(cfg.replace(transcription="condensed"), "ipopt", TIGHT).solve(snap)
    b = make_solver(cfg.replace(transcription="lifted-information"), "sqp").solve(snap)
    assert a.status == b.status == "converged", (a.message, b.message)
    assert b.cost == pytest.approx(a.cost, rel=1e-8, abs=1e-8)
    # the last speed command and the last two turn-rate commands move no position of the horizon
    # (a command reaches the speed or turn rate a step later, the position one or two after): flat
    d = np.abs(a.plan - b.plan) / cfg.uav.u_halfwidth
    assert max(d[:, :-2].max(), d[:, -2, 0].max()) < 1e-3 and b.violation < 1e-6
    return b


def test_the_information_form_starts_feasible_at_the_whitened_information_of_the_numpy_recursion(
    turned_snapshot2,
):
    cfg = small_config(
        rate_weight=1.0, standoff=1000.0, criterion="A-pos", transcription="lifted-information"
    )
    pb, ss, li, plan, p, states, w = _random_start(cfg, turned_snapshot2, LiftedInformation)
    assert li.violation(w, p) < 1e-8  # the start is rolled out in the stage variables themselves
    snap = pb.check_snapshot(turned_snapshot2)
    m, idx = pb.model, list(pb.lifted_index)
    xy = np.concatenate([states[j, 1:, :2] for j in range(2)], axis=1)
    truth = fim.horizon_covariance(snap.target_mean, snap.target_cov, xy, m.F, m.Q, cfg.R, m.pos_index)
    L = np.linalg.cholesky(snap.target_cov[np.ix_(idx, idx)])
    rows, cols = np.array(vech_index(len(idx))).T
    for k, (_, P) in enumerate(truth):
        Y = L.T @ np.linalg.inv(P[np.ix_(idx, idx)]) @ L
        np.testing.assert_allclose(w[li.iP[k]], Y[rows, cols], rtol=1e-8, atol=1e-8)
    f = ca.Function("f", [li.w, pb.p], [li.J])
    assert float(f(w, p)) == pytest.approx(ss.cost(plan, p), rel=1e-10)


@pytest.mark.parametrize("criterion", ["D", "A", "D-pos", "A-pos"])
def test_sqp_on_the_information_form_reaches_the_condensed_optimum(criterion, turned_snapshot2, recorded):
    cfg = PlannerConfig(horizon=9, criterion=criterion)
    for snap in (turned_snapshot2, *recorded):
        _sqp_information_optimum(cfg, snap)


def test_sqp_on_the_information_form_with_three_uavs_a_long_horizon_and_every_term(
    snapshot3, turned_snapshot2
):
    _sqp_information_optimum(PlannerConfig(n_uav=3, horizon=15), snapshot3)
    s = turned_snapshot2
    R = np.stack([np.diag([25.0, 1e-5]), np.diag([100.0, 4e-5])])
    snap = Snapshot(s.uav_states, s.target_mean, s.target_cov, None, R)
    cfg = small_config(
        effort_weight=0.3,
        rate_weight=2.0,
        separation=6_500.0,
        standoff=109_400.0,
        measurement_noise="localisation",
    )
    _sqp_information_optimum(cfg, snap)
    _sqp_information_optimum(cfg.replace(planning_model="cv4", rate_weight=0.0), snap)


def _gauss_newton(horizon, **kw):
    from nmpc.solvers.sqp import information_gauss_newton_hessian

    cfg = small_config(horizon=horizon, **kw)
    pb = Problem(cfg.replace(transcription="lifted-information"))
    li = LiftedInformation(pb)
    return cfg, pb, li, information_gauss_newton_hessian(pb, li, 1e-6)


def test_the_information_forms_gauss_newton_hessian_is_positive_semidefinite_and_stage_banded(
    turned_snapshot2,
):
    """At perturbed feasible points with random multipliers its smallest eigenvalue is not below
    zero (the regularisation aside), while the exact Lagrangian Hessian's is; it couples only
    neighbouring stages, and its size grows linearly with the horizon."""
    cfg, pb, li, hess = _gauss_newton(9, rate_weight=1.0)
    ss = SingleShooting(pb)
    p = pb.pack(turned_snapshot2)
    p[pb.layout.cost_scale.slice] = 0.1
    lam = ca.SX.sym("lam", li.ng)
    exact = ca.Function("exact", [li.w, pb.p, lam], [ca.hessian(li.nlp["f"] + ca.dot(lam, li.g), li.w)[0]])
    rng = np.random.default_rng(3)
    smallest_exact = []
    for _ in range(4):
        plan = cfg.uav.u_center + cfg.uav.u_halfwidth * rng.uniform(-1, 1, (2, cfg.horizon, 2))
        w = li.initial_guess(plan, ss.states(plan, p), p) + rng.normal(scale=1e-3, size=li.nw)
        mult = rng.normal(scale=10.0, size=li.ng)
        H = np.array(hess(w, p, 1.0, mult))
        assert np.allclose(H, H.T)
        assert np.linalg.eigvalsh(H).min() >= 1e-6 - 1e-9 * np.abs(H).max()
        smallest_exact.append(np.linalg.eigvalsh(np.array(exact(w, p, mult))).min())
    assert min(smallest_exact) < -1e-3  # what it replaces is indefinite
    stride = li.nu_stage + li.nx_stage
    r, c = np.array(hess.sparsity_out(0).get_triplet())
    assert np.max(np.abs(r // stride - c // stride)) <= 1
    nnz = [_gauss_newton(N)[3].sparsity_out(0).nnz() for N in (6, 12)]
    assert nnz[1] <= 2.1 * nnz[0]
