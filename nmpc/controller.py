"""Receding-horizon control: solve, apply the first control, shift, repeat (paper section 4; docs/nmpc.md).

Every call of :meth:`Controller.step` builds a :class:`nmpc.problem.Snapshot` from the UAV states
and the fused target estimate, warm-starts the solver from the previous plan shifted by one step
(primal, and the solver's multipliers; ``warm_start=False`` solves cold every step), and returns the
first control of each UAV. (A closed loop's observer receives every step's inputs, for replays
through other solvers: :meth:`scenarios.experiments.loop.Step.snapshot`.)

**Failures never raise into the simulation.** If the solver raises, returns ``success = False`` or
non-finite values, the controller applies the previous plan shifted by one step (projected onto the
input box; straight flight ``[v0, 0]`` when there is none), records the failure in
:attr:`Controller.history`, and solves again from that plan at the next step. Only malformed input
(wrong shapes) is an error: a :class:`ValueError` naming the argument.

**Budget stops.** A solve stopped by its iteration or time budget (status ``max_iter``,
``max_time`` or ``safety_limit``: real-time iterations end this way every step) returns its last
iterate, whose cost is finite (:func:`nmpc.solvers._common.finish` fails it otherwise). It is flown,
and recorded as a budget stop (:attr:`StepRecord.budget_stop`), when ``max_violation`` is ``None``
(the default) or its final iterate's constraint violation (:attr:`nmpc.solution.Solution.violation`)
is at most ``max_violation``; otherwise it is treated as a failure (a violation the solver does not
report, NaN, does not pass a limit). A converged solve met the solver's own tolerances and is flown
whatever ``max_violation`` is.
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
    plan was applied, the cost of the applied plan, iterations, solver wall time (s), the largest
    constraint violation of the solver's own final iterate (:attr:`nmpc.solution.Solution.violation`;
    NaN when the solver returned nothing) and whether the plan applied is a budget stop's last
    iterate (``budget_stop``; see the module docstring)."""

    step: int
    status: Status
    success: bool
    fallback: bool
    cost: float
    iterations: int
    wall_time: float
    message: str = ""
    violation: float = float("nan")
    budget_stop: bool = False


#: The statuses of a solve stopped by its budget (:data:`nmpc.solution.Status`): a last iterate
BUDGET_STOPS = ("max_iter", "max_time", "safety_limit")


def check_max_violation(max_violation) -> float | None:
    """``max_violation`` checked: ``None`` or a number > 0 (ValueError naming it otherwise)."""
    if max_violation is None:
        return None
    try:
        v = float(max_violation)
    except (TypeError, ValueError):
        v = float("nan")
    if not v > 0.0:
        raise ValueError(f"max_violation must be None or a number > 0, got {max_violation!r}")
    return v


def flown(status, violation, max_violation: float | None) -> np.ndarray:
    """Whether solves of ``status`` (one or an array) and final ``violation`` are flown: not failed,
    and a budget stop only within ``max_violation`` (None: always). NaN passes no limit."""
    status = np.asarray(status)
    budget = np.isin(status, BUDGET_STOPS)
    ok = status != "failed"
    if max_violation is None:
        return ok
    with np.errstate(invalid="ignore"):
        within = np.asarray(violation, dtype=float) <= max_violation
    return ok & (~budget | within)


def fallback_plan(problem, previous) -> np.ndarray:
    """The plan applied when a solve fails: the previous plan shifted to this step (``previous``,
    ``(..., n_uav, N, 2)``) projected onto the input box, non-finite entries replaced by straight
    flight ``[v0, 0]``; straight flight when there is no previous plan."""
    pb = problem
    if previous is None:
        return np.tile(pb.uav.u_nominal, (pb.config.n_uav, pb.N, 1))
    return uav.clip_controls(np.where(np.isfinite(previous), previous, pb.uav.u_nominal), pb.uav)


