"""Attitude correction from cooperative platforms and target localisation (SPEC section 2; paper section 3).

Per UAV and time step, with ``X*`` the RTK-measured UAV position, ``theta*`` the navigation attitude,
``s(z)`` the body vector of a spherical observation ``z`` (:func:`estimation.frames.spherical_to_cartesian`):

* **navigation** ``X_t = X* + M(theta*) s(z_t)``;
* **static** ``X_t = X* + M(theta) s(z_t)`` with the true attitude (a simulation-only reference);
* **corrected** ``X_t = X* + M(theta_hat) s(z_t)`` with

      theta_hat = argmin  sum_j I_j^T Sigma_Ij^-1 I_j + w (theta - theta*)^T Sigma_theta^-1 (theta - theta*),
      I_j(theta) = X* + M(theta) s(z_cj) - X_cj                                   (paper eq. 10-12)

  over the cooperative platforms j at known positions ``X_cj``. ``Sigma_Ij = J_s diag(var_zc) J_s^T
  + Sigma_rtk`` (``J_s = M(theta*) ds/dz`` at ``z_cj``) is the residual's covariance from the
  platform observation's random error and the RTK noise; ``Sigma_theta`` the navigation attitude's
  error covariance; ``w`` the prior weight.

**Rank deficiency.** With one platform, a rotation about the line of sight to it leaves ``I``
unchanged: three residuals, rank two. The prior fixes that direction; with ``w -> 0`` the solution
tends to the minimum-(prior-)norm step from ``theta*``, which is what the paper's gradient descent
from ``theta*`` does implicitly. A full-strength prior (w = 1) also pulls the observable directions
towards ``theta*`` and so stops the attitude from absorbing the platform sensor's systematic error;
absorbing it is what lets the correction beat the static method when the platform and target
observations share a bias. The default is therefore a weak prior (``w = 1e-6``).

The problem is posed once as a parametric CasADi NLP and solved per call by a selectable solver:

* ``"gauss-newton"`` (default, the Monte-Carlo path): a fixed number of damped Gauss-Newton steps
  from ``theta*``, unrolled into one CasADi Function (and mapped over time steps for whole runs);
* ``"ipopt"``: the reference, ``nlpsol("ipopt")``;
* ``"sqp"``: ``nlpsol("sqpmethod")`` with the ``qrqp`` QP solver;
* ``"gradient"``: the paper's baseline, steepest descent on the unweighted ``||I(theta)||`` from
  ``theta*`` with a normalised step that is reduced when the cost does not fall (no prior).

**Covariance of the localised target** (first-order propagation of the remaining errors): the
inputs ``X*`` (RTK), ``z_t`` and ``z_c`` (random and systematic errors, as variances), and
``theta*`` (navigation error) are propagated through ``X_t``; for the corrected method through
``theta_hat`` by the implicit-function theorem at the solution,
``d theta_hat / dp = -(d^2 f / d theta^2)^-1 d^2 f / d theta dp``, whichever solver found it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Annotated, Literal

import casadi as ca
import numpy as np
from pydantic import Field

from estimation._config import Config, PositiveFloat
from estimation.frames import rotation, spherical_to_cartesian

SOLVERS = ("gauss-newton", "ipopt", "sqp", "gradient")
METHODS = ("navigation", "corrected", "static")


class CorrectionConfig(Config):
    """How the attitude correction is solved (the number of platforms is the problem's, not a setting)."""

    solver: Literal[SOLVERS] = "gauss-newton"
    """``gauss-newton`` (fixed damped steps, the fast path), ``ipopt`` (the reference), ``sqp``
    (sqpmethod + qrqp) or ``gradient`` (the paper's steepest descent, no prior)."""
    prior_weight: Annotated[float, Field(ge=0.0, le=1e6)] = 1e-6
    """Weight w of the navigation-attitude prior (0: the paper's unregularised problem)."""
    iterations: Annotated[int, Field(ge=1, le=50)] = 6
    """Gauss-Newton steps."""
    gd_step: PositiveFloat = 1e-3
    """Gradient baseline: initial step (rad)."""
    gd_shrink: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.5
    """Gradient baseline: step reduction factor when the cost does not fall."""
    gd_tol: PositiveFloat = 1e-12
    """Gradient baseline: stop when the step is below this (rad)."""
    gd_max_iter: Annotated[int, Field(ge=0)] = 2000
    """Gradient baseline: iteration cap."""
    tol: PositiveFloat = 1e-8
    """IPOPT / SQP tolerance on the (whitened, O(1)) objective's optimality."""


@dataclass(frozen=True)
class Correction:
    """One correction: attitude (3,), the objective at it, iterations, solver status, wall time (s)."""

    attitude: np.ndarray
    cost: float
    iterations: int
    status: str
    wall_time: float


# ---- the symbolic problem -------------------------------------------------------------------------
def _param_layout(n_p):
    """Names and sizes of the parameter vector p (one column per call)."""
    return [
        ("uav_pos", 3),  # X*, RTK-measured (m)
        ("att_nav", 3),  # theta*, navigation attitude (rad)
        ("z_platform", 3 * n_p),  # body spherical observations of the platforms
        ("platform_pos", 3 * n_p),  # X_c, known (m)
        ("var_platform", 3 * n_p),  # variances of the platform observations (m^2, rad^2, rad^2)
        ("var_rtk", 3),
        ("var_att", 3),  # navigation attitude error variances (rad^2)
        ("weight", 1),
    ]


def _split(p, n_p):
    out, k = {}, 0
    for name, size in _param_layout(n_p):
        out[name] = p[k : k + size]
        k += size
    return out


def _sph_jacobian_sym(z):
    r, b, e = z[0], z[1], z[2]
    cb, sb, ce, se = ca.cos(b), ca.sin(b), ca.cos(e), ca.sin(e)
    return ca.vertcat(
        ca.horzcat(cb * ce, -r * sb * ce, -r * cb * se),
        ca.horzcat(sb * ce, r * cb * ce, -r * sb * se),
        ca.horzcat(se, 0, r * ce),
    )


def _residuals(theta, q, n_p):
    """Platform residuals I_j(theta) and their weights Sigma_Ij^-1 (weights use theta*, not theta)."""
    M = rotation(theta)
    M_nav = rotation(q["att_nav"])
    res, weights = [], []
    for j in range(n_p):
        z = q["z_platform"][3 * j : 3 * j + 3]
        Xc = q["platform_pos"][3 * j : 3 * j + 3]
        res.append(q["uav_pos"] + ca.mtimes(M, spherical_to_cartesian(z)) - Xc)
        Js = ca.mtimes(M_nav, _sph_jacobian_sym(z))
        S = ca.mtimes(Js, ca.mtimes(ca.diag(q["var_platform"][3 * j : 3 * j + 3]), Js.T)) + ca.diag(
            q["var_rtk"]
        )
        weights.append(ca.inv(S))
    return res, weights


def _objective(theta, q, n_p):
    res, weights = _residuals(theta, q, n_p)
    f = 0
    for r, W in zip(res, weights, strict=True):
        f += ca.mtimes(r.T, ca.mtimes(W, r))
    d = theta - q["att_nav"]
    return f + q["weight"] * ca.sum1(d * d / q["var_att"])


@lru_cache(maxsize=16)
def _problem(n_p):
    """The symbolic problem for ``n_p`` platforms: Functions of (theta, p), built once per process."""
    n_par = sum(s for _, s in _param_layout(n_p))
    theta = ca.SX.sym("theta", 3)
    p = ca.SX.sym("p", n_par)
    q = _split(p, n_p)
    res, weights = _residuals(theta, q, n_p)
    r = ca.vertcat(*res)
    W = ca.diagcat(*weights)
    d = theta - q["att_nav"]
    f = ca.mtimes(r.T, ca.mtimes(W, r)) + q["weight"] * ca.sum1(d * d / q["var_att"])
    plain = ca.sumsqr(r)  # the paper's unweighted ||I||^2
    return {
        "theta": theta,
        "p": p,
        "q": q,
        "f": f,
        "residual": ca.Function("residual", [theta, p], [r, ca.jacobian(r, theta), W]),
        "objective": ca.Function("objective", [theta, p], [f]),
        "plain": ca.Function("plain", [theta, p], [plain, ca.gradient(plain, theta)]),
        "hessians": ca.Function(
            "hessians", [theta, p], [ca.hessian(f, theta)[0], ca.jacobian(ca.gradient(f, theta), p)]
        ),
    }


@lru_cache(maxsize=16)
def _gauss_newton_function(n_p, iterations):
    """theta_hat(p): ``iterations`` damped Gauss-Newton steps from theta*, unrolled into one Function."""
    pr = _problem(n_p)
    p, q = pr["p"], pr["q"]
    prior = q["weight"] / q["var_att"]
    th = q["att_nav"]
    for _ in range(iterations):
        r, J, W = pr["residual"](th, p)
        A = ca.mtimes(J.T, ca.mtimes(W, J)) + ca.diag(prior)
        g = ca.mtimes(J.T, ca.mtimes(W, r)) + prior * (th - q["att_nav"])
        # a relative damping of 1e-12 keeps the step defined when w = 0 (rank-2 A with one platform)
        # and makes it the minimum-norm step there
        A = A + 1e-12 * ca.trace(A) / 3 * ca.SX.eye(3)
        th = th - ca.solve(A, g)
    return ca.Function("attitude_gauss_newton", [p], [th, pr["objective"](th, p)], ["p"], ["theta", "f"])


# ---- numeric interface ----------------------------------------------------------------------------
@dataclass(frozen=True)
class ErrorModel:
    """Second moments (variance = random std^2 + systematic^2) of the errors, per channel.

    ``var_rtk`` (3,) m^2; ``var_target`` (3,) and ``var_platform`` (n_p, 3) for (r, beta, eps) in
    m^2, rad^2, rad^2; ``var_att`` (3,) rad^2 for (yaw, pitch, roll).
    """

    var_rtk: np.ndarray
    var_target: np.ndarray
    var_platform: np.ndarray
    var_att: np.ndarray

    def __post_init__(self):
        for name in ("var_rtk", "var_target", "var_att"):
            v = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (3,)).copy()
            if not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
            object.__setattr__(self, name, v)
        vp = np.atleast_2d(np.asarray(self.var_platform, dtype=float))
        if vp.shape[-1] != 3 or not np.all(np.isfinite(vp)) or np.any(vp <= 0):
            raise ValueError(f"var_platform must be (n_platforms, 3), finite and > 0, got {vp}")
        object.__setattr__(self, "var_platform", vp)

    @staticmethod
    def from_errors(rtk_std, target, platforms, attitude):
        """From sensor error objects (estimation.sensors.SphericalErrors / AttitudeErrors)."""
        sq = lambda e: np.asarray(e.random_std) ** 2 + np.asarray(e.systematic) ** 2  # noqa: E731
        return ErrorModel(
            var_rtk=np.asarray(rtk_std, dtype=float) ** 2,
            var_target=sq(target),
            var_platform=np.stack([sq(p) for p in platforms]),
            var_att=sq(attitude),
        )


