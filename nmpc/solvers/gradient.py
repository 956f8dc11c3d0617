"""``gradient``: the paper's Algorithm 1 as published (Algorithm 1, eq. 26-46), penalty gradient descent.

The defaults are the published method; every choice the project could make otherwise is an option,
so that a user can flip one and see what it does (docs/solvers.md has the measurements):

========== ========================= ===================================================
option     published (default)       alternative
========== ========================= ===================================================
criterion  ``det``: L_m = -|Y_m|m|   ``logdet``: L_m = -log |Y_m|m| (the planner's D)
model      ``cv4`` [x, vx, y, vy]    ``cv6``: the filter's 6-state CV model
costate    ``stagewise`` (eq. 33-39) ``exact``: the total derivative, dH/du = dJ/du
rule       ``paper``                 ``monotone``: take a trial step only if it lowers J
penalty    ``linear``, /bound        ``quadratic`` in physical units
start      ``U0`` = [v0, 0] x N_p    ``warm``: the previous plan, shifted
descent    ``per-uav`` (the J_i)     ``joint``: all free UAVs' controls at once
output     ``last`` iterate          ``best``: the iterate of J_min
========== ========================= ===================================================

The **paper rule** (Algorithm 1): ``Delta = Delta0``, ``J_min = inf``; while ``Delta > eps``:
evaluate ``J`` and ``dH/du`` at ``U``; if ``J < J_min`` then ``J_min = J``, else
``Delta <- alpha Delta``; then always ``U <- U - Delta dH/du`` (not monotone). The **monotone rule**
evaluates the trial ``U - Delta dH/du`` and takes it only if it lowers ``J``, else shrinks ``Delta``
(every iterate is then the best so far, so ``output`` does not matter).

``J`` is the penalised cost: ``sum_m L_m`` over m = k+1 .. k+N_p (the paper's stage m = k does not
depend on the controls and is left out) plus the bound penalty, which is zero inside the box (and
the problem's effort and soft terms, zero by default). The penalty of a control component with
bound half-width ``b`` around its centre ``c`` (``[v0, 0]``, ``[dv_max, omega_max]``) is
``mu l S`` with ``S = (|u - c| - b) / b`` (linear, eq. 28-29) or ``mu l (|u - c| - b)^2``
(quadratic), ``l = 1`` where ``S > 0``. The step acts on the physical controls (m/s, rad/s).
``per-uav`` descends on each free UAV's controls in turn with the others' plans as last computed
(the warm start's plan, shifted, for the UAVs still to come), each with its own ``Delta`` from
``Delta0``. The returned plan is clipped to the bounds (the autopilot saturates). The iteration
budget (``max_iter``, 2000 per descent by default) is not in the paper, whose only stopping rule is
``Delta <= eps``: a descent it stops reports ``status = "max_iter"`` (still a usable plan);
``max_iter = "unlimited"`` runs the paper's rule alone, up to our safety limit (``status = "safety_limit"``
if hit), and ``max_time`` bounds the solve's wall time (``status = "max_time"``).
``Solution.cost`` is the problem's cost (:mod:`nmpc.single_shooting`), the one every solver is
compared on, not the descent's own ``J``.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from estimation.config import Config, PositiveFloat
from nmpc.costate import COSTATES, STAGE_COSTS, costate_gradient_function, position_cost
from nmpc.jit import BufferedFunction, compile_function
from nmpc.problem import PLANNING_MODELS, Problem, Snapshot
from nmpc.single_shooting import SingleShooting
from nmpc.solution import STATUSES, Solution, WarmStart
from nmpc.solvers._common import (
    SAFETY_ITER,
    MaxTime,
    Recorder,
    bound_violation,
    check_transcription,
    finish,
    start_plan,
)

SWITCHES = {  # option: (published, alternative)
    "criterion": ("det", "logdet"),
    "model": ("cv4", "cv6"),
    "costate": ("stagewise", "exact"),
    "rule": ("paper", "monotone"),
    "penalty": ("linear", "quadratic"),
    "start": ("U0", "warm"),
    "descent": ("per-uav", "joint"),
    "output": ("last", "best"),
}
# The monotone log-det method on the problem's own model and exact gradient (docs/solvers.md's
# alternatives together, except the start and the output, which it shares with the published one).
MONOTONE_LOGDET = {"criterion": "logdet", "model": "cv6", "costate": "exact", "rule": "monotone",
                   "penalty": "quadratic", "descent": "joint"}  # fmt: skip


class GradientOptions(Config):
    """Algorithm 1's switches and constants (defaults: the method as the paper publishes it)."""

    criterion: Literal[STAGE_COSTS] = "det"
    """Stage cost: ``det`` (L_m = -|Y_m|, the paper's) or ``logdet`` (L_m = -log |Y_m|)."""
    model: Literal[PLANNING_MODELS] = "cv4"
    """Target model of the descent's information: ``cv4`` (the paper's 4-state) or ``cv6``."""
    costate: Literal[COSTATES] = "stagewise"
    """``stagewise`` (the paper's: each stage's own measurement term) or ``exact`` (dJ/du)."""
    rule: Literal["paper", "monotone"] = "paper"
    """``paper``: always step, shrink Delta when J does not beat J_min; ``monotone``: step only
    when the trial lowers J."""
    penalty: Literal["linear", "quadratic"] = "linear"
    """Bound penalty: ``linear`` in the violation over the bound (the paper's) or ``quadratic``."""
    start: Literal["U0", "warm"] = "U0"
    """Start of each solve: ``U0`` = [v0, 0] x N_p (the paper's) or ``warm``, the previous plan."""
    descent: Literal["per-uav", "joint"] = "per-uav"
    """``per-uav``: each UAV on its own controls in turn (the paper's J_i); ``joint``: all at once."""
    output: Literal["last", "best"] = "last"
    """Plan returned: the ``last`` iterate (the paper's) or the ``best`` (J_min) one."""
    step0: PositiveFloat = 0.05
    """Initial step Delta0 (on the physical controls)."""
    alpha: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.9
    """Step reduction factor."""
    eps: PositiveFloat = 1e-3
    """Stop when the step is at most eps."""
    mu_v: PositiveFloat = 1e5
    """Penalty weight on speed-bound violations."""
    mu_omega: PositiveFloat = 1e5
    """Penalty weight on turn-rate-bound violations."""
    max_iter: int | Literal["unlimited"] = 2000
    """Iteration budget of one descent (not in the paper, which stops by its rule Delta <= eps
    alone); status ``max_iter`` when spent. ``"unlimited"``: the paper's rule alone, with our safety
    limit of 1 000 000 iterations per descent (``SAFETY_ITER``), reported as status
    ``safety_limit`` when hit."""
    max_time: MaxTime = None
    """Wall-time budget per solve call (s; unset: none), checked before every iteration; status
    ``max_time`` when spent. The per-UAV descents share it equally, each ending by its part (as if
    each UAV planned on its own computer in its share of the time)."""
    trace: bool = False
    """Record the iterates of the whole plan and when each was reached (``Solution.trace``)."""
    jit: bool = False
    """Compile the cost-and-gradient function to C once (needs a C compiler; same numbers to
    round-off, about 10x faster)."""
    jit_dir: str = "jit_cache"
    """Folder of the compiled functions."""
    jit_flags: str = "-O1"
    """Compiler flags of the JIT."""

    @field_validator("max_iter", mode="before")
    @classmethod
    def _budget(cls, v):
        if v != "unlimited" and (isinstance(v, bool) or not isinstance(v, int) or v < 0):
            raise ValueError('must be an integer >= 0 or "unlimited"')
        return v

    @model_validator(mode="after")
    def _step_above_eps(self):
        if self.step0 <= self.eps:
            raise ValueError(f"step0 = {self.step0:g} must be above eps = {self.eps:g} (else no step)")
        return self

    def setting(self) -> str:
        """``"published"``, or the flipped switches as ``"name=value, ..."``."""
        flipped = [f"{k}={getattr(self, k)}" for k, (pub, _) in SWITCHES.items() if getattr(self, k) != pub]
        return ", ".join(flipped) or "published"