class Controller:
    """Receding-horizon stepping around one solver built for all UAVs (joint or distributed);
    ``max_violation``: the largest final violation of a budget stop that is flown (module docstring;
    None: every one)."""

    def __init__(self, solver, warm_start: bool = True, max_violation: float | None = None):
        problem = getattr(solver, "problem", None)
        if problem is None or problem.free != tuple(range(problem.config.n_uav)):
            raise ValueError("solver must be built for all UAVs (a joint solver or a DistributedSolver)")
        self.solver = solver
        self.problem = problem
        self.warm_start = bool(warm_start)
        self.max_violation = check_max_violation(max_violation)
        self.history: list[StepRecord] = []
        self.plan: np.ndarray | None = None  # (n_uav, N, 2), the plan applied at the last step
        self.last: Solution | None = None  # the last step's solution (None if the solver raised)
        self._duals = None
        self._k = 0

    def reset(self):
        """Forget the previous plan and the history."""
        self.history.clear()
        self.plan, self._duals, self._k, self.last = None, None, 0, None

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
            warm = None if guess is None else WarmStart(guess, self._duals, 1)
            sol = self.solver.solve(snap, warm)
        except Exception as e:  # a failed solve must never stop the simulation
            message = f"{type(e).__name__}: {e}".splitlines()[0]
        self.last = sol
        ok = sol is not None and sol.success and np.all(np.isfinite(sol.plan)) and np.all(np.isfinite(sol.u0))
        ok = ok and bool(flown(sol.status, sol.violation, self.max_violation))
        if sol is not None and sol.success and not ok and sol.status in BUDGET_STOPS:
            message = f"{sol.message}; violation {sol.violation:.3g} > max_violation {self.max_violation:g}"
        if ok:
            plan, self._duals = sol.plan, sol.duals
        else:
            plan = fallback_plan(pb, previous)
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
                message=message if sol is None or message else sol.message,
                violation=float("nan") if sol is None else float(sol.violation),
                budget_stop=bool(ok and sol.status in BUDGET_STOPS),
            )
        )
        self._k += 1
        return plan[:, 0, :].copy()

    @property
    def failures(self) -> int:
        """Number of steps at which the fallback plan was applied."""
        return sum(r.fallback for r in self.history)

    @property
    def budget_stops(self) -> int:
        """Number of steps at which a budget stop's last iterate was flown."""
        return sum(r.budget_stop for r in self.history)


@dataclass(frozen=True)
class BatchStep:
    """One step of the R controllers of a batch: the controls to apply ``(R, n_uav, 2)``, the plans
    applied ``(R, n_uav, N, 2)``, and per run (``(R,)``) the solve's wall time (ms), iterations,
    whether it failed, whether the fallback plan was applied and whether the plan applied is a budget
    stop's last iterate (0/1), the cost of the applied plan (NaN on a fallback) and the solver's final
    violation (NaN when not reported); ``measurement_cov`` what the planner was given (``(R, n_uav,
    2, 2)`` or ``None``)."""

    controls: np.ndarray
    plans: np.ndarray
    solve_ms: np.ndarray
    iterations: np.ndarray
    failed: np.ndarray
    fallback: np.ndarray
    cost: np.ndarray
    violation: np.ndarray
    budget_stop: np.ndarray
    measurement_cov: np.ndarray | None = None


