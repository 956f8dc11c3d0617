import numpy as np
import pytest

from estimation import sensors
from estimation.attitude import (
    SOLVERS,
    AttitudeCorrector,
    CorrectionConfig,
    CorrectionProblem,
    ErrorModel,
    Localiser,
    SystematicSplit,
    localise,
    pack_params,
)
from estimation.checks import InvalidInputError
from estimation.frames import attitude_from_rotation, rotation, spherical_to_cartesian

D2R = np.pi / 180
TRUE_ATT = np.array([np.pi / 2, 0.0, 0.0])  # level, heading north
UAV = np.array([5e3, 10e3, 2e3])
PLATFORMS = np.array([[5e3, 0.0, 0.0], [-3e3, 6e3, 0.0], [9e3, 2e3, 50.0]])
TARGET = np.array([5e3, 199e3, 0.0])
ERR_T = sensors.SphericalErrors(angle_systematic_deg=[0.02, 0.02], angle_random_std_deg=[0.2, 0.2])
ERR_P = sensors.SphericalErrors(angle_systematic_deg=[0.01, 0.01], angle_random_std_deg=[0.01, 0.01])
ERR_A = sensors.AttitudeErrors(systematic_deg=[0.05] * 3, random_std_deg=[0.05] * 3)


def _params(att_nav, platforms, weight, uav=UAV, z=None):
    n_p = len(platforms)
    if z is None:
        z = sensors.true_spherical(platforms, uav, np.tile(TRUE_ATT, (n_p, 1)))
    em = ErrorModel.from_errors(np.ones(3), ERR_T, [ERR_P] * n_p, ERR_A)
    return pack_params(uav[None], att_nav[None], z[None], platforms[None], em, weight)[:, 0]


def _wahba(body, ref):
    """Closed form of Wahba's problem: the rotation M minimising sum ||ref_i - M body_i||^2 (SVD)."""
    B = sum(np.outer(r, b) for r, b in zip(ref, body, strict=True))
    U, _, Vt = np.linalg.svd(B)
    d = np.sign(np.linalg.det(U) * np.linalg.det(Vt))
    return U @ np.diag([1, 1, d]) @ Vt


@pytest.mark.parametrize("solver", ["gauss-newton", "ipopt", "sqp"])
@pytest.mark.parametrize("n_p", [2, 3])
def test_observable_case_recovers_the_true_attitude_from_a_large_error(solver, n_p):
    platforms = PLATFORMS[:n_p]
    att_nav = TRUE_ATT + np.array([12.0, -8.0, 15.0]) * D2R
    cfg = CorrectionConfig(solver=solver, prior_weight=0.0, iterations=10)
    r = AttitudeCorrector(cfg, n_platforms=n_p).correct(_params(att_nav, platforms, 0.0))
    np.testing.assert_allclose(r.attitude, TRUE_ATT, atol=1e-9)
    # the independent closed form: Wahba's problem solved by SVD on the same vectors
    body = spherical_to_cartesian(sensors.true_spherical(platforms, UAV, np.tile(TRUE_ATT, (n_p, 1))))
    M = _wahba(body, platforms - UAV)
    np.testing.assert_allclose(attitude_from_rotation(M), r.attitude, atol=1e-9)
    np.testing.assert_allclose(rotation(r.attitude), M, atol=1e-9)


def test_with_noise_the_correction_agrees_with_wahba_to_the_noise_level():
    rng = np.random.default_rng(3)
    n_p = 3
    z = sensors.observe(PLATFORMS, np.tile(UAV, (n_p, 1)), np.tile(TRUE_ATT, (n_p, 1)), ERR_P, rng)
    att_nav = TRUE_ATT + np.array([1.0, -1.0, 2.0]) * D2R
    cfg = CorrectionConfig(prior_weight=0.0, iterations=8)
    th = AttitudeCorrector(cfg, n_platforms=n_p).correct(_params(att_nav, PLATFORMS, 0.0, z=z)).attitude
    M = _wahba(spherical_to_cartesian(z), PLATFORMS - UAV)
    # the two weight the residuals differently, so they agree to the noise level, not exactly
    assert np.abs(attitude_from_rotation(M) - th).max() < 0.05 * D2R
    assert np.abs(th - TRUE_ATT).max() < 0.1 * D2R


