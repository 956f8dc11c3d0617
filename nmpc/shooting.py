"""Multiple-shooting transcription of the planning problem, the sibling of :mod:`nmpc.single_shooting`.

Shared by the ``ipopt`` and ``sqp`` solvers, started from the single-shooting rollout of a plan.

Decision vector ``w``, per free UAV j and stage k = 0..N-1, ``[u~_{j,k} (2), x~_{j,k+1} (5)]``, then the
slacks ``s (N, n_soft)`` of the soft constraints. Everything is scaled to O(1):

* controls in units of their bounds, ``u = [v0, 0] + [dv_max, omega_max] * u~``, box ``u~ in [-1, 1]``;
* states relative to the current state, ``x = ref + S x~`` with ``ref = [x_0, y_0, psi_0, v0, 0]`` and
  ``S = diag(1 km, 1 km, 1 rad, dv_max, omega_max)``;
* dynamics defects ``S^-1 (x_{k+1} - f(x_k, u_k)) = 0`` (equalities);
* soft constraints ``h + s >= 0``, ``s >= 0`` with ``rho sum s`` in the cost;
* objective ``cost_scale * (J - cost_offset)`` with both parameters set per solve (the part of J the
  controls can change is a small fraction of its value; docs/nmpc.md).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from nmpc import uav
from nmpc.problem import POSITION_SCALE, Problem
from nmpc.uav import NU, NX


class MultipleShooting:
    """The NLP ``{x: w, p, f, g}`` with bounds, index maps for shifting, and scaling helpers."""

    def __init__(self, problem: Problem):
        self.problem = problem
        cfg = problem.uav
        N, nf, ns = problem.N, problem.n_free, problem.n_soft_per_step
        self.state_scale = np.array([POSITION_SCALE, POSITION_SCALE, 1.0, cfg.dv_max, cfg.omega_max])
        c, h = cfg.u_center, cfg.u_halfwidth
        S = ca.DM(self.state_scale)
        blocks, defects, positions, controls = [], [], [], []
        self.iu = np.zeros((nf, N, NU), dtype=int)
        self.ix = np.zeros((nf, N, NX), dtype=int)
        self.gd = np.zeros((nf, N, NX), dtype=int)
        nw = ng = 0
        for j in range(nf):
            x0 = problem.p_x_init[j]
            ref = ca.vertcat(x0[0], x0[1], x0[2], cfg.v0, 0.0)
            x_prev = x0
            us_rows, xy_rows = [], []
            for k in range(N):
                us = ca.SX.sym(f"u{j}_{k}", NU)
                xs = ca.SX.sym(f"x{j}_{k + 1}", NX)
                blocks += [us, xs]
                self.iu[j, k] = nw + np.arange(NU)
                self.ix[j, k] = nw + NU + np.arange(NX)
                nw += NU + NX
                u = ca.DM(c) + ca.DM(h) * us
                x = ref + S * xs
                defects.append((x - uav.step(x_prev, u, cfg)) / S)
                self.gd[j, k] = ng + np.arange(NX)
                ng += NX
                x_prev = x
                us_rows.append(u.T)
                xy_rows.append(ca.horzcat(x[0], x[1]))
            controls.append(ca.vertcat(*us_rows))
            positions.append(ca.vertcat(*xy_rows))
        self.positions, self.controls = positions, controls
        J_info, J_effort, soft = problem.objective(positions, controls)
        self.J_effort = J_effort
        slack = ca.SX.sym("s", N, ns) if ns else ca.SX(N, 0)
        self.is_ = nw + np.arange(N * ns).reshape(ns, N).T if ns else np.zeros((N, 0), dtype=int)
        self.gs = ng + np.arange(N * ns).reshape(ns, N).T if ns else np.zeros((N, 0), dtype=int)
        J = J_info + J_effort
        if ns:
            J = J + problem.config.soft_weight * ca.sum1(ca.sum2(slack))
        w = ca.vertcat(*blocks, ca.vec(slack))
        g = ca.vertcat(*defects, ca.vec(soft + slack))
        self._finalise(w, g, J, ca.vec(soft))

    def _finalise(self, w, g, J, soft):
        """The NLP, its bounds and the evaluation functions, from the decision vector ``w``, the
        constraints ``g``, the cost ``J`` and the soft residuals ``soft`` (in the order of :attr:`is_`
        read column by column), once :attr:`iu`, :attr:`is_`, :attr:`gd` and :attr:`gs` are set."""
        problem = self.problem
        self.nw, self.ng = w.shape[0], g.shape[0]
        self.w, self.g = w, g
        self.J = J
        self.nlp = {"x": w, "p": problem.p, "f": problem.p_cost_scale * (J - problem.p_cost_offset), "g": g}
        self.lbx = np.full(self.nw, -np.inf)
        self.ubx = np.full(self.nw, np.inf)
        self.lbx[self.iu.ravel()] = -1.0
        self.ubx[self.iu.ravel()] = 1.0
        self.lbx[self.is_.ravel()] = 0.0
        self.lbg = np.zeros(self.ng)
        self.ubg = np.zeros(self.ng)
        self.ubg[self.gs.ravel()] = np.inf
        self.equality = np.ones(self.ng, dtype=bool)
        self.equality[self.gs.ravel()] = False
        self.soft_function = ca.Function("soft", [w, problem.p], [soft]) if soft.numel() else None
        self.constraint_function = ca.Function("constraints", [w, problem.p], [g])
        lam_g = ca.SX.sym("lam_g", self.ng)
        grad_lag = ca.gradient(self.nlp["f"] + ca.dot(lam_g, g), w)
        self.lagrangian_gradient = ca.Function("grad_lag", [w, problem.p, lam_g], [grad_lag])

    def initial_guess(self, plan, states, p) -> np.ndarray:
        """``w`` for a free-UAV plan ``(n_free, N, 2)`` in the box and its rollout ``states``
        ``(n_free, N + 1, 5)`` from the current states (:meth:`nmpc.single_shooting.SingleShooting.states`),
        with the smallest feasible slacks."""
        cfg = self.problem.uav
        x0, xs = states[:, 0, :], states[:, 1:, :]
        ref = np.column_stack([x0[:, 0], x0[:, 1], x0[:, 2], np.full(len(x0), cfg.v0), np.zeros(len(x0))])
        w = np.zeros(self.nw)
        w[self.iu] = (plan - cfg.u_center) / cfg.u_halfwidth
        w[self.ix] = (xs - ref[:, None, :]) / self.state_scale
        if self.soft_function is not None:
            h = np.asarray(self.soft_function(w, p)).ravel()
            w[self.is_.T.ravel()] = np.maximum(0.0, -h)
        return w

    def plan_from(self, w) -> np.ndarray:
        """Physical controls ``(n_free, N, 2)`` of a decision vector, projected onto the box."""
        cfg = self.problem.uav
        w = np.asarray(w, dtype=float).ravel()
        return uav.clip_controls(cfg.u_center + cfg.u_halfwidth * w[self.iu], cfg)

    def violation(self, w, p) -> float:
        """Largest violation at ``w``: dynamics defects and soft-constraint rows below zero (scaled)
        and the control box (in bound units)."""
        w = np.asarray(w, dtype=float).ravel()
        g = np.asarray(self.constraint_function(w, p)).ravel()
        v = max(
            float(np.max(np.abs(g[self.gd]), initial=0.0)),
            float(np.max(-g[self.gs], initial=0.0)),
            float(np.max(np.abs(w[self.iu]) - 1.0, initial=0.0)),
        )
        return v if np.isfinite(v) else float("inf")

    def stationarity(self, w, p, lam_x, lam_g) -> float:
        """``|grad f + J_g' lam_g + lam_x|_inf`` of the scaled NLP (the dual infeasibility)."""
        r = np.asarray(self.lagrangian_gradient(w, p, lam_g)).ravel() + np.asarray(lam_x).ravel()
        v = float(np.max(np.abs(r), initial=0.0))
        return v if np.isfinite(v) else float("inf")

    def shift(self, lam_x, lam_g, steps: int):
        """Multipliers shifted along the stage axis by ``steps`` (the last stage repeated)."""
        N = self.problem.N
        k = np.minimum(np.arange(N) + steps, N - 1)
        lx, lg = np.array(lam_x, dtype=float).ravel(), np.array(lam_g, dtype=float).ravel()
        out_x, out_g = lx.copy(), lg.copy()
        for idx in (self.iu, self.ix):
            out_x[idx] = lx[idx[:, k, :]]
        out_x[self.is_] = lx[self.is_[k, :]]
        out_g[self.gd] = lg[self.gd[:, k, :]]
        out_g[self.gs] = lg[self.gs[k, :]]
        return out_x, out_g


def transcription(problem: Problem) -> MultipleShooting:
    """The constrained solvers' NLP for ``problem``: lifted (:class:`nmpc.lifted.LiftedShooting`) or
    condensed multiple shooting, as the problem's configuration resolves ``transcription``."""
    if problem.lifted:
        from nmpc.lifted import LiftedShooting  # the lifted module builds on this one

        return LiftedShooting(problem)
    return MultipleShooting(problem)
