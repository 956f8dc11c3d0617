"""``ipopt``: interior point on the multiple-shooting transcription (docs/nmpc.md).

IPOPT (``casadi.nlpsol``, SX, ``expand=True``) solves the scaled NLP of :mod:`nmpc.shooting`,

    min_w  scale (J(w) - J(start))   s.t.  dynamics defects = 0,  h + s >= 0,  s >= 0,  |u~| <= 1,

with ``scale = 1 / |dJ/du~|_inf`` at the start (:meth:`nmpc.single_shooting.SingleShooting.scaling`;
``scale_cost=False``: no scaling), by :func:`nmpc.solvers._common.solve_multiple_shooting`. The start
is the warm start's plan (else the snapshot's, else straight flight) re-simulated from the current
state. Two instances are built once: a cold one (IPOPT's default barrier start) and a warm one
(``warm_start_init_point``, ``mu_init_warm``, bound pushes ``warm_bound_push``), called whenever the
previous solve's multipliers are at hand; they are passed rescaled by the ratio of the cost scales
and *unshifted* (``shift_duals`` shifts them with the plan; why unshifted, and what it measures:
docs/nmpc.md). With ``jit=True`` the NLP functions are compiled once (:mod:`nmpc.jit`) and loaded at
construction, never inside a solve.
"""

from __future__ import annotations

from typing import Annotated, Literal

import casadi as ca
from pydantic import Field

from estimation.config import Config, PositiveFloat
from nmpc.jit import compile_nlp, compiled_nlpsol
from nmpc.problem import Problem
from nmpc.single_shooting import SingleShooting
from nmpc.solution import Solution, Status, WarmStart
from nmpc.solvers._common import (
    TRANSCRIPTIONS,
    MaxTime,
    make_watch,
    solve_multiple_shooting,
    transcription,
    with_watch,
)

HESSIANS = ("exact", "limited-memory")


class IpoptOptions(Config):
    """IPOPT's settings on the scaled multiple-shooting NLP."""

    max_iter: Annotated[int, Field(ge=0)] = 100
    """IPOPT iterations per solve (a budget: status ``max_iter`` when spent)."""
    max_time: MaxTime = None
    """Wall-time budget per solve call (s; unset: none). Checked after every iteration, so a solve
    may overrun it by one iteration; status ``max_time`` when spent."""
    trace: bool = False
    """Record every iterate and when it was reached (``Solution.trace``, for anytime curves)."""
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
    Options = IpoptOptions
    transcriptions = TRANSCRIPTIONS
    #: why it refuses the other transcription
    why_not = ""

    def __init__(self, problem: Problem, options: IpoptOptions | None = None):
        self.problem = problem
        self.options = options or IpoptOptions()
        self.ss = SingleShooting(problem)
        self.ms = transcription(problem)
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
        self._watch = make_watch("ipopt", self.ms.nlp, o.max_time, o.trace)
        cold, warm = (with_watch(dict(common, ipopt=opts), self._watch) for opts in (base, warm))
        if o.jit:
            lib = compile_nlp("ipopt", self.ms.nlp, dict(common, ipopt=base), o.jit_dir, o.jit_flags)
            self._cold = compiled_nlpsol("ipopt_cold", "ipopt", lib, cold)
            self._warm = compiled_nlpsol("ipopt_warm", "ipopt", lib, warm)
        else:
            self._cold = ca.nlpsol("ipopt_cold", "ipopt", self.ms.nlp, cold)
            self._warm = ca.nlpsol("ipopt_warm", "ipopt", self.ms.nlp, warm)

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
            watch=self._watch,
        )