def pack_params(uav_pos, att_nav, z_platform, platform_pos, errors: ErrorModel, weight):
    """The NLP parameter columns ``(n_par, K)`` for K calls.

    ``uav_pos``, ``att_nav``: (K, 3); ``z_platform``, ``platform_pos``: (K, n_p, 3).
    """
    uav_pos = np.atleast_2d(np.asarray(uav_pos, dtype=float))
    K = uav_pos.shape[0]
    att_nav = np.broadcast_to(np.asarray(att_nav, dtype=float), (K, 3))
    zp = np.asarray(z_platform, dtype=float).reshape(K, -1)
    n_p = zp.shape[1] // 3
    Xc = np.broadcast_to(np.asarray(platform_pos, dtype=float).reshape(-1, 3 * n_p), (K, 3 * n_p))
    if errors.var_platform.shape[0] != n_p:
        raise ValueError(f"errors.var_platform has {errors.var_platform.shape[0]} rows for {n_p} platforms")
    cols = [
        uav_pos,
        att_nav,
        zp,
        Xc,
        np.broadcast_to(errors.var_platform.reshape(1, -1), (K, 3 * n_p)),
        np.broadcast_to(errors.var_rtk, (K, 3)),
        np.broadcast_to(errors.var_att, (K, 3)),
        np.full((K, 1), float(weight)),
    ]
    return np.ascontiguousarray(np.hstack(cols).T)