class BatchController:
    """The receding-horizon controllers of the ``runs`` runs of a batch, stepped together around one
    solver: each run keeps its own plan, multipliers and history, and gets the same controls as a
    :class:`Controller` of its own. A solver with ``batch(runs)`` (the generated C planner) solves
    all runs in one call and applies the same fallback as :class:`Controller` per run; any other
    solver is called run by run through one :class:`Controller` per run (:attr:`controllers`).
    ``max_violation`` as for :class:`Controller`."""

    def __init__(self, solver, runs: int, warm_start: bool = True, max_violation: float | None = None):
        if int(runs) != runs or runs < 1:
            raise ValueError(f"runs must be an integer >= 1, got {runs!r}")
        self.solver, self.runs, self.warm_start = solver, int(runs), bool(warm_start)
        self.max_violation = check_max_violation(max_violation)
        self.problem = getattr(solver, "problem", None)
        if self.problem is None or self.problem.free != tuple(range(self.problem.config.n_uav)):
            raise ValueError("solver must be built for all UAVs (a joint solver or a DistributedSolver)")
        self._batch = solver.batch(self.runs) if hasattr(solver, "batch") else None
        self.controllers = (
            [] if self._batch else [Controller(solver, warm_start, max_violation) for _ in range(self.runs)]
        )
        self.plans: np.ndarray | None = None  # (R, n_uav, N, 2), the plans applied at the last step

    def close(self) -> None:
        """Give back what the batch solver holds (the generated planner's solver memory) now rather
        than when the object is collected."""
        close = getattr(getattr(self._batch, "generated", None), "close", None)
        if close is not None:
            close()

    def step(self, uav_states, target_mean, target_cov, measurement_cov=None) -> BatchStep:
        """The controls of every run from ``uav_states (R, n_uav, 5)``, ``target_mean (R, 6)``,
        ``target_cov (R, 6, 6)`` and, with localisation noise, ``measurement_cov (R, n_uav, 2, 2)``."""
        R = self.runs
        arrays = [np.asarray(a, dtype=float) for a in (uav_states, target_mean, target_cov)]
        for name, a in zip(("uav_states", "target_mean", "target_cov"), arrays, strict=True):
            if a.ndim < 1 or a.shape[0] != R:
                raise ValueError(f"{name} must have one row per run ({R}), got shape {a.shape}")
        meas = None if measurement_cov is None else np.asarray(measurement_cov, dtype=float)
        if self._batch is not None:
            return self._together(*arrays, meas)
        controls = [
            c.step(
                arrays[0][r], arrays[1][r], arrays[2][r], measurement_cov=None if meas is None else meas[r]
            )
            for r, c in enumerate(self.controllers)
        ]
        last = [c.history[-1] for c in self.controllers]
        self.plans = np.stack([c.plan for c in self.controllers])
        return BatchStep(
            controls=np.stack(controls),
            plans=self.plans,
            solve_ms=np.array([h.wall_time * 1e3 for h in last]),
            iterations=np.array([h.iterations for h in last], dtype=float),
            failed=np.array([h.status == "failed" for h in last], dtype=float),
            fallback=np.array([h.fallback for h in last], dtype=float),
            cost=np.array([h.cost for h in last]),
            violation=np.array([h.violation for h in last]),
            budget_stop=np.array([h.budget_stop for h in last], dtype=float),
            measurement_cov=meas,
        )

    def _together(self, X, x, P, meas) -> BatchStep:
        """One call of the batch solver for every run; a run whose solve failed (or gave non-finite
        values, or stopped at its budget beyond ``max_violation``) flies its fallback plan
        (:func:`fallback_plan`)."""
        pb, R = self.problem, self.runs
        n, N = pb.config.n_uav, pb.N
        for name, a, shape in (
            ("uav_states", X, (n, NX)),
            ("target_mean", x, (6,)),
            ("target_cov", P, (6, 6)),
        ):
            if a.shape != (R, *shape):
                raise ValueError(f"{name} must have shape {(R, *shape)}, got {a.shape}")
        if (meas is None) != (pb.config.measurement_noise == "fixed"):
            pb.check_measurement_cov(None if meas is None else meas[0])  # the error naming the field
        if meas is not None and meas.shape != (R, n, 2, 2):  # malformed input is an error, not a fallback
            raise ValueError(f"measurement_cov must have shape {(R, n, 2, 2)}, got {meas.shape}")
        previous = None if self.plans is None else shift_plan(self.plans)
        guess = previous if self.warm_start else None
        try:
            sol = self._batch.solve(X, x, P, guess, meas)
            status, plan, cost, violation = sol.status, sol.plan, sol.cost, sol.violation
            ok = sol.success & np.all(np.isfinite(plan), axis=(1, 2, 3)) & np.isfinite(cost)
            ok &= flown(status, violation, self.max_violation)
            iterations, wall = sol.iterations, sol.wall_time
        except Exception:  # a failed solve must never stop the simulation
            status, plan, cost = ("failed",) * R, np.full((R, n, N, 2), np.nan), np.full(R, np.nan)
            ok, iterations, wall = np.zeros(R, dtype=bool), np.zeros(R), np.zeros(R)
            violation = np.full(R, np.nan)
        fallback = fallback_plan(pb, previous)
        self.plans = np.where(ok[:, None, None, None], plan, fallback)
        return BatchStep(
            controls=self.plans[:, :, 0, :].copy(),
            plans=self.plans,
            solve_ms=np.asarray(wall, dtype=float) * 1e3,
            iterations=np.asarray(iterations, dtype=float),
            failed=np.array([s == "failed" for s in status], dtype=float),
            fallback=(~ok).astype(float),
            cost=np.where(ok, cost, np.nan),
            violation=np.asarray(violation, dtype=float),
            budget_stop=(ok & np.isin(status, BUDGET_STOPS)).astype(float),
            measurement_cov=meas,
        )
