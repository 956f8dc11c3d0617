"""The ``gradient`` solver (the paper's penalty gradient descent, section 4; docs/nmpc.md): pinned
behaviour, its switches, its pieces."""

import shutil

import casadi as ca
import numpy as np
import pytest

from estimation import fim, models
from nmpc import uav
from nmpc.problem import PlannerConfig, Problem
from nmpc.solution import WarmStart
from nmpc.solvers import GradientOptions, GradientSolver
from nmpc.solvers.gradient import MONOTONE_LOGDET, SWITCHES

from .conftest import central_differences, small_config

# The monotone log-det method this solver was before the published defaults (same numbers after).
TODAY = MONOTONE_LOGDET


@pytest.mark.parametrize(
    "key, cost, iterations, status, u_omega_00, u_omega_13, u_v_02, plan_sum",
    [
        ("initial", -258.0821870955325, 403, "converged", -0.35, 0.08356293470262456,
         100.0002689317389, 1799.996748984111),
        ("turned", -259.3112409767546, 2000, "max_iter", 0.00207325544656441,
         -0.0005318686260521843, 100.0102247082708, 1800.1159484099328),
    ],
)  # fmt: skip
def test_the_monotone_log_det_setting_reproduces_the_pinned_solves(
    request, key, cost, iterations, status, u_omega_00, u_omega_13, u_v_02, plan_sum
):
    snap = request.getfixturevalue({"initial": "snapshot2", "turned": "turned_snapshot2"}[key])
    sol = GradientSolver(Problem(PlannerConfig()), GradientOptions(**TODAY)).solve(snap)
    assert (sol.iterations, sol.status) == (iterations, status)
    # rel 1e-8: 2000 non-monotone steps carry the rounding of the linear algebra (1.5e-9 between
    # numpy releases); a changed method moves the cost by far more
    assert sol.cost == pytest.approx(cost, rel=1e-8)
    got = (sol.plan[0, 0, 1], sol.plan[1, 3, 1], sol.plan[0, 2, 0], sol.plan.sum())
    np.testing.assert_allclose(got, (u_omega_00, u_omega_13, u_v_02, plan_sum), rtol=1e-6, atol=1e-9)


# -- the gradient of every setting against an independent objective ----------------------------


def _stage_terms(pb, U, p_snap):
    """Numpy: per step m the posterior information of the full n x n recursion (no determinant
    lemma) as a function of the prior, ``[(prior_m, A_m)]`` for the plan ``U`` of the free UAVs."""
    snap = pb.check_snapshot(p_snap)
    plan = pb.full_plan(snap).copy()
    plan[list(pb.free)] = U.reshape(pb.n_free, pb.N, 2)
    xs = uav.rollout(snap.uav_states, plan, pb.uav)
    uav_xy = np.concatenate([xs[i, 1:, :2] for i in range(pb.config.n_uav)], axis=1)
    m = pb.model
    incr = fim.horizon_position_information(snap.target_mean, uav_xy, m.F, pb.config.R, m.pos_index)
    P, out = snap.target_cov, []
    E = np.zeros((m.n, 2))
    E[list(m.pos_index), [0, 1]] = 1.0
    for _, A in incr:
        prior = m.F @ P @ m.F.T + m.Q
        out.append((prior, A))
        P = np.linalg.inv(np.linalg.inv(prior) + E @ A @ E.T)
    return out, E


def _objective(pb, kind, snap, frozen=None):
    """``U -> sum_m L_m`` in numpy, with the priors of the recursion or ``frozen`` ones."""

    def J(U):
        terms, E = _stage_terms(pb, U, snap)
        total = 0.0
        for m, (prior, A) in enumerate(terms):
            Y = np.linalg.inv(prior if frozen is None else frozen[m]) + E @ A @ E.T
            total += -np.linalg.det(Y) if kind == "det" else -np.linalg.slogdet(Y)[1]
        return total

    return J