class AttitudeCorrector:
    """The attitude-correction NLP for a number of platforms, built once and solved per call."""

    def __init__(self, config: CorrectionConfig | None = None, n_platforms: int = 1):
        if int(n_platforms) != n_platforms or n_platforms < 1:
            raise ValueError(f"n_platforms must be an integer >= 1, got {n_platforms!r}")
        self.config = config = CorrectionConfig() if config is None else config
        self.n_platforms = n_p = int(n_platforms)
        self._problem = _problem(n_p)
        self._mapped = {}
        if config.solver == "gauss-newton":
            self._gn = _gauss_newton_function(n_p, config.iterations)
            # CasADi's buffer interface: bound numpy arrays, ~5 us a call instead of ~25 us
            self._buf, self._trigger = self._gn.buffer()
            self._arg = np.zeros(self._gn.size1_in(0))
            self._theta = np.zeros(3)
            self._cost = np.zeros(1)
            self._buf.set_arg(0, memoryview(self._arg))
            self._buf.set_res(0, memoryview(self._theta))
            self._buf.set_res(1, memoryview(self._cost))
        elif config.solver in ("ipopt", "sqp"):
            pr = self._problem
            nlp = {"x": pr["theta"], "p": pr["p"], "f": pr["f"]}
            if config.solver == "ipopt":
                opts = {
                    "ipopt.print_level": 0,
                    "print_time": False,
                    "ipopt.sb": "yes",
                    "ipopt.tol": config.tol * 1e-2,
                    "ipopt.max_iter": 200,
                }
                self._nlp = ca.nlpsol("attitude_ipopt", "ipopt", nlp, opts)
            else:
                opts = {
                    "qpsol": "qrqp",
                    "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
                    "print_header": False,
                    "print_iteration": False,
                    "print_status": False,
                    "print_time": False,
                    "max_iter": 50,
                    "tol_du": config.tol,
                    "tol_pr": config.tol,
                    "error_on_fail": False,
                }
                self._nlp = ca.nlpsol("attitude_sqp", "sqpmethod", nlp, opts)

    # one call ----------------------------------------------------------------------------------
    def correct(self, params) -> Correction:
        """Solve for one parameter column ``params (n_par,)`` (see :func:`pack_params`)."""
        p = np.asarray(params, dtype=float).reshape(-1)
        theta0 = p[3:6]
        t0 = time.perf_counter()
        solver = self.config.solver
        if solver == "gauss-newton":
            self._arg[:] = p
            self._trigger()
            th, f, it, status = (
                self._theta.copy(),
                float(self._cost[0]),
                self.config.iterations,
                "fixed_steps",
            )
        elif solver in ("ipopt", "sqp"):
            sol = self._nlp(x0=theta0, p=p)
            stats = self._nlp.stats()
            th, f = np.array(sol["x"]).ravel(), float(sol["f"])
            it, status = int(stats.get("iter_count", -1)), str(stats.get("return_status", ""))
        else:
            th, f, it, status = self._gradient_descent(theta0, p)
        return Correction(th, f, it, status, time.perf_counter() - t0)

    def _gradient_descent(self, theta0, p):
        """The paper's baseline: steepest descent on ||I(theta)|| from theta*, normalised steps."""
        c = self.config
        plain = self._problem["plain"]
        th = theta0.copy()
        f2, g = plain(th, p)
        f = float(np.sqrt(float(f2)))
        g = np.array(g).ravel()
        step, it = c.gd_step, 0
        while step >= c.gd_tol and it < c.gd_max_iter:
            it += 1
            gn = np.linalg.norm(g)
            if gn == 0:
                break
            trial = th - step * g / gn
            f2t, gt = plain(trial, p)
            ft = float(np.sqrt(float(f2t)))
            if ft < f:
                th, f, g = trial, ft, np.array(gt).ravel()
            else:
                step *= c.gd_shrink
        status = "converged" if step < c.gd_tol else "max_iter"
        return th, float(self._problem["objective"](th, p)), it, status

    # many calls --------------------------------------------------------------------------------
    def correct_many(self, P):
        """Attitudes ``(K, 3)`` for parameter columns ``P (n_par, K)``; one mapped call on the fast path."""
        P = np.asarray(P, dtype=float)
        K = P.shape[1]
        if self.config.solver == "gauss-newton":
            if K not in self._mapped:
                self._mapped[K] = self._gn.map(K)
            return np.array(self._mapped[K](P)[0]).T
        return np.stack([self.correct(P[:, k]).attitude for k in range(K)])


