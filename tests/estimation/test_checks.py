"""Bad numbers are refused at the step that receives them, with a one-line error naming the argument."""

import numpy as np
import pytest

from estimation import fim, models
from estimation.attitude import AttitudeCorrector, ErrorModel, Localiser, localise, pack_params
from estimation.checks import (
    InvalidInputError,
    NonFiniteError,
    NotPositiveDefiniteError,
    NotSymmetricError,
    covariance,
    finite,
)
from estimation.cubature import ckf_update, information_to_moments, predict
from estimation.fusion import cif_update
from estimation.imm import IMM
from estimation.linalg import gaussian_loglik, inv_spd
from estimation.measurement import (
    LinearPosition,
    Observation,
    RangeAzimuthElevation,
    RangeBearing,
)

T = 0.5
RB = RangeBearing()
R = np.diag([25.0, np.deg2rad(0.2) ** 2])
X = np.array([50_000.0, 10.0, 0.0, 40_000.0, 10.0, 0.0])
P = np.diag([400.0, 25.0, 0.01, 400.0, 25.0, 0.01])
SENSOR = np.array([1000.0, 2000.0])
Z = RB.h(X, SENSOR)
NAN2 = np.array([np.nan, 0.1])


def _imm(**kw):
    args = dict(
        models=[models.cv(T, 1e-6), models.ca(T, 1e-5), models.ct(T, np.deg2rad(0.2), 1e-5)],
        transition=np.full((3, 3), 0.025) + np.eye(3) * 0.925,
        mu0=[0.3, 0.3, 0.4],
        x0=X,
        P0=P,
    )
    args.update(kw)
    return IMM(**args)


def _raises(kind, match, fn, *args, **kw):
    with pytest.raises(kind, match=match) as e:
        fn(*args, **kw)
    assert issubclass(e.type, ValueError) and "\n" not in str(e.value)
    return str(e.value)


# -- a NaN measurement ---------------------------------------------------------------------------


def test_nan_measurement_is_refused_by_ckf_update_naming_z():
    _raises(NonFiniteError, r"^ckf_update: z has non-finite", ckf_update, X, P, NAN2, R, RB, SENSOR)


def test_nan_measurement_is_refused_when_the_observation_is_made():
    # cif_update and IMM.update take Observations: the measurement is checked when it is made
    _raises(NonFiniteError, r"^Observation: z has non-finite", Observation, NAN2, R, SENSOR, RB)


def test_imm_update_refuses_what_is_not_an_observation():
    imm = _imm()
    imm.predict()
    _raises(InvalidInputError, r"^IMM.update: observation 0 must be an Observation", imm.update, [(Z, R)])


# -- inv_spd and the innovation covariance ------------------------------------------------------------


def test_inv_spd_refuses_an_indefinite_matrix_as_its_docstring_says():
    _raises(NotPositiveDefiniteError, "smallest eigenvalue -1.000e\\+00", inv_spd, np.diag([1.0, -1.0]), "Y")
    np.testing.assert_allclose(inv_spd(np.diag([2.0, 4.0])), np.diag([0.5, 0.25]))


def test_information_to_moments_refuses_an_indefinite_information_matrix():
    _raises(
        NotPositiveDefiniteError, r"^information_to_moments: Y is not positive definite",
        information_to_moments, np.diag([1.0, -1.0]), np.zeros(2),
    )  # fmt: skip


def test_negative_measurement_variance_is_refused_naming_r():
    R_bad = np.diag([-25.0, 1e-5])
    _raises(
        NotPositiveDefiniteError,
        r"^ckf_update: R is not positive definite",
        ckf_update,
        X,
        P,
        Z,
        R_bad,
        RB,
        SENSOR,
    )
    _raises(
        NotPositiveDefiniteError,
        r"^Observation: R is not positive definite",
        Observation,
        Z,
        R_bad,
        SENSOR,
        RB,
    )


def test_three_dimensional_update_with_an_indefinite_covariance_gives_the_project_error():
    S = np.diag([1.0, -1.0, 1.0])
    msg = _raises(NotPositiveDefiniteError, "innovation covariance S", gaussian_loglik, np.zeros(3), S)
    assert "smallest eigenvalue -1" in msg
    rae = RangeAzimuthElevation()
    p, Pp = np.array([1000.0, 2000.0, 100.0]), np.eye(3) * 100.0
    z = rae.h(p, np.zeros(3))
    _raises(
        NotPositiveDefiniteError,
        r"^ckf_update: R is not positive definite",
        ckf_update,
        p,
        Pp,
        z,
        S,
        rae,
        np.zeros(3),
    )


# -- the IMM's Markov chain -------------------------------------------------------------------------


