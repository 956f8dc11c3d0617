"""``sqp``: CasADi ``sqpmethod`` with the code-generable active-set QP solver ``qrqp``.

The same multiple-shooting NLP and solve as ``ipopt`` (:mod:`nmpc.shooting`,
:func:`nmpc.solvers._common.solve_multiple_shooting`). ``qrqp`` needs convex QPs, so the (indefinite)
Lagrangian Hessian is replaced by

    H = lam_f scale (J_a' (d2 phi/da2) J_a + d2 E/dw2) + diag+(sum_{dynamics} lam_g,i d2 g_i/dw2) + delta I

with the information cost written as ``phi(a(w))``: ``a`` the 3 N_p entries of the per-step position
information ``A_m`` (the nonlinear part: bearings, ranges) and ``phi`` the criterion of the
covariance recursion driven by them, which is *convex* in ``a`` (``Y_m`` is a matrix-concave,
increasing function of the ``A``'s and every criterion is convex and decreasing in ``Y``); ``E`` the
effort terms; ``diag+(M) = diag(max(0, M_ii))``; ``delta`` regularises directions the cost does not
see (last controls, slacks). The first term is the generalised Gauss-Newton matrix of the cost; of
the dynamics curvature only the non-negative diagonal is kept, and the soft constraints are only
linearised. ``H`` is positive semidefinite by construction, so every QP is convex.

On the information-form lifted transcription (``transcription = "lifted-information"``,
:class:`nmpc.lifted.LiftedInformation`) the criterion is convex in the stage variables themselves,
so the cost's own Hessian is kept whole and the constraints' curvature dropped but for the
dynamics' non-negative diagonal (:func:`information_gauss_newton_hessian`):

    H = lam_f scale d2 J/dw2 + diag+(sum_{dynamics} lam_g,i d2 g_i/dw2) + delta I,

block-diagonal in the stages, so the QP's KKT system is banded and its size linear in N_p. A vanishing step
(``Search_Direction_Becomes_Too_Small``) at a point with dual infeasibility at most ``acceptable_du``
and violation at most 1e-6 counts as converged. Why this matrix, and what the alternatives do:
docs/nmpc.md and docs/solvers.md.
"""

from __future__ import annotations

from typing import Annotated, Literal

import casadi as ca
import numpy as np
from pydantic import Field

from estimation.config import Config, NonNegativeFloat, PositiveFloat
from nmpc.lifted import LiftedInformation
from nmpc.problem import Problem
from nmpc.shooting import MultipleShooting
from nmpc.single_shooting import SingleShooting
from nmpc.solution import Solution, Status, WarmStart
from nmpc.solvers._common import (
    MaxTime,
    check_transcription,
    make_watch,
    solve_multiple_shooting,
    transcription,
    with_watch,
)

HESSIANS = ("gauss-newton", "limited-memory", "exact")


class SqpOptions(Config):
    """sqpmethod's settings on the scaled multiple-shooting NLP."""

    max_iter: Annotated[int, Field(ge=0)] = 50
    """SQP iterations per solve (a budget: status ``max_iter`` when spent)."""
    max_time: MaxTime = None
    """Wall-time budget per solve call (s; unset: none), checked after every iteration; status
    ``max_time`` when spent."""
    trace: bool = False
    """Record every iterate and when it was reached (``Solution.trace``, for anytime curves)."""
    tol_pr: PositiveFloat = 1e-8
    """Primal stopping tolerance (scaled problem)."""
    tol_du: PositiveFloat = 1e-6
    """Dual stopping tolerance (scaled problem)."""
    acceptable_du: PositiveFloat = 1e-4
    """A stop on a vanishing step counts as converged if the dual infeasibility is below this (and
    the iterate is feasible)."""
    hessian: Literal[HESSIANS] = "gauss-newton"
    """``gauss-newton`` (above), ``limited-memory`` (BFGS) or ``exact`` (indefinite; comparison only)."""
    regularization: NonNegativeFloat = 1e-6
    """delta, the regularisation of directions the cost does not see."""
    warm: bool = True
    """Start from the warm start's primal and dual values."""


def positive_diagonal(H):
    """``diag(max(0, H_ii))``: the non-negative diagonal of a curvature matrix (couplings dropped)."""
    return ca.diag(ca.fmax(0.0, ca.diag(H)))


