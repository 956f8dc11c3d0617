import casadi as ca
import numpy as np
import pytest

from estimation import fim, models
from estimation.measurement import RangeBearing, range_bearing_noise

R = range_bearing_noise(5.0, np.deg2rad(0.2))
M6 = models.cv(0.5, 1e-4)
M4 = models.cv4(0.5, 1e-4)


def _setup(model, n_uav=2, horizon=9, seed=0):
    rng = np.random.default_rng(seed)
    n = model.n
    x0 = np.zeros(n)
    x0[list(model.pos_index)] = [95e3, 95e3]
    x0[list(model.vel_index)] = [10.0, 10.0]
    A = rng.normal(size=(n, n))
    P0 = A @ A.T + np.diag(rng.uniform(1, 100, n))
    starts = np.array([[16200.0, 11700.0], [11700.0, 16200.0], [13950.0, 13950.0]])[:n_uav]
    heading = rng.uniform(0, 2 * np.pi, n_uav)
    steps = np.arange(1, horizon + 1)[:, None] * 50.0
    U = np.hstack([starts[i] + steps * [np.cos(heading[i]), np.sin(heading[i])] for i in range(n_uav)])
    return x0, P0, U


def test_position_information_equals_the_closed_form():
    uav, tgt = np.array([1000.0, -500.0]), (31000.0, 39500.0)
    d = np.array(tgt) - uav
    r = np.hypot(*d)
    u = d / r
    t = np.array([-u[1], u[0]])
    expected = np.outer(u, u) / R[0, 0] + np.outer(t, t) / (R[1, 1] * r**2)
    A = fim.position_information(uav, tgt, [np.linalg.inv(R)], range_floor=0.0)
    np.testing.assert_allclose(A, expected, rtol=1e-12)
    # the bounded form differs from it by (r_0 / r)^2 relative
    bounded = fim.position_information(uav, tgt, [np.linalg.inv(R)])
    np.testing.assert_allclose(bounded, expected, rtol=3 * (fim.RANGE_FLOOR / r) ** 2)


@pytest.mark.parametrize("r", [0.0, 0.01, 1.0])
def test_information_stays_finite_and_bounded_over_the_target(r):
    """A UAV over (or 1 cm from) the target: finite information, below the floor's bound
    1/s_r^2 + 1/(4 r_0^2 s_t^2), and a finite gradient for the planner."""
    A = fim.position_information(np.array([500.0, 200.0]), (500.0 + r, 200.0), [np.linalg.inv(R)])
    bound = 1 / R[0, 0] + 1 / (4 * fim.RANGE_FLOOR**2 * R[1, 1])
    assert np.all(np.isfinite(A)) and np.linalg.eigvalsh(A).max() <= bound * (1 + 1e-12)
    x0, P0, _ = _setup(M6, n_uav=1, horizon=3)
    U = ca.SX.sym("U", 3, 2)
    J = fim.horizon_cost(ca.DM(x0), ca.DM(P0), U, M6.F, M6.Q, R, M6.pos_index, "D")
    predicted = [np.linalg.matrix_power(M6.F, m) @ x0 for m in (1, 2, 3)]
    at_target = np.array([x[list(M6.pos_index)] for x in predicted]) + [r, 0.0]  # over the target
    j, g = ca.Function("j", [U], [J, ca.gradient(J, U)])(at_target)
    assert np.isfinite(float(j)) and np.all(np.isfinite(np.asarray(g)))


