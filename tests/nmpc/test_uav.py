import numpy as np
import pytest
from pydantic import ValidationError

from nmpc import uav
from nmpc.uav import UavConfig


@pytest.mark.parametrize("integrator", uav.INTEGRATORS)
def test_casadi_and_numpy_dynamics_agree(integrator):
    cfg = UavConfig(integrator=integrator, tau_v=0.7, tau_omega=0.4)
    rng = np.random.default_rng(3)
    X = np.column_stack(
        [
            rng.uniform(-1e5, 1e5, 50),
            rng.uniform(-1e5, 1e5, 50),
            rng.uniform(-np.pi, np.pi, 50),
            rng.uniform(80, 120, 50),
            rng.uniform(-0.4, 0.4, 50),
        ]
    )
    U = rng.uniform(cfg.u_lower, cfg.u_upper, (50, 2))
    f = uav.step_function(cfg)
    x_np = uav.step(X, U, cfg)  # vectorised over the 50 rows
    x_ca = np.column_stack([np.array(f(X[i], U[i])).ravel() for i in range(50)]).T
    np.testing.assert_allclose(x_np, x_ca, rtol=1e-13, atol=1e-9)
    # rollout: numpy batch against the CasADi column list
    Useq = rng.uniform(cfg.u_lower, cfg.u_upper, (7, 2))
    import casadi as ca

    cols = uav.rollout(ca.DM(X[0]), ca.DM(Useq), cfg)
    np.testing.assert_allclose(
        uav.rollout(X[0], Useq, cfg), np.hstack([np.array(c) for c in cols]).T, rtol=1e-13, atol=1e-9
    )


def test_euler_step_matches_the_closed_form_for_constant_inputs():
    """Explicit Euler with constant (u_v, u_w): v_k and w_k relax geometrically, psi_k sums w_j, and
    in a steady turn (v = u_v, w = u_w) the position is the Dirichlet sum of the headings."""
    cfg = UavConfig(T_s=0.2, tau_v=0.5, tau_omega=0.8)
    T = cfg.T_s
    x0 = np.array([100.0, -50.0, 0.3, 95.0, -0.1])
    u = np.array([108.0, 0.2])
    K = 25
    xs = uav.rollout(x0, np.tile(u, (K, 1)), cfg)
    k = np.arange(K + 1)
    av, aw = 1 - T / cfg.tau_v, 1 - T / cfg.tau_omega
    np.testing.assert_allclose(xs[:, 3], u[0] + (x0[3] - u[0]) * av**k, rtol=1e-13)
    np.testing.assert_allclose(xs[:, 4], u[1] + (x0[4] - u[1]) * aw**k, rtol=1e-12, atol=1e-15)
    psi = x0[2] + T * (k * u[1] + (x0[4] - u[1]) * (1 - aw**k) / (1 - aw))
    np.testing.assert_allclose(xs[:, 2], psi, rtol=1e-13)
    # steady turn
    v, w = 100.0, 0.1
    x0 = np.array([0.0, 0.0, 0.5, v, w])
    xs = uav.rollout(x0, np.tile([v, w], (K, 1)), cfg)
    d = w * T
    ratio = np.sin(k * d / 2) / np.sin(d / 2)
    np.testing.assert_allclose(xs[:, 0], T * v * ratio * np.cos(0.5 + (k - 1) * d / 2), atol=1e-9)
    np.testing.assert_allclose(xs[:, 1], T * v * ratio * np.sin(0.5 + (k - 1) * d / 2), atol=1e-9)


def test_rk4_is_fourth_order_on_the_exact_circular_arc():
    """In a steady turn the exact trajectory is a circle of radius v / w; RK4's error falls 16x when
    the step halves, Euler's 2x."""
    v, w, t_end = 100.0, 0.3, 10.0
    exact = np.array([v / w * np.sin(w * t_end), v / w * (1 - np.cos(w * t_end))])
    errs = {}
    for integ in uav.INTEGRATORS:
        errs[integ] = []
        for T in (0.5, 0.25):
            cfg = UavConfig(T_s=T, integrator=integ)
            n = int(round(t_end / T))
            xs = uav.rollout(np.array([0.0, 0.0, 0.0, v, w]), np.tile([v, w], (n, 1)), cfg)
            errs[integ].append(np.hypot(*(xs[-1, :2] - exact)))
    assert 14 < errs["rk4"][0] / errs["rk4"][1] < 18
    assert 1.8 < errs["euler"][0] / errs["euler"][1] < 2.2
    assert errs["rk4"][0] < 1e-2 < errs["euler"][1]


def test_input_bounds_come_from_v0_dv_max_and_omega_max():
    cfg = UavConfig(v0=100.0, dv_max=10.0, omega_max=0.35)
    np.testing.assert_array_equal(cfg.u_lower, [90.0, -0.35])
    np.testing.assert_array_equal(cfg.u_upper, [110.0, 0.35])
    U = np.array([[200.0, -1.0], [100.0, 0.1], [0.0, 0.9]])
    np.testing.assert_array_equal(uav.clip_controls(U, cfg), [[110.0, -0.35], [100.0, 0.1], [90.0, 0.35]])


@pytest.mark.parametrize(
    "kwargs, loc, kind",
    [
        ({"v0": -1.0}, ("v0",), "greater_than"),
        ({"dv_max": 0.0}, ("dv_max",), "greater_than"),
        ({"omega_max": float("nan")}, ("omega_max",), "finite_number"),
        ({"T_s": 0.0}, ("T_s",), "greater_than"),
        ({"integrator": "rk45"}, ("integrator",), "literal_error"),
    ],
)
def test_bad_uav_config_names_the_field_and_its_range(kwargs, loc, kind):
    with pytest.raises(ValidationError) as e:
        UavConfig(**kwargs)
    (err,) = e.value.errors()
    assert err["loc"] == loc and err["type"] == kind


def test_the_speed_band_must_lie_below_the_nominal_speed():
    with pytest.raises(ValidationError, match=r"dv_max = 150 m/s: must be below v0 \(100 m/s\)"):
        UavConfig(dv_max=150.0)


def test_the_turn_rate_bound_may_be_given_in_degrees():
    assert UavConfig(omega_max_deg=20.0).omega_max == pytest.approx(np.deg2rad(20.0))
    with pytest.raises(ValidationError, match="both given"):
        UavConfig(omega_max=0.3, omega_max_deg=20.0)