@pytest.mark.parametrize("model", ["cv4", "cv6"])
@pytest.mark.parametrize("costate", ["stagewise", "exact"])
@pytest.mark.parametrize("criterion", ["det", "logdet"])
def test_every_settings_gradient_is_that_of_its_own_objective(snapshot2, criterion, costate, model):
    """The costate gradient equals central differences of the same objective, evaluated in numpy
    with full n x n inverses and determinants: the whole recursion for ``exact``, the priors frozen
    at the evaluation point for ``stagewise``; and its J is the objective's value."""
    opts = GradientOptions(criterion=criterion, costate=costate, model=model, descent="joint")
    f = GradientSolver(Problem(small_config(horizon=5)), opts).descents[0]
    pb = f.problem
    p = pb.pack(snapshot2)
    rng = np.random.default_rng(3)
    U = rng.uniform(pb.uav.u_lower, pb.uav.u_upper, (pb.n_free, pb.N, 2)).ravel()
    J, g = f(U, p)  # inside the box: no penalty
    frozen = None if costate == "exact" else [prior for prior, _ in _stage_terms(pb, U, snapshot2)[0]]
    objective = _objective(pb, criterion, snapshot2, frozen)
    assert J == pytest.approx(_objective(pb, criterion, snapshot2)(U), rel=1e-9)
    h = np.broadcast_to(3e-3 * pb.uav.u_halfwidth, (pb.n_free, pb.N, 2)).ravel()
    g_fd = central_differences(objective, U, h)
    scale = np.broadcast_to(pb.uav.u_halfwidth, (pb.n_free, pb.N, 2)).ravel()
    assert np.linalg.norm((g - g_fd) * scale) < 1e-5 * np.linalg.norm(g_fd * scale)


@pytest.mark.parametrize("model", ["cv4", "cv6"])
@pytest.mark.parametrize("costate", ["stagewise", "exact"])
@pytest.mark.parametrize("criterion", ["det", "logdet"])
def test_every_settings_gradient_is_casadi_ad_of_its_own_objective(snapshot2, criterion, costate, model):
    """AD of the objective written out with full n x n inverses: the recursion's priors as SX
    expressions for ``exact``, as constants (their values at the evaluation point) for
    ``stagewise``."""
    opts = GradientOptions(criterion=criterion, costate=costate, model=model, descent="joint")
    f = GradientSolver(Problem(small_config(horizon=5)), opts).descents[0]
    pb = f.problem
    p = pb.pack(snapshot2)
    U0 = np.random.default_rng(5).uniform(pb.uav.u_lower, pb.uav.u_upper, (pb.n_free, pb.N, 2)).ravel()
    frozen = [ca.DM(prior) for prior, _ in _stage_terms(pb, U0, snapshot2)[0]]
    U = ca.SX.sym("U", U0.size)
    positions = []
    for j in range(pb.n_free):
        Uj = ca.reshape(U[j * pb.N * 2 : (j + 1) * pb.N * 2], 2, pb.N).T
        xs = uav.rollout(pb.p_x_init[j], Uj, pb.uav)
        positions.append(ca.horzcat(*[ca.vertcat(x[0], x[1]) for x in xs[1:]]).T)
    m = pb.model
    E = np.zeros((m.n, 2))
    E[list(m.pos_index), [0, 1]] = 1.0
    J, P = 0.0, pb.p_target_cov
    for k, (_, A) in enumerate(pb.information_increments(pb.uav_xy(positions))):
        prior = ca.mtimes(ca.mtimes(m.F, P), m.F.T) + m.Q if costate == "exact" else frozen[k]
        Y = ca.inv(prior) + ca.mtimes(ca.mtimes(E, A), E.T)
        J = J - (ca.det(Y) if criterion == "det" else ca.log(ca.det(Y)))
        P = ca.inv(Y)
    g_ad = np.asarray(ca.Function("ad", [U, pb.p], [ca.gradient(J, U)])(U0, p)).ravel()
    g = f(U0, p)[1]
    np.testing.assert_allclose(g, g_ad, rtol=1e-6, atol=1e-9 * np.abs(g_ad).max())


