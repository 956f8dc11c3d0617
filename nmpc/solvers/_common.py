"""Helpers shared by the solvers: turning a plan into a :class:`nmpc.solution.Solution`."""

from __future__ import annotations

import time

import numpy as np

from nmpc import uav
from nmpc.problem import Problem
from nmpc.single_shooting import SingleShooting
from nmpc.solution import Solution, Status


def finish(
    single: SingleShooting,
    plan,
    p,
    *,
    t0: float,
    iterations: int,
    status: Status,
    success: bool,
    solver: str,
    message: str = "",
    violation: float = 0.0,
    duals=None,
) -> Solution:
    """Project ``plan`` onto the box, roll it out, evaluate the shared cost; a non-finite plan or
    cost turns the result into a failure (the plan is then replaced by straight flight)."""
    problem = single.problem
    plan = np.asarray(plan, dtype=float)
    if not np.all(np.isfinite(plan)):
        plan = problem.straight_plan()
        status, success, message = "failed", False, (message + "; non-finite plan").lstrip("; ")
    plan = uav.clip_controls(plan, problem.uav)
    states = single.states(plan, p)
    cost = single.cost(plan, p)
    if not np.isfinite(cost) and success:
        status, success, message = "failed", False, (message + "; non-finite cost").lstrip("; ")
    return Solution(
        u0=plan[:, 0, :].copy(),
        plan=plan,
        states=states,
        cost=cost,
        iterations=int(iterations),
        wall_time=time.perf_counter() - t0,
        status=status,
        success=bool(success),
        solver=solver,
        message=message,
        violation=float(violation),
        duals=duals,
    )


def evaluation_failure(single: SingleShooting, plan, p, t0: float, solver: str, error: Exception) -> Solution:
    """The failed Solution of an NLP call that raised (e.g. NaN in a model evaluation): the starting
    plan, projected and rolled out, with the error's first line as the message."""
    return finish(
        single,
        plan,
        p,
        t0=t0,
        iterations=0,
        status="failed",
        success=False,
        solver=solver,
        message=str(error).splitlines()[0],
    )


def bound_violation(problem: Problem, plan) -> float:
    """Largest violation of the input box by a raw plan, in units of the bounds' half-width."""
    cfg = problem.uav
    z = np.abs((np.asarray(plan, dtype=float) - cfg.u_center) / cfg.u_halfwidth)
    return float(np.max(z - 1.0, initial=0.0)) if np.all(np.isfinite(z)) else float("inf")


def start_plan(problem: Problem, snap, warm_start) -> np.ndarray:
    """The free UAVs' starting plan: the warm start's, else the snapshot's, else straight flight."""
    if warm_start is not None and warm_start.plan is not None:
        plan = np.asarray(warm_start.plan, dtype=float)
        if plan.shape != (problem.n_free, problem.N, 2):
            raise ValueError(
                f"warm_start.plan must have shape ({problem.n_free}, {problem.N}, 2), got {plan.shape}"
            )
        if np.all(np.isfinite(plan)):
            return uav.clip_controls(plan, problem.uav)
    return problem.free_plan(snap)