def test_imm_refuses_a_chain_that_gives_a_mode_zero_probability():
    ms = [models.cv(T, 1e-6), models.ca(T, 1e-5)]
    msg = _raises(InvalidInputError, "transition and mu0", IMM, ms, np.eye(2), [1.0, 0.0], X, P)
    assert "mode CA zero predicted probability" in msg
    IMM(ms, np.eye(2), [0.5, 0.5], X, P)  # both modes alive: accepted
    IMM(ms, [[0.5, 0.5], [0.0, 1.0]], [1.0, 0.0], X, P)  # CA is reached from CV in one step


def test_imm_mixing_stays_finite_when_a_mode_probability_underflows_to_zero():
    ms = [models.cv(T, 1e-6), models.ca(T, 1e-5)]
    imm = IMM(ms, [[0.9, 0.1], [0.0, 1.0]], [0.5, 0.5], X, P)
    imm.mu = np.array([0.0, 1.0])  # e.g. after an extreme likelihood ratio: CV can never come back
    with np.errstate(all="raise"):
        imm.predict()
        imm.update(Observation(Z, R, SENSOR, RB))
    assert np.isfinite(imm.x_models).all() and np.isfinite(imm.P_models).all()
    np.testing.assert_array_equal(imm.mu, [0.0, 1.0])
    np.testing.assert_allclose(imm.x, imm.x_models[1])


# -- NaN in the prior, the sensor position, R; an asymmetric P -------------------------------------------


def test_nan_in_the_initial_state_is_refused_naming_x0():
    _raises(NonFiniteError, r"^IMM: x0 has non-finite", _imm, x0=np.r_[np.nan, X[1:]])


def test_nan_in_the_sensor_position_is_refused_naming_sensor():
    bad = np.array([np.nan, 0.0])
    _raises(NonFiniteError, r"^Observation: sensor has non-finite", Observation, Z, R, bad, RB)
    _raises(NonFiniteError, r"^ckf_update: sensor has non-finite", ckf_update, X, P, Z, R, RB, bad)


def test_nan_in_r_is_refused_naming_r():
    bad = np.diag([np.nan, 1e-5])
    _raises(NonFiniteError, r"^Observation: R has non-finite", Observation, Z, bad, SENSOR, RB)
    _raises(NonFiniteError, r"^ckf_update: R has non-finite", ckf_update, X, P, Z, bad, RB, SENSOR)


def test_asymmetric_covariance_is_refused_naming_it():
    A = P.copy()
    A[0, 1] = 5.0  # A[1, 0] stays 0
    _raises(NotSymmetricError, r"^IMM: P0 is not symmetric", _imm, P0=A)
    _raises(NotSymmetricError, r"^ckf_update: P is not symmetric", ckf_update, X, A, Z, R, RB, SENSOR)
    _raises(
        NotSymmetricError,
        r"^cif_update: P is not symmetric",
        cif_update,
        X,
        A,
        [Observation(Z, R, SENSOR, RB)],
    )
    _raises(NotSymmetricError, r"^predict: P is not symmetric", predict, X, A, np.eye(6), np.zeros((6, 6)))
    Rb = R.copy()
    Rb[0, 1] = 1e-3
    _raises(NotSymmetricError, r"^Observation: R is not symmetric", Observation, Z, Rb, SENSOR, RB)


def test_rounding_level_asymmetry_is_accepted_and_symmetrised():
    A = P.copy()
    A[0, 1], A[1, 0] = 1e-13, 0.0
    S = covariance(A, "P", "test")
    np.testing.assert_array_equal(S, S.T)
    _imm(P0=A)


# -- the measurement Jacobians at zero range -------------------------------------------------------


def test_range_bearing_jacobian_refuses_zero_range():
    x = np.array([SENSOR[0], 1.0, 0.0, SENSOR[1], 1.0, 0.0])
    _raises(
        InvalidInputError, r"^RangeBearing.jacobian: x puts the target at the sensor", RB.jacobian, x, SENSOR
    )


def test_range_azimuth_elevation_jacobian_refuses_zero_horizontal_range():
    rae = RangeAzimuthElevation()
    _raises(
        InvalidInputError,
        "zero horizontal range",
        rae.jacobian,
        np.array([1.0, 2.0, 500.0]),
        np.array([1.0, 2.0, 0.0]),
    )


def test_fim_with_the_exact_jacobian_refuses_a_uav_at_the_target():
    A_inv = [np.linalg.inv(R)]
    _raises(
        InvalidInputError,
        "zero range",
        fim.position_information,
        np.array([5.0, 6.0]),
        (5.0, 6.0),
        A_inv,
        0.0,
    )


