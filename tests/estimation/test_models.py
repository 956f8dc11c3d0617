import numpy as np
import pytest

from estimation import models


def test_cv_matrices_equal_closed_form():
    T, q = 0.5, (0.3, 0.7)
    F, G, Q = models.cv_matrices(T, q, acc_floor=1e-6)
    F1 = np.array([[1, T, 0], [0, 1, 0], [0, 0, 0]])
    np.testing.assert_array_equal(F[:3, :3], F1)
    np.testing.assert_array_equal(F[3:, 3:], F1)
    assert np.all(F[:3, 3:] == 0) and np.all(F[3:, :3] == 0)
    g = np.array([T**2 / 2, T, 0])
    Qx = q[0] * np.outer(g, g) + np.diag([0, 0, 1e-6])
    Qy = q[1] * np.outer(g, g) + np.diag([0, 0, 1e-6])
    np.testing.assert_allclose(Q[:3, :3], Qx, rtol=1e-15)
    np.testing.assert_allclose(Q[3:, 3:], Qy, rtol=1e-15)


def test_cv_floor_makes_the_prediction_invertible():
    F, _, Q = models.cv_matrices(1.0, 0.1)
    P = F @ np.eye(6) @ F.T + Q
    assert np.linalg.eigvalsh(P).min() > 0
    _, _, Q0 = models.cv_matrices(1.0, 0.1, acc_floor=0.0)
    assert np.linalg.matrix_rank(F @ F.T + Q0) < 6


def test_ca_matrices_equal_closed_form():
    T, q = 2.0, (0.01, 0.02)
    F, G, Q = models.ca_matrices(T, q)
    F1 = np.array([[1, T, T**2 / 2], [0, 1, T], [0, 0, 1]])
    g = np.array([T**3 / 6, T**2 / 2, T])
    np.testing.assert_array_equal(F[:3, :3], F1)
    np.testing.assert_allclose(Q[3:, 3:], q[1] * np.outer(g, g))
    np.testing.assert_allclose(G[:3, 0], g)


@pytest.mark.parametrize("omega", [0.3, -0.05, 1e-3])
def test_ct_matrices_equal_closed_form(omega):
    T = 0.5
    F, _, Q = models.ct_matrices(T, omega, 0.1)
    w = omega
    F1 = np.array(
        [
            [1, np.sin(w * T) / w, (1 - np.cos(w * T)) / w**2],
            [0, np.cos(w * T), np.sin(w * T) / w],
            [0, -w * np.sin(w * T), np.cos(w * T)],
        ]
    )
    # the textbook (1 - cos wT)/w^2 loses ~eps/(wT)^2 to cancellation; the tolerance allows it
    rtol = 1e-12 + 1e-15 / (w * T) ** 2
    np.testing.assert_allclose(F[:3, :3], F1, rtol=rtol, atol=1e-15)
    np.testing.assert_allclose(F[3:, 3:], F1, rtol=rtol, atol=1e-15)


def test_ct_tends_to_ca_without_nan():
    T = 1.0
    Fca, _, Qca = models.ca_matrices(T, 0.1)
    F0, _, Q0 = models.ct_matrices(T, 0.0, 0.1)
    assert np.all(np.isfinite(F0))
    np.testing.assert_allclose(F0, Fca, atol=1e-15)
    np.testing.assert_allclose(Q0, Qca, atol=1e-15)
    for w in (1e-4, 1e-8, 1e-12, 1e-300):
        Fw, _, _ = models.ct_matrices(T, w, 0.1)
        assert np.all(np.isfinite(Fw))
        np.testing.assert_allclose(Fw, Fca, atol=2 * w)


def test_ct_obeys_the_turn_ode_and_serves_both_directions():
    """Per axis x''' = -W^2 x': the CT step equals the matrix exponential of that ODE."""
    from scipy.linalg import expm

    T = 0.5
    for w in (0.2, -0.2):
        A = np.array([[0, 1, 0], [0, 0, 1], [0, -(w**2), 0]])
        F, _, _ = models.ct_matrices(T, w, 0.0)
        np.testing.assert_allclose(F[:3, :3], expm(A * T), atol=1e-13)
    Fp, _, _ = models.ct_matrices(T, 0.2, 0.0)
    Fm, _, _ = models.ct_matrices(T, -0.2, 0.0)
    np.testing.assert_allclose(Fp, Fm, atol=1e-15)


@pytest.mark.parametrize("omega", [0.0035, -0.0035, 0.3])
def test_signed_ct_flies_the_exact_arc_of_a_coordinated_turn(omega):
    """k steps of CT(W) from (p0, v0) land where the circle of rate W puts the target: velocity
    Rot(W t) v0, position p0 + (sin(Wt) I + (1 - cos(Wt)) J) v0 / W (J the rotation by +90 deg)."""
    T, k = 0.5, 700
    F, _, _ = models.ct_signed_matrices(T, omega, 0.0)
    x = np.array([100.0, 10.0, 0.0, -50.0, 7.0, 0.0])
    for _ in range(k):
        x = F @ x
    th = omega * T * k
    c, s = np.cos(th), np.sin(th)
    v0 = np.array([10.0, 7.0])
    v = np.array([[c, -s], [s, c]]) @ v0
    p = np.array([100.0, -50.0]) + np.array([[s, -(1 - c)], [1 - c, s]]) @ v0 / omega
    np.testing.assert_allclose(x[[1, 4]], v, rtol=1e-10)
    np.testing.assert_allclose(x[[0, 3]], p, rtol=1e-10, atol=1e-8)
    assert x[2] == x[5] == 0.0  # no acceleration state: the turn is in the model


