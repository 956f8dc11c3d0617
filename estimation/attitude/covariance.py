"""First-order covariance of a localised target, per method (paper section 3; docs/attitude.md).

The target is localised as ``X_t = X* + M(theta) s(z_t)`` with the attitude each method uses
(:mod:`estimation.attitude.localisation`). Its covariance propagates the remaining errors to first
order: the RTK position ``X*``, the target observation ``z_t`` and, for the navigation method, the
navigation attitude ``theta*``, each as its second moment (random variance plus systematic offset
squared). For the corrected method the errors of ``X*``, ``theta*`` and the platform observations
``z_c`` also act through ``theta_hat(p)``, by the implicit-function theorem at the solution,

    d theta_hat / dp = -(d^2 f / d theta^2)^-1 d^2 f / d theta dp,

so the covariance holds whichever solver found ``theta_hat``. The static method (true attitude) has
no attitude term. Each Function also returns the range/bearing from ``X*`` and its 2x2 covariance,
the local filter's measurement.
"""

from __future__ import annotations

import casadi as ca

from estimation.attitude.problem import CorrectionProblem
from estimation.frames import rotation, spherical_to_cartesian
from estimation.measurement import range_bearing_jacobian_xy

METHODS = ("navigation", "corrected", "static")


def covariance_functions(problem: CorrectionProblem) -> dict[str, ca.Function]:
    """For each of :data:`METHODS` the Function ``(theta, p, z_target, var_target) -> (X_t, cov,
    z_rb, R_rb)``: the localised position (3), its covariance (3x3), range/bearing from ``X*`` (2)
    and its covariance (2x2); and under ``"METHOD/jacobian"`` the same Function with a fifth output
    ``J_rb``, the range/bearing's first-order sensitivity (2, 3 + n_par) to the errors of
    ``(z_target, p)``, so that ``R_rb = J_rb diag(var) J_rb^T`` for their variances ``var``."""
    n_p, p, q = problem.n_platforms, problem.p, problem.q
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
    H, G = problem.hessians(th, p)
    # With w = 0 and one platform H is singular along the line of sight; the same relative damping
    # as the Gauss-Newton steps (a vanishing prior centred at theta*) makes the derivative there 1
    # with respect to theta*, as for the solvers' minimum-norm step, and changes nothing measurable
    # when w > 0.
    eps = 1e-9 * ca.trace(H) / 3
    E_att = ca.DM.zeros(3, p.shape[0])
    E_att[:, problem.slices["att_nav"]] = ca.DM.eye(3)
    dth_dp = -ca.solve(H + eps * ca.DM.eye(3), G - eps * E_att)
    Jp = ca.jacobian(Xt, p) + ca.mtimes(Jth, dth_dp)
    covs["corrected"] = base + ca.mtimes(Jp, ca.mtimes(ca.diag(var_p), Jp.T))
    d = Xt - q["uav_pos"]
    Jrb = range_bearing_jacobian_xy(d[0], d[1])
    zrb = ca.vertcat(ca.sqrt(d[0] * d[0] + d[1] * d[1]), ca.atan2(d[1], d[0]))
    out = {}
    # d(range, bearing)/d(z_target, p): what each input's error does to the local filter's measurement
    Jx_p = ca.jacobian(Xt, p)
    errors = {
        "static": Jx_p,
        "navigation": Jx_p + ca.mtimes(Jth, E_att),
        "corrected": Jp,
    }
    args, names = [th, p, zt, vt], ["theta", "p", "z_target", "var_target"]
    for method, S in covs.items():
        S = 0.5 * (S + S.T)
        R = ca.mtimes(Jrb, ca.mtimes(S[:2, :2], Jrb.T))
        outputs, out_names = [Xt, S, zrb, R], ["X_t", "cov", "z_rb", "R_rb"]
        out[method] = ca.Function(f"localise_{method}", args, outputs, names, out_names)
        # the same outputs and J_rb from one evaluation: the implicit derivative is computed once
        E = ca.mtimes(Jrb, ca.horzcat(Jz, errors[method])[:2, :])
        out[f"{method}/jacobian"] = ca.Function(
            f"localise_{method}_jacobian", args, [*outputs, E], names, [*out_names, "J_rb"]
        )
    return out