class _Descent:
    """One objective of the method: ``(J, dH/du)`` of the penalised cost for one set of free UAVs."""

    def __init__(self, problem: Problem, o: GradientOptions):
        self.problem = problem
        self.ss = SingleShooting(problem)
        if o.criterion == "logdet" and o.costate == "exact":  # the problem's own D cost (same numbers)
            fn = costate_gradient_function(self.ss)
        else:
            fn = costate_gradient_function(self.ss, position_cost(self.ss, o.criterion, o.costate))
        self.gradient = BufferedFunction(compile_function(fn, o.jit_dir, o.jit_flags) if o.jit else fn)
        shape = (problem.n_free, problem.N, 2)
        self.lo = np.broadcast_to(problem.uav.u_lower, shape).ravel()
        self.hi = np.broadcast_to(problem.uav.u_upper, shape).ravel()
        self.h = np.broadcast_to(problem.uav.u_halfwidth, shape).ravel()
        self.mu = np.broadcast_to([o.mu_v, o.mu_omega], shape).ravel()
        self.linear = o.penalty == "linear"

    def __call__(self, U, p):
        (J,), g = self.gradient(U, p)
        viol = U - np.clip(U, self.lo, self.hi)  # nonzero exactly where the indicator l = 1
        if not viol.any():
            return float(J), g
        if self.linear:  # mu S with S = (|u - c| - b) / b = |viol| / b
            pen, dpen = self.mu * np.abs(viol) / self.h, self.mu * np.sign(viol) / self.h
        else:
            pen, dpen = self.mu * viol**2, 2.0 * self.mu * viol
        return float(J) + float(np.sum(pen)), g + dpen


