"""What every solver returns, what it may be warm-started from, and the protocol they share.

A solver is built once for a :class:`nmpc.problem.Problem` and then called every step:

    solver.solve(snapshot, warm_start) -> Solution

``Solution.cost`` is the problem cost J of the returned plan evaluated by the one shared function
:attr:`nmpc.single_shooting.SingleShooting.cost_function` (never a solver's internal, scaled or penalised
objective), so costs of different solvers are directly comparable. The returned plan always lies in
the input box (projected) and ``states`` is its rollout through the UAV model, so a plan is
dynamically consistent whatever the solver did internally.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, get_args, runtime_checkable

import numpy as np

#: ``converged``: the solver's own stopping test was met; ``max_iter``: its iteration budget was
#: spent; ``max_time``: its wall-time budget was spent; ``safety_limit``: a solver asked to run to its
#: own stopping rule hit the iteration limit kept against a rule that never fires (ours, reported);
#: ``failed``: an error, non-finite values, or a solver-reported failure. All but ``failed`` return
#: a usable plan (the last iterate).
Status = Literal["converged", "max_iter", "max_time", "safety_limit", "failed"]
#: The statuses, best first.
STATUSES: tuple[Status, ...] = get_args(Status)


@dataclass(frozen=True, eq=False)
class Solution:
    """One solve.

    ``u0 (n_free, 2)``: the first control of each free UAV; ``plan (n_free, N, 2)``: the whole
    control sequence; ``states (n_free, N + 1, 5)``: its rollout from the current states; ``cost``:
    the problem cost J of ``plan``; ``iterations``; ``wall_time`` (s, the whole call);
    ``status`` (:data:`Status`, checked); ``success``: the plan may be applied (every status but
    ``failed``: a solve stopped by a budget returns its last iterate, projected onto the box);
    ``solver``: name;
    ``message``: the solver's own status text; ``violation``: the largest constraint violation
    of the solver's own final iterate before projection — input bounds in units of their
    half-width and, for multiple shooting, dynamics defects in scaled units (km, rad, bound units);
    ``duals``: what a warm start of the
    same solver reuses (:class:`Duals` for multiple shooting,
    one entry per UAV in distributed mode, ``None`` for the gradient solvers).
    """

    u0: np.ndarray
    plan: np.ndarray
    states: np.ndarray
    cost: float
    iterations: int
    wall_time: float
    status: Status
    success: bool
    solver: str
    message: str = ""
    violation: float = 0.0
    duals: Duals | tuple[Duals | None, ...] | None = None
    trace: Trace | None = None

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")


@dataclass(frozen=True, eq=False)
class Trace:
    """The iterates of one solve, for anytime curves: ``iterations (k,)`` (0 is the start),
    ``seconds (k,)`` since the solve call began when each was reached, and ``plans (k, n_free, N, 2)``,
    each iterate's controls (the gradient methods' as they held them, before projection onto the
    input box; the multiple-shooting solvers' read from the iterate, projected). A
    solver stopped at any of these points would return that plan, projected; a solver with many
    iterations keeps a geometric subset of them (every one up to 10, then about 20 per decade),
    always with the last."""

    iterations: np.ndarray
    seconds: np.ndarray
    plans: np.ndarray


@dataclass(frozen=True, eq=False)
class Duals:
    """The multipliers of a multiple-shooting solve, for the next warm start: ``lam_x (nw,)`` of the
    variable bounds and ``lam_g (ng,)`` of the constraints of the scaled NLP, and the cost ``scale``
    that NLP had (multipliers scale with the objective)."""

    lam_x: np.ndarray
    lam_g: np.ndarray
    scale: float


@dataclass(frozen=True, eq=False)
class WarmStart:
    """A starting point: ``plan (n_free, N, 2)`` aligned with the current step, and optionally the
    ``duals`` of a previous solve by the same solver, still to be shifted by ``shift`` steps."""

    plan: np.ndarray
    duals: Duals | tuple[Duals | None, ...] | None = None
    shift: int = 0

    @classmethod
    def from_solution(cls, sol: Solution, steps: int = 1) -> WarmStart:
        """The previous solution shifted by ``steps`` (last control repeated)."""
        from nmpc.problem import shift_plan

        return cls(shift_plan(sol.plan, steps), sol.duals, steps)


@runtime_checkable
class Solver(Protocol):
    """The one protocol: ``name``, the ``problem`` it was built for, and ``solve``."""

    name: str
    problem: object  # the nmpc.problem.Problem it was built for (all UAVs free for a controller)

    def solve(self, snapshot, warm_start: WarmStart | None = None) -> Solution: ...
