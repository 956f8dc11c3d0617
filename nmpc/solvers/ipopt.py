"""``ipopt``: interior point on the multiple-shooting transcription (SPEC section 4).

The NLP of :mod:`nmpc.shooting` (scaled controls, scaled states relative to the current state,
dynamics as equality constraints, soft constraints with L1 slacks) is passed to IPOPT through
``casadi.nlpsol`` with SX and ``expand=True``. Two instances are built once: a cold one (IPOPT's
default barrier start) and a warm one (``warm_start_init_point``, ``mu_init = 1e-8``, bound pushes
1e-9) used whenever the previous solve's multipliers are at hand.

* **Cost scaling** per solve: ``scale * (J - J(start))`` with ``scale = 1 / |dJ/du~|_inf`` at the start
  (:meth:`nmpc.single_shooting.SingleShooting.scaling`); the part of J the controls can change is
  only 1e-6..1e-2 of its value, and IPOPT's tolerances now act on that part.
* **Warm start**: the primal start is the previous plan shifted by one step and re-simulated from
  the current state (dynamically consistent). The multipliers are passed *unshifted*, rescaled by
  the ratio of the cost scales: the costates of this horizon-sum objective depend on the distance to
  the end of the horizon (the position multiplier of stage k sums the information gradients of
  stages k..N), not on absolute time, so shifting them by one stage is wrong by one stage —
  measured: shifted duals start with a dual infeasibility of ~9 (scaled) and need 4-5 iterations,
  unshifted ones ~1e-3 and 2 (``shift_duals`` restores the textbook shift).
* Optional **JIT** (``jit=True``): the NLP functions are generated as C, compiled once into a shared
  library cached on disk (:mod:`nmpc.jit`) and loaded at construction, never inside a solve.
"""

from __future__ import annotations

from typing import Annotated, Literal

import casadi as ca
from pydantic import Field

from estimation._config import Config, PositiveFloat
from nmpc.jit import compile_nlp, compiled_nlpsol
from nmpc.problem import Problem
from nmpc.shooting import MultipleShooting
from nmpc.single_shooting import SingleShooting
from nmpc.solution import Solution, Status, WarmStart
from nmpc.solvers._common import solve_multiple_shooting

HESSIANS = ("exact", "limited-memory")


class IpoptOptions(Config):
    """IPOPT's settings on the scaled multiple-shooting NLP."""

    max_iter: Annotated[int, Field(ge=0)] = 100
    """IPOPT iterations."""
    tol: PositiveFloat = 1e-6
    """IPOPT's tolerance on the scaled problem."""
    acceptable_tol: PositiveFloat = 1e-4
    """IPOPT's acceptable tolerance."""
    mu_init_warm: PositiveFloat = 1e-8
    """Barrier parameter of warm starts."""
    warm_bound_push: PositiveFloat = 1e-9
    """Bound pushes of warm starts."""
    hessian: Literal[HESSIANS] = "exact"
    """``exact`` or ``limited-memory``."""
    scale_cost: bool = True
    """Normalise the objective per solve."""
    print_level: Annotated[int, Field(ge=0, le=12)] = 0
    """IPOPT's verbosity."""
    shift_duals: bool = False
    """Shift the multipliers with the plan (the textbook warm start; unshifted ones converge faster here)."""
    jit: bool = False
    """Compile the NLP functions to C once (needs a C compiler)."""
    jit_dir: str = "jit_cache"
    """Folder of the compiled functions."""
    jit_flags: str = "-O1"
    """Compiler flags of the JIT."""


_STATUS = {
    "Solve_Succeeded": "converged",
    "Solved_To_Acceptable_Level": "converged",
    "Maximum_Iterations_Exceeded": "max_iter",
}


def _classify(ret: str, res, p) -> tuple[Status, str]:
    """IPOPT's return status as a status and a message."""
    return _STATUS.get(ret, "failed"), ret


class IpoptSolver:
    """IPOPT on the multiple-shooting NLP; build once, call :meth:`solve` every step."""

    name = "ipopt"

    def __init__(self, problem: Problem, options: IpoptOptions | None = None):
        self.problem = problem
        self.options = options or IpoptOptions()
        self.ss = SingleShooting(problem)
        self.ms = MultipleShooting(problem)
        o = self.options
        base = {
            "print_level": int(o.print_level),
            "sb": "yes",
            "max_iter": int(o.max_iter),
            "tol": o.tol,
            "acceptable_tol": o.acceptable_tol,
            "acceptable_iter": 5,
            "hessian_approximation": o.hessian,
        }
        warm = dict(
            base,
            warm_start_init_point="yes",
            mu_init=o.mu_init_warm,
            warm_start_bound_push=o.warm_bound_push,
            warm_start_slack_bound_push=o.warm_bound_push,
            warm_start_mult_bound_push=o.warm_bound_push,
        )
        common = {"expand": True, "print_time": False, "error_on_fail": False}
        if o.jit:
            lib = compile_nlp("ipopt", self.ms.nlp, dict(common, ipopt=base), o.jit_dir, o.jit_flags)
            self._cold = compiled_nlpsol("ipopt_cold", "ipopt", lib, dict(common, ipopt=base))
            self._warm = compiled_nlpsol("ipopt_warm", "ipopt", lib, dict(common, ipopt=warm))
        else:
            self._cold = ca.nlpsol("ipopt_cold", "ipopt", self.ms.nlp, dict(common, ipopt=base))
            self._warm = ca.nlpsol("ipopt_warm", "ipopt", self.ms.nlp, dict(common, ipopt=warm))

    def solve(self, snapshot, warm_start: WarmStart | None = None) -> Solution:
        o = self.options
        return solve_multiple_shooting(
            self.ss,
            self.ms,
            snapshot,
            warm_start,
            name=self.name,
            cold=self._cold,
            warm=self._warm,
            classify=_classify,
            scale_cost=o.scale_cost,
            shift_duals=o.shift_duals,
        )
