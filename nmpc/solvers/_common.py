"""Helpers shared by the solvers: turning a plan into a :class:`nmpc.solution.Solution`, the
budgets and traces of a solve (:class:`Recorder`, :class:`IterationWatch`), and the one solve of the
multiple-shooting NLP that ``ipopt``, ``sqp`` and ``fatrop`` share."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Annotated

import casadi as ca
import numpy as np
from pydantic import Field

from nmpc import uav
from nmpc.lifted import LiftedInformation, LiftedShooting
from nmpc.problem import Problem
from nmpc.shooting import MultipleShooting
from nmpc.single_shooting import SingleShooting
from nmpc.solution import Duals, Solution, Status, Trace, WarmStart
from nmpc.transcription import Transcription

#: The iteration limit of a solver asked to run to its own stopping rule (``max_iter = "unlimited"``):
#: ours, not a method's, so that a rule that never fires cannot hang a loop; a solve that hits it
#: reports ``status = "safety_limit"``.
SAFETY_ITER = 1_000_000


def iteration_budget(n, options, n_uav: int):
    """A solver's ``max_iter`` for a budget of ``n`` iterations per solve (``"unlimited"``: its own
    stopping rule, up to :data:`SAFETY_ITER`); a solver class whose ``max_iter`` means something
    else defines its own ``iteration_budget`` (``gradient``: per descent)."""
    return SAFETY_ITER if n == "unlimited" else int(n)


#: The type of every solver's ``max_time`` option: a wall-time budget per solve call (s), or None.
MaxTime = Annotated[float | None, Field(gt=0.0)]


class Recorder:
    """A solve's clock, its time budget and, with ``trace``, the iterates it passes through.

    ``start()`` at the beginning of a solve call; ``spent()`` is true once ``max_time`` seconds
    (None: no budget) have passed; ``keep(iteration, plan)`` records an iterate (every one up to
    10, then a geometric subset of about 20 per decade; ``keep(..., last=True)`` always).
    """

    def __init__(self, max_time: float | None = None, trace: bool = False):
        self.max_time, self.trace = max_time, trace
        self.start()

    def start(self) -> float:
        self.t0 = time.perf_counter()
        self.deadline = self.t0 + self.max_time if self.max_time is not None else float("inf")
        self.iterations, self.seconds, self.plans = [], [], []
        self._next = 0
        return self.t0

    def share(self, k: int, n: int) -> None:
        """Split the budget into ``n`` equal parts taken in turn: part ``k`` (0-based) ends at
        ``t0 + (k + 1) max_time / n`` (the per-UAV descents of ``gradient``)."""
        if self.max_time is not None:
            self.deadline = self.t0 + (k + 1) * self.max_time / n

    def spent(self) -> bool:
        return time.perf_counter() >= self.deadline

    def wants(self, iteration: int) -> bool:
        """Whether :meth:`keep` would record ``iteration`` (so that a caller can skip building it)."""
        return self.trace and iteration >= self._next

    def keep(self, iteration: int, plan, last: bool = False) -> None:
        if not self.trace or (iteration < self._next and not last):
            return
        if self.iterations and self.iterations[-1] >= iteration:
            return
        self.iterations.append(int(iteration))
        self.seconds.append(time.perf_counter() - self.t0)
        self.plans.append(np.array(plan, dtype=float))
        self._next = iteration + 1 if iteration < 10 else max(iteration + 1, int(iteration * 1.12))

    def result(self, shape) -> Trace | None:
        """The recorded :class:`~nmpc.solution.Trace`, plans reshaped to ``shape`` (None untraced)."""
        if not self.trace:
            return None
        plans = np.stack([np.reshape(p, shape) for p in self.plans]) if self.plans else np.zeros((0, *shape))
        return Trace(np.array(self.iterations, dtype=int), np.array(self.seconds), plans)


class IterationWatch(ca.Callback):
    """CasADi's per-iteration callback of an ``nlpsol`` (option ``iteration_callback``) around a
    :class:`Recorder`: it records each iterate ``x`` and stops the solve (CasADi's
    ``User_Requested_Stop``) once the recorder's time budget is spent; ``stopped`` says it did.
    Called at iteration 0 (the start) and after every iteration."""

    def __init__(self, name: str, nx: int, ng: int, np_: int, recorder: Recorder):
        ca.Callback.__init__(self)
        self.sizes = {"x": nx, "f": 1, "g": ng, "lam_x": nx, "lam_g": ng, "lam_p": np_}
        self.recorder, self.count, self.stopped = recorder, 0, False
        self.construct(name, {})

    def reset(self) -> None:
        self.count, self.stopped = 0, False

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.sizes[ca.nlpsol_out(i)], 1)

    def eval(self, arg):
        self.recorder.keep(self.count, np.asarray(arg[0]).ravel())
        self.count += 1
        if self.recorder.spent():
            self.stopped = True
            return [1]
        return [0]


def make_watch(name: str, nlp: dict, max_time: float | None, trace: bool) -> IterationWatch | None:
    """The :class:`IterationWatch` an ``nlpsol`` of ``nlp`` needs for a time budget or a trace, else
    None (no callback: the solve is untouched)."""
    if max_time is None and not trace:
        return None
    sizes = [int(nlp[k].numel()) for k in ("x", "g", "p")]
    return IterationWatch(f"{name}_watch", *sizes, Recorder(max_time, trace))


def with_watch(opts: dict, watch: IterationWatch | None) -> dict:
    """``opts`` with ``iteration_callback`` set to ``watch`` (unchanged without one)."""
    return opts if watch is None else dict(opts, iteration_callback=watch)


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
    trace=None,
) -> Solution:
    """Project ``plan`` onto the box, roll it out, evaluate the shared cost; a non-finite plan or
    cost turns the result into a failure (the plan is then replaced by straight flight). ``trace``
    (a :class:`~nmpc.solution.Trace`) is attached as it is."""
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
        trace=trace,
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


def transcription(problem: Problem) -> Transcription:
    """The constrained solvers' NLP for ``problem``: lifted in information form
    (:class:`nmpc.lifted.LiftedInformation`), lifted (:class:`nmpc.lifted.LiftedShooting`) or
    condensed multiple shooting (:class:`nmpc.shooting.MultipleShooting`), as the problem's
    configuration resolves ``transcription``."""
    if problem.config.information_form:
        return LiftedInformation(problem)
    return LiftedShooting(problem) if problem.lifted else MultipleShooting(problem)


#: Every transcription (nmpc.transcription); a solver class's ``transcriptions`` is the subset it can solve.
TRANSCRIPTIONS = ("condensed", "lifted", "lifted-information")


def check_transcription(solver, transcription: str) -> None:
    """ValueError (naming the field and the allowed values) when the solver class ``solver`` cannot
    pose the problem in ``planner.transcription`` (its ``transcriptions``; ``why_not`` says why)."""
    allowed = solver.transcriptions
    if transcription != "auto" and transcription not in allowed:
        raise ValueError(
            f"planner.transcription = {transcription!r} cannot be solved by {solver.name}: {solver.why_not}; "
            f"use {' or '.join(repr(t) for t in ('auto', *allowed))}"
        )


def resolve_transcription(solver, config):
    """``config`` with ``transcription`` fixed, after :func:`check_transcription`: for a solver class
    that can use only one, that one; ``auto`` as ``ipopt`` resolves it (lifted from
    ``LIFTED_FROM``) where the solver takes that choice, else the solver's first (``sqp``:
    condensed)."""
    check_transcription(solver, config.transcription)
    allowed = solver.transcriptions
    if len(allowed) == 1 and config.transcription != allowed[0]:
        return config.replace(transcription=allowed[0])
    if config.transcription == "auto" and ("lifted" if config.lifted else "condensed") not in allowed:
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
    ms: Transcription,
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
    watch: IterationWatch | None = None,
) -> Solution:
    """One solve of the multiple-shooting NLP ``ms`` by a CasADi ``nlpsol``.

    Starts from :func:`start_plan` and its rollout; with ``scale_cost`` the objective is
    ``scale * (J - J(start))`` with ``scale`` from :meth:`SingleShooting.scaling`. With the
    :class:`~nmpc.solution.Duals` of a warm start the ``warm`` instance is called (else ``cold``) from
    those multipliers rescaled by the ratio of the cost scales, shifted with the plan if
    ``shift_duals``. ``classify(return_status, result, p) -> (status, message)`` maps the plugin's
    return status (the entry ``status_key`` of its stats); non-finite iterates or multipliers fail.
    A converged solve's multipliers are the solution's ``duals``. ``watch``: the
    :class:`IterationWatch` both instances were built with (a time budget or a trace); a solve it
    stopped reports ``max_time``.
    """
    t0 = time.perf_counter() if watch is None else watch.recorder.start()
    if watch is not None:
        watch.reset()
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
    iterations = stats.get("iter_count", 0)
    if watch is not None and watch.stopped:
        status = "max_time"
        message = f"time budget of {watch.recorder.max_time * 1e3:g} ms spent after {iterations} iterations"
    w = np.asarray(res["x"]).ravel()
    new = Duals(np.asarray(res["lam_x"]).ravel(), np.asarray(res["lam_g"]).ravel(), scale)
    if not all(np.all(np.isfinite(v)) for v in (w, new.lam_x, new.lam_g)):
        status = "failed"
    failed = status == "failed"
    trace = None
    if watch is not None and watch.recorder.trace:
        rec = watch.recorder
        rec.keep(iterations, w, last=True)  # the iterate returned, if the callback did not see it
        trace = rec.result((ms.nw,))
        trace = Trace(trace.iterations, trace.seconds, np.stack([ms.plan_from(x) for x in trace.plans]))
    return finish(
        ss,
        plan0 if failed else ms.plan_from(w),
        p,
        t0=t0,
        iterations=iterations,
        status=status,
        success=status != "failed",  # a budget's stop returns its last iterate, to be flown
        solver=name,
        message=message,
        violation=0.0 if failed else ms.violation(w, p),
        duals=new if status == "converged" else None,
        trace=trace,
    )