@pytest.mark.parametrize("criterion", ["det", "logdet"])
@pytest.mark.parametrize("key", ["snapshot2", "turned_snapshot2"])
def test_the_stagewise_gradient_points_where_the_exact_one_does_but_is_not_it(request, key, criterion):
    """The paper's costate drops the dependence of later stages on a position through the
    information recursion: not the gradient of J, but within cos >= 0.9 of its direction."""
    snap = request.getfixturevalue(key)
    pb = Problem(PlannerConfig())
    g = {}
    for costate in ("stagewise", "exact"):
        opts = GradientOptions(criterion=criterion, costate=costate, descent="joint")
        f = GradientSolver(pb, opts).descents[0]
        U = f.problem.straight_plan().ravel()
        g[costate] = f(U, f.problem.pack(snap))[1] * np.tile(pb.uav.u_halfwidth, pb.n_free * pb.N)
    a, b = g["stagewise"], g["exact"]
    cos = a @ b / (np.linalg.norm(a) * np.linalg.norm(b))
    assert 0.9 <= cos < 1.0 - 1e-4


# -- the published first iterations by hand ----------------------------------------------------


def _published_by_hand(pb_cfg: PlannerConfig, snap, U_own):
    """Numpy, independent of the solver: UAV 0's ``J`` and ``dH/du`` of the published method with
    UAV 1 flying straight; 4-state CV, L_m = -|Y_m|m|, the stage-wise costate of eq. 33-39 with the
    Euler Jacobians of eq. 42, linear penalty."""
    c, T = pb_cfg.uav, pb_cfg.uav.T_s
    N = pb_cfg.horizon
    m4 = models.cv4(T, pb_cfg.target_q)
    x, P = models.reduce_to_cv4(snap.target_mean, snap.target_cov)
    R_inv = np.linalg.inv(np.diag([pb_cfg.sigma_r**2, pb_cfg.sigma_theta**2]))

    def step(s, u):
        return s + T * np.array([s[3] * np.cos(s[2]), s[3] * np.sin(s[2]), s[4],
                                 (u[0] - s[3]) / c.tau_v, (u[1] - s[4]) / c.tau_omega])  # fmt: skip

    def roll(s, U):
        out = [np.asarray(s, float)]
        for u in U:
            out.append(step(out[-1], u))
        return out

    def H(target, pos):  # eq. 40, Delta = target - UAV
        dx, dy = target[0] - pos[0], target[2] - pos[1]
        r2 = dx * dx + dy * dy
        r = np.sqrt(r2)
        return np.array([[dx / r, 0, dy / r, 0], [-dy / r2, 0, dx / r2, 0]])

    own = roll(snap.uav_states[0], U_own)
    other = roll(snap.uav_states[1], np.tile(c.u_nominal, (N, 1)))
    J, dL = 0.0, []
    for m in range(1, N + 1):
        x = m4.F @ x
        prior = m4.F @ P @ m4.F.T + m4.Q
        Hs = [H(x, own[m][:2]), H(x, other[m][:2])]
        Y = np.linalg.inv(prior) + sum(Hm.T @ R_inv @ Hm for Hm in Hs)
        J -= np.linalg.det(Y)
        # eq. 39: d|Y|/dp = 2 |Y| tr(Y^-1 H^T R^-1 dH/dp), dH/dp by central differences
        grad = np.zeros(2)
        for a in range(2):
            e = np.zeros(2)
            e[a] = 1e-3
            dH = (H(x, own[m][:2] + e) - H(x, own[m][:2] - e)) / 2e-3
            grad[a] = -2.0 * np.linalg.det(Y) * np.trace(np.linalg.solve(Y, Hs[0].T @ R_inv @ dH))
        dL.append(grad)
        P = np.linalg.inv(Y)
    # costate, eq. 33-38 with df/dx, df/du of eq. 42
    lam = np.r_[dL[N - 1], 0, 0, 0]
    g = np.zeros((N, 2))
    B = T * np.array([[0, 0], [0, 0], [0, 0], [1 / c.tau_v, 0], [0, 1 / c.tau_omega]])
    for k in range(N - 1, -1, -1):
        s = own[k]
        A = np.eye(5) + T * np.array([[0, 0, -s[3] * np.sin(s[2]), np.cos(s[2]), 0],
                                      [0, 0, s[3] * np.cos(s[2]), np.sin(s[2]), 0],
                                      [0, 0, 0, 0, 1], [0, 0, 0, -1 / c.tau_v, 0],
                                      [0, 0, 0, 0, -1 / c.tau_omega]])  # fmt: skip
        g[k] = B.T @ lam
        if k >= 1:
            lam = np.r_[dL[k - 1], 0, 0, 0] + A.T @ lam
    # linear penalty mu l S, S = (|u - c| - b) / b
    dev = np.abs(U_own - c.u_center) - c.u_halfwidth
    on = dev > 0
    J += np.sum(1e5 * on * dev / c.u_halfwidth)
    g += 1e5 * on * np.sign(U_own - c.u_center) / c.u_halfwidth
    return J, g


