"""Helpers shared by the solvers: turning a plan into a :class:`nmpc.solution.Solution`, and the
one solve of the multiple-shooting NLP that ``ipopt`` and ``sqp`` share."""

from __future__ import annotations

import time
from collections.abc import Callable

import casadi as ca
import numpy as np

from nmpc import uav
from nmpc.problem import Problem
from nmpc.shooting import MultipleShooting
from nmpc.single_shooting import SingleShooting
from nmpc.solution import Duals, Solution, Status, WarmStart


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


#: the solvers that can pose the problem in each transcription (``auto`` resolves to the only one)
TRANSCRIPTIONS_OF = {
    "ipopt": ("condensed", "lifted"),
    "fatrop": ("lifted",),
    "sqp": ("condensed",),
    "gradient": ("condensed",),
    "gradient-scaled": ("condensed",),
    "codegen": ("condensed",),
}
_WHY = {
    "fatrop": "it needs the stage-wise layout of the lifted transcription",
    "sqp": "its Gauss-Newton Hessian is that of the condensed cost (the lifted Lagrangian is indefinite)",
    "gradient": "it plans by single shooting",
    "gradient-scaled": "it plans by single shooting",
    "codegen": "it is the sqp solver generated as C",
}


def check_transcription(solver: str, transcription: str) -> None:
    """ValueError (naming the field and the allowed values) when ``solver`` cannot pose the problem
    in ``planner.transcription``."""
    allowed = TRANSCRIPTIONS_OF.get(solver, ("condensed", "lifted"))
    if transcription != "auto" and transcription not in allowed:
        raise ValueError(
            f"planner.transcription = {transcription!r} cannot be solved by {solver}: {_WHY[solver]}; "
            f"use {' or '.join(repr(t) for t in ('auto', *allowed))}"
        )


def resolve_transcription(solver: str, config):
    """``config`` with ``transcription`` fixed for a solver that can use only one (``auto`` resolves
    to it), after :func:`check_transcription`."""
    check_transcription(solver, config.transcription)
    allowed = TRANSCRIPTIONS_OF.get(solver, ("condensed", "lifted"))
    if len(allowed) == 1 and config.transcription != allowed[0]:
        return config.replace(transcription=allowed[0])
    return config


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


def solve_multiple_shooting(
    ss: SingleShooting,
    ms: MultipleShooting,
    snapshot,
    warm_start: WarmStart | None,
    *,
    name: str,
    cold: ca.Function,
    warm: ca.Function,
    classify: Callable[[str, dict, np.ndarray], tuple[Status, str]],
    scale_cost: bool = True,
    shift_duals: bool = False,
    status_key: str = "return_status",
) -> Solution:
    """One solve of the multiple-shooting NLP ``ms`` by a CasADi ``nlpsol``.

    Starts from :func:`start_plan` and its rollout; with ``scale_cost`` the objective is
    ``scale * (J - J(start))`` with ``scale`` from :meth:`SingleShooting.scaling`. With the
    :class:`~nmpc.solution.Duals` of a warm start the ``warm`` instance is called (else ``cold``) from
    those multipliers rescaled by the ratio of the cost scales, shifted with the plan if
    ``shift_duals``. ``classify(return_status, result, p) -> (status, message)`` maps the plugin's
    return status (the entry ``status_key`` of its stats); non-finite iterates or multipliers fail.
    A converged solve's multipliers are the solution's ``duals``.
    """
    t0 = time.perf_counter()
    pb = ss.problem
    snap = pb.check_snapshot(snapshot)
    plan0 = start_plan(pb, snap, warm_start)
    p = pb.pack(snap, checked=True)
    scale, offset = 1.0, 0.0
    if scale_cost:
        J0, scale = ss.scaling(plan0, p)
        offset = J0 if np.isfinite(J0) else 0.0
    p[pb.layout.cost_scale.slice], p[pb.layout.cost_offset.slice] = scale, offset
    w0 = ms.initial_guess(plan0, ss.states(plan0, p), p)
    args = dict(x0=w0, p=p, lbx=ms.lbx, ubx=ms.ubx, lbg=ms.lbg, ubg=ms.ubg)
    duals = None if warm_start is None else warm_start.duals
    solver = cold
    if duals is not None:
        lam_x, lam_g = duals.lam_x, duals.lam_g
        if shift_duals:
            lam_x, lam_g = ms.shift(lam_x, lam_g, warm_start.shift)
        ratio = scale / duals.scale  # multipliers scale with the objective
        args.update(lam_x0=lam_x * ratio, lam_g0=lam_g * ratio)
        solver = warm
    try:
        res = solver(**args)
        stats = solver.stats()
    except RuntimeError as e:  # evaluation errors (NaN in the model) surface here
        return evaluation_failure(ss, plan0, p, t0, name, e)
    status, message = classify(str(stats.get(status_key, "unknown")), res, p)
    w = np.asarray(res["x"]).ravel()
    new = Duals(np.asarray(res["lam_x"]).ravel(), np.asarray(res["lam_g"]).ravel(), scale)
    if not all(np.all(np.isfinite(v)) for v in (w, new.lam_x, new.lam_g)):
        status = "failed"
    failed = status == "failed"
    return finish(
        ss,
        plan0 if failed else ms.plan_from(w),
        p,
        t0=t0,
        iterations=stats.get("iter_count", 0),
        status=status,
        success=status == "converged",
        solver=name,
        message=message,
        violation=0.0 if failed else ms.violation(w, p),
        duals=new if status == "converged" else None,
    )
