"""``gradient``: the paper's Algorithm 1 — penalty gradient descent in single shooting (paper section 4.3).

Faithfully, with the paper's settings as defaults:

1. ``U = U0 = [v0, 0] x N_p`` (optionally the warm start instead), ``Delta = Delta0 = 0.05``;
2. penalised cost
   ``J_mu(U) = J(U) + sum_k mu_v l_v,k (u_v,k - b_v,k)^2 + mu_omega l_omega,k (u_omega,k - b_omega,k)^2``
   with ``l = 1`` where a control violates its bound ``b`` (the indicator) and 0 elsewhere,
   ``mu_v = mu_omega = 1e5``;
3. ``dJ_mu/dU = dH/dU`` from the costate recursion (:mod:`nmpc.costate`) plus the penalty gradient;
4. trial ``U' = U - Delta dJ_mu/dU``; accept it if ``J_mu(U') < J_mu(U)``, otherwise keep ``U`` and
   reduce ``Delta <- alpha Delta`` (``alpha = 0.9``);
5. stop when ``Delta < epsilon = 0.001`` (or at the iteration cap, which the paper does not state).

The step is applied to the *physical* controls (m/s and rad/s) and the unscaled cost, as in the
paper (what that does to the two controls: docs/solvers.md). The returned plan is projected onto
the box. Every iterate is a dynamically consistent plan no worse than the start, so reaching the cap
is a normal stop here (``status = "max_iter"``, ``success = True``).
"""

from __future__ import annotations

import time
from typing import Annotated

import numpy as np
from pydantic import Field

from estimation.config import Config, PositiveFloat
from nmpc.costate import costate_gradient_function
from nmpc.problem import Problem
from nmpc.single_shooting import SingleShooting
from nmpc.solution import Solution, WarmStart
from nmpc.solvers._common import bound_violation, finish, start_plan


class GradientOptions(Config):
    """Algorithm 1's constants (the paper's defaults)."""

    step0: PositiveFloat = 0.05
    """Initial step Delta0 (applied to the physical controls)."""
    alpha: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.9
    """Step reduction factor when a trial does not lower the cost."""
    eps: PositiveFloat = 1e-3
    """Stop when the step is below eps."""
    mu_v: PositiveFloat = 1e5
    """Penalty weight on speed-bound violations."""
    mu_omega: PositiveFloat = 1e5
    """Penalty weight on turn-rate-bound violations."""
    max_iter: Annotated[int, Field(ge=0)] = 2000
    """Cap on the gradient steps tried (the paper states none)."""
    warm: bool = False
    """Start from the warm start instead of U0 = [v0, 0] (the paper restarts from U0)."""


class GradientSolver:
    """The paper's penalty gradient descent; build once per problem."""

    name = "gradient"

    def __init__(self, problem: Problem, options: GradientOptions | None = None):
        self.problem = problem
        self.options = options or GradientOptions()
        self.ss = SingleShooting(problem)
        self.gradient = costate_gradient_function(self.ss)
        self._lo = np.broadcast_to(problem.uav.u_lower, (problem.n_free, problem.N, 2)).ravel()
        self._hi = np.broadcast_to(problem.uav.u_upper, (problem.n_free, problem.N, 2)).ravel()
        mu = np.array([self.options.mu_v, self.options.mu_omega])
        self._mu = np.broadcast_to(mu, (problem.n_free, problem.N, 2)).ravel()

    def penalised(self, U, p):
        """``(J_mu, dJ_mu/dU)`` at flattened controls ``U``."""
        J, g = self.gradient(U, p)
        viol = U - np.clip(U, self._lo, self._hi)  # nonzero exactly where the indicator l = 1
        return float(J) + float(np.sum(self._mu * viol**2)), np.asarray(g).ravel() + 2.0 * self._mu * viol

    def solve(self, snapshot, warm_start: WarmStart | None = None) -> Solution:
        t0 = time.perf_counter()
        pb, o = self.problem, self.options
        snap = pb.check_snapshot(snapshot)
        p = pb.pack(snap, checked=True)
        U = (start_plan(pb, snap, warm_start) if o.warm else pb.straight_plan()).ravel()
        J, g = self.penalised(U, p)
        delta, it = o.step0, 0
        while delta >= o.eps and it < o.max_iter:
            it += 1
            U_try = U - delta * g
            J_try, g_try = self.penalised(U_try, p)
            if np.isfinite(J_try) and J_try < J:
                U, J, g = U_try, J_try, g_try
            else:
                delta *= o.alpha
        status = "converged" if delta < o.eps else "max_iter"
        ok = bool(np.isfinite(J))
        return finish(
            self.ss,
            U.reshape(pb.n_free, pb.N, 2),
            p,
            t0=t0,
            iterations=it,
            status=status if ok else "failed",
            success=ok,
            solver=self.name,
            message=f"step {delta:.3g}",
            violation=bound_violation(pb, U.reshape(pb.n_free, pb.N, 2)),
        )