@pytest.mark.parametrize("horizon", [2, 3])
def test_the_published_defaults_make_the_first_two_iterations_computed_by_hand(snapshot2, horizon):
    """Algorithm 1 on UAV 0 (the first of the per-UAV descents, UAV 1 straight): U1 = U0 - Delta0 g0
    (J0 < J_min = inf keeps Delta0); then Delta1 = Delta0 if J(U1) < J0, else alpha Delta0, and
    U2 = U1 - Delta1 g1. On two steps only the speed reaches a position (Euler); on three the turn
    rate does too."""
    cfg = PlannerConfig(horizon=horizon)
    o = GradientOptions()
    solver = GradientSolver(Problem(cfg), o)
    f = solver.descents[0]
    assert f.problem.free == (0,)
    p = f.problem.pack(snapshot2)
    U0 = np.tile(cfg.uav.u_nominal, (horizon, 1))
    J0, g0 = _published_by_hand(cfg, snapshot2, U0)
    assert f(U0.ravel(), p)[0] == pytest.approx(J0, rel=1e-10)
    # rtol 1e-5: on two steps the speed's gradient is a difference of two stages' terms, and the
    # hand's determinants of the ill-conditioned information lose about 1e-6 of it
    np.testing.assert_allclose(f(U0.ravel(), p)[1], g0.ravel(), rtol=1e-5, atol=1e-9 * np.abs(g0).max())
    one = GradientSolver(Problem(cfg), o.replace(max_iter=1))
    U1, it, delta, _ = one.descend(one.descents[0], U0.ravel(), p)
    assert (it, delta) == (1, o.step0)
    # (atol: the round-off of 100 m/s in U1 - U0)
    np.testing.assert_allclose(U1 - U0.ravel(), -o.step0 * g0.ravel(), rtol=1e-6, atol=1e-13)
    J1, g1 = _published_by_hand(cfg, snapshot2, U1.reshape(horizon, 2))
    assert f(U1, p)[0] == pytest.approx(J1, rel=1e-10)
    # the rule on the solver's J (equal to the hand J above; on two steps J1 - J0 is round-off)
    delta1 = o.step0 if f(U1, p)[0] < f(U0.ravel(), p)[0] else o.alpha * o.step0
    two = GradientSolver(Problem(cfg), o.replace(max_iter=2))
    U2, it, delta, _ = two.descend(two.descents[0], U0.ravel(), p)
    assert (it, delta) == (2, pytest.approx(delta1, rel=1e-15))
    np.testing.assert_allclose(U2 - U1, -delta1 * g1.ravel(), rtol=1e-6, atol=1e-13)
    if horizon == 2:
        assert np.all(g0[:, 1] == 0.0) and g0[0, 0] != 0.0
    else:
        assert g0[0, 1] != 0.0


# -- each switch changes only its own piece -----------------------------------------------------


@pytest.fixture(scope="module")
def pieces(snapshot2):
    """One recorded state, a plan with one speed and one turn rate beyond their bounds."""
    pb = Problem(small_config(horizon=4))
    U = np.tile(pb.uav.u_nominal, (pb.n_free, pb.N, 1))
    U[0, 1] = [113.0, 0.1]
    U[1, 2] = [101.0, -0.5]
    return pb, U.ravel(), snapshot2


def _objective_of(pb, snap, **kw):
    f = GradientSolver(pb, GradientOptions(descent="joint", **kw)).descents[0]
    return lambda U: f(U, f.problem.pack(snap))


