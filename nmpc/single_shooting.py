"""Single-shooting transcription of the planning problem, the sibling of :mod:`nmpc.shooting`.

The decision is the free UAVs' physical controls ``U``, flattened from ``(n_free, N_p, 2)``; the states
are not variables but the rollout ``x_{k+1} = f(x_k, u_k)`` (:func:`nmpc.uav.rollout`) from the current
states, so every ``U`` is a dynamically consistent plan. The soft constraints enter in their hinge form:

    J(U) = J_info(p_1..p_N) + J_effort(U) + rho sum max(0, -h(p_1..p_N))

with ``p_m`` the planned positions and ``J_info``, ``J_effort``, ``h`` of
:meth:`nmpc.problem.Problem.objective` (multiple shooting, :mod:`nmpc.shooting`, poses the same soft
terms with L1 slacks instead). This ``J`` is the problem cost every solver reports
(:attr:`SingleShooting.cost_function`), the cost the gradient solvers minimise, and its rollout of a
plan is the start of a multiple-shooting solve.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from nmpc import uav
from nmpc.problem import Problem
from nmpc.uav import NU, NX


class SingleShooting:
    """The single-shooting functions of a :class:`~nmpc.problem.Problem`, shared by every solver.

    Built at construction (so that no CasADi function is ever built inside a solve):
    :attr:`cost_function` ``(U, p) -> J``, :attr:`cost_gradient` ``(U, p) -> (J, dJ/dU)`` (reverse
    AD) and :attr:`rollout_function` ``(U, p) -> X``, the free UAVs' states ``x_0..x_N`` as a
    ``5 x n_free (N + 1)`` matrix; the pieces of the costate recursion (:attr:`position_cost_gradient`,
    :attr:`effort_gradient`) on first use.
    """

    def __init__(self, problem: Problem):
        self.problem = problem
        N = problem.N
        U = ca.SX.sym("U", problem.n_free * N * NU)
        controls, positions, states = [], [], []
        for j in range(problem.n_free):
            Uj = ca.reshape(U[j * N * NU : (j + 1) * N * NU], NU, N).T  # N x 2, row k = u_k
            xs = uav.rollout(problem.p_x_init[j], Uj, problem.uav)
            controls.append(Uj)
            states.append(xs)
            positions.append(ca.horzcat(*[ca.vertcat(x[0], x[1]) for x in xs[1:]]).T)
        self.U, self.controls = U, controls
        p = problem.p
        J = self._cost(positions, controls)
        self.cost_function = ca.Function("plan_cost", [U, p], [J], ["U", "p"], ["J"])
        g = ca.gradient(J, U)
        self.cost_gradient = ca.Function("plan_cost_grad", [U, p], [J, g], ["U", "p"], ["J", "g"])
        X = ca.horzcat(*[ca.horzcat(*xs) for xs in states])
        self.rollout_function = ca.Function("plan_rollout", [U, p], [X], ["U", "p"], ["X"])

    def hinge(self, soft):
        """``rho sum max(0, -h)`` of soft-constraint residuals ``h`` (0.0 without any)."""
        if soft.numel() == 0:
            return 0.0
        return self.problem.config.soft_weight * ca.sum1(ca.sum2(ca.fmax(0.0, -soft)))

    def _cost(self, positions, controls):
        J_info, J_effort, soft = self.problem.objective(positions, controls)
        return J_info + J_effort + self.hinge(soft)

    @cached_property
    def position_cost_gradient(self) -> ca.Function:
        """``(xy (N x 2 n_free), p) -> (J_pos, dJ_pos/dxy)`` for the position-dependent terms.

        ``J_pos`` = information criterion + soft hinges as a function of the free UAVs' planned
        positions alone (the "stage" derivatives that drive the costate recursion).
        """
        pb = self.problem
        xy = ca.SX.sym("xy", pb.N, 2 * pb.n_free)
        positions = [xy[:, 2 * j : 2 * j + 2] for j in range(pb.n_free)]
        J_info, _, soft = pb.objective(positions, [])
        J = J_info + self.hinge(soft)
        return ca.Function("position_cost", [xy, pb.p], [J, ca.gradient(J, xy)], ["xy", "p"], ["J", "g"])

    @cached_property
    def effort_gradient(self) -> ca.Function:
        """``(U, p) -> (J_effort, dJ_effort/dU)`` (zero when both weights are zero)."""
        U, J = self.U, ca.SX(self.problem.effort(self.controls))
        return ca.Function("effort", [U, self.problem.p], [J, ca.gradient(J, U)], ["U", "p"], ["J", "g"])

    def cost(self, plan, p) -> float:
        """Problem cost of a free-UAV plan ``(n_free, N, 2)`` (NaN if not finite)."""
        J = float(self.cost_function(np.asarray(plan, dtype=float).ravel(), p))
        return J if np.isfinite(J) else float("nan")

    def states(self, plan, p) -> np.ndarray:
        """Rollout ``(n_free, N + 1, 5)`` of a free-UAV plan from the current states."""
        pb = self.problem
        X = np.asarray(self.rollout_function(np.asarray(plan, dtype=float).ravel(), p))
        return X.T.reshape(pb.n_free, pb.N + 1, NX)

    def scaling(self, plan, p, floor=1e-12):
        """``(J, scale)`` at a plan: its cost and ``1 / |dJ/du~|_inf`` (gradient w.r.t. the controls in
        units of their bounds), so that the scaled objective ``scale * (J - J(plan))`` changes by
        O(1) over the box. ``floor`` guards a vanishing gradient."""
        pb = self.problem
        J, g = self.cost_gradient(np.asarray(plan, dtype=float).ravel(), p)
        J = float(J)
        g = np.asarray(g).reshape(pb.n_free, pb.N, NU) * pb.uav.u_halfwidth
        gmax = float(np.max(np.abs(g))) if g.size else 0.0
        if not (np.isfinite(J) and np.isfinite(gmax)):
            return J, 1.0
        return J, 1.0 / max(gmax, floor * max(1.0, abs(J)))
