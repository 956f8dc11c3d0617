"""Multiple-shooting transcription of the planning problem (condensed: the covariances follow from
the UAV states), a :class:`nmpc.transcription.Transcription` beside :mod:`nmpc.lifted`.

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
from nmpc.problem import Problem
from nmpc.transcription import Transcription
from nmpc.uav import NU, NX


class MultipleShooting(Transcription):
    """The NLP ``{x: w, p, f, g}`` with bounds, index maps for shifting, and scaling helpers."""

    def __init__(self, problem: Problem):
        super().__init__(problem)
        cfg = problem.uav
        N, nf, ns = problem.N, problem.n_free, problem.n_soft_per_step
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

    def initial_guess(self, plan, states, p) -> np.ndarray:
        """``w`` for a free-UAV plan ``(n_free, N, 2)`` in the box and its rollout ``states``
        ``(n_free, N + 1, 5)`` from the current states (:meth:`nmpc.single_shooting.SingleShooting.states`),
        with the smallest feasible slacks."""
        return self._feasible_slacks(self._uav_guess(plan, states), p)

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