def test_switch_criterion_changes_the_stage_cost_only(pieces):
    pb, U, snap = pieces
    det, logdet = _objective_of(pb, snap), _objective_of(pb, snap, criterion="logdet")
    pb4 = Problem(pb.config.replace(planning_model="cv4"))
    pen_det = det(U)[0] - _objective(pb4, "det", snap)(U)
    pen_log = logdet(U)[0] - _objective(pb4, "logdet", snap)(U)
    assert pen_det == pytest.approx(pen_log, rel=1e-9) and pen_det > 0  # the same penalty on both


def test_switch_model_changes_the_target_model_only(pieces):
    pb, U, snap = pieces
    for model, n in (("cv4", 4), ("cv6", 6)):
        f = GradientSolver(pb, GradientOptions(model=model, descent="joint")).descents[0]
        assert f.problem.model.n == n
        J = f(U, f.problem.pack(snap))[0]
        inside = _objective(f.problem, "det", snap)(U)
        penalty = 1e5 * (3.0 / 10.0 + (0.5 - 0.35) / 0.35)  # the same for both models
        assert J - inside == pytest.approx(penalty, abs=1e-9 * abs(inside) + 1e-6)


def test_switch_costate_changes_the_gradient_not_the_cost(pieces):
    pb, U, snap = pieces
    (J_s, g_s), (J_e, g_e) = _objective_of(pb, snap)(U), _objective_of(pb, snap, costate="exact")(U)
    assert J_s == J_e and not np.allclose(g_s, g_e, rtol=1e-3, atol=0)


def test_switch_penalty_changes_only_the_terms_of_the_violating_controls(pieces):
    pb, U, snap = pieces
    (J_l, g_l), (J_q, g_q) = _objective_of(pb, snap)(U), _objective_of(pb, snap, penalty="quadratic")(U)
    # speed 3 m/s over (bound 10 m/s), turn rate 0.15 rad/s over (bound 0.35 rad/s)
    assert J_l - J_q == pytest.approx(1e5 * (3.0 / 10 + 0.15 / 0.35 - 3.0**2 - 0.15**2), rel=1e-9)
    diff = (g_l - g_q).reshape(pb.n_free, pb.N, 2)
    expected = np.zeros_like(diff)
    expected[0, 1, 0] = 1e5 / 10 - 2e5 * 3.0
    expected[1, 2, 1] = -1e5 / 0.35 + 2e5 * 0.15
    np.testing.assert_allclose(diff, expected, rtol=1e-9, atol=1e-6)


def test_switch_rule_paper_steps_even_when_j_rises_monotone_refuses(pieces):
    """From a plan far outside the box the linear penalty's step overshoots; the paper rule takes
    it anyway (and shrinks Delta), the monotone rule stays."""
    pb, U, snap = pieces
    for rule in ("paper", "monotone"):
        s = GradientSolver(pb, GradientOptions(rule=rule, descent="joint", step0=50.0, max_iter=2))
        f = s.descents[0]
        p = f.problem.pack(snap)
        J0, g0 = f(U, p)
        U1 = U - 50.0 * g0
        assert f(U1, p)[0] > J0  # the step makes J worse
        U_end, it, delta, _ = s.descend(f, U, p)
        if rule == "paper":  # step 1 always taken; J(U1) > J_min shrinks Delta, step 2 taken too
            np.testing.assert_allclose(U_end, U1 - 45.0 * f(U1, p)[1], rtol=1e-12)
            assert delta == pytest.approx(45.0)
        else:
            assert delta < 50.0 and f(U_end, p)[0] <= J0


def test_switch_start_changes_the_first_iterate_only(pieces):
    pb, U, snap = pieces
    warm = WarmStart(np.clip(U.reshape(pb.n_free, pb.N, 2), pb.uav.u_lower, pb.uav.u_upper))
    for start, expected in (("U0", pb.straight_plan()), ("warm", warm.plan)):
        sol = GradientSolver(pb, GradientOptions(start=start, max_iter=0)).solve(snap, warm)
        np.testing.assert_array_equal(sol.plan, expected)