def test_single_platform_rank_deficiency_and_minimum_prior_weighted_correction():
    platforms = PLATFORMS[:1]
    att_nav = TRUE_ATT + np.array([0.3, -0.2, 0.25]) * D2R
    p = _params(att_nav, platforms, 1e-6)
    pr = CorrectionProblem(1)
    th = AttitudeCorrector(CorrectionConfig(iterations=8)).correct(p).attitude
    r, J, _ = (np.array(v) for v in pr.residual(th, p))
    # the corrected attitude reproduces the platform observation (residual ~ 0, in m) ...
    assert np.linalg.norm(r) < 1e-4
    # ... the residual's Jacobian has rank 2: a rotation about the line of sight is unobservable
    sv = np.linalg.svd(J, compute_uv=False)
    assert sv[2] < 1e-9 * sv[0]
    # ... and among the attitudes that also reproduce it (rotations about that line of sight), the
    # correction is the one closest to theta* in the prior's metric
    los = (platforms[0] - UAV) / np.linalg.norm(platforms[0] - UAV)
    K = np.array([[0, -los[2], los[1]], [los[2], 0, -los[0]], [-los[1], los[0], 0]])

    def about_los(a):
        Ra = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
        return attitude_from_rotation(Ra @ rotation(th))

    var = ErrorModel.from_errors(np.ones(3), ERR_T, [ERR_P], ERR_A).var_att
    dist = lambda t: np.sum((t - att_nav) ** 2 / var)  # noqa: E731
    for a in (-2e-3, -1e-4, 1e-4, 2e-3):
        other = about_los(a)
        assert np.linalg.norm(np.array(pr.residual(other, p)[0])) < 1e-3
        assert dist(other) > dist(th)


def test_paper_gradient_descent_tends_to_the_minimum_norm_correction():
    platforms = PLATFORMS[:1]
    att_nav = TRUE_ATT + np.array([0.05, 0.05, 0.05]) * D2R
    p = _params(att_nav, platforms, 1e-9)
    gd = AttitudeCorrector(CorrectionConfig(solver="gradient")).correct(p)
    gn = AttitudeCorrector(CorrectionConfig(prior_weight=1e-9, iterations=8)).correct(p)
    assert gd.status == "converged"
    np.testing.assert_allclose(gd.attitude, gn.attitude, atol=2e-7)


def test_fast_path_matches_ipopt_on_noisy_data():
    rng = np.random.default_rng(0)
    z = sensors.observe(PLATFORMS[:1], UAV[None], TRUE_ATT[None], ERR_P, rng)
    att_nav = sensors.navigation_attitude(TRUE_ATT[None], ERR_A, rng)[0]
    p = _params(att_nav, PLATFORMS[:1], 1e-6, z=z)
    ref = AttitudeCorrector(CorrectionConfig(solver="ipopt")).correct(p)
    for solver in ("gauss-newton", "sqp"):
        r = AttitudeCorrector(CorrectionConfig(solver=solver)).correct(p)
        np.testing.assert_allclose(r.attitude, ref.attitude, atol=1e-7)
        assert r.cost <= ref.cost + 1e-9
    many = AttitudeCorrector().correct_many(np.column_stack([p, p]))
    np.testing.assert_allclose(many, np.tile(ref.attitude, (2, 1)), atol=1e-7)