# ---- localisation and its covariance ----------------------------------------------------------------
def localise(uav_pos, attitude, z_target):
    """``X_t = X* + M(theta) s(z_t)`` for ``(K, 3)`` arrays (any of the three methods)."""
    M = rotation(np.asarray(attitude, dtype=float))
    s = spherical_to_cartesian(np.asarray(z_target, dtype=float))
    return np.asarray(uav_pos, dtype=float) + np.einsum("...ij,...j->...i", M, s)


@lru_cache(maxsize=16)
def _covariance_functions(n_p):
    """Symbolic first-order covariances of X_t and of its range/bearing from X*, per method."""
    pr = _problem(n_p)
    p, q = pr["p"], pr["q"]
    th = ca.SX.sym("theta_used", 3)
    zt = ca.SX.sym("z_target", 3)
    vt = ca.SX.sym("var_target", 3)
    Xt = q["uav_pos"] + ca.mtimes(rotation(th), spherical_to_cartesian(zt))
    # variances of the entries of p that carry errors (the rest are exact)
    var_p = ca.vertcat(
        q["var_rtk"],
        q["var_att"],
        q["var_platform"],
        ca.DM.zeros(3 * n_p),
        ca.DM.zeros(3 * n_p),
        ca.DM.zeros(6),
        0,
    )
    Jz = ca.jacobian(Xt, zt)
    base = ca.mtimes(Jz, ca.mtimes(ca.diag(vt), Jz.T))
    Jx = ca.jacobian(Xt, q["uav_pos"])
    Jth = ca.jacobian(Xt, th)
    rtk = ca.mtimes(Jx, ca.mtimes(ca.diag(q["var_rtk"]), Jx.T))
    covs = {
        "static": base + rtk,
        "navigation": base + rtk + ca.mtimes(Jth, ca.mtimes(ca.diag(q["var_att"]), Jth.T)),
    }
    H, G = pr["hessians"](th, p)
    # implicit-function theorem at the solution. With w = 0 and one platform H is singular along
    # the line of sight; the same relative damping as the Gauss-Newton steps (a vanishing prior
    # centred at theta*) makes the derivative there 1 with respect to theta*, as for the solvers'
    # minimum-norm step, and changes nothing measurable when w > 0.
    eps = 1e-9 * ca.trace(H) / 3
    E_att = ca.DM.zeros(3, p.shape[0])
    E_att[:, 3:6] = ca.DM.eye(3)
    dth_dp = -ca.solve(H + eps * ca.DM.eye(3), G - eps * E_att)
    Jp = ca.jacobian(Xt, p) + ca.mtimes(Jth, dth_dp)
    covs["corrected"] = base + ca.mtimes(Jp, ca.mtimes(ca.diag(var_p), Jp.T))
    d = Xt - q["uav_pos"]
    rho2 = d[0] ** 2 + d[1] ** 2
    Jrb = ca.vertcat(ca.horzcat(d[0], d[1]) / ca.sqrt(rho2), ca.horzcat(-d[1], d[0]) / rho2)
    zrb = ca.vertcat(ca.sqrt(rho2), ca.atan2(d[1], d[0]))
    out = {}
    for method, S in covs.items():
        S = 0.5 * (S + S.T)
        R = ca.mtimes(Jrb, ca.mtimes(S[:2, :2], Jrb.T))
        out[method] = ca.Function(
            f"localise_{method}",
            [th, p, zt, vt],
            [Xt, S, zrb, R],
            ["theta", "p", "z_target", "var_target"],
            ["X_t", "cov", "z_rb", "R_rb"],
        )
    return out


