"""The solvers of the attitude-correction NLP, behind one small protocol, and the corrector.

Each solver takes a :class:`~estimation.attitude.problem.CorrectionProblem` and the
:class:`CorrectionConfig`, builds what it needs once, and then solves per parameter column:

* ``"gauss-newton"`` (default, the Monte-Carlo path): a fixed number of damped Gauss-Newton steps
  from ``theta*``, unrolled into one CasADi Function (and mapped over many calls at once);
* ``"ipopt"``: the reference, ``nlpsol("ipopt")``;
* ``"sqp"``: ``nlpsol("sqpmethod")`` with the ``qrqp`` QP solver;
* ``"gradient"``: the paper's baseline, steepest descent on the unweighted ``||I(theta)||`` from
  ``theta*`` with a normalised step that is reduced when the cost does not fall (no prior).

**Rank deficiency.** With one platform, a rotation about the line of sight to it leaves ``I``
unchanged: three residuals, rank two. The prior fixes that direction; with ``w -> 0`` the solution
tends to the minimum-(prior-)norm step from ``theta*``, which is what the paper's gradient descent
from ``theta*`` does implicitly. The Gauss-Newton steps add a relative damping of 1e-12 so that the
step stays defined at ``w = 0`` and is that minimum-norm step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Annotated, ClassVar, Literal

import casadi as ca
import numpy as np
from pydantic import Field

from estimation.attitude.problem import WEIGHTS, CorrectionProblem
from estimation.checks import InvalidInputError, finite
from estimation.config import Config, PositiveFloat


@dataclass(frozen=True)
class Correction:
    """One correction: attitude (3,), the objective at it, iterations, solver status, wall time (s)."""

    attitude: np.ndarray
    cost: float
    iterations: int
    status: str
    wall_time: float


class CorrectionSolver:
    """The protocol: ``solve`` one parameter column ``p (n_par,)`` to ``(theta (3,), f, iterations,
    status)``; ``solve_many`` columns ``P (n_par, K)`` to attitudes ``(K, 3)`` (one by one unless a
    solver has a batched path)."""

    name: ClassVar[str]

    def __init__(self, problem: CorrectionProblem, config: CorrectionConfig):
        self.problem, self.config = problem, config

    def solve(self, p: np.ndarray) -> tuple[np.ndarray, float, int, str]:
        raise NotImplementedError

    def solve_many(self, P: np.ndarray) -> np.ndarray:
        return np.stack([self.solve(P[:, k])[0] for k in range(P.shape[1])])


class GaussNewtonSolver(CorrectionSolver):
    """``config.iterations`` damped Gauss-Newton steps from theta*, unrolled into one Function."""

    name = "gauss-newton"

    def __init__(self, problem, config):
        super().__init__(problem, config)
        p, q = problem.p, problem.q
        prior = q["weight"] / q["var_att"]
        th = q["att_nav"]
        for _ in range(config.iterations):
            r, J, W = problem.residual(th, p)
            A = ca.mtimes(J.T, ca.mtimes(W, J)) + ca.diag(prior)
            g = ca.mtimes(J.T, ca.mtimes(W, r)) + prior * (th - q["att_nav"])
            # a relative damping of 1e-12 keeps the step defined when w = 0 (rank-2 A with one
            # platform) and makes it the minimum-norm step there
            A = A + 1e-12 * ca.trace(A) / 3 * ca.SX.eye(3)
            th = th - ca.solve(A, g)
        self.function = ca.Function(
            "attitude_gauss_newton", [p], [th, problem.objective(th, p)], ["p"], ["theta", "f"]
        )
        # CasADi's buffer interface: bound numpy arrays, a fraction of the cost of a dict call
        self._buf, self._trigger = self.function.buffer()
        self._arg = np.zeros(self.function.size1_in(0))
        self._theta, self._cost = np.zeros(3), np.zeros(1)
        self._buf.set_arg(0, memoryview(self._arg))
        self._buf.set_res(0, memoryview(self._theta))
        self._buf.set_res(1, memoryview(self._cost))
        self._mapped = {}  # batch size -> the Function mapped over that many columns

    def solve(self, p):
        self._arg[:] = p
        self._trigger()
        return self._theta.copy(), float(self._cost[0]), self.config.iterations, "fixed_steps"

    def solve_many(self, P):
        K = P.shape[1]
        if K not in self._mapped:
            self._mapped[K] = self.function.map(K)
        return np.array(self._mapped[K](P)[0]).T


class _NlpsolSolver(CorrectionSolver):
    """A CasADi ``nlpsol`` plugin on the problem, started at theta*."""

    plugin: ClassVar[str]

    def __init__(self, problem, config):
        super().__init__(problem, config)
        nlp = {"x": problem.theta, "p": problem.p, "f": problem.f}
        self._nlp = ca.nlpsol(f"attitude_{self.name}", self.plugin, nlp, self.options(config))

    def solve(self, p):
        sol = self._nlp(x0=p[self.problem.slices["att_nav"]], p=p)
        stats = self._nlp.stats()
        theta, f = np.array(sol["x"]).ravel(), float(sol["f"])
        return theta, f, int(stats.get("iter_count", -1)), str(stats.get("return_status", ""))


class IpoptSolver(_NlpsolSolver):
    """IPOPT, the reference."""

    name, plugin = "ipopt", "ipopt"

    @staticmethod
    def options(config):
        return {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": config.tol * 1e-2,
            "ipopt.max_iter": 200,
        }


class SqpSolver(_NlpsolSolver):
    """``sqpmethod`` with the ``qrqp`` QP solver."""

    name, plugin = "sqp", "sqpmethod"

    @staticmethod
    def options(config):
        return {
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


class GradientSolver(CorrectionSolver):
    """The paper's baseline: steepest descent on ||I(theta)|| from theta*, normalised steps."""

    name = "gradient"

    def solve(self, p):
        c, plain = self.config, self.problem.plain
        th = p[self.problem.slices["att_nav"]].copy()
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
        return th, float(self.problem.objective(th, p)), it, status