@pytest.mark.parametrize("method", ["static", "navigation", "corrected"])
def test_first_order_covariance_matches_monte_carlo(method):
    """The propagated covariance of the localised target against the sample covariance of 3000 draws
    (random errors only, so the truth is zero-mean)."""
    rng = np.random.default_rng(11)
    n = 3000
    unbiased = dict(range_systematic=0.0, angle_systematic=(0.0, 0.0))
    no_bias_t = ERR_T.replace(**unbiased)
    no_bias_p = ERR_P.replace(**unbiased)
    no_bias_a = ERR_A.replace(systematic=(0.0, 0.0, 0.0))
    uav, att = np.tile(UAV, (n, 1)), np.tile(TRUE_ATT, (n, 1))
    zt = sensors.observe(np.tile(TARGET, (n, 1)), uav, att, no_bias_t, rng)
    zc = sensors.observe(np.tile(PLATFORMS[0], (n, 1)), uav, att, no_bias_p, rng)
    um = sensors.rtk_position(uav, 1.0, rng)
    an = sensors.navigation_attitude(att, no_bias_a, rng)
    em = ErrorModel.from_errors(np.ones(3), no_bias_t, [no_bias_p], no_bias_a)
    P = pack_params(um, an, zc[:, None], PLATFORMS[:1][None], em, 1e-6)
    used = {"static": att, "navigation": an, "corrected": AttitudeCorrector().correct_many(P)}[method]
    L = Localiser(1).localise(method, used, P, zt, em.var_target)
    np.testing.assert_allclose(L.X, localise(um, used, zt))
    e = L.X - TARGET
    S = np.cov(e.T)
    C = L.cov.mean(axis=0)
    # variances within 10% (3000 draws: the sampling error of a variance is ~2.6%)
    np.testing.assert_allclose(np.diag(S), np.diag(C), rtol=0.1)
    # and the range/bearing measurement's covariance likewise
    d = L.X - um
    zrb = np.column_stack([np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0])])
    ztrue = np.array([np.hypot(*(TARGET - um)[:, :2].T), np.arctan2(*(TARGET - um)[:, [1, 0]].T)]).T
    Sz = np.cov((zrb - ztrue).T)
    np.testing.assert_allclose(np.diag(Sz), np.diag(L.R.mean(axis=0)), rtol=0.1)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(solver="newton"), "solver"),
        (dict(prior_weight=-1.0), "prior_weight"),
        (dict(iterations=0), "iterations"),
        (dict(gd_shrink=1.5), "gd_shrink"),
    ],
)
def test_bad_correction_config_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        CorrectionConfig(**kwargs)


def test_the_platform_count_must_be_a_positive_integer():
    with pytest.raises(ValueError, match="n_platforms"):
        AttitudeCorrector(n_platforms=0)


def test_all_solvers_are_listed():
    assert set(SOLVERS) == {"gauss-newton", "ipopt", "sqp", "gradient"}


def test_without_prior_the_covariance_stays_finite_and_matches_the_weak_prior():
    """w = 0 leaves the line of sight unobservable; the damped sensitivity keeps the covariance
    defined, equal to the weak-prior one."""
    rng = np.random.default_rng(2)
    n = 5
    uav, att = np.tile(UAV, (n, 1)), np.tile(TRUE_ATT, (n, 1))
    zt = sensors.observe(np.tile(TARGET, (n, 1)), uav, att, ERR_T, rng)
    zc = sensors.observe(np.tile(PLATFORMS[0], (n, 1)), uav, att, ERR_P, rng)
    an = sensors.navigation_attitude(att, ERR_A, rng)
    em = ErrorModel.from_errors(np.ones(3), ERR_T, [ERR_P], ERR_A)
    covs = []
    for w in (0.0, 1e-6):
        P = pack_params(uav, an, zc[:, None], PLATFORMS[:1][None], em, w)
        th = AttitudeCorrector(CorrectionConfig(prior_weight=w)).correct_many(P)
        covs.append(Localiser(1).localise("corrected", th, P, zt, em.var_target).cov)
    assert np.all(np.isfinite(covs[0]))
    np.testing.assert_allclose(covs[0], covs[1], rtol=1e-3, atol=1e-4 * np.abs(covs[1]).max())