# -- the other entry points: filters, fusion, FIM, attitude -----------------------------------------


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: predict(X, P, np.eye(6), np.full((6, 6), np.nan)), r"^predict: Q has non-finite"),
        (lambda: predict(X, P, np.eye(5), np.eye(6)), r"^predict: F must be \(6, 6\)"),
        (lambda: cif_update(np.r_[np.inf, X[1:]], P, [Observation(Z, R, SENSOR, RB)]), r"^cif_update: x has"),
        (lambda: RB.h(np.full(6, np.nan), SENSOR), r"^RangeBearing.h: x has non-finite"),
        (lambda: RB.invert(Z, SENSOR, -R), r"^RangeBearing.invert: R is not positive definite"),
        (lambda: LinearPosition().jacobian(np.full(6, np.inf)), r"^LinearPosition.jacobian: x has"),
        (lambda: _imm(transition=np.full((3, 3), np.nan)), r"^IMM: transition has non-finite"),
        (lambda: _imm(mu0=[np.nan, 0.5, 0.5]), r"^IMM: mu0 has non-finite"),
        (lambda: _imm(bias_cov=-np.eye(2)), r"^IMM: bias_cov is not positive semi-definite"),
    ],
)
def test_every_filter_entry_point_names_the_bad_argument(call, match):
    _raises(InvalidInputError, match, call)


def test_fim_names_its_bad_argument():
    m = models.cv4(T, 1e-4)
    x0, P0 = np.array([0.0, 10.0, 0.0, 10.0]), np.eye(4) * 100
    uav = np.array([[1000.0, 2000.0], [1050.0, 2000.0]])
    ok = fim.horizon_cost(x0, P0, uav, m.F, m.Q, R, m.pos_index)
    assert np.isfinite(ok)
    bad_uav = uav.copy()
    bad_uav[1, 0] = np.nan
    _raises(
        NonFiniteError,
        r"^horizon_position_information: uav_xy",
        fim.horizon_cost,
        x0,
        P0,
        bad_uav,
        m.F,
        m.Q,
        R,
        m.pos_index,
    )
    _raises(
        NotPositiveDefiniteError,
        r"^covariance_recursion: P0",
        fim.horizon_cost,
        x0,
        -P0,
        uav,
        m.F,
        m.Q,
        R,
        m.pos_index,
    )
    _raises(
        NotPositiveDefiniteError,
        r"R is not positive definite",
        fim.horizon_cost,
        x0,
        P0,
        uav,
        m.F,
        m.Q,
        -R,
        m.pos_index,
    )
    _raises(NotPositiveDefiniteError, r"^criterion: P", fim.criterion, -P0)


def test_attitude_correction_names_its_bad_argument():
    errors = ErrorModel(
        var_rtk=[0.01] * 3, var_target=[1.0, 1e-6, 1e-6], var_platform=[[1.0, 1e-6, 1e-6]], var_att=[1e-4] * 3
    )
    uav, att = np.array([[0.0, 0.0, 1000.0]]), np.zeros((1, 3))
    zp, xp = np.array([[[5000.0, 0.1, -0.2]]]), np.array([[4000.0, 500.0, 0.0]])
    p = pack_params(uav, att, zp, xp, errors, 1.0)
    bad_att = att.copy()
    bad_att[0, 2] = np.nan
    _raises(
        NonFiniteError,
        r"^pack_params: att_nav has non-finite",
        pack_params,
        uav,
        bad_att,
        zp,
        xp,
        errors,
        1.0,
    )
    _raises(
        InvalidInputError, r"^pack_params: weight must be >= 0", pack_params, uav, att, zp, xp, errors, -1.0
    )
    corrector = AttitudeCorrector()
    assert np.isfinite(corrector.correct(p[:, 0]).attitude).all()
    bad = p.copy()
    bad[0, 0] = np.inf
    _raises(
        NonFiniteError, r"^AttitudeCorrector.correct: params has non-finite", corrector.correct, bad[:, 0]
    )
    _raises(NonFiniteError, r"^AttitudeCorrector.correct_many: P has non-finite", corrector.correct_many, bad)
    _raises(InvalidInputError, r"^AttitudeCorrector.correct: params must have", corrector.correct, p[:-1, 0])
    z_t = np.array([[8000.0, 0.3, -0.1]])
    _raises(NonFiniteError, r"^localise: z_target has non-finite", localise, uav, att, z_t * np.nan)
    loc = Localiser()
    assert np.isfinite(loc.localise("corrected", att, p, z_t, errors.var_target).X).all()
    _raises(
        NonFiniteError,
        r"^Localiser.localise: attitude_used",
        loc.localise,
        "corrected",
        bad_att,
        p,
        z_t,
        errors.var_target,
    )


def test_finite_reports_the_values_on_one_line():
    msg = _raises(NonFiniteError, "non-finite", finite, np.full((4, 4), np.nan), "A", "step")
    assert msg.startswith("step: A has non-finite entries: [[nan")