class GradientSolver:
    """The paper's penalty gradient descent and its switches; build once per problem."""

    name = "gradient"
    Options = GradientOptions
    transcriptions = ("condensed",)
    #: why it refuses the other transcription
    why_not = "it plans by single shooting"

    @staticmethod
    def iteration_budget(n, options: GradientOptions, n_uav: int):
        """``max_iter`` for a budget of ``n`` iterations per solve: the per-UAV descents share it
        (``n // n_uav`` each); ``"unlimited"``: the paper's rule alone."""
        if n == "unlimited":
            return "unlimited"
        return int(n) // n_uav if options.descent == "per-uav" else int(n)

    def __init__(self, problem: Problem, options: GradientOptions | None = None):
        check_transcription(type(self), problem.config.transcription)
        self.problem = problem
        self.options = o = options or GradientOptions()
        if o.model == "cv6" and problem.config.planning_model == "cv4":
            raise ValueError(
                "gradient option model = 'cv6' needs planner.planning_model = 'cv6' "
                "(a 4-state target estimate cannot be expanded)"
            )
        self.ss = SingleShooting(problem)
        config = problem.config.replace(planning_model=o.model, criterion="D")
        groups = [(i,) for i in problem.free] if o.descent == "per-uav" else [problem.free]
        self.descents = [_Descent(Problem(config, free=g), o) for g in groups]

    def descend(self, f, U, p, rec: Recorder | None = None, note=None):
        """One descent of ``f`` (one of :attr:`descents`) from the flat controls ``U`` with its parameters
        ``p``; returns the raw (unclipped) ``(U, iterations, Delta, status)``. ``rec``: the solve's
        :class:`~nmpc.solvers._common.Recorder` (its time budget is checked before every iteration);
        ``note(iterations, U)`` is called after every iteration when it traces."""
        o = self.options
        cap = SAFETY_ITER if o.max_iter == "unlimited" else o.max_iter
        tracing = rec is not None and rec.trace and note is not None
        delta, it, timed_out = o.step0, 0, False
        if o.rule == "monotone":
            J, g = f(U, p)
            while delta > o.eps and it < cap:
                if rec is not None and rec.spent():
                    timed_out = True
                    break
                it += 1
                U_try = U - delta * g
                J_try, g_try = f(U_try, p)
                if np.isfinite(J_try) and J_try < J:
                    U, J, g = U_try, J_try, g_try
                else:
                    delta *= o.alpha
                if tracing:
                    note(it, U)
            ok = np.isfinite(J)
        else:
            J_min, best, ok = np.inf, U, True
            while delta > o.eps and it < cap:
                if rec is not None and rec.spent():
                    timed_out = True
                    break
                J, g = f(U, p)
                if not (np.isfinite(J) and np.all(np.isfinite(g))):  # left the model's domain
                    ok, U = bool(np.isfinite(J_min)), best
                    break
                it += 1
                if J < J_min:
                    J_min, best = J, U
                else:
                    delta *= o.alpha
                U = U - delta * g
                if tracing:
                    note(it, best if o.output == "best" else U)
            if o.output == "best" and np.isfinite(J_min):
                U = best
        if not ok:
            status = "failed"
        elif delta <= o.eps:
            status = "converged"
        elif timed_out:
            status = "max_time"
        else:
            status = "safety_limit" if o.max_iter == "unlimited" else "max_iter"
        return U, it, delta, status

    def solve(self, snapshot, warm_start: WarmStart | None = None) -> Solution:
        pb, o = self.problem, self.options
        rec = Recorder(o.max_time, o.trace)
        t0 = rec.t0
        snap = pb.check_snapshot(snapshot)
        p = pb.pack(snap, checked=True)
        plan = start_plan(pb, snap, warm_start).copy()  # the others' plans as last computed
        full = pb.full_plan(snap).copy()
        iterations, steps, statuses = 0, [], []
        rec.keep(0, plan)
        for k, f in enumerate(self.descents):
            rec.share(k, len(self.descents))  # each UAV's descent its share of the time budget
            rows = [pb.free.index(i) for i in f.problem.free]
            U = (plan[rows] if o.start == "warm" else f.problem.straight_plan()).ravel()
            full[list(pb.free)] = plan
            sub = Snapshot(snap.uav_states, snap.target_mean, snap.target_cov, full, snap.measurement_cov)

            def note(it, U, rows=rows, before=iterations):
                if not rec.wants(before + it):
                    return
                now = plan.copy()
                now[rows] = U.reshape(len(rows), pb.N, 2)
                rec.keep(before + it, now)

            U, it, delta, status = self.descend(f, U, f.problem.pack(sub), rec, note)
            plan[rows] = U.reshape(len(rows), pb.N, 2)
            iterations += it
            steps.append(f"{delta:.3g}")
            statuses.append(status)
        rec.keep(iterations, plan, last=True)
        status = max(statuses, key=STATUSES.index)  # the worst descent's
        if status == "max_time":
            message = f"time budget of {o.max_time * 1e3:g} ms spent after {iterations} iterations; "
        elif status == "safety_limit":
            message = f"safety limit of {SAFETY_ITER} iterations per descent hit (ours, not the paper's); "
        else:
            message = ""
        return finish(
            self.ss,
            plan,
            p,
            t0=t0,
            iterations=iterations,
            status=status,
            success=status != "failed",
            solver=self.name,
            message=message + "step " + ", ".join(steps),
            violation=bound_violation(pb, plan),
            trace=rec.result((pb.n_free, pb.N, 2)),
        )
