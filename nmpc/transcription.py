"""What the two constrained transcriptions share: the NLP ``{x: w, p, f, g}`` with its bounds, the
evaluation functions, and the reading of a decision vector (:class:`Transcription`).

:class:`nmpc.shooting.MultipleShooting` (condensed: the UAV states are variables, the covariances
follow from them) and :class:`nmpc.lifted.LiftedShooting` (the covariances are stage variables too)
are its two siblings; each builds its decision vector ``w``, constraints ``g`` and cost ``J``, sets
the index maps and calls :meth:`Transcription._finalise`. The factory that picks one for a problem,
:func:`nmpc.solvers._common.transcription`, sits above both.

Index maps (arrays of indices into ``w`` or ``g``): ``iu (n_free, N, 2)`` the scaled controls,
``ix (n_free, N, 5)`` the scaled states, ``is_ (N, n_soft)`` the slacks, ``gd`` the dynamics defects
(and, lifted, the covariance defects), ``gs (N, n_soft)`` the soft rows.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from nmpc import uav
from nmpc.problem import POSITION_SCALE, Problem


class Transcription:
    """The shared part of a constrained transcription of ``problem`` (see the module docstring)."""

    def __init__(self, problem: Problem):
        self.problem = problem
        cfg = problem.uav
        self.state_scale = np.array([POSITION_SCALE, POSITION_SCALE, 1.0, cfg.dv_max, cfg.omega_max])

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

    def _uav_guess(self, plan, states) -> np.ndarray:
        """``w`` with the scaled controls of ``plan`` and states of ``states`` set, the rest zero."""
        cfg = self.problem.uav
        x0, xs = states[:, 0, :], states[:, 1:, :]
        ref = np.column_stack([x0[:, 0], x0[:, 1], x0[:, 2], np.full(len(x0), cfg.v0), np.zeros(len(x0))])
        w = np.zeros(self.nw)
        w[self.iu] = (plan - cfg.u_center) / cfg.u_halfwidth
        w[self.ix] = (xs - ref[:, None, :]) / self.state_scale
        return w

    def _feasible_slacks(self, w, p) -> np.ndarray:
        """``w`` with the smallest slacks that make the soft rows feasible."""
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
        """Largest violation at ``w``: equality defects and soft-constraint rows below zero (scaled)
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

    def initial_guess(self, plan, states, p) -> np.ndarray:  # pragma: no cover - each sibling's own
        raise NotImplementedError

    def shift(self, lam_x, lam_g, steps: int):  # pragma: no cover - each sibling's own
        raise NotImplementedError