def test_one_horizon_step_equals_an_extended_kalman_update():
    x0, P0, U = _setup(M6, n_uav=1, horizon=1)
    ((x1, P1),) = fim.horizon_covariance(x0, P0, U, M6.F, M6.Q, R, M6.pos_index)
    xp, Pp = M6.F @ x0, M6.F @ P0 @ M6.F.T + M6.Q
    H = RangeBearing().jacobian(xp, U[0])
    S = H @ Pp @ H.T + R
    K = Pp @ H.T @ np.linalg.inv(S)
    np.testing.assert_allclose(x1, xp)
    np.testing.assert_allclose(P1, Pp - K @ S @ K.T, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("model", [M6, M4], ids=["6-state", "4-state"])
def test_covariance_form_equals_the_information_recursion(model):
    x0, P0, U = _setup(model, n_uav=3)
    Ps = fim.horizon_covariance(x0, P0, U, model.F, model.Q, R, model.pos_index)
    Ys = fim.horizon_information(x0, np.linalg.inv(P0), U, model.F, model.Q, R, model.pos_index)
    for (_, P), Y in zip(Ps, Ys, strict=True):
        np.testing.assert_allclose(P @ Y, np.eye(model.n), atol=1e-8)


@pytest.mark.parametrize("kind", fim.CRITERIA)
@pytest.mark.parametrize("model", [M6, M4], ids=["6-state", "4-state"])
def test_numpy_and_casadi_forms_agree(model, kind):
    x0, P0, U = _setup(model, n_uav=2)
    f = fim.horizon_cost_function(model, 2, U.shape[0], R, kind)
    j_np = fim.horizon_cost(x0, P0, U, model.F, model.Q, R, model.pos_index, kind)
    j_ca = float(f(x0, P0, U))
    assert abs(j_ca - j_np) <= 1e-10 * max(1.0, abs(j_np))
    # the matrices too, through a symbolic function of the whole sequence
    xs, Ps, Us = ca.SX.sym("x", model.n), ca.SX.sym("P", model.n, model.n), ca.SX.sym("U", *U.shape)
    seq = fim.horizon_covariance(xs, Ps, Us, model.F, model.Q, R, model.pos_index)
    g = ca.Function("seq", [xs, Ps, Us], [P for _, P in seq])
    for P_ca, (_, P_np) in zip(
        g(x0, P0, U),
        fim.horizon_covariance(x0, P0, U, model.F, model.Q, R, model.pos_index),
        strict=True,
    ):
        np.testing.assert_allclose(np.array(P_ca), P_np, rtol=1e-10, atol=1e-10 * np.abs(P_np).max())


def test_criteria_definitions():
    x0, P0, _ = _setup(M6)
    Y = np.linalg.inv(P0)
    assert fim.criterion(P0, "D") == pytest.approx(-np.linalg.slogdet(Y)[1], rel=1e-12)
    assert fim.criterion(P0, "A") == pytest.approx(np.trace(np.linalg.inv(Y)), rel=1e-12)
    Pp = P0[np.ix_([0, 3], [0, 3])]
    assert fim.criterion(P0, "D-pos") == pytest.approx(np.log(np.linalg.det(Pp)), rel=1e-12)
    assert fim.criterion(P0, "A-pos") == pytest.approx(np.trace(Pp), rel=1e-12)
    with pytest.raises(ValueError, match="criterion"):
        fim.criterion(P0, "E")


@pytest.mark.parametrize("kind", ["D", "A-pos"])
def test_casadi_gradient_wrt_uav_positions_matches_central_differences(kind):
    x0, P0, U = _setup(M6, n_uav=2)
    Us = ca.SX.sym("U", *U.shape)
    J = fim.horizon_cost(ca.DM(x0), ca.DM(P0), Us, M6.F, M6.Q, R, M6.pos_index, kind)
    grad = np.array(ca.Function("g", [Us], [ca.gradient(J, Us)])(U))
    h = 1.0  # m; the cost varies on the scale of the ~100 km range
    fd = np.zeros_like(U)
    for idx in np.ndindex(*U.shape):
        e = np.zeros_like(U)
        e[idx] = h
        jp = fim.horizon_cost(x0, P0, U + e, M6.F, M6.Q, R, M6.pos_index, kind)
        jm = fim.horizon_cost(x0, P0, U - e, M6.F, M6.Q, R, M6.pos_index, kind)
        fd[idx] = (jp - jm) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
    assert np.abs(grad).max() > 0


def test_more_information_when_lines_of_sight_are_orthogonal():
    """Bearing information is cross-range: two UAVs 90 deg apart beat two UAVs side by side."""
    x0, P0, _ = _setup(M6)
    tgt = np.array([95e3, 95e3])
    ortho = np.tile(np.r_[tgt + [-80e3, 0], tgt + [0, -80e3]], (9, 1))
    side = np.tile(np.r_[tgt + [-80e3, 0], tgt + [-80e3, 2e3]], (9, 1))
    J = lambda U: fim.horizon_cost(x0, P0, U, M6.F, M6.Q, R, M6.pos_index, "D-pos")  # noqa: E731
    assert J(ortho) < J(side)


def test_bad_shapes_are_rejected():
    x0, P0, U = _setup(M6)
    with pytest.raises(ValueError, match="uav_xy"):
        fim.horizon_cost(x0, P0, U[:, :3], M6.F, M6.Q, R, M6.pos_index)
    with pytest.raises(ValueError, match="R must be"):
        fim.horizon_cost(x0, P0, U, M6.F, M6.Q, [R, R, R], M6.pos_index)