def test_signed_ct_is_cv_at_zero_rate_and_mirrors_across_the_x_axis():
    Fcv, _, Qcv = models.cv_matrices(0.5, 1e-5, acc_floor=1e-3)
    F0, _, Q0 = models.ct_signed_matrices(0.5, 0.0, 1e-5, acc_floor=1e-3)
    np.testing.assert_array_equal(F0, Fcv)
    np.testing.assert_array_equal(Q0, Qcv)
    Fp, _, Qp = models.ct_signed_matrices(0.5, 0.01, 1e-5)
    Fm, _, _ = models.ct_signed_matrices(0.5, -0.01, 1e-5)
    M = np.diag([1.0, 1.0, 1.0, -1.0, -1.0, -1.0])  # y -> -y turns a left turn into a right one
    np.testing.assert_allclose(M @ Fp @ M, Fm, atol=1e-16)
    assert np.linalg.eigvalsh(Qp).min() > -1e-18  # CV's noise and floor: the prediction stays invertible
    assert np.linalg.eigvalsh(Fp @ Fp.T + Qp).min() > 0
    assert [models.ct_signed(0.5, w, 1e-5).name for w in (0.01, -0.01)] == ["CT+", "CT-"]


def test_cv4_is_the_marginal_of_cv():
    F6, _, Q6 = models.cv_matrices(0.5, 0.2, acc_floor=0.0)
    m4 = models.cv4(0.5, 0.2)
    idx = [0, 1, 3, 4]
    np.testing.assert_allclose(m4.F, F6[np.ix_(idx, idx)])
    np.testing.assert_allclose(m4.Q, Q6[np.ix_(idx, idx)])
    assert m4.pos_index == (0, 2)


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda: models.cv(0.0, 1.0), "T"),
        (lambda: models.ca(1.0, -1.0), "q_x"),
        (lambda: models.ct(1.0, float("nan"), 1.0), "omega"),
        (lambda: models.ct_signed(1.0, float("inf"), 1.0), "omega"),
        (lambda: models.ct_signed(1.0, 0.1, -1.0), "q_x"),
        (lambda: models.cv(1.0, 1.0, acc_floor=-1), "acc_floor"),
    ],
)
def test_bad_model_parameters_name_the_field(call, field):
    with pytest.raises(ValueError, match=field):
        call()


def _turning(omega, v=(10.0, 7.0), p=(100.0, -50.0)):
    """A 6-state whose acceleration is the coordinated turn's, ``a = omega J v``."""
    return np.array([p[0], v[0], -omega * v[1], p[1], v[1], omega * v[0]])


@pytest.mark.parametrize("omega", [0.0035, -0.0035, 0.3])
def test_ctr_carries_its_rate_and_flies_the_exact_arc(omega):
    """k steps of CTR from a state turning at W land where CT(W) with the rate known puts it, and
    the state keeps carrying W."""
    T, k = 0.5, 700
    x = _turning(omega)
    assert models.turn_rate(x) == pytest.approx(omega, rel=1e-12)
    F, _, _ = models.ct_signed_matrices(T, omega, 0.0)
    ref = x.copy()
    ref[[2, 5]] = 0.0
    m = models.ct_rate(T, 1e-5, 1e-7)
    for _ in range(k):
        x, ref = m.transition(x), F @ ref
    np.testing.assert_allclose(x[[0, 1, 3, 4]], ref[[0, 1, 3, 4]], rtol=1e-9, atol=1e-7)
    assert models.turn_rate(x) == pytest.approx(omega, rel=1e-9)


def test_ctr_is_cv_on_a_straight_and_its_noise_splits_along_and_normal_to_the_velocity():
    T, q, q_rate, floor = 0.5, 1e-5, 1e-7, 1e-3
    m = models.ct_rate(T, q, q_rate, floor)
    Fcv, _, Qcv = models.cv_matrices(T, q, floor)
    x = np.array([100.0, 10.0, 0.0, -50.0, 7.0, 0.0])  # a = 0: no turn
    np.testing.assert_allclose(m.transition(x), Fcv @ x, rtol=1e-15)
    Q = m.noise(x)
    idx = [0, 1, 3, 4]
    np.testing.assert_array_equal(Q[np.ix_(idx, idx)], Qcv[np.ix_(idx, idx)])  # CV's white acceleration
    v = x[[1, 4]]
    t, n = v / np.linalg.norm(v), np.array([-v[1], v[0]]) / np.linalg.norm(v)
    Qa = Q[np.ix_([2, 5], [2, 5])]
    assert t @ Qa @ t == pytest.approx(floor)  # the floor along the velocity
    assert n @ Qa @ n == pytest.approx(q_rate * T * (v @ v))  # the rate's walk normal to it
    assert t @ Qa @ n == pytest.approx(0.0, abs=1e-18)
    # a batch of states, and a state with biases appended (passed through, their noise left to the caller)
    X = np.stack([x, _turning(0.01)])
    np.testing.assert_array_equal(m.transition(X)[0], m.transition(x))
    xa = np.concatenate([_turning(0.01), [3.0, -2.0]])
    np.testing.assert_array_equal(m.transition(xa)[:6], m.transition(xa[:6]))
    np.testing.assert_array_equal(m.transition(xa)[6:], [3.0, -2.0])
    assert m.noise(xa).shape == (8, 8) and not m.noise(xa)[6:].any()
    # near zero speed the rate is bounded and the floor isotropic
    slow = np.array([0.0, 1e-9, 0.01, 0.0, 0.0, 0.0])
    assert np.isfinite(m.transition(slow)).all()
    assert np.linalg.eigvalsh(m.noise(slow)[np.ix_([2, 5], [2, 5])]).min() == pytest.approx(floor)