def test_switch_output_last_or_best(pieces):
    pb, U, snap = pieces
    opts = dict(descent="joint", step0=50.0, max_iter=3)
    s = GradientSolver(pb, GradientOptions(**opts))
    f = s.descents[0]
    p = f.problem.pack(snap)
    iterates = [U]
    U_last, *_ = s.descend(f, U, p)
    U_best, *_ = GradientSolver(pb, GradientOptions(output="best", **opts)).descend(f, U, p)
    # replay the paper rule to list the evaluated iterates
    delta, J_min = 50.0, np.inf
    for _ in range(3):
        J, g = f(iterates[-1], p)
        delta = delta if J < J_min else 0.9 * delta
        J_min = min(J, J_min)
        iterates.append(iterates[-1] - delta * g)
    np.testing.assert_array_equal(U_last, iterates[-1])
    best = min(iterates[:-1], key=lambda V: f(V, p)[0])
    np.testing.assert_array_equal(U_best, best)


def test_switch_descent_per_uav_holds_the_others_on_their_last_plans(snapshot2):
    """Within UAV i's descent the others' planned positions are constant: the warm start's plan for
    the UAVs still to come, the new plan for those done. Joint mode moves all at once."""
    pb = Problem(small_config(horizon=4))
    warm = np.tile(pb.uav.u_nominal, (2, pb.N, 1))
    warm[1, :, 1] = 0.2  # UAV 1 planned to turn
    s = GradientSolver(pb, GradientOptions(max_iter=20))
    calls = []
    for f in s.descents:
        f.gradient = _recording(f.gradient, calls, f.problem)
    sol = s.solve(snapshot2, WarmStart(warm))
    by_uav = {0: [c for c in calls if c[0] == (0,)], 1: [c for c in calls if c[0] == (1,)]}
    assert len(by_uav[0]) == len(by_uav[1]) == 20
    for i, other in ((0, 1), (1, 0)):
        fixed = {c[1].tobytes() for c in by_uav[i]}
        assert len(fixed) == 1  # the other UAV does not move within this descent
        plan_other = warm[other] if i == 0 else sol.plan[0]
        xs = uav.rollout(snapshot2.uav_states[other], plan_other, pb.uav)
        np.testing.assert_allclose(by_uav[i][0][1], xs[1:, :2], rtol=1e-12)


def _recording(fn, calls, problem):
    def wrapped(U, p):
        fixed = np.asarray(p)[problem.layout.fixed_xy.slice].reshape(-1)
        calls.append((problem.free, np.asarray(fixed).reshape(problem.N, 2, order="F")))
        return fn(U, p)

    return wrapped


@pytest.mark.parametrize("flip", [None, *SWITCHES])
def test_every_setting_returns_a_plan_inside_the_bounds(turned_snapshot2, flip):
    pb = Problem(small_config(horizon=6))
    opts = GradientOptions(**({flip: SWITCHES[flip][1]} if flip else {}), max_iter=300)
    sol = GradientSolver(pb, opts).solve(turned_snapshot2)
    assert sol.success and np.all(sol.plan >= pb.uav.u_lower) and np.all(sol.plan <= pb.uav.u_upper)
    assert opts.setting() == (f"{flip}={SWITCHES[flip][1]}" if flip else "published")


def test_bad_options_are_refused_by_name():
    with pytest.raises(ValueError, match="step0 = 0.001 must be above eps = 0.001"):
        GradientOptions(step0=1e-3)
    with pytest.raises(ValueError, match="model = 'cv6' needs planner.planning_model = 'cv6'"):
        GradientSolver(Problem(PlannerConfig(planning_model="cv4")), GradientOptions(model="cv6"))
    with pytest.raises(ValueError, match="rule"):
        GradientOptions(rule="armijo")


@pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="no C compiler")
def test_the_compiled_gradient_makes_the_same_descent(snapshot2, tmp_path):
    pb = Problem(small_config(horizon=5))
    plain = GradientSolver(pb, GradientOptions(max_iter=200)).solve(snapshot2)
    jit = GradientSolver(pb, GradientOptions(max_iter=200, jit=True, jit_dir=str(tmp_path))).solve(snapshot2)
    assert jit.iterations == plain.iterations and list(tmp_path.glob("fn_*.so"))
    np.testing.assert_allclose(jit.plan, plain.plan, rtol=1e-12, atol=1e-12)