def gauss_newton_hessian(
    problem: Problem, ms: MultipleShooting, regularization: float, convexify: bool = True
) -> ca.Function:
    """``(x, p, lam_f, lam_g) -> H`` (full symmetric) as described in the module docstring."""
    N = problem.N
    uav_xy = problem.uav_xy(ms.positions)
    increments = problem.information_increments(uav_xy)
    a_of_w = ca.vertcat(*[ca.vertcat(A[0, 0], A[0, 1], A[1, 1]) for _, A in increments])
    a = ca.SX.sym("a", 3 * N)
    As = [
        ca.vertcat(ca.horzcat(a[3 * m], a[3 * m + 1]), ca.horzcat(a[3 * m + 1], a[3 * m + 2]))
        for m in range(N)
    ]
    phi = problem.information_cost(As)
    hess_phi = ca.Function("hess_phi", [a, problem.p], [ca.hessian(phi, a)[0]])
    J_a = ca.jacobian(a_of_w, ms.w)
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", ms.ng)
    H_cost = ca.mtimes([J_a.T, hess_phi(a_of_w, problem.p), J_a])
    if isinstance(ms.J_effort, ca.SX):  # effort/rate terms: convex quadratics, exact Hessian
        H_cost = H_cost + ca.hessian(ms.J_effort, ms.w)[0]
    # curvature of the dynamics only: the soft constraints ``|p - q|^2 / r_min^2 - 1 >= 0`` keep out of
    # a disc, their weighted curvature is negative definite and would make the QP nonconvex
    dyn = ms.gd.ravel()
    H_con = ca.hessian(ca.dot(lam_g[dyn], ms.g[dyn]), ms.w)[0]
    if convexify:
        H_con = positive_diagonal(H_con)
    H = lam_f * problem.p_cost_scale * H_cost + H_con + regularization * ca.SX.eye(ms.nw)
    return ca.Function(
        "nlp_hess_l", [ms.w, problem.p, lam_f, lam_g], [H], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]
    )


def information_gauss_newton_hessian(
    problem: Problem, li: LiftedInformation, regularization: float
) -> ca.Function:
    """``(x, p, lam_f, lam_g) -> H`` on the information-form lifted NLP (module docstring): the
    cost's Hessian, the UAV dynamics' non-negative curvature diagonal and ``delta I``."""
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", li.ng)
    rows = li.gx.ravel().tolist()
    H_con = positive_diagonal(ca.hessian(ca.dot(lam_g[rows], li.g[rows]), li.w)[0])
    H = lam_f * problem.p_cost_scale * ca.hessian(li.J, li.w)[0] + H_con + regularization * ca.SX.eye(li.nw)
    return ca.Function(
        "nlp_hess_l", [li.w, problem.p, lam_f, lam_g], [H], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]
    )


def sqpmethod_options(problem: Problem, ms: MultipleShooting | LiftedInformation, o: SqpOptions) -> dict:
    """sqpmethod's options for ``o``: qrqp, quiet, expanded, and the Hessian :func:`gauss_newton_hessian`
    (or BFGS, or the exact one). Also what :mod:`nmpc.codegen` generates C from."""
    opts = {
        "qpsol": "qrqp",
        "qpsol_options": {
            "print_iter": False,
            "print_header": False,
            "print_info": False,
            "error_on_fail": False,
        },
        "print_time": False,
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "expand": True,
        "max_iter": int(o.max_iter),
        "tol_pr": o.tol_pr,
        "tol_du": o.tol_du,
        "error_on_fail": False,
    }
    if o.hessian == "gauss-newton" and isinstance(ms, LiftedInformation):
        opts["hess_lag"] = information_gauss_newton_hessian(problem, ms, o.regularization)
    elif o.hessian == "gauss-newton":
        opts["hess_lag"] = gauss_newton_hessian(problem, ms, o.regularization)
    elif o.hessian == "limited-memory":
        opts["hessian_approximation"] = "limited-memory"
    return opts


class SqpSolver:
    """sqpmethod + qrqp on the multiple-shooting NLP with a Gauss-Newton-type Hessian."""

    name = "sqp"
    Options = SqpOptions
    transcriptions = ("condensed", "lifted-information")
    #: why it refuses the other transcription
    why_not = (
        "its Gauss-Newton Hessian needs a cost convex in the variables: the condensed one, or the lifted "
        "one in information form (in covariance form the lifted Lagrangian is indefinite)"
    )

    def __init__(self, problem: Problem, options: SqpOptions | None = None):
        check_transcription(type(self), problem.config.transcription)
        self.problem = problem
        self.options = options or SqpOptions()
        o = self.options
        self.ss = SingleShooting(problem)
        self.ms = transcription(problem)
        self._watch = make_watch("sqp", self.ms.nlp, o.max_time, o.trace)
        opts = with_watch(sqpmethod_options(problem, self.ms, o), self._watch)
        self._solver = ca.nlpsol("sqp", "sqpmethod", self.ms.nlp, opts)

    def _classify(self, ret: str, res, p) -> tuple[Status, str]:
        """sqpmethod's return status as a status and a message."""
        if ret == "Solve_Succeeded":
            return "converged", ret
        if ret == "Maximum_Iterations_Exceeded":
            return "max_iter", ret
        if ret == "Search_Direction_Becomes_Too_Small" and self._acceptable(res, p):
            return "converged", ret + " (acceptable KKT point)"
        return "failed", ret

    def _acceptable(self, res, p) -> bool:
        """A vanishing SQP step at a point that is (nearly) a KKT point."""
        w = np.asarray(res["x"]).ravel()
        if not np.all(np.isfinite(w)):
            return False
        du = self.ms.stationarity(w, p, res["lam_x"], res["lam_g"])
        return du <= self.options.acceptable_du and self.ms.violation(w, p) <= 1e-6

    def solve(self, snapshot, warm_start: WarmStart | None = None) -> Solution:
        return solve_multiple_shooting(
            self.ss,
            self.ms,
            snapshot,
            warm_start if self.options.warm else None,
            name=self.name,
            cold=self._solver,
            warm=self._solver,
            classify=self._classify,
            watch=self._watch,
        )
