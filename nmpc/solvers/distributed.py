"""Distributed planning: each UAV optimises its own controls in turn (the paper's J_i, section 4).

One sub-problem per UAV (:class:`nmpc.problem.Problem` with ``free = (i,)``) and one solver for each,
all built once. At every step the UAVs are visited in order (one Gauss-Seidel pass): UAV i
minimises the common cost J over its own controls while the others follow their latest plans (the
ones already updated in this pass, the shifted previous plans for the rest). A sub-solve that fails
leaves that UAV on its previous plan. The result is reported as one :class:`Solution` over all UAVs
with the joint problem's cost, the summed iterations and wall time, and the worst status.
"""

from __future__ import annotations

import time

import numpy as np

from nmpc.problem import PlannerConfig, Problem, Snapshot
from nmpc.single_shooting import SingleShooting
from nmpc.solution import STATUSES, Solution, WarmStart


class DistributedSolver:
    """Sequential per-UAV solves behind the same ``solve(snapshot, warm_start)`` protocol.

    ``make(problem) -> solver`` builds the per-UAV solver (any solver of :mod:`nmpc.solvers`).
    """

    def __init__(self, config: PlannerConfig, make):
        self.problem = Problem(config)  # the joint problem: validation, cost and rollout of the result
        self.ss = SingleShooting(self.problem)
        self.solvers = [make(Problem(config, free=(i,))) for i in range(config.n_uav)]
        self.name = f"distributed-{self.solvers[0].name}"

    def solve(self, snapshot, warm_start: WarmStart | None = None) -> Solution:
        t0 = time.perf_counter()
        pb = self.problem
        snap = pb.check_snapshot(snapshot)
        if warm_start is not None and warm_start.plan is not None:
            plan = np.array(warm_start.plan, dtype=float)
            if plan.shape != (pb.n_free, pb.N, 2):
                raise ValueError(
                    f"warm_start.plan must have shape ({pb.n_free}, {pb.N}, 2), got {plan.shape}"
                )
        else:
            plan = pb.full_plan(snap).copy()
        duals = (
            list(warm_start.duals) if (warm_start is not None and warm_start.duals) else [None] * pb.n_free
        )
        shift = 0 if warm_start is None else warm_start.shift
        iterations, worst, messages = 0, "converged", []
        for i, solver in enumerate(self.solvers):
            sub = Snapshot(
                snap.uav_states, snap.target_mean, snap.target_cov, plan.copy(), snap.measurement_cov
            )
            sol = solver.solve(sub, WarmStart(plan[i : i + 1], duals[i], shift))
            iterations += sol.iterations
            worst = max(worst, sol.status, key=STATUSES.index)
            if sol.success:
                plan[i] = sol.plan[0]
            duals[i] = sol.duals
            messages.append(sol.message)
        p = pb.pack(snap, checked=True)
        return Solution(
            u0=plan[:, 0, :].copy(),
            plan=plan,
            states=self.ss.states(plan, p),
            cost=self.ss.cost(plan, p),
            iterations=iterations,
            wall_time=time.perf_counter() - t0,
            status=worst,
            success=worst != "failed",
            solver=self.name,
            message="; ".join(m for m in messages if m),
            duals=tuple(duals),
        )
