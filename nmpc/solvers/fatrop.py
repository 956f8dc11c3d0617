"""``fatrop``: the structure-exploiting interior point of CasADi on the lifted transcription.

FATROP (``casadi.nlpsol(..., "fatrop")``, shipped with CasADi) is an interior-point method like IPOPT
whose linear algebra is a Riccati recursion over the stages of an optimal-control problem: its cost
per iteration is linear in the horizon. It needs the stage-wise layout of :mod:`nmpc.lifted`
(``structure_detection = "auto"`` reads the stages from the sparsity of that NLP), so this solver
always uses the lifted transcription and refuses ``transcription = "condensed"``. The solve itself is
that of ``ipopt`` (:func:`nmpc.solvers._common.solve_multiple_shooting`): the scaled NLP from the
warm start's plan, re-simulated. CasADi's interface takes the primal start only (no dual warm start),
so a warm start is a cold barrier start from a better point; ``mu_init_warm`` lowers the barrier
parameter of those solves.
"""

from __future__ import annotations

from typing import Annotated

import casadi as ca
from pydantic import Field

from estimation.config import Config, PositiveFloat
from nmpc.jit import compile_nlp, compiled_nlpsol
from nmpc.lifted import LiftedShooting
from nmpc.problem import Problem
from nmpc.single_shooting import SingleShooting
from nmpc.solution import Solution, Status, WarmStart
from nmpc.solvers._common import check_transcription, solve_multiple_shooting


class FatropOptions(Config):
    """FATROP's settings on the scaled lifted NLP."""

    max_iter: Annotated[int, Field(ge=0)] = 100
    """FATROP iterations per solve (a budget: status ``max_iter`` when spent)."""
    tol: PositiveFloat = 1e-6
    """FATROP's tolerance on the scaled problem."""
    acceptable_tol: PositiveFloat = 1e-4
    """FATROP's acceptable tolerance."""
    mu_init: PositiveFloat = 1e-1
    """Barrier parameter of cold solves."""
    mu_init_warm: PositiveFloat = 1e-3
    """Barrier parameter of solves started from a warm start's plan (measured on the 6.2(a) loop: 4-5
    iterations instead of 6 at 0.1)."""
    print_level: Annotated[int, Field(ge=0, le=10)] = 0
    """FATROP's verbosity."""
    jit: bool = False
    """Compile the NLP functions to C once (needs a C compiler; :mod:`nmpc.jit`)."""
    jit_dir: str = "jit_cache"
    """Folder of the compiled functions."""
    jit_flags: str = "-O1"
    """Compiler flags of the JIT."""


_STATUS = {"SOLVER_RET_SUCCESS": "converged", "SOLVER_RET_LIMITED": "max_iter"}


def _classify(ret: str, res, p) -> tuple[Status, str]:
    """CasADi's unified return status of FATROP as a status and a message."""
    return _STATUS.get(ret, "failed"), ret


class FatropSolver:
    """FATROP on the lifted NLP; build once, call :meth:`solve` every step."""

    name = "fatrop"
    Options = FatropOptions
    transcriptions = ("lifted",)
    #: why it refuses the other transcription
    why_not = "it needs the stage-wise layout of the lifted transcription"

    def __init__(self, problem: Problem, options: FatropOptions | None = None):
        check_transcription(type(self), problem.config.transcription)
        if not problem.lifted:  # 'auto' below LIFTED_FROM: make_solver resolves it
            raise ValueError("fatrop needs a Problem built with planner.transcription = 'lifted'")
        self.problem = problem
        self.options = o = options or FatropOptions()
        self.ss = SingleShooting(problem)
        self.ms = LiftedShooting(problem)

        def options(mu):
            fatrop = {
                "max_iter": int(o.max_iter),
                "tolerance": o.tol,
                "tol_acceptable": o.acceptable_tol,
                "mu_init": mu,
                "print_level": int(o.print_level),
            }
            return {
                "structure_detection": "auto",
                "equality": [bool(e) for e in self.ms.equality],
                "expand": True,
                "print_time": False,
                "error_on_fail": False,
                "fatrop": fatrop,
            }

        lib = None
        if o.jit:
            lib = compile_nlp("fatrop", self.ms.nlp, options(o.mu_init), o.jit_dir, o.jit_flags)

        def build(name, mu):
            if lib is not None:
                return compiled_nlpsol(name, "fatrop", lib, options(mu))
            return ca.nlpsol(name, "fatrop", self.ms.nlp, options(mu))

        self._cold = build("fatrop_cold", o.mu_init)
        self._warm = build("fatrop_warm", o.mu_init_warm) if o.mu_init_warm != o.mu_init else self._cold

    def solve(self, snapshot, warm_start: WarmStart | None = None) -> Solution:
        return solve_multiple_shooting(
            self.ss,
            self.ms,
            snapshot,
            warm_start,
            name=self.name,
            cold=self._cold,
            warm=self._warm,
            classify=_classify,
            status_key="unified_return_status",
        )