SOLVERS: dict[str, type[CorrectionSolver]] = {
    s.name: s for s in (GaussNewtonSolver, IpoptSolver, SqpSolver, GradientSolver)
}


class CorrectionConfig(Config):
    """How the attitude correction is solved (the number of platforms is the problem's, not a setting)."""

    solver: Literal[tuple(SOLVERS)] = "gauss-newton"
    """``gauss-newton`` (fixed damped steps, the fast path), ``ipopt`` (the reference), ``sqp``
    (sqpmethod + qrqp) or ``gradient`` (the paper's steepest descent, no prior)."""
    prior_weight: Annotated[float, Field(ge=0.0, le=1e6)] = 1e-6
    """Weight w of the navigation-attitude prior (0: the paper's unregularised problem)."""
    weights: Literal[WEIGHTS] = "covariance"
    """The platform residuals' weights: ``covariance``, each residual whitened by its covariance
    (evaluated at the navigation attitude); ``paper``, the paper's unweighted sum of squares (eq. 15),
    with which a platform's range error leaves the attitude alone."""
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


class AttitudeCorrector:
    """The correction NLP for a number of platforms and the solver of ``config``, built once and
    solved per call. One instance serves any number of runs, one call at a time: the fast path
    solves in buffers bound to the instance, so threads need one instance each."""

    def __init__(self, config: CorrectionConfig | None = None, n_platforms: int = 1):
        self.config = config = CorrectionConfig() if config is None else config
        self.problem = CorrectionProblem(n_platforms, config.weights)
        self.n_platforms = self.problem.n_platforms
        self.solver = SOLVERS[config.solver](self.problem, config)

    def correct(self, params) -> Correction:
        """Solve for one parameter column ``params (n_par,)`` (see
        :func:`~estimation.attitude.problem.pack_params`)."""
        p = finite(params, "params", "AttitudeCorrector.correct").reshape(-1)
        if p.size != self.problem.n_par:
            raise InvalidInputError(
                f"AttitudeCorrector.correct: params must have {self.problem.n_par} entries "
                f"(pack_params), got {p.size}"
            )
        t0 = time.perf_counter()
        theta, f, iterations, status = self.solver.solve(p)
        return Correction(theta, f, iterations, status, time.perf_counter() - t0)

    def correct_many(self, P) -> np.ndarray:
        """Attitudes ``(K, 3)`` for parameter columns ``P (n_par, K)``; one mapped call on the fast path."""
        P = finite(P, "P", "AttitudeCorrector.correct_many")
        if P.ndim != 2 or P.shape[0] != self.problem.n_par:
            raise InvalidInputError(
                f"AttitudeCorrector.correct_many: P must be (n_par = {self.problem.n_par}, K), got {P.shape}"
            )
        return self.solver.solve_many(P)