@pytest.mark.parametrize("method", ["navigation", "corrected", "static"])
def test_the_systematic_split_recomposes_the_second_moment_noise_and_its_jacobian_is_the_derivative(method):
    # one platform: R_rb treats every input's second moment as independent, as the split does
    rng = np.random.default_rng(21)
    n = 4
    uav, att = np.tile(UAV, (n, 1)), np.tile(TRUE_ATT, (n, 1))
    zt = sensors.observe(np.tile(TARGET, (n, 1)), uav, att, ERR_T, rng)
    plats = PLATFORMS[:1]
    zc = np.stack([sensors.observe(np.tile(pl, (n, 1)), uav, att, ERR_P, rng) for pl in plats], axis=1)
    an = sensors.navigation_attitude(att, ERR_A, rng)
    em = ErrorModel.from_errors(np.ones(3), ERR_T, [ERR_P], ERR_A)
    P = pack_params(uav, an, zc, plats[None], em, 1e-6)
    corrector = AttitudeCorrector(CorrectionConfig(prior_weight=1e-6), n_platforms=1)
    used = {"static": att, "navigation": an, "corrected": corrector.correct_many(P)}[method]
    localiser = Localiser(1, corrector.problem)
    L = localiser.localise(method, used, P, zt, em.var_target, jacobian=True)
    split = SystematicSplit.of(corrector.problem, np.ones(3), ERR_T, ERR_P, ERR_A)
    assert split.n_bias == 9
    R_white, G = split.split(L.J)
    scale = np.sqrt(np.diagonal(L.R, axis1=1, axis2=2))  # compare in units of each channel's std
    recomposed = R_white + G @ np.diag(split.var_bias) @ G.swapaxes(1, 2)
    np.testing.assert_allclose(
        recomposed / scale[:, :, None] / scale[:, None, :],
        L.R / scale[:, :, None] / scale[:, None, :],
        atol=1e-9,
    )
    # J is d(range, bearing)/d(z_target): central differences through the whole localisation
    k, h = 0, np.array([1e-2, 1e-5, 1e-5])
    fd = []
    for i in range(3):
        dz = np.zeros(3)
        dz[i] = h[i]
        up = localiser.localise(method, used[k : k + 1], P[:, k : k + 1], zt[k : k + 1] + dz, em.var_target).z
        dn = localiser.localise(method, used[k : k + 1], P[:, k : k + 1], zt[k : k + 1] - dz, em.var_target).z
        fd.append((up - dn)[0] / (2 * h[i]))
    fd = np.column_stack(fd)  # its rounding: ~1e-11 relative of a 190 km range over a 2e-5 step
    np.testing.assert_allclose(L.J[k][0, :3], fd[0], rtol=1e-3, atol=1e-5)
    np.testing.assert_allclose(L.J[k][1, :3], fd[1], rtol=1e-3, atol=1e-10)


