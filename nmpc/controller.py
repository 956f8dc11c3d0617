"""Receding-horizon control: solve, apply the first control, shift, repeat (SPEC section 4).

Every call of :meth:`Controller.step` builds a :class:`nmpc.problem.Snapshot` from the UAV states
and the fused target estimate, warm-starts the solver from the previous plan shifted by one step
(primal, and the solver's multipliers; ``warm_start=False`` solves cold every step), and returns the
first control of each UAV. ``record=True`` keeps every step's inputs (:attr:`Controller.snapshots`,
without the warm start) so that the same states can be replayed through other solvers.

**Failures never raise into the simulation.** If the solver raises, returns ``success = False`` or
non-finite values, the controller applies the previous plan shifted by one step (projected onto the
input box; straight flight ``[v0, 0]`` when there is none), records the failure in
:attr:`Controller.history`, and solves again from that plan at the next step. Only malformed input
(wrong shapes) is an error: a :class:`ValueError` naming the argument.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nmpc import uav
from nmpc.problem import Snapshot, shift_plan
from nmpc.solution import Solution, Status, WarmStart
from nmpc.uav import NX


@dataclass(frozen=True)
class StepRecord:
    """One controller step: the solver's ``status``/``success``/``message``, whether the fallback
    plan was applied, the cost of the applied plan, iterations, solver wall time (s) and the largest
    constraint violation of the solver's own final iterate (:attr:`nmpc.solution.Solution.violation`;
    NaN when the solver returned nothing)."""

    step: int
    status: Status
    success: bool
    fallback: bool
    cost: float
    iterations: int
    wall_time: float
    message: str = ""
    violation: float = float("nan")


class Controller:
    """Receding-horizon stepping around one solver built for all UAVs (joint or distributed)."""

    def __init__(self, solver, warm_start: bool = True, record: bool = False):
        problem = getattr(solver, "problem", None)
        if problem is None or problem.free != tuple(range(problem.config.n_uav)):
            raise ValueError("solver must be built for all UAVs (a joint solver or a DistributedSolver)")
        self.solver = solver
        self.problem = problem
        self.warm_start = bool(warm_start)
        self.history: list[StepRecord] = []
        self.record = bool(record)
        self.snapshots: list[Snapshot] = []  # with record: every step's inputs, plan None
        self.plan: np.ndarray | None = None  # (n_uav, N, 2), the plan applied at the last step
        self._duals = None
        self._k = 0

    def reset(self):
        """Forget the previous plan and the history."""
        self.history.clear()
        self.snapshots.clear()
        self.plan, self._duals, self._k = None, None, 0

    def _check_shapes(self, uav_states, target_mean, target_cov):
        n = self.problem.config.n_uav
        X = np.asarray(uav_states, dtype=float)
        if X.shape != (n, NX):
            raise ValueError(f"uav_states must have shape ({n}, {NX}) = [x, y, psi, v, omega], got {X.shape}")
        x = np.asarray(target_mean, dtype=float)
        if x.ndim != 1 or x.shape[0] not in (4, 6):
            raise ValueError(f"target_mean must have shape (6,) (or (4,) with cv4), got {x.shape}")
        P = np.asarray(target_cov, dtype=float)
        if P.shape != (x.shape[0], x.shape[0]):
            raise ValueError(
                f"target_cov must have shape {(x.shape[0],) * 2} matching target_mean, got {P.shape}"
            )
        return X, x, P

    def step(
        self, uav_states, target_mean, target_cov=None, *, target_information=None, measurement_cov=None
    ) -> np.ndarray:
        """Controls ``(n_uav, 2)`` to apply now, from the states ``(n_uav, 5)`` and the fused estimate
        (covariance ``target_cov`` or information ``target_information``, exactly one);
        ``measurement_cov (n_uav, 2, 2)``: every UAV's range/bearing noise, given exactly when the
        planner's ``measurement_noise`` is ``"localisation"``."""
        if (target_cov is None) == (target_information is None):
            raise ValueError("give exactly one of target_cov and target_information")
        mat = target_cov if target_cov is not None else target_information
        X, x, M = self._check_shapes(uav_states, target_mean, mat)
        R = self.problem.check_measurement_cov(measurement_cov)
        pb = self.problem
        previous = None if self.plan is None else shift_plan(self.plan)
        guess = previous if self.warm_start else None
        sol: Solution | None = None
        message = ""
        try:
            if target_cov is None:
                snap = Snapshot.from_information(X, x, M, guess, R)
            else:
                snap = Snapshot(X, x, M, guess, R)
            if self.record:
                copy = None if R is None else np.array(R)
                self.snapshots.append(Snapshot(X.copy(), x.copy(), np.array(snap.target_cov), None, copy))
            warm = None if guess is None else WarmStart(guess, self._duals, 1)
            sol = self.solver.solve(snap, warm)
        except Exception as e:  # a failed solve must never stop the simulation
            message = f"{type(e).__name__}: {e}".splitlines()[0]
        ok = sol is not None and sol.success and np.all(np.isfinite(sol.plan)) and np.all(np.isfinite(sol.u0))
        if ok:
            plan, self._duals = sol.plan, sol.duals
        else:
            plan = previous if previous is not None else np.tile(pb.uav.u_nominal, (pb.config.n_uav, pb.N, 1))
            plan = uav.clip_controls(np.where(np.isfinite(plan), plan, pb.uav.u_nominal), pb.uav)
            self._duals = None
        self.plan = plan
        self.history.append(
            StepRecord(
                step=self._k,
                status="failed" if sol is None else sol.status,
                success=bool(ok),
                fallback=not ok,
                cost=float("nan") if (sol is None or not ok) else sol.cost,
                iterations=0 if sol is None else sol.iterations,
                wall_time=0.0 if sol is None else sol.wall_time,
                message=message if sol is None else sol.message,
                violation=float("nan") if sol is None else float(sol.violation),
            )
        )
        self._k += 1
        return plan[:, 0, :].copy()

    @property
    def failures(self) -> int:
        """Number of steps at which the fallback plan was applied."""
        return sum(r.fallback for r in self.history)