@dataclass(frozen=True)
class Localisation:
    """Localised target positions ``X (K, 3)`` and covariances ``cov (K, 3, 3)``, and the local
    filter's measurement: range/bearing from the UAV's measured position ``z (K, 2)``, ``R (K, 2, 2)``."""

    X: np.ndarray
    cov: np.ndarray
    z: np.ndarray
    R: np.ndarray


_MAPPED_COV: dict = {}


def localise_with_covariance(method, attitude_used, P, z_target, var_target, n_platforms=1):
    """Localise K observations with the attitude each method uses, with first-order covariances.

    ``attitude_used`` (K, 3): theta* (navigation), the true attitude (static) or theta_hat
    (corrected); ``P`` (n_par, K) from :func:`pack_params`; ``z_target`` (K, 3); ``var_target``
    (3,) or one row per call (K, 3).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    z_target = np.asarray(z_target, dtype=float)
    K = z_target.shape[0]
    key = (method, n_platforms, K)
    f = _MAPPED_COV.get(key)
    if f is None:
        f = _MAPPED_COV[key] = _covariance_functions(n_platforms)[method].map(K)
    vt = np.asarray(var_target, dtype=float)
    vt = np.broadcast_to(vt.T if vt.ndim == 2 else vt.reshape(3, 1), (3, K))
    X, S, z, R = f(np.asarray(attitude_used, dtype=float).T, P, z_target.T, vt)
    X = np.array(X).T
    S = np.array(S).reshape(3, K, 3).transpose(1, 0, 2)
    z = np.array(z).T
    R = np.array(R).reshape(2, K, 2).transpose(1, 0, 2)
    return Localisation(X, S, z, R)