@pytest.mark.parametrize("method", ["navigation", "corrected"])
def test_a_platform_sensor_observing_two_platforms_is_one_bias_whose_g_is_the_pipelines_derivative(method):
    """The simulation applies a UAV's platform-sensor offset to every platform it observes; the
    split's G must be the derivative of the localisation's (range, bearing) with respect to each
    sensor offset applied that way (central differences through sensing, correction, localisation),
    and its bias covariance the truth's."""
    uav, att = UAV[None], TRUE_ATT[None]
    plats = PLATFORMS[:2]
    em = ErrorModel.from_errors(np.ones(3), ERR_T, [ERR_P] * 2, ERR_A)
    corrector = AttitudeCorrector(CorrectionConfig(prior_weight=1e-6, iterations=20), n_platforms=2)
    localiser = Localiser(2, corrector.problem)
    split = SystematicSplit.of(corrector.problem, np.ones(3), ERR_T, ERR_P, ERR_A)

    def measured(b):  # (range, bearing) with the 9 offsets b = (target, platform sensor, attitude)
        err_t = sensors.ErrorRows(b[None, :3], np.zeros((1, 3)))
        err_p = sensors.ErrorRows(b[None, 3:6], np.zeros((1, 3)))
        zt = sensors.observe(TARGET[None], uav, att, err_t, noise=np.zeros((1, 3)))
        zc = np.stack(
            [sensors.observe(pl[None], uav, att, err_p, noise=np.zeros((1, 3))) for pl in plats], axis=1
        )
        an = att + b[6:9]
        P = pack_params(uav, an, zc, plats[None], em, 1e-6)
        used = an if method == "navigation" else corrector.correct_many(P)
        return localiser.localise(method, used, P, zt, em.var_target, jacobian=True)

    L = measured(np.zeros(9))
    R_white, G = split.split(L.J)
    assert G.shape == (1, 2, 9)
    h = np.array([1.0] + [1e-5] * 8)  # m, then rad
    fd = np.column_stack(
        [
            (measured(np.eye(9)[i] * h[i]).z - measured(-np.eye(9)[i] * h[i]).z)[0] / (2 * h[i])
            for i in range(9)
        ]
    )
    np.testing.assert_allclose(G[0][0], fd[0], rtol=1e-4, atol=1e-3)  # range (m per m or rad): its
    # rounding is ~1e-5 of a 195 km range over a 2e-5 step
    np.testing.assert_allclose(G[0][1], fd[1], rtol=1e-4, atol=1e-9)  # bearing (rad per m or rad): the
    # entries are ~1, the correction's convergence moves the 1e-8 ones by ~1e-9
    truth = fd @ np.diag(split.var_bias) @ fd.T  # the offsets' covariance, one draw per sensor
    model = G[0] @ np.diag(split.var_bias) @ G[0].T
    np.testing.assert_allclose(model, truth, rtol=1e-4, atol=1e-12 * np.abs(truth).max())


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda s: SystematicSplit.of(CorrectionProblem(1), [1.0, 1.0], ERR_T, ERR_P, ERR_A), "rtk_std"),
        (lambda s: SystematicSplit.of(CorrectionProblem(1), [1.0, 0.0, 1.0], ERR_T, ERR_P, ERR_A), "rtk_std"),
        (lambda s: s.split(np.zeros((4, 2, 5))), "J must be"),
        (lambda s: s.split(np.full((2, s.var_white.size), np.nan)), "J has non-finite"),
    ],
)
def test_bad_input_to_the_systematic_split_is_a_one_line_error_naming_it(call, field):
    split = SystematicSplit.of(CorrectionProblem(1), np.ones(3), ERR_T, ERR_P, ERR_A)
    with pytest.raises(InvalidInputError, match=field) as e:
        call(split)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("solver", ["gauss-newton", "ipopt"])
def test_with_the_papers_unweighted_objective_a_platform_range_error_leaves_the_attitude_alone(solver):
    # one platform observed with a +5 m range error and no other error, the navigation attitude off by
    # 0.1 deg: a rotation keeps |s|, so the best the correction can do is point s at the platform
    platforms = PLATFORMS[:1]
    z = sensors.true_spherical(platforms, UAV, TRUE_ATT[None]) + [5.0, 0.0, 0.0]
    att_nav = TRUE_ATT + np.array([0.1, -0.1, 0.1]) * D2R
    p = _params(att_nav, platforms, 1e-6, z=z)
    los = (platforms[0] - UAV) / np.linalg.norm(platforms[0] - UAV)

    def pointing_error(weights):  # angle between the corrected body vector and the true line of sight
        th = (
            AttitudeCorrector(CorrectionConfig(solver=solver, weights=weights, iterations=10))
            .correct(p)
            .attitude
        )
        s = rotation(th) @ spherical_to_cartesian(z[0])
        return np.arccos(np.clip(s @ los / np.linalg.norm(s), -1, 1))

    assert pointing_error("paper") < 1e-9
    # whitened by W = Sigma^-1, evaluated at the navigation attitude (its axes off the true line of
    # sight), part of the range error e becomes a tilt: to first order the body vector |s| (los + d)
    # with d ⊥ los minimising (e los + |s| d)^T W (e los + |s| d), d = -e/|s| (P W P)^+ P W los
    W = np.array(CorrectionProblem(1).residual(att_nav, p)[2])
    P = np.eye(3) - np.outer(los, los)
    d = -5.0 / np.linalg.norm(platforms[0] - UAV) * np.linalg.pinv(P @ W @ P) @ P @ W @ los
    assert pointing_error("covariance") == pytest.approx(np.linalg.norm(d), rel=0.02)
    with pytest.raises(ValueError, match="weights must be one of covariance, paper"):
        CorrectionProblem(1, "unit")
