"""The attitude-correction NLP, posed once per number of platforms (paper eq. 10-12).

    theta_hat = argmin  f(theta; p),
    f = sum_j I_j^T W_j I_j + w (theta - theta*)^T Sigma_theta^-1 (theta - theta*),
    I_j(theta) = X* + M(theta) s(z_cj) - X_cj

over the cooperative platforms j at known positions ``X_cj``; ``X*`` the RTK-measured UAV position,
``theta*`` the navigation attitude, ``s(z)`` the body vector of a spherical observation
(:func:`estimation.frames.spherical_to_cartesian`). The weights ``W_j`` are, with ``weights =
"covariance"`` (the default), ``Sigma_Ij^-1``: ``Sigma_Ij = J_s diag(var_zc) J_s^T + Sigma_rtk``
(``J_s = M(theta*) ds/dz`` at ``z_cj``) is the residual's covariance from the platform observation's
errors and the RTK noise, evaluated at ``theta*`` (so it is a parameter of the problem, not a
function of ``theta``); with ``weights = "paper"`` they are the identity, the paper's unweighted
``sum_j ||I_j||^2`` (eq. 15). ``Sigma_theta`` is the navigation attitude's error covariance, ``w``
the prior weight. A rotation preserves ``|s|``, so with the identity a platform's range error
stays along its line of sight and leaves the attitude alone; an anisotropic ``Sigma_Ij^-1`` trades
part of it for a tilt of the attitude.

Every input is one entry of the flat parameter vector ``p`` (:data:`PARAMETERS`, packed by
:func:`pack_params`), so one symbolic problem serves every call and every solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from estimation.checks import InvalidInputError, finite
from estimation.frames import cartesian_jacobian, rotation, spherical_to_cartesian

#: The parameter vector's entries in order: (name, whether the size is per platform, size).
PARAMETERS = (
    ("uav_pos", False, 3),  # X*, RTK-measured (m)
    ("att_nav", False, 3),  # theta*, navigation attitude (rad)
    ("z_platform", True, 3),  # body spherical observations of the platforms
    ("platform_pos", True, 3),  # X_c, known (m)
    ("var_platform", True, 3),  # variances of the platform observations (m^2, rad^2, rad^2)
    ("var_rtk", False, 3),
    ("var_att", False, 3),  # navigation attitude error variances (rad^2)
    ("weight", False, 1),
)


#: the platform residuals' weights: their inverse covariances, or the paper's identity (eq. 15)
WEIGHTS = ("covariance", "paper")


def parameter_sizes(n_platforms: int) -> list[tuple[str, int]]:
    """``(name, size)`` of each entry of ``p`` for ``n_platforms`` platforms, in order."""
    return [(name, size * n_platforms if per_platform else size) for name, per_platform, size in PARAMETERS]


class CorrectionProblem:
    """The symbolic problem for ``n_platforms`` platforms and its CasADi Functions of ``(theta, p)``.

    Attributes: ``theta`` (3) and ``p`` the symbols, ``q`` the named parts of ``p`` (``slices``
    their positions), ``f`` the
    objective, and the Functions ``residual`` (``r``, ``dr/dtheta``, the weights ``W``),
    ``objective`` (``f``), ``plain`` (the paper's unweighted ``||I||^2`` and its gradient) and
    ``hessians`` (``d^2 f/d theta^2``, ``d^2 f/d theta dp``, for the implicit-function theorem).
    """

    def __init__(self, n_platforms: int = 1, weights: str = "covariance"):
        if int(n_platforms) != n_platforms or n_platforms < 1:
            raise ValueError(f"n_platforms must be an integer >= 1, got {n_platforms!r}")
        if weights not in WEIGHTS:
            raise ValueError(f"weights must be one of {', '.join(WEIGHTS)}, got {weights!r}")
        self.n_platforms = n_p = int(n_platforms)
        self.weights = weights
        sizes = parameter_sizes(n_p)
        self.n_par = sum(s for _, s in sizes)
        self.theta = theta = ca.SX.sym("theta", 3)
        self.p = p = ca.SX.sym("p", self.n_par)
        self.q = q = {}
        self.slices = {}  # name -> slice of p
        k = 0
        for name, size in sizes:
            self.slices[name] = slice(k, k + size)
            q[name] = p[k : k + size]
            k += size
        res, weights = _residuals(theta, q, n_p)
        if self.weights == "paper":
            weights = [ca.SX.eye(3) for _ in res]
        r = ca.vertcat(*res)
        W = ca.diagcat(*weights)
        d = theta - q["att_nav"]
        self.f = f = ca.mtimes(r.T, ca.mtimes(W, r)) + q["weight"] * ca.sum1(d * d / q["var_att"])
        plain = ca.sumsqr(r)
        self.residual = ca.Function("residual", [theta, p], [r, ca.jacobian(r, theta), W])
        self.objective = ca.Function("objective", [theta, p], [f])
        self.plain = ca.Function("plain", [theta, p], [plain, ca.gradient(plain, theta)])
        self.hessians = ca.Function(
            "hessians", [theta, p], [ca.hessian(f, theta)[0], ca.jacobian(ca.gradient(f, theta), p)]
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
        Js = ca.mtimes(M_nav, cartesian_jacobian(z))
        S = ca.mtimes(Js, ca.mtimes(ca.diag(q["var_platform"][3 * j : 3 * j + 3]), Js.T)) + ca.diag(
            q["var_rtk"]
        )
        weights.append(ca.inv(S))
    return res, weights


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
        """From sensor error objects (:class:`estimation.sensors.SensorErrors`)."""
        return ErrorModel(
            var_rtk=np.asarray(rtk_std, dtype=float) ** 2,
            var_target=target.second_moment,
            var_platform=np.stack([p.second_moment for p in platforms]),
            var_att=attitude.second_moment,
        )


def pack_params(uav_pos, att_nav, z_platform, platform_pos, errors: ErrorModel, weight):
    """The parameter columns ``(n_par, K)`` for K calls.

    ``uav_pos``, ``att_nav``: (K, 3); ``z_platform``, ``platform_pos``: (K, n_p, 3).
    """
    step = "pack_params"
    uav_pos = np.atleast_2d(finite(uav_pos, "uav_pos", step))
    K = uav_pos.shape[0]
    if uav_pos.shape != (K, 3):
        raise InvalidInputError(f"{step}: uav_pos must be (K, 3), got {uav_pos.shape}")
    try:
        att_nav = np.broadcast_to(finite(att_nav, "att_nav", step), (K, 3))
        zp = finite(z_platform, "z_platform", step).reshape(K, -1)
        n_p = zp.shape[1] // 3
        Xc = np.broadcast_to(finite(platform_pos, "platform_pos", step).reshape(-1, 3 * n_p), (K, 3 * n_p))
    except ValueError as e:
        if isinstance(e, InvalidInputError):
            raise
        raise InvalidInputError(
            f"{step}: att_nav (K, 3), z_platform and platform_pos (K, n_p, 3) "
            f"do not match uav_pos (K = {K}): {e}"
        ) from None
    if errors.var_platform.shape[0] != n_p:
        raise InvalidInputError(
            f"{step}: errors.var_platform has {errors.var_platform.shape[0]} rows for {n_p} platforms"
        )
    weight = float(finite(weight, "weight", step, ()))
    if weight < 0:
        raise InvalidInputError(f"{step}: weight must be >= 0, got {weight}")
    cols = [
        uav_pos,
        att_nav,
        zp,
        Xc,
        np.broadcast_to(errors.var_platform.reshape(1, -1), (K, 3 * n_p)),
        np.broadcast_to(errors.var_rtk, (K, 3)),
        np.broadcast_to(errors.var_att, (K, 3)),
        np.full((K, 1), weight),
    ]
    return np.ascontiguousarray(np.hstack(cols).T)
